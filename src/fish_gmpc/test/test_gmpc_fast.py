"""fast and faithful G-MPC solve the same problem: exact GetRef, autograd-checked gradient, close costs."""

import copy
import dataclasses
import os

import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.getref import BlockGetRef, nearest, reference
from fish_core.path import bezier_path, get_ref
from fish_core.units import pose_si_to_paper
from fish_gmpc.controller import gmpc_config
from fish_gmpc.gmpc import GmpcSolver
from fish_gmpc.gmpc_fast import FastGmpcSolver
from fish_gmpc.solvers import make_solver

PATH_MM = np.ascontiguousarray(pose_si_to_paper(bezier_path()))


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def random_states(n, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0, 600, n), rng.uniform(0, 600, n), rng.uniform(-7, 7, n),
                            rng.normal(0, 15, (n, 2)), rng.normal(0, 0.3, n)])


@pytest.mark.parametrize('wh', [0.0, 100.0, 1e5])
def test_block_getref_equals_the_full_scan(wh):
    blocks = BlockGetRef(PATH_MM).blocks
    rng = np.random.default_rng(1)
    for s in random_states(400, 2):
        expect = get_ref(PATH_MM, s[:3], 50.0, wh)
        hint = int(rng.integers(0, len(PATH_MM)))
        i_near = nearest(PATH_MM, *blocks, s[0], s[1], s[2], wh, hint)
        i_ref = reference(PATH_MM, *blocks, s[0], s[1], i_near, 50.0, hint)
        assert (i_near, i_ref) == expect


def test_gradient_matches_autograd(model, assert_fast_rollout_matches_autograd):
    model64 = copy.deepcopy(model).double()
    config = gmpc_config({'iterations': 1})
    fast = FastGmpcSolver(model, config)
    faithful = GmpcSolver(model64, config)
    rng = np.random.default_rng(3)
    for s in random_states(6, 4):
        s[:2] = rng.uniform(80, 480, 2)
        actions = rng.uniform(200, 900, (10, 2))
        assert_fast_rollout_matches_autograd(fast, faithful, s, actions, PATH_MM)


@pytest.mark.slow               # the faithful solver, ~11 s a row
@pytest.mark.parametrize('state', [(100.0, 450.0, 0.0, 0.0, 0.0, 0.0), (100.0, 400.0, 0.0, 12.0, 0.0, 0.0),
                                   (300.0, 380.0, -0.3, 15.0, 1.0, -0.1), (480.0, 250.0, -1.3, 14.0, 0.0, 0.0)])
def test_fast_cost_close_to_faithful(model, state):
    """Fast from a cold start only (no warm start to help it) against Algorithm 1 with N = 1000:
    within 5 % on fixed states (bench/gmpc_speed.py measures the closed-loop median)."""
    state = np.array(state)
    faithful = make_solver('faithful', model, gmpc_config()).solve(state, PATH_MM)
    fast = make_solver('fast', model, gmpc_config()).solve(state, PATH_MM)
    assert faithful.iterations == 1000
    assert fast.cost <= 1.05 * faithful.cost
    assert fast.iterations <= 1000
    assert np.all((fast.actions_ms >= 200.0) & (fast.actions_ms <= 900.0))


def test_warm_start_is_used_and_never_worse_than_cold(model):
    solver = FastGmpcSolver(model, gmpc_config({'iterations': 1000, 'tolerance': 1e-4}))
    s = np.array([100.0, 450.0, 0.0, 0.0, 0.0, 0.0])
    first = solver.solve(s, PATH_MM)
    nxt = first.plan[1].copy()
    cold_only = FastGmpcSolver(model, dataclasses.replace(solver.config, cold_restart=False)).solve(nxt, PATH_MM)
    both = solver.solve(nxt, PATH_MM, GmpcSolver.shift(first.actions_ms))
    assert both.extra['starts'] == 2
    assert both.cost <= cold_only.cost + 1e-9


def test_faithful_mode_is_algorithm_1(model):
    faithful = make_solver('faithful', model, gmpc_config({'iterations': 3, 'tolerance': 0.5}))
    assert faithful.config.tolerance == 0.0
    s = np.array([100.0, 450.0, 0.0, 0.0, 0.0, 0.0])
    warm = np.full((10, 2), 800.0)
    # a warm start passed in is ignored: the cold start (550 ms) is used
    np.testing.assert_allclose(faithful.solve(s, PATH_MM, warm).initial_cost,
                               faithful.solve(s, PATH_MM).initial_cost)
    with pytest.raises(ValueError, match='mode'):
        make_solver('quick', model, gmpc_config())


def test_after_warm_up_the_kernel_cache_is_there_to_load():
    """gmpc_node's start-up message says whether it loads or compiles; after a warm-up, it loads."""
    from fish_gmpc.gmpc_fast import kernel_cache, warm_up
    warm_up()
    cached, folder = kernel_cache()
    assert cached in (True, None)
    assert cached is None or os.path.isdir(folder)
