"""Live model error (fish_core.model_error): about 1 on the robot the FDM was fitted to, an alarm on another."""

import math

import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.closed_loop import run_episode
from fish_core.model_error import ModelErrorMonitor, observed_next, predicted_next
from fish_core.path import bezier_path
from fish_fdm_sim.plant import robot_params
from fish_fdm_sim.simulator import FdmRobot, PlantRobot
from fish_gmpc.controller import GmpcController

PATH = bezier_path()
STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def episode_ratios(model, robot, start, cost='contouring'):
    """Per step of a closed-loop G-MPC episode: (its model_error_ratio, its warning)."""
    ep = run_episode(GmpcController(model, {'cost': cost}), robot, PATH, STARTS[start])
    return [(s.diagnostics['model_error_ratio'], s.warning) for s in ep.steps]


def test_the_fdm_predicts_itself_exactly(model):
    s, a = np.array([0.2, 0.3, 0.4, 0.01, 0.002, 0.05]), (0.55, 0.4)
    robot = FdmRobot(model)
    pose, twist = robot.reset(tuple(s[:3]), (0.0, 0.0, 0.0))
    moved = robot.step(*a)
    from fish_core.frames import body_twist_to_world_state
    s0 = body_twist_to_world_state(pose, twist)
    s1 = body_twist_to_world_state(moved.pose, moved.twist)
    np.testing.assert_allclose(predicted_next(model, s0, a), observed_next(s0, s1), atol=1e-3)
    monitor = ModelErrorMonitor(model)
    assert math.isnan(monitor.ratio) and not monitor.lost
    assert monitor.observe(s0, a, s1) < 0.01


@pytest.mark.parametrize('start', STARTS)
def test_no_alarm_on_the_robot_the_fdm_was_fitted_to(model, start):
    steps = episode_ratios(model, PlantRobot(seed=1), start)
    assert steps[0][0] == ''                                   # no transition yet at the first step
    ratios = [r for r, _ in steps[1:]]
    assert all(r > 0.0 for r in ratios) and not any(w for _, w in steps)
    assert max(ratios[4:]) < 3.0          # once the window holds model_error_min_steps: below model_error_warn


@pytest.mark.parametrize('robot', ['slow', 'fast'])
@pytest.mark.parametrize('start', STARTS)
def test_the_alarm_comes_within_10_steps_on_a_robot_it_does_not_fit(model, robot, start):
    steps = episode_ratios(model, PlantRobot(seed=0, params=robot_params(robot)), start)
    first = next(k for k, (_, w) in enumerate(steps, 1) if w)
    assert first <= 10 and 'model' in steps[first - 1][1]


def test_a_new_model_is_judged_from_an_empty_window(model):
    monitor = ModelErrorMonitor(model)
    s0, s1 = np.zeros(6) + [0.3, 0.3, 0, 0, 0, 0], np.array([0.4, 0.3, 0, 0, 0, 0])   # 100 mm in one step
    for _ in range(6):
        monitor.observe(s0, (0.55, 0.55), s1)
    assert monitor.lost and monitor.ratio > 10
    monitor.set_model(fdm.load(assets.shipped(assets.fdm_for('fast'))))
    assert not monitor.window and not monitor.lost
