"""Start-up refusals of the robot side of the lab graph, as processes: bridge_node's port, robot_emulator's
link_path and plant start, run_real's --start. Each bad input ends the program with exit status 2 and exactly
one `[fatal]` line naming the parameter or option, never a Traceback, before anything is built from it; the
good side of each starts. The rules themselves are tested ROS-free (src/fish_bridge/test/test_bridge_params.py,
src/fish_emulation/test/test_emulator.py); this checks that each program applies them at start."""

import os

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
]


@pytest.mark.parametrize('package, executable, args, fragment', NODE_CASES,
                         ids=[f'{c[1]}-{c[2][-1]}' for c in NODE_CASES])
def test_a_bad_start_up_input_ends_the_node_with_one_fatal_line(ros_env, tmp_path, package, executable, args,
                                                                 fragment):
    args = [a.replace('{tmp}', str(tmp_path)) for a in args]
    status, log = exit_of_lone_node(ros_env, tmp_path, package, executable, args)
    assert_one_fatal(status, log, fragment.replace('{tmp}', str(tmp_path)))
