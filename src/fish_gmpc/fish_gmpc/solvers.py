"""The two G-MPC modes behind one interface: solve(s^W_k, path, initial sequence) -> GmpcResult.

- faithful: Algorithm 1 exactly (fish_gmpc.gmpc): eager autograd, cold start, all N iterations.
  Any warm start passed in is ignored, and early stopping is off. The reference.
- fast: the same problem in compiled code (fish_gmpc.gmpc_fast): warm start plus a cold restart,
  early stop with N as the cap. The default in gmpc_node.
"""

from .gmpc import GmpcConfig, GmpcSolver

MODES = ('fast', 'faithful')
FAST_DEFAULTS = {'tolerance': 1e-4, 'patience': 50}


class FaithfulGmpcSolver(GmpcSolver):
    mode = 'faithful'

    def __init__(self, fdm, config=None):
        config = config or GmpcConfig()
        if config.tolerance:
            config = GmpcConfig(**{**config.__dict__, 'tolerance': 0.0})
        super().__init__(fdm, config)

    def solve(self, state_world, path, initial_actions_ms=None):
        return super().solve(state_world, path, None)


def make_solver(mode, fdm, config=None, **overrides):
    """A solver for `mode` ('fast' or 'faithful'); overrides are GmpcConfig fields."""
    if mode not in MODES:
        raise ValueError(f'G-MPC mode must be one of {MODES}, got {mode!r}')
    fields = dict(config.__dict__) if config is not None else {}
    if config is None and mode == 'fast':
        fields.update(FAST_DEFAULTS)
    fields.update(overrides)
    config = GmpcConfig(**fields)
    if mode == 'faithful':
        return FaithfulGmpcSolver(fdm, config)
    from .gmpc_fast import FastGmpcSolver
    return FastGmpcSolver(fdm, config)
