"""IlcController: GetRef with the settings the ILC was trained with, then one forward pass."""

import numpy as np
import pytest

from fish_core.path import bezier_path, get_ref
from fish_core.units import pose_si_to_paper, state_si_to_paper
from fish_ilc import assets
from fish_ilc.controller import IlcController
from fish_ilc.policy import features, load

PATH_M = bezier_path()
STATE = np.array([0.12, 0.43, -0.1, 0.01, -0.002, -0.05])


@pytest.fixture(scope='module')
def policy():
    return load(assets.shipped(assets.ILC_DAGGER))[1]


def test_getref_defaults_to_what_the_ilc_was_trained_with(policy):
    expert = policy.meta['expert']
    c = IlcController(policy)
    assert (c.lookahead, c.heading_weight) == (expert['lookahead_m'], expert['heading_weight_m2'])
    c = IlcController(policy, {'lookahead': 0.03, 'heading_weight': 0.0})
    assert (c.lookahead_mm, c.heading_weight_mm2) == (pytest.approx(30.0), 0.0)
    with pytest.raises(ValueError, match='lookahead'):
        IlcController(policy, {'lookahead': -0.1})


def test_a_step_is_getref_then_one_forward_pass(policy):
    c = IlcController(policy)
    step = c.step(STATE, PATH_M)
    path_mm, s = pose_si_to_paper(PATH_M), state_si_to_paper(STATE)
    _, i_ref = get_ref(path_mm, s[:3], c.lookahead_mm, c.heading_weight_mm2)   # the full scan
    assert step.reference_index == i_ref and step.reference == pytest.approx(tuple(PATH_M[i_ref]))
    np.testing.assert_allclose(step.action, policy.action_ms(features(s, path_mm[i_ref])) / 1000, atol=1e-12)
    assert step.plan is None and step.diagnostics == {'method': 'DAgger'}


def test_the_compiled_getref_is_built_once_per_path(policy):
    c = IlcController(policy)
    c.step(STATE, PATH_M)
    first = c.getref
    c.step(STATE, PATH_M)
    assert c.getref is first
    other = PATH_M.copy()
    other[:, 1] -= 0.05                                  # the same turn 50 mm lower
    moved = c.step(STATE, other)
    assert c.getref is not first and moved.reference == pytest.approx(tuple(other[moved.reference_index]))
