"""A G-MPC solve that is not finite gives no command (NonFiniteStep), drops the warm start, and the next
good state solves clean; in both solver modes. The campaign found the NaN warm start of one bad solve
failing every later step, and NaN actions 'solved' with a finite cost (the ReLU maps NaN to 0)."""

import numpy as np
import pytest
import torch

from fish_core import assets, fdm
from fish_core.control import NonFiniteStep
from fish_core.path import bezier_path
from fish_core.units import pose_si_to_paper, state_si_to_paper
from fish_gmpc import gmpc_fast
from fish_gmpc.controller import GmpcController, gmpc_config
from fish_gmpc.solvers import make_solver

PATH_M = bezier_path()
GOOD = np.array([0.10, 0.45, 0.0, 0.0, 0.0, 0.0])
MOVING = np.array([0.12, 0.44, -0.1, 0.01, -0.002, -0.05])
# finite, but so fast that the shipped FDM's activations overflow: float32 (faithful) already at 1e10 m/s,
# float64 (fast) at 1e35 m/s. The odometry rules refuse such states upstream; the solver must not trust that.
EXTREME = {'fast': np.array([0.10, 0.45, 0.0, 1e35, 0.0, 0.0]), 'faithful': np.array([0.10, 0.45, 0.0, 1e10, 0.0, 0.0])}
MODES = ['fast', 'faithful']
SETTINGS = {'iterations': 20}


@pytest.fixture(scope='module')
def model():
    return fdm.load(assets.shipped(assets.FDM))


def nan_weight_model():
    """An FDM with one NaN weight, made in code (fdm.load refuses such a file)."""
    m = fdm.load(assets.shipped(assets.FDM))
    with torch.no_grad():
        m.net[2].weight[3, 4] = float('nan')
    return m


def assert_finite(step):
    assert np.all(np.isfinite(step.action)) and np.all(np.isfinite(step.plan))
    assert np.isfinite(step.diagnostics['cost'])


@pytest.mark.parametrize('mode', MODES)
def test_a_bad_state_gives_no_command_and_the_next_good_state_solves(model, mode):
    c = GmpcController(model, {'mode': mode, **SETTINGS})
    assert_finite(c.step(GOOD, PATH_M))                 # a warm start exists (fast mode)
    with pytest.raises(NonFiniteStep, match='non-finite solve: .*actions'):
        c.step(EXTREME[mode], PATH_M)
    assert c.previous is None                           # the warm start is dropped
    for state in (MOVING, GOOD):                         # and later steps are not poisoned
        step = c.step(state, PATH_M)
        assert_finite(step)
        assert c.previous is not None and np.all(np.isfinite(c.previous))


@pytest.mark.parametrize('mode', MODES)
def test_a_good_state_after_a_bad_first_one_is_the_cold_start_solve(model, mode):
    """After the failure the controller is where a fresh one is: the same action for the same state."""
    c = GmpcController(model, {'mode': mode, **SETTINGS})
    with pytest.raises(NonFiniteStep):
        c.step(EXTREME[mode], PATH_M)
    after = c.step(MOVING, PATH_M)
    fresh = GmpcController(model, {'mode': mode, **SETTINGS}).step(MOVING, PATH_M)
    assert after.action == pytest.approx(fresh.action, abs=1e-12)


@pytest.mark.parametrize('mode', MODES)
def test_a_nan_model_never_solves(mode):
    """The campaign's 'solved, cost nan' with the cold-start action: now no command, every step. (The fast
    mode's ReLU maps the NaN to 0, so its cost stays finite; its gradient, and so its actions, do not.)"""
    c = GmpcController(nan_weight_model(), {'mode': mode, **SETTINGS})
    for state in (GOOD, MOVING):
        with pytest.raises(NonFiniteStep, match='cost nan' if mode == 'faithful' else 'actions'):
            c.step(state, PATH_M)
        assert c.previous is None


@pytest.mark.parametrize('mode', MODES)
def test_ordinary_states_solve_finite_on_both_sides_of_the_overflow(model, mode):
    """The check refuses only what is not finite: a fast but finite-solving state still gives a command."""
    fine = EXTREME[mode].copy()
    fine[3] = 1e3 if mode == 'faithful' else 1e30       # below each mode's overflow
    assert_finite(GmpcController(model, {'mode': mode, **SETTINGS}).step(fine, PATH_M))


def test_the_fast_solver_prefers_a_finite_start_over_a_non_finite_one(model, monkeypatch):
    """Warm start and cold restart: a start that went NaN does not win (its cost may even be finite)."""
    real, calls = gmpc_fast._optimise, []

    def first_start_goes_nan(*args):
        a, cost, it = real(*args)
        calls.append(it)
        return (a * np.nan if len(calls) == 1 else a), cost, it

    monkeypatch.setattr(gmpc_fast, '_optimise', first_start_goes_nan)
    solver = make_solver('fast', model, gmpc_config(SETTINGS))
    path_mm = pose_si_to_paper(PATH_M)
    warm = solver.initial_actions() * 0.9
    result = solver.solve(state_si_to_paper(MOVING), path_mm, warm)
    assert len(calls) == 2 and result.extra['starts'] == 2
    assert np.all(np.isfinite(result.actions_ms)) and np.isfinite(result.cost)
