"""Shared by the fdm_sim tests: a stand-in FDM whose every step goes to one fixed world state."""

import numpy as np
import pytest
import torch

from fish_core.units import state_si_to_paper


class FixedStepFdm:
    """A stand-in FDM whose every step goes to one world state (given in SI): the walls' input exactly, or a
    non-finite state."""

    meta = {}

    def __init__(self, state_si):
        self.next = torch.as_tensor(state_si_to_paper(np.asarray(state_si, float)), dtype=torch.float64)

    def step_world(self, state, action):
        return self.next.clone()


@pytest.fixture
def fixed_step_fdm():
    return FixedStepFdm
