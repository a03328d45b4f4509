"""ExcitationPolicy: seeded random on-times, holds near the walls, placement requests, done after `steps`."""

import numpy as np
import pytest

from fish_core.tank import TANK_SIZE_M, near_wall
from fish_record.excitation import EXCITATION, SHELL_PARAMETERS, ExcitationPolicy

MIDDLE = (0.3, 0.3, 0.0, 0.0, 0.0, 0.0)


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_on_times_are_seeded_uniform_and_stop_after_steps():
    a, b = (ExcitationPolicy({'seed': 3, 'steps': 200, 'on_time_min': 0.3, 'on_time_max': 0.6}) for _ in range(2))
    actions = []
    while not a.done:
        step = a.step(MIDDLE)
        assert step.action == b.step(MIDDLE).action and step.reference is None and step.plan is None
        actions.append(step.action)
    assert len(actions) == 200 and b.done
    x = np.array(actions)
    assert x.min() >= 0.3 and x.max() <= 0.6 and abs(x.mean() - 0.45) < 0.02
    other = ExcitationPolicy({'seed': 4, 'on_time_min': 0.3, 'on_time_max': 0.6})
    assert actions[:5] != [other.step(MIDDLE).action for _ in range(5)]


def test_a_wall_holds_asks_for_a_placement_and_the_put_back_robot_resumes():
    clock = Clock()
    p = ExcitationPolicy({'seed': 0, 'placement_retry': 5.0}, clock=clock)
    assert p.step(MIDDLE).diagnostics == {'episode': 1, 'episode_step': 1}
    wall = (0.05, 0.3, 0.0, 0.0, 0.0, 0.0)
    assert p.step(wall) is None
    pose, why = p.take_placement()
    assert why == 'near a wall' and not near_wall(pose[:2], 0.08 + 0.05)
    assert p.take_placement() is None
    assert p.step(wall) is None and p.take_placement() is None        # not yet time to ask again
    clock.now = 5.0
    assert p.step(wall) is None and p.take_placement()[1] == 'waiting for the robot to be put back'
    assert p.step((0.3, 0.3, 0.0, 0.05, 0.0, 0.0)) is None              # put back but still moving
    step = p.step(MIDDLE)
    assert step.diagnostics == {'episode': 2, 'episode_step': 1}


def test_long_episodes_are_cut():
    p = ExcitationPolicy({'max_episode_steps': 3})
    assert [p.step(MIDDLE) is None for _ in range(4)] == [False, False, False, True]
    assert '3 steps in this episode' in p.take_placement()[1]


def test_the_schemas():
    with pytest.raises(ValueError, match='on_time_min'):
        ExcitationPolicy({'on_time_min': 0.0})
    with pytest.raises(ValueError, match='on_time_min <= on_time_max'):
        ExcitationPolicy({'on_time_min': 0.8, 'on_time_max': 0.5})
    assert 'goal_tolerance' not in SHELL_PARAMETERS and SHELL_PARAMETERS['max_state_age'].default == 0.1
    assert all(p.read_only for p in EXCITATION)


# the tank is fish_core.tank's, as the odometry rules' (no tank_size of its own): both sides of each wall's margin
@pytest.mark.parametrize('x, y, holds', [
    (0.08, 0.3, False), (0.0799, 0.3, True),
    (TANK_SIZE_M - 0.08, 0.3, False), (TANK_SIZE_M - 0.0799, 0.3, True),
    (0.3, TANK_SIZE_M - 0.08, False), (0.3, TANK_SIZE_M - 0.0799, True),
    (0.3, 0.08, False), (0.3, 0.0799, True),
])
def test_the_walls_are_those_of_the_tank(x, y, holds):
    assert (ExcitationPolicy({'wall_margin': 0.08}).step((x, y, 0.0, 0.0, 0.0, 0.0)) is None) == holds


def test_the_tank_size_is_not_a_parameter():
    assert 'tank_size' not in EXCITATION
    with pytest.raises(ValueError, match='unknown parameter.*tank_size'):
        ExcitationPolicy({'tank_size': 0.3})
