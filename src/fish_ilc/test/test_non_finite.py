"""An ILC step whose action is not finite gives no command (NonFiniteStep); the next good state a command."""

import numpy as np
import pytest

from fish_core.control import NonFiniteStep
from fish_core.path import bezier_path
from fish_ilc import assets
from fish_ilc.controller import IlcController
from fish_ilc.policy import IlcPolicy, load

PATH_M = bezier_path()
GOOD = np.array([0.12, 0.43, -0.1, 0.01, -0.002, -0.05])


@pytest.fixture(scope='module')
def loaded():
    return load(assets.shipped(assets.ILC_DAGGER))


def test_a_nan_weight_policy_gives_no_command(loaded):
    net, policy = loaded
    bad = IlcPolicy(net, policy.meta)
    bad.w2 = bad.w2.copy()
    bad.w2[0, 3] = np.nan                  # made in code: fish_ilc.policy.load refuses such a file
    with pytest.raises(NonFiniteStep, match='non-finite solve: action'):
        IlcController(bad).step(GOOD, PATH_M)


@pytest.mark.parametrize('speed, finite', [(1e3, True), (1e300, True), (1.7e305, False)])
def test_an_extreme_state_gives_no_command_and_the_next_good_one_does(loaded, speed, finite):
    """Finite inputs so large that the forward pass overflows (inf - inf) are refused; smaller ones are not
    (the logit clip keeps them inside the on-time range)."""
    c = IlcController(loaded[1])
    state = np.array([0.12, 0.43, 0.0, 0.0, speed, 0.0])       # sideways (v_y), heading 0
    if finite:
        assert np.all(np.isfinite(c.step(state, PATH_M).action))
    else:
        with pytest.raises(NonFiniteStep):
            c.step(state, PATH_M)
    step = c.step(GOOD, PATH_M)
    assert step.action == pytest.approx(IlcController(loaded[1]).step(GOOD, PATH_M).action)
    assert np.all(np.isfinite(step.action))
