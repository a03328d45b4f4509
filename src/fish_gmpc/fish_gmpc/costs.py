"""G-MPC's objectives as objects, from one registry (COSTS) that both solver modes use. No ROS here.

A cost carries its own weights and knows how to be evaluated two ways: `rollout` with autograd
through the model's step_world (the faithful mode, fish_gmpc.gmpc) and `kernel_inputs`, the
structure the compiled kernels read (the fast mode, fish_gmpc.gmpc_fast, whose `kind` selects that
cost's compiled rollout). `reference_indices` gives the (i', i*) a solve reports.

- lookahead: Algorithm 1's Cost, sum_j (s_j - p_ref,j)^T W (s_j - p_ref,j) against GetRef's point L ahead.
- contouring: contour, heading, progress and action-rate terms at each predicted state's own path
  parameter (fish_gmpc.contouring; docs/method.md).

Units are the paper's: mm, rad, ms. The weights were checked by the G-MPC schema (fish_gmpc.controller.GMPC).
"""

from collections import namedtuple
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import torch

from fish_core.fdm import denormalize_action
from fish_core.frames import wrap_angle
from fish_core.path import get_ref

from .contouring import PathGeometry

# What a compiled rollout reads of its cost: `kind` (the cost's `kernel`), GetRef's L and w_h, the weights
# (lookahead: diag(W); contouring: w_c, w_theta, w_p, w_r and the nominal step b + d in ms) and, for the
# contouring cost, the current state's segment k0 and arc length sigma0.
CostInputs = namedtuple('CostInputs', 'kind lookahead heading_weight weights k0 sigma0')


@dataclass(frozen=True)
class LookaheadCost:
    """Algorithm 1's Cost against GetRef's point (L = lookahead_mm, w_h = heading_weight), diag(W) = weights."""
    lookahead_mm: float
    heading_weight: float        # w_h in E(i), mm^2/rad^2
    weights: tuple               # diag(W) on x (mm), y (mm), yaw (rad)

    name: ClassVar[str] = 'lookahead'
    kernel: ClassVar[int] = 0
    restart_stops_behind: ClassVar[bool] = False     # a cold restart always runs to its own stop

    def prepare(self, path, dtype, nominal_step_ms):
        """What rollout() needs of one path, once per solve."""
        return path, torch.as_tensor(path, dtype=dtype), torch.tensor(self.weights, dtype=dtype)

    def rollout(self, model, state, a_norm, prepared):
        """Horizon loop of Algorithm 1: J, predicted states and reference indices (torch, differentiable)."""
        path_np, path_t, w = prepared
        s = state
        cost = state.new_zeros(())
        states, ref_idx = [s], []
        for j in range(len(a_norm)):
            _, i_ref = get_ref(path_np, s.detach().numpy()[:3], self.lookahead_mm, self.heading_weight)
            s = model.step_world(s, a_norm[j])
            ref = path_t[i_ref]
            err = torch.stack([s[0] - ref[0], s[1] - ref[1], wrap_angle(s[2] - ref[2])])
            cost = cost + torch.sum(w * err * err)
            states.append(s)
            ref_idx.append(i_ref)
        return cost, states, ref_idx

    def kernel_inputs(self, state_world, geometry, i_near, nominal_step_ms):
        return CostInputs(self.kernel, float(self.lookahead_mm), float(self.heading_weight),
                          np.asarray(self.weights, dtype=np.float64), 0, 0.0)

    def reference_indices(self, state_world, refs, getref):
        """(i', i*) of the current state: GetRef's."""
        return getref(state_world[:3], self.lookahead_mm, self.heading_weight)


@dataclass(frozen=True)
class ContouringCost:
    """The contouring objective (fish_gmpc.contouring): weights = (w_c per mm^2, w_theta per rad^2, w_p per mm,
    w_r per normalised action^2); w_h = heading_weight picks the current state's segment as GetRef's i'."""
    heading_weight: float
    weights: tuple

    name: ClassVar[str] = 'contouring'
    kernel: ClassVar[int] = 1
    restart_stops_behind: ClassVar[bool] = True      # a cold restart behind the warm start stops early

    def prepare(self, path, dtype, nominal_step_ms):
        g = PathGeometry(path)
        return g, tuple(torch.as_tensor(v, dtype=dtype) for v in (g.start, g.tangent, g.length, g.arc, g.theta)), \
            nominal_step_ms

    def rollout(self, model, state, a_norm, prepared):
        """J, predicted states and, per predicted state, the path point nearest its projection. The segment
        of each state is chosen on detached values (a discrete choice, as GetRef's); e_c, the arc length and
        the path heading are differentiable."""
        geo, (start, tangent, length, arc, theta), nominal_step_ms = prepared
        w_c, w_h, w_p, w_r = self.weights
        horizon = len(a_norm)
        s = state
        pose = s.detach().numpy()
        k, _ = geo.first_segment(pose[:3], self.heading_weight)
        sigma0 = float(geo.measure(k, float(pose[0]), float(pose[1]))[1])
        cost = state.new_zeros(())
        states, ref_idx = [s], []
        sigma = None
        for j in range(horizon):
            s = model.step_world(s, a_norm[j])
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
        cost = cost - w_p * (sigma - sigma0) * (horizon * nominal_step_ms / duration)
        if w_r > 0 and horizon > 1:
            cost = cost + w_r * torch.sum((a_norm[1:] - a_norm[:-1]) ** 2)
        return cost, states, ref_idx

    def kernel_inputs(self, state_world, geometry, i_near, nominal_step_ms):
        """The current state's segment (from GetRef's i', then the walk) and its arc length, with the weights."""
        x, y = float(state_world[0]), float(state_world[1])
        k0 = geometry.walk(min(i_near, geometry.segments - 1), x, y)
        sigma0 = float(geometry.arc[k0] + geometry.fraction(k0, x, y) * geometry.length[k0])
        return CostInputs(self.kernel, 0.0, float(self.heading_weight),
                          np.array([*self.weights, nominal_step_ms], dtype=np.float64), int(k0), sigma0)

    def reference_indices(self, state_world, refs, getref):
        """(i', the path point at the first predicted state's projection)."""
        return getref.nearest(state_world[:3], self.heading_weight), int(refs[0])


COSTS = {cost.name: cost for cost in (LookaheadCost, ContouringCost)}


def make_cost(name, lookahead_mm, heading_weight, cost_weights, contouring_weights):
    """The cost `name` of COSTS with its weights (the other cost's are not used), from values the G-MPC schema
    checked (fish_gmpc.controller.GMPC)."""
    if name == LookaheadCost.name:
        return LookaheadCost(float(lookahead_mm), float(heading_weight), tuple(cost_weights))
    return ContouringCost(float(heading_weight), tuple(contouring_weights))
