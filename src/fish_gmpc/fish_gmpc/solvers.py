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

    def __init__(self, fdm, config):
        super().__init__(fdm, dataclasses.replace(config, tolerance=0.0))

    def solve(self, state_world, path, initial_actions_ms=None):
        return super().solve(state_world, path, None)


def make_solver(mode, fdm, config):
    """A solver for `mode` ('fast' or 'faithful') with `config` (a GmpcConfig)."""
    if mode not in MODES:
        raise ValueError(f'G-MPC mode must be one of {MODES}, got {mode!r}')
    if mode == 'faithful':
        return FaithfulGmpcSolver(fdm, config)
    from .gmpc_fast import FastGmpcSolver
    return FastGmpcSolver(fdm, config)
