"""Shared by the G-MPC tests: the fast solver's rollout against the faithful one's autograd (look-ahead and
contouring)."""

import numpy as np
import pytest
import torch

from fish_core import fdm


def _assert_fast_rollout_matches_autograd(fast, faithful, state, actions, path_mm):
    """Same references, cost and states to rounding, and the hand-written gradient equals autograd's."""
    cost, grad, refs, states = fast.rollout(state, path_mm, actions)
    a = torch.tensor(fdm.normalize_action(actions), requires_grad=True)
    c = faithful.config
    prepared = c.cost.prepare(np.asarray(path_mm, dtype=float), faithful.model.dtype, c.nominal_step_ms)
    j, torch_states, torch_refs = c.cost.rollout(faithful.model, torch.tensor(state), a, prepared)
    j.backward()
    assert list(refs) == torch_refs
    np.testing.assert_allclose(cost, float(j.detach()), rtol=1e-10)
    np.testing.assert_allclose(states, torch.stack(torch_states).detach().numpy(), rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(grad, a.grad.numpy(), rtol=1e-7, atol=1e-9 * np.abs(a.grad.numpy()).max())


@pytest.fixture
def assert_fast_rollout_matches_autograd():
    return _assert_fast_rollout_matches_autograd
