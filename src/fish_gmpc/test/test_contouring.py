"""The contouring objective: its path parameter (the projection), its terms, and both solver modes agreeing."""

import copy

import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.closed_loop import run_episode
from fish_core.path import bezier_path, polyline_path
from fish_core.units import pose_si_to_paper
from fish_fdm_sim.simulator import FdmRobot
from fish_gmpc.contouring import PathGeometry
from fish_gmpc.controller import GmpcController, gmpc_config
from fish_gmpc.gmpc import GmpcSolver
from fish_gmpc.gmpc_fast import FastGmpcSolver, _walk
from fish_gmpc.solvers import make_solver

PATH_M = bezier_path()
PATH_MM = np.ascontiguousarray(pose_si_to_paper(PATH_M))
CONTOURING = {'cost': 'contouring'}


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def brute_force(geo, x, y):
    """(segment, distance) of the nearest segment of the polyline, clamped projection, by a full scan."""
    f = np.clip(((x - geo.start[:, 0]) * geo.tangent[:, 0] + (y - geo.start[:, 1]) * geo.tangent[:, 1])
                / geo.length, 0.0, 1.0)
    px = geo.start[:, 0] + f * geo.length * geo.tangent[:, 0]
    py = geo.start[:, 1] + f * geo.length * geo.tangent[:, 1]
    d = np.hypot(px - x, py - y)
    return int(np.argmin(d)), float(d.min())


def test_the_walk_finds_the_nearest_segment_and_the_signed_contour_error():
    """From GetRef's nearest point, the walk (numpy and compiled alike) ends on the nearest segment or its
    neighbour: |e_c| is the distance to the path within 1e-3 mm, positive on the path's left."""
    geo = PathGeometry(PATH_MM)
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(300):
        i = int(rng.integers(5, len(PATH_MM) - 5))
        side = rng.uniform(-60, 60)
        p, th = PATH_MM[i, :2], PATH_MM[i, 2]
        x, y = p + side * np.array([-np.sin(th), np.cos(th)]) + rng.normal(0, 2, 2)
        k, i_near = geo.first_segment((x, y, th + rng.normal(0, 0.3)), 100.0)
        hint = int(rng.integers(max(0, k - 30), min(geo.segments, k + 30)))
        other = geo.walk(hint, x, y)
        assert other == _walk(geo.start, geo.tangent, geo.length, hint, x, y)
        # from the other side the walk may stop one segment earlier, where two segments both hold the
        # point's projection (inside a bend) or neither does (outside): the same e_c within 1e-3 mm
        assert abs(other - k) <= 1 and abs(geo.measure(other, x, y)[0] - geo.measure(k, x, y)[0]) < 1e-3
        e_c, sigma, theta, f, inside = geo.measure(k, x, y)
        k_bf, d_bf = brute_force(geo, x, y)
        if inside:
            assert abs(abs(e_c) - d_bf) < 1e-3 and abs(k - k_bf) <= 1
            if abs(side) > 10:             # placed `side` mm along the path's left normal (+ 2 mm noise)
                assert np.sign(e_c) == np.sign(side)
            checked += 1
        else:       # the outer wedge of a vertex: the line distance, not the distance to the vertex
            assert abs(abs(e_c) - d_bf) < 1e-3
    assert checked > 250
    # left of the path heading +x (above it, at its start) is positive
    assert geo.measure(0, 60.0, 410.0)[0] == pytest.approx(10.0, abs=0.01)
    assert geo.measure(0, 60.0, 390.0)[0] == pytest.approx(-10.0, abs=0.01)


def test_the_path_continues_straight_beyond_its_ends():
    geo = PathGeometry(pose_si_to_paper(polyline_path([(0.0, 0.0), (0.1, 0.0)])))     # 0-100 mm along x
    last = geo.segments - 1
    k = geo.walk(0, 130.0, 4.0)
    assert k == last
    e_c, sigma, theta, f, inside = geo.measure(k, 130.0, 4.0)
    assert (e_c, sigma, theta) == pytest.approx((4.0, 130.0, 0.0)) and f > 1 and not inside
    k = geo.walk(last, -20.0, -3.0)
    assert k == 0
    assert geo.measure(k, -20.0, -3.0)[:3] == pytest.approx((-3.0, -20.0, 0.0))


@pytest.mark.parametrize('weights', [[1.0, 2500.0, 2.0, 0.0], [0.3, 0.0, 7.0, 50.0], [0.0, 0.0, 1.0, 0.0]])
def test_fast_gradient_matches_autograd(model, weights, assert_fast_rollout_matches_autograd):
    model64 = copy.deepcopy(model).double()
    config = gmpc_config({'iterations': 1, 'cost': 'contouring', 'contouring_weights': weights})
    fast, faithful = FastGmpcSolver(model, config), GmpcSolver(model64, config)
    rng = np.random.default_rng(7)
    for _ in range(6):
        s = np.array([*rng.uniform(80, 480, 2), rng.uniform(-2, 1), *rng.normal(0, 15, 2), rng.normal(0, 0.3)])
        actions = rng.uniform(200, 900, (10, 2))
        assert_fast_rollout_matches_autograd(fast, faithful, s, actions, PATH_MM)


