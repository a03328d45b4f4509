"""Gradient-based MPC (G-MPC), Algorithm 1 of the paper, through the learned FDM. No ROS here.

Two objectives: `lookahead` is Algorithm 1's Cost against GetRef's point (the paper), `contouring`
the contour, heading, progress and action-rate terms of fish_gmpc.contouring. The optimiser, the
rollout and the projection of the actions are the same for both.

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
from fish_core.frames import wrap_angle
from fish_core.limits import check_on_time_range
from fish_core.path import get_ref, validate_path
from fish_core.units import ms_to_s

from .contouring import PathGeometry

COSTS = ('lookahead', 'contouring')


@dataclass(frozen=True)
class GmpcConfig:
    """The solver's configuration in the paper's units. Built from the SI parameters by
    fish_gmpc.controller.gmpc_config(), the one place their defaults (fish_gmpc.controller.GMPC) and
    the unit conversion live."""
    horizon: int                 # H
    iterations: int              # N
    learning_rate: float
    weight_decay: float
    lookahead_mm: float          # L_lookahead
    heading_weight: float        # w_h in E(i), mm^2/rad^2
    cost_weights: tuple          # diag(W) on x (mm), y (mm), yaw (rad)
    on_time_min_ms: float
    on_time_max_ms: float
    initial_on_time_ms: tuple    # the cold-start sequence, every step
    tolerance: float             # stop when the cost falls by less than this share over
    patience: int                # `patience` iterations; 0 runs all N (Algorithm 1)
    cold_restart: bool           # fast mode: also solve from the cold start, keep the lower cost
    cost: str                    # 'lookahead' (Algorithm 1) or 'contouring' (fish_gmpc.contouring)
    contouring_weights: tuple    # (w_c per mm^2, w_theta per rad^2, w_p per mm, w_r per normalised action^2)

    def __post_init__(self):
        if self.horizon < 1 or self.iterations < 0:
            raise ValueError('horizon must be >= 1 and iterations >= 0')
        check_on_time_range(ms_to_s(self.on_time_min_ms), ms_to_s(self.on_time_max_ms))   # ValueError: why
        if self.lookahead_mm <= 0 or self.learning_rate <= 0:
            raise ValueError('lookahead and learning rate must be positive')
        if len(self.cost_weights) != 3 or len(self.initial_on_time_ms) != 2:
            raise ValueError('cost_weights needs 3 values, initial_on_time_ms 2')
        if self.cost not in COSTS:
            raise ValueError(f'cost must be one of {COSTS}, got {self.cost!r}')
        if len(self.contouring_weights) != 4 or min(self.contouring_weights) < 0:
            raise ValueError('contouring_weights needs 4 values >= 0 (contour, heading, progress, action rate)')
        if not any(self.cost_weights):
            raise ValueError(f'cost_weights {list(self.cost_weights)} are all zero: the cost would not depend on '
                             'the tracking error (at least one weight must be positive)')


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
    """solve(s^W_k, path, initial sequence) -> GmpcResult, the paper's eager-autograd solver."""

    def __init__(self, fdm, config):
        self.fdm = fdm
        self.config = config
        c = self.config
        self._dtype = next(fdm.parameters()).dtype  # float32 as trained; float64 for gradient checks
        self._w = torch.tensor(c.cost_weights, dtype=self._dtype)
        self._lo = float(normalize_action(c.on_time_min_ms))
        self._hi = float(normalize_action(c.on_time_max_ms))

    def initial_actions(self):
        return np.tile(np.asarray(self.config.initial_on_time_ms, dtype=float), (self.config.horizon, 1))

    def clip_actions(self, actions_ms):
        return np.clip(actions_ms, self.config.on_time_min_ms, self.config.on_time_max_ms)

    @staticmethod
    def shift(actions_ms):
        """Warm start for the next step: drop the applied action, repeat the last one."""
        return np.concatenate([actions_ms[1:], actions_ms[-1:]], axis=0)

    def _rollout(self, state, a_norm, path_np, path_t):
        """Horizon loop of Algorithm 1: J, predicted states and reference indices."""
        c = self.config
        if c.cost == 'contouring':
            return self._rollout_contouring(state, a_norm, path_np)
        s = state
        cost = state.new_zeros(())
        states, ref_idx = [s], []
        for j in range(c.horizon):
            pose = s.detach().numpy()[:3]
            _, i_ref = get_ref(path_np, pose, c.lookahead_mm, c.heading_weight)
            s = self.fdm.step_world(s, a_norm[j])
            ref = path_t[i_ref]
            err = torch.stack([s[0] - ref[0], s[1] - ref[1], wrap_angle(s[2] - ref[2])])
            cost = cost + torch.sum(self._w * err * err)
            states.append(s)
            ref_idx.append(i_ref)
        return cost, states, ref_idx

    def _geometry(self, path_np):
        key = (id(path_np), path_np.shape)
        if getattr(self, '_geometry_key', None) != key or not np.array_equal(self._geometry_of.path, path_np):
            g = PathGeometry(path_np)
            self._geometry_key, self._geometry_of = key, g
            self._geometry_t = tuple(torch.as_tensor(v, dtype=self._dtype)
                                     for v in (g.start, g.tangent, g.length, g.arc, g.theta))
        return self._geometry_of, self._geometry_t

    def _rollout_contouring(self, state, a_norm, path_np):
        """The contouring objective (fish_gmpc.contouring): J, predicted states and, per predicted state,
        the path point nearest its projection. The segment of each state is chosen on detached values
        (a discrete choice, as GetRef's); e_c, the arc length and the path heading are differentiable."""
        c = self.config
        w_c, w_h, w_p, w_r = c.contouring_weights
        geo, (start, tangent, length, arc, theta) = self._geometry(path_np)
        s = state
        pose = s.detach().numpy()
        k, _ = geo.first_segment(pose[:3], c.heading_weight)
        sigma0 = float(geo.measure(k, float(pose[0]), float(pose[1]))[1])
        cost = state.new_zeros(())
        states, ref_idx = [s], []
        sigma = None
        for j in range(c.horizon):
            s = self.fdm.step_world(s, a_norm[j])
            x, y = float(s[0].detach()), float(s[1].detach())
            k = geo.walk(k, x, y)
            dx, dy = s[0] - start[k, 0], s[1] - start[k, 1]
            f = (dx * tangent[k, 0] + dy * tangent[k, 1]) / length[k]
            e_c = tangent[k, 0] * dy - tangent[k, 1] * dx
            fc = torch.clamp(f, 0.0, 1.0)
            e_h = wrap_angle(s[2] - (theta[k] + fc * (theta[k + 1] - theta[k])))
            cost = cost + w_c * e_c * e_c + w_h * e_h * e_h
            sigma = arc[k] + f * length[k]
            states.append(s)
            ref_idx.append(geo.point_index(k, x, y))
        duration = torch.sum(denormalize_action(a_norm))          # sum of b_j + d_j over the horizon, ms
        cost = cost - w_p * (sigma - sigma0) * (c.horizon * (c.on_time_min_ms + c.on_time_max_ms) / duration)
        if w_r > 0 and c.horizon > 1:
            cost = cost + w_r * torch.sum((a_norm[1:] - a_norm[:-1]) ** 2)
        return cost, states, ref_idx

    def solve(self, state_world, path, initial_actions_ms=None):
        """Optimise the next H actions from world state s^W_k (mm, rad) along path (M, 3) in mm, rad."""
        c = self.config
        state_world = np.asarray(state_world, dtype=float)
        if state_world.shape != (6,) or not np.all(np.isfinite(state_world)):
            raise ValueError(f'state must be 6 finite values, got {state_world!r}')
        path = validate_path(path)
        init = self.initial_actions() if initial_actions_ms is None else np.asarray(initial_actions_ms, float)
        if init.shape != (c.horizon, 2) or not np.all(np.isfinite(init)):
            raise ValueError(f'initial actions must be finite, shape ({c.horizon}, 2), got {init.shape}')
        path_t = torch.as_tensor(path, dtype=self._dtype)
        s0 = torch.as_tensor(state_world, dtype=self._dtype)
        a = torch.as_tensor(normalize_action(self.clip_actions(init)), dtype=self._dtype).clone()
        a.requires_grad_(True)
        opt = torch.optim.AdamW([a], lr=c.learning_rate, weight_decay=c.weight_decay)
        history = []
        iterations = 0
        for _ in range(c.iterations):
            cost, _, _ = self._rollout(s0, a, path, path_t)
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
            cost, states, ref_idx = self._rollout(s0, a, path, path_t)
            init_cost = history[0] if history else float(cost)
        actions_ms = denormalize_action(a.detach().numpy().astype(float))
        actions_ms = self.clip_actions(actions_ms)
        if c.cost == 'contouring':     # the reference: the path point at the first predicted state
            i_near, i_ref = get_ref(path, state_world[:3], c.lookahead_mm, c.heading_weight)[0], ref_idx[0]
        else:
            i_near, i_ref = get_ref(path, state_world[:3], c.lookahead_mm, c.heading_weight)
        return GmpcResult(actions_ms=actions_ms, cost=float(cost), initial_cost=init_cost,
                          iterations=iterations, plan=torch.stack(states).numpy().astype(float),
                          references=path[ref_idx], nearest_index=i_near, reference_index=i_ref)
