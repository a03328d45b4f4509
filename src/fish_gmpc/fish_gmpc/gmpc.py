"""Gradient-based MPC (G-MPC), Algorithm 1 of the paper, through the learned FDM. No ROS here.

The solver takes a model (fish_gmpc.dynamics: the FDM today) and a cost (fish_gmpc.costs:
`lookahead`, Algorithm 1's Cost against GetRef's point, or `contouring`), both objects; the
optimiser, the rollout and the projection of the actions are the same for every cost. GmpcSolver
here is the faithful mode, eager autograd; fish_gmpc.gmpc_fast the compiled one.

Units inside are the paper's: positions mm, angles rad, on-times ms (fish_core.units converts).
The optimiser works on normalised actions a' = (a - 200) / 700, so Table 2's learning rate
0.005 is a step in that scale; after every update the actions are projected back into the
allowed on-time range. Angle differences (in E(i) of GetRef and in Cost) are wrapped to
(-pi, pi].
"""

from dataclasses import dataclass, field

import numpy as np
import torch

from fish_core.fdm import denormalize_action, normalize_action
from fish_core.path import PathGetRef, validate_path

from .dynamics import dynamics


@dataclass(frozen=True)
class GmpcConfig:
    """The solver's configuration in the paper's units. Built from the SI parameters by
    fish_gmpc.controller.gmpc_config(), the one place their defaults (fish_gmpc.controller.GMPC) and
    the unit conversion live; the schema checked them, the solver trusts it."""
    horizon: int                 # H
    iterations: int              # N
    learning_rate: float
    weight_decay: float
    on_time_min_ms: float
    on_time_max_ms: float
    initial_on_time_ms: tuple    # the cold-start sequence, every step
    tolerance: float             # stop when the cost falls by less than this share over
    patience: int                # `patience` iterations; 0 runs all N (Algorithm 1)
    cold_restart: bool           # fast mode: also solve from the cold start, keep the lower cost
    cost: object                 # a cost of fish_gmpc.costs.COSTS, with its weights

    @property
    def nominal_step_ms(self):
        """b + d of a step at the middle of the on-time range: the contouring cost's unit of progress time."""
        return self.on_time_min_ms + self.on_time_max_ms


@dataclass
class GmpcResult:
    actions_ms: np.ndarray      # (H, 2) optimised sequence; apply actions_ms[0] only
    cost: float                 # J of the returned sequence
    initial_cost: float         # J of the initial sequence
    iterations: int             # optimiser iterations run
    plan: np.ndarray            # (H + 1, 6) predicted world states s_k .. s_{k+H} (mm, rad)
    references: np.ndarray      # (H, 3) p_ref,k+1 .. p_ref,k+H chosen along the plan
    nearest_index: int          # i' of the current state (for progress)
    reference_index: int        # i* of the current state: p_ref,k+1 = path[reference_index]
    extra: dict = field(default_factory=dict)


class GmpcSolver:
    """solve(s^W_k, path, initial sequence) -> GmpcResult, the paper's eager-autograd solver, planning through
    `model` (an FDM or a fish_gmpc.dynamics object; replaceable between solves) with `config` (GmpcConfig)."""

    def __init__(self, model, config):
        self.model = model
        self.config = config
        self._lo = float(normalize_action(config.on_time_min_ms))
        self._hi = float(normalize_action(config.on_time_max_ms))

    @property
    def model(self):
        return self._model

    @model.setter
    def model(self, model):
        """The model the next solve plans through (the current solve, if any, keeps its own)."""
        self._model = dynamics(model)

    def initial_actions(self):
        return np.tile(np.asarray(self.config.initial_on_time_ms, dtype=float), (self.config.horizon, 1))

    def clip_actions(self, actions_ms):
        return np.clip(actions_ms, self.config.on_time_min_ms, self.config.on_time_max_ms)

    @staticmethod
    def shift(actions_ms):
        """Warm start for the next step: drop the applied action, repeat the last one."""
        return np.concatenate([actions_ms[1:], actions_ms[-1:]], axis=0)

    def checked_inputs(self, state_world, path, initial_actions_ms):
        """(state (6,), path (M, 3), initial actions (H, 2) or None) as float arrays; ValueError if bad."""
        state_world = np.asarray(state_world, dtype=np.float64)
        if state_world.shape != (6,) or not np.all(np.isfinite(state_world)):
            raise ValueError(f'state must be 6 finite values, got {state_world!r}')
        path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        init = None
        if initial_actions_ms is not None:
            init = np.asarray(initial_actions_ms, dtype=float)
            if init.shape != (self.config.horizon, 2) or not np.all(np.isfinite(init)):
                raise ValueError(f'initial actions must be finite, shape ({self.config.horizon}, 2), '
                                 f'got {init.shape}')
        return state_world, path, init

    def solve(self, state_world, path, initial_actions_ms=None):
        """Optimise the next H actions from world state s^W_k (mm, rad) along path (M, 3) in mm, rad."""
        c = self.config
        model, cost_fn = self.model, c.cost
        state_world, path, init = self.checked_inputs(state_world, path, initial_actions_ms)
        init = self.initial_actions() if init is None else init
        prepared = cost_fn.prepare(path, model.dtype, c.nominal_step_ms)
        s0 = torch.as_tensor(state_world, dtype=model.dtype)
        a = torch.as_tensor(normalize_action(self.clip_actions(init)), dtype=model.dtype).clone()
        a.requires_grad_(True)
        opt = torch.optim.AdamW([a], lr=c.learning_rate, weight_decay=c.weight_decay)
        history = []
        iterations = 0
        for _ in range(c.iterations):
            cost, _, _ = cost_fn.rollout(model, s0, a, prepared)
            opt.zero_grad()
            cost.backward()
            opt.step()
            with torch.no_grad():
                a.clamp_(self._lo, self._hi)
            iterations += 1
            history.append(float(cost.detach()))
            if c.tolerance > 0 and len(history) > c.patience:
                before = history[-1 - c.patience]
                if before - history[-1] <= c.tolerance * abs(before):
                    break
        with torch.no_grad():
            cost, states, ref_idx = cost_fn.rollout(model, s0, a, prepared)
            init_cost = history[0] if history else float(cost)
        actions_ms = self.clip_actions(denormalize_action(a.detach().numpy().astype(float)))
        i_near, i_ref = cost_fn.reference_indices(state_world, ref_idx, PathGetRef(path))
        return GmpcResult(actions_ms=actions_ms, cost=float(cost), initial_cost=init_cost,
                          iterations=iterations, plan=torch.stack(states).numpy().astype(float),
                          references=path[ref_idx], nearest_index=i_near, reference_index=i_ref)
