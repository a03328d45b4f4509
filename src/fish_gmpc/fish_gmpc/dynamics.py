"""The solver's model of the robot: what G-MPC plans through. No ROS here.

Both solver modes take a dynamics object: the faithful one steps it with autograd
(step_world, torch), the fast one hands its weights to the compiled kernels (`kernel`, a Net of
float64 arrays). FdmDynamics wraps one FDM (fish_core.fdm), the paper's model; an ensemble or an
FDM refitted while the robot swims is another object with the same two faces. A controller
swaps its model between two steps (fish_gmpc.controller.GmpcController.set_model) without
rebuilding anything else.
"""

from collections import namedtuple

import numpy as np

# One MLP as the compiled kernels read it (fish_gmpc.gmpc_fast): three layers' weights and biases,
# the input standardisation (state_mean, state_std) and the output's (next_mean, next_std).
Net = namedtuple('Net', 'w1 b1 w2 b2 w3 b3 state_mean state_std next_mean next_std')


def _f64(t):
    return np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)


class FdmDynamics:
    """One FDM (fish_core.fdm.FDM) as the solver's model."""

    def __init__(self, fdm):
        self.fdm = fdm
        self.dtype = next(fdm.parameters()).dtype   # float32 as trained; float64 for gradient checks
        net = fdm.net
        self.kernel = Net(_f64(net[0].weight), _f64(net[0].bias), _f64(net[2].weight), _f64(net[2].bias),
                          _f64(net[4].weight), _f64(net[4].bias), _f64(fdm.state_mean), _f64(fdm.state_std),
                          _f64(fdm.next_mean), _f64(fdm.next_std))

    def step_world(self, state_world, action_norm):
        """s^W_{k+1} from s^W_k and the normalised action (torch, differentiable; paper units)."""
        return self.fdm.step_world(state_world, action_norm)

    @property
    def meta(self):
        return self.fdm.meta


def dynamics(model):
    """`model` as a dynamics object: a dynamics object as it is, an FDM wrapped in FdmDynamics."""
    if hasattr(model, 'kernel') and hasattr(model, 'step_world'):
        return model
    return FdmDynamics(model)
