"""GmpcController: one object, from the GMPC schema, owning its warm start (fish_core.control protocol)."""

import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.closed_loop import run_episode
from fish_core.path import bezier_path
from fish_core.units import pose_si_to_paper, state_si_to_paper
from fish_fdm_sim.simulator import FdmRobot
from fish_gmpc.controller import GMPC, GmpcController, gmpc_config
from fish_gmpc.gmpc import GmpcSolver
from fish_gmpc.solvers import make_solver

PATH_M = bezier_path()
PATH_MM = pose_si_to_paper(PATH_M)
ABOVE = np.array([0.10, 0.45, 0.0, 0.0, 0.0, 0.0])
MOVING = np.array([0.12, 0.44, -0.1, 0.01, -0.002, -0.05])


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def test_the_schema_converts_to_the_papers_units_in_one_place():
    c = gmpc_config({'lookahead': 0.02, 'heading_weight': 2e-4, 'on_time_min': 0.25, 'initial_on_time': [0.3, 0.4]})
    assert c.cost.lookahead_mm == pytest.approx(20.0) and c.cost.heading_weight == pytest.approx(200.0)
    assert c.on_time_min_ms == pytest.approx(250.0) and c.on_time_max_ms == pytest.approx(900.0)
    assert c.initial_on_time_ms == pytest.approx((300.0, 400.0))
    assert (c.horizon, c.iterations, c.tolerance, c.patience) == (10, 1000, 1e-4, 50)   # Table 2, fast mode
    with pytest.raises(ValueError, match='unknown'):
        gmpc_config({'look_ahead': 0.02})
    with pytest.raises(ValueError, match='horizon'):
        GMPC.check({'horizon': 0})


def test_a_step_gives_action_reference_plan_and_diagnostics(model):
    step = GmpcController(model, {'iterations': 50}).step(ABOVE, PATH_M)
    b, d = step.action
    assert isinstance(b, float) and 0.2 <= b <= 0.9 and 0.2 <= d <= 0.9
    assert step.reference == pytest.approx(tuple(PATH_M[step.reference_index]))
    assert step.plan.shape == (11, 3)
    np.testing.assert_allclose(step.plan[0], ABOVE[:3], atol=1e-6)       # s_k, in m
    assert step.diagnostics['mode'] == 'fast' and 0 < step.diagnostics['iterations'] <= 100
    assert step.diagnostics['cost'] <= step.diagnostics['initial_cost']


def test_the_warm_start_is_owned_and_dropped_on_a_new_path(model):
    values = {'iterations': 200, 'cold_restart': False}     # the warm start alone, so it shows
    controller = GmpcController(model, values)
    solver = make_solver('fast', model, gmpc_config(values))
    first = solver.solve(state_si_to_paper(ABOVE), PATH_MM)
    assert controller.step(ABOVE, PATH_M).action == pytest.approx(tuple(first.actions_ms[0] / 1000), abs=1e-12)
    # the next step starts from the previous solution shifted by one step
    warm = solver.solve(state_si_to_paper(MOVING), PATH_MM, GmpcSolver.shift(first.actions_ms))
    cold = solver.solve(state_si_to_paper(MOVING), PATH_MM)
    assert not np.allclose(warm.actions_ms[0], cold.actions_ms[0])     # so the comparison below can fail
    assert controller.step(MOVING, PATH_M).action == pytest.approx(tuple(warm.actions_ms[0] / 1000), abs=1e-12)
    # a new path (another array, the same points): cold again
    assert controller.step(MOVING, PATH_M.copy()).action == pytest.approx(tuple(cold.actions_ms[0] / 1000),
                                                                         abs=1e-12)


