"""run_real's start checks, ROS-free (in-process main()): --start, and with --emulate the emulated robot's
start after --params and --set, are checked like fdm_sim_node's start (fish_fdm_sim.walls.validate_start)
before the emulated camera is calibrated and before any node starts: one [fatal] line, exit 2. Both sides of
each wall; nothing is started on the good side (check_start alone)."""

import pytest

from fish_bringup import real
from fish_bringup.graphs import lab_graph

# (argv, words of the [fatal] line; None: taken)
STARTS = [
    (['--emulate', '--start', '9,9,0'], '--start 9,9,0: start position x = 9.0 m is outside [0.025, 0.575] m'),
    (['--emulate', '--start', '0.0249,0.3,0'], 'x = 0.0249 m is outside'),
    (['--emulate', '--start', '0.025,0.3,0'], None),
    (['--emulate', '--start', '0.3,0.575,0'], None),
    (['--emulate', '--start', '0.3,0.5751,0'], 'y = 0.5751 m is outside'),
    (['--emulate', '--start=-0.1,0.3,0'], 'x = -0.1 m is outside'),
    (['--emulate', '--start', 'on'], None),
    (['--start', '9,9,0'], '--start 9,9,0: start position x = 9.0 m'),          # the lab records it: no nonsense
    (['--start', '0.3,0.3,0'], None),
    # the emulated robot's own start, when --set (or --params) overrides the one --start gives it
    (['--emulate', '--set', 'robot_emulator.initial_pose=[0.3,0.7,0.0]'],
     'robot_emulator initial_pose [0.3, 0.7, 0.0]: start position y = 0.7 m is outside'),
    (['--emulate', '--set', 'robot_emulator.initial_twist=[0.6,0.0,0.0]'],
     'robot_emulator initial_twist [0.6, 0.0, 0.0]: start twist [0.6, 0.0, 0.0] is faster than the odometry rules'),
    (['--emulate', '--set', 'robot_emulator.initial_twist=[0.5,0.0,0.0]'], None),
    (['--emulate', '--set', 'robot_emulator.plant=false', '--set', 'robot_emulator.initial_pose=[9.0,9.0,0.0]'],
     None),                                                         # no plant: its start is not used
]


@pytest.mark.parametrize('argv, words', STARTS, ids=[' '.join(a) for a, _ in STARTS])
def test_the_start_is_checked_before_anything_starts(tmp_path, argv, words):
    args = real.build_parser().parse_args([*argv, '--out', str(tmp_path / 'out')])
    spec = lab_graph(args.controller, args.emulate, args.record)
    if words is None:
        real.check_start(args, spec)
        return
    with pytest.raises(real.startup.Fatal) as e:
        real.check_start(args, spec)
    assert words in str(e.value), str(e.value)


def test_a_start_outside_the_tank_ends_run_real_at_once(tmp_path, capsys):
    out = tmp_path / 'out'
    assert real.main(['--emulate', '--start', '9,9,0', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == ['[fatal] run_real.py: --start 9,9,0: start position x = 9.0 m is outside [0.025, '
                                '0.575] m: the 0.6 m tank, less the body radius 0.025 m at each wall']
    assert not out.exists()                                          # nothing made, nothing calibrated