def test_each_term_is_what_the_docs_say(model):
    """J = sum_j (w_c e_c^2 + w_theta e_theta^2) - w_p (sigma_H - sigma_0) H (b + d)_mid / sum_j (b_j + d_j)
    + w_r sum_j |a'_j - a'_j-1|^2, recomputed from the plan with PathGeometry."""
    geo = PathGeometry(PATH_MM)
    s0 = np.array([120.0, 420.0, -0.2, 10.0, 0.0, 0.0])
    actions = np.random.default_rng(2).uniform(200, 900, (10, 2))
    terms = {}
    for name, w in (('contour', [1, 0, 0, 0]), ('heading', [0, 1, 0, 0]), ('progress', [0, 0, 1, 0]),
                    ('rate', [0, 0, 0, 1])):
        terms[name], _, refs, states = FastGmpcSolver(model, gmpc_config(
            {'cost': 'contouring', 'contouring_weights': w})).rollout(s0, PATH_MM, actions, want_grad=False)
    k, _ = geo.first_segment(s0[:3], 100.0)
    sigma0 = geo.measure(k, *s0[:2])[1]
    e_c, e_h = [], []
    for st in states[1:]:
        k = geo.walk(k, *st[:2])
        c, sigma, theta, _, _ = geo.measure(k, *st[:2])
        e_c.append(c)
        e_h.append((st[2] - theta + np.pi) % (2 * np.pi) - np.pi)
    assert terms['contour'] == pytest.approx(np.sum(np.square(e_c)), rel=1e-12)
    assert terms['heading'] == pytest.approx(np.sum(np.square(e_h)), rel=1e-12)
    assert terms['progress'] == pytest.approx(-(sigma - sigma0) * 10 * 1100.0 / actions.sum(), rel=1e-12)
    assert terms['rate'] == pytest.approx(np.sum(np.diff(fdm.normalize_action(actions), axis=0) ** 2), rel=1e-12)
    assert sigma - sigma0 > 0 and list(refs) == sorted(refs)


@pytest.mark.slow               # the faithful solver, ~3.5 s a row
@pytest.mark.parametrize('state', [(100.0, 450.0, 0.0, 0.0, 0.0, 0.0), (300.0, 380.0, -0.3, 15.0, 1.0, -0.1)])
def test_fast_ends_as_low_as_faithful(model, state):
    """Fast from a cold start against the faithful contouring solve, both with N = 300 (faithful runs all of
    them): at most 1 % of the cost's magnitude higher (the costs can be negative: the progress reward)."""
    state = np.array(state)
    values = {**CONTOURING, 'iterations': 300}
    faithful = make_solver('faithful', model, gmpc_config(values)).solve(state, PATH_MM)
    fast = make_solver('fast', model, gmpc_config(values)).solve(state, PATH_MM)
    assert faithful.iterations == 300 and fast.iterations <= 300
    assert fast.cost <= faithful.cost + 0.01 * abs(faithful.cost)
    assert np.all((fast.actions_ms >= 200.0) & (fast.actions_ms <= 900.0))


def test_the_parameter_selects_it_and_bad_values_are_refused(model):
    step = GmpcController(model, {**CONTOURING, 'iterations': 50}).step(np.array([0.1, 0.45, 0, 0, 0, 0]), PATH_M)
    assert step.plan.shape == (11, 3) and step.reference == pytest.approx(tuple(PATH_M[step.reference_index]))
    assert gmpc_config().cost.name == 'lookahead'                     # Algorithm 1 stays the default
    with pytest.raises(ValueError, match='cost'):
        gmpc_config({'cost': 'mpcc'})
    with pytest.raises(ValueError, match='contouring_weights'):
        gmpc_config({'contouring_weights': [1.0, 2500.0, -2.0, 0.0]})
    with pytest.raises(ValueError, match='contouring_weights'):
        gmpc_config({'contouring_weights': [1.0, 2500.0, 2.0]})


def test_closed_loop_on_path_follows_within_the_target(model):
    """The on-path start on the FDM sim with the shipped weights: docs/method.md's 0.23 mm in 30 steps (the
    target: <= 0.6 mm, in no more steps than L = 20 mm G-MPC's 31 plus 10 %)."""
    ep = run_episode(GmpcController(model, CONTOURING), FdmRobot(model), PATH_M, (0.10, 0.40, 0.0))
    summary = ep.summary(PATH_M)
    assert summary['reached_end'] and summary['steps'] == 30
    assert summary['rmse_mm'] == pytest.approx(0.23, abs=0.01)


def test_a_cold_restart_still_behind_after_patience_iterations_stops(model):
    """Contouring's cost has no reference jumps, so a warm start is rarely beaten by the cold one: the cold
    restart stops once it is still behind the warm result after `patience` iterations (lookahead's does not)."""
    values = {**CONTOURING, 'patience': 50}
    solver = FastGmpcSolver(model, gmpc_config(values))
    warm_only = FastGmpcSolver(model, gmpc_config({**values, 'cold_restart': False}))
    s = np.array([100.0, 400.0, 0.0, 0.0, 0.0, 0.0])
    first = solver.solve(s, PATH_MM)
    nxt = first.plan[1].copy()
    alone = warm_only.solve(nxt, PATH_MM, GmpcSolver.shift(first.actions_ms))
    both = solver.solve(nxt, PATH_MM, GmpcSolver.shift(first.actions_ms))
    cold = warm_only.solve(nxt, PATH_MM)
    assert cold.iterations > 2 * 50 and cold.cost > alone.cost       # a full cold solve is long, and behind
    assert both.extra['starts'] == 2 and both.iterations == alone.iterations + 50
    assert both.cost == alone.cost