def test_configure_applies_between_steps_and_refuses_bad_values(model):
    controller = GmpcController(model)
    controller.step(ABOVE, PATH_M)
    with pytest.raises(ValueError, match='on-time range'):
        controller.configure({'on_time_min': 0.95})
    assert controller.values['on_time_min'] == 0.2 and controller.previous is not None   # nothing changed
    controller.configure({'iterations': 0, 'initial_on_time': [0.3, 0.7]})
    step = controller.step(MOVING, PATH_M)                 # cold (configure dropped the warm start), N = 0
    assert step.action == pytest.approx((0.3, 0.7)) and step.diagnostics['iterations'] == 0
    controller.configure({'mode': 'faithful', 'iterations': 2})
    once, twice = controller.step(MOVING, PATH_M), controller.step(MOVING, PATH_M)
    assert once.action == twice.action                      # faithful: no warm start, the same solve twice
    assert controller.values['mode'] == 'faithful' and controller.config.tolerance == 0.0


def test_closed_loop_gives_the_make_sim_episode(model):
    """make sim (gmpc_node, default parameters, FDM simulation, start above) reports 25 steps and RMSE
    19.188 mm (README, docs/results.md); closed_loop with the same controller object gives the same."""
    ep = run_episode(GmpcController(model), FdmRobot(model), PATH_M, ABOVE[:3])
    summary = ep.summary(PATH_M)
    assert summary['reached_end'] and summary['steps'] == 25
    assert summary['rmse_mm'] == pytest.approx(19.188, abs=0.01)
    assert [s.action for s in ep.steps] == ep.actions


# cost_weights: each at least 0, not all zero (a zero cost would not depend on the tracking error)
COST_WEIGHTS = [
    ([5.0, 5.0, 1.0], None),
    ([0.0, 0.0, 1.0], None),
    ([0.0, 1e-9, 0.0], None),
    ([0.0, 0.0, 0.0], 'cost_weights .* are all zero'),
    ([-0.0, 0.0, 0.0], 'cost_weights .* are all zero'),
    ([-5.0, 5.0, 1.0], r'cost_weights must be in >= 0, got -5.0'),
    ([5.0, 5.0, -1e-9], r'cost_weights must be in >= 0'),
    ([float('nan'), 1.0, 1.0], 'cost_weights must be finite'),
]


@pytest.mark.parametrize('weights, refused', COST_WEIGHTS)
def test_cost_weights_are_not_negative_and_not_all_zero(model, weights, refused):
    if refused is None:
        assert gmpc_config({'cost_weights': weights}).cost.weights == tuple(weights)
        GmpcController(model).configure({'cost_weights': weights})
        return
    with pytest.raises(ValueError, match=refused):
        gmpc_config({'cost_weights': weights})
    controller = GmpcController(model)
    with pytest.raises(ValueError, match=refused):          # at run time too (a parameter change)
        controller.configure({'cost_weights': weights})
    assert controller.values['cost_weights'] == [5.0, 5.0, 1.0]


@pytest.mark.parametrize('mode', ['fast', 'faithful'])
def test_the_model_is_replaced_between_two_steps_without_rebuilding_the_controller(model, mode):
    """set_model: the next step plans through the new model, with the same solver, configuration and warm start
    (as a controller built on the new model and handed the same warm start would)."""
    other = fdm.load(assets.shipped(assets.fdm_for('fast')))
    values = {'mode': mode, 'iterations': 30 if mode == 'faithful' else 200}
    controller = GmpcController(model, values)
    controller.step(ABOVE, PATH_M)
    solver, warm = controller.solver, controller.previous.copy()
    same_model = GmpcController(model, values)
    same_model.step(ABOVE, PATH_M)
    controller.set_model(other)
    assert controller.solver is solver and controller.solver.model.fdm is other
    swapped = controller.step(MOVING, PATH_M)
    fresh = GmpcController(other, values)
    fresh.path_mm(PATH_M)               # the path is not new to it: the warm start below stays
    fresh.previous = warm
    expected = fresh.step(MOVING, PATH_M)
    assert swapped.action == expected.action and np.array_equal(swapped.plan, expected.plan)
    assert not np.allclose(swapped.plan, same_model.step(MOVING, PATH_M).plan)    # the model did change the plan
