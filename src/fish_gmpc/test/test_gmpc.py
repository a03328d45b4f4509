import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.path import bezier_path
from fish_core.units import pose_si_to_paper
from fish_gmpc.controller import gmpc_config
from fish_gmpc.gmpc import GmpcSolver

PATH_MM = pose_si_to_paper(bezier_path())


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def test_one_solve_lowers_the_cost_and_respects_bounds(model):
    solver = GmpcSolver(model, gmpc_config({'iterations': 60, 'on_time_min': 0.25, 'on_time_max': 0.85}))
    state = np.array([100.0, 450.0, 0.0, 0.0, 0.0, 0.0])
    r = solver.solve(state, PATH_MM)
    assert r.iterations == 60
    assert r.cost < 0.9 * r.initial_cost
    assert r.actions_ms.shape == (10, 2)
    assert np.all((r.actions_ms >= 250.0) & (r.actions_ms <= 850.0))
    np.testing.assert_allclose(r.plan[0], state, atol=1e-4)
    assert r.plan.shape == (11, 6) and r.references.shape == (10, 3)
    # above the path heading +x: the first action turns right (clockwise), i.e. right coil longer
    assert r.actions_ms[0, 1] > r.actions_ms[0, 0]


def test_zero_iterations_returns_the_initial_sequence(model):
    solver = GmpcSolver(model, gmpc_config({'iterations': 0}))
    r = solver.solve(np.array([100.0, 400.0, 0, 0, 0, 0]), PATH_MM)
    np.testing.assert_allclose(r.actions_ms, 550.0)
    assert r.cost == pytest.approx(r.initial_cost)


def test_warm_start_shift():
    a = np.arange(20, dtype=float).reshape(10, 2)
    s = GmpcSolver.shift(a)
    np.testing.assert_array_equal(s[:9], a[1:])
    np.testing.assert_array_equal(s[9], a[9])


def test_bad_inputs_raise(model):
    solver = GmpcSolver(model, gmpc_config({'iterations': 1}))
    with pytest.raises(ValueError, match='state'):
        solver.solve(np.array([np.nan, 0, 0, 0, 0, 0]), PATH_MM)
    with pytest.raises(ValueError, match='path'):
        solver.solve(np.zeros(6), PATH_MM[:1])
    with pytest.raises(ValueError, match='on-time range'):
        gmpc_config({'on_time_min': 0.9, 'on_time_max': 0.2})
    with pytest.raises(ValueError, match='mode'):
        gmpc_config({'mode': 'quick'})
