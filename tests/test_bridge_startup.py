"""Start-up refusals of the robot side of the lab graph, as processes: bridge_node's port, robot_emulator's
link_path and plant start, run_real's --start. Each bad input ends the program with exit status 2 and exactly
one `[fatal]` line naming the parameter or option, never a Traceback, before anything is built from it; the
good side of each starts. The rules themselves are tested ROS-free (src/fish_bridge/test/test_bridge_params.py,
src/fish_emulation/test/test_emulator.py); this checks that each program applies them at start."""

import os
import subprocess
import sys
import time

import pytest

from ros_probe import exit_of_lone_node

pytestmark = pytest.mark.integration
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def assert_one_fatal(status, text, fragment):
    fatal = [line for line in text.splitlines() if line.startswith('[fatal]')]
    assert status == 2 and len(fatal) == 1 and fragment in fatal[0] and 'Traceback' not in text, \
        f'status {status}, expected one [fatal] line with {fragment!r}:\n{text}'


# (package, executable, ros args ('{tmp}': the test's folder), fragment of the [fatal] line)
NODE_CASES = [
    ('fish_bridge', 'bridge_node', ['-p', 'port:=socket://'], "port 'socket://': socket:// needs HOST:PORT"),
    ('fish_bridge', 'bridge_node', ['-p', 'port:=socket://localhost:99999'], 'port number from 1 to 65535'),
    ('fish_bridge', 'bridge_node', ['-p', 'port:=socket://localhost:7777?logging=loud'], "option logging='loud'"),
    ('fish_bridge', 'bridge_node', ['-p', 'port:={tmp}'], 'is a directory, not a serial device'),
    # link_path: a file there would be replaced by the pty link (its content lost) and removed on exit
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}/notes.txt'],
     "link_path '{tmp}/notes.txt' is a regular file: the emulator replaces only a symlink to a pty"),
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}/to_notes'], 'is a symlink to {tmp}/notes.txt'),
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}'], 'is a directory'),
    # the plant's start, fdm_sim_node's rule
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}/robot', '-p', 'initial_pose:=[9.0, 9.0, 0.0]'],
     'initial_pose [9.0, 9.0, 0.0]: start position x = 9.0 m is outside [0.025, 0.575] m'),
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}/robot', '-p', 'initial_twist:=[0.0, 0.0, 20.0]'],
     'initial_twist [0.0, 0.0, 20.0]: start twist [0.0, 0.0, 20.0] is faster than the odometry rules allow'),
]
NOTES = 'the lab notes: not to be lost\n'


def files(tmp_path):
    (tmp_path / 'notes.txt').write_text(NOTES)
    (tmp_path / 'to_notes').symlink_to(tmp_path / 'notes.txt')


@pytest.mark.parametrize('package, executable, args, fragment', NODE_CASES,
                         ids=[f'{c[1]}-{c[2][-1]}' for c in NODE_CASES])
def test_a_bad_start_up_input_ends_the_node_with_one_fatal_line(ros_env, tmp_path, package, executable, args,
                                                                 fragment):
    files(tmp_path)
    args = [a.replace('{tmp}', str(tmp_path)) for a in args]
    status, log = exit_of_lone_node(ros_env, tmp_path, package, executable, args)
    assert_one_fatal(status, log, fragment.replace('{tmp}', str(tmp_path)))
    assert (tmp_path / 'notes.txt').read_text() == NOTES and os.readlink(tmp_path / 'to_notes') == \
        str(tmp_path / 'notes.txt')
    assert not os.path.lexists(tmp_path / 'robot')


def test_robot_emulator_takes_a_stale_pty_link_and_removes_only_its_own(ros_env, tmp_path):
    """The good side: a symlink to a pty left by a killed emulator is replaced, and removed on exit."""
    from fish_bringup.runner import Graph
    link = tmp_path / 'robot'
    link.symlink_to('/dev/pts/99999')
    with Graph(ros_env, str(tmp_path / 'logs')) as graph:
        node = graph.start('fish_emulation', 'robot_emulator', ros_args=['-p', f'link_path:={link}'])
        deadline = time.monotonic() + 60
        while os.readlink(link) == '/dev/pts/99999' and node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert node.alive() and os.readlink(link).startswith('/dev/pts/') and os.path.exists(link), node.log_tail()
    assert node.proc.returncode == 0 and not os.path.lexists(link), node.log_tail()


def test_run_real_refuses_a_start_outside_the_tank_before_calibrating(ros_env, tmp_path):
    out = tmp_path / 'out'
    r = subprocess.run([sys.executable, os.path.join(ROOT, 'ros2_ws', 'run_real.py'), '--emulate', '--start', '9,9,0',
                        '--out', str(out)], capture_output=True, text=True, timeout=300, env=ros_env)
    assert_one_fatal(r.returncode, r.stdout + r.stderr, '--start 9,9,0: start position x = 9.0 m is outside')
    assert 'calibrating' not in r.stdout and not out.exists()
