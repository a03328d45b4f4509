"""The two G-MPC modes behind one interface: solve(s^W_k, path, initial sequence) -> GmpcResult.

- faithful: Algorithm 1 exactly (fish_gmpc.gmpc): eager autograd, cold start, all N iterations.
  Any warm start passed in is ignored, and early stopping is off. The reference.
- fast: the same problem in compiled code (fish_gmpc.gmpc_fast): warm start plus a cold restart,
  early stop with N as the cap. The default mode (fish_gmpc.controller.GMPC).

fish_gmpc.controller.GmpcController builds the solver from the SI parameters and owns the warm start.
"""

import dataclasses

from .gmpc import GmpcSolver

MODES = ('fast', 'faithful')


class FaithfulGmpcSolver(GmpcSolver):
    mode = 'faithful'

    def __init__(self, model, config):
        super().__init__(model, dataclasses.replace(config, tolerance=0.0))

    def solve(self, state_world, path, initial_actions_ms=None):
        return super().solve(state_world, path, None)


def make_solver(mode, model, config):
    """A solver for `mode` ('fast' or 'faithful') planning through `model` (an FDM or a fish_gmpc.dynamics
    object) with `config` (a GmpcConfig, whose cost is one of fish_gmpc.costs.COSTS)."""
    if mode not in MODES:
        raise ValueError(f'G-MPC mode must be one of {MODES}, got {mode!r}')
    if mode == 'faithful':
        return FaithfulGmpcSolver(model, config)
    from .gmpc_fast import FastGmpcSolver
    return FastGmpcSolver(model, config)
