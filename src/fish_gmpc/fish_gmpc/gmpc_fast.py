"""The fast G-MPC: the same problem as Algorithm 1, solved in compiled code. No ROS here.

Same cost, same FDM, same GetRef, same AdamW update and projection as fish_gmpc.gmpc; what
differs is how it is computed and how much of it is needed:

- the whole iteration (rollout, hand-written reverse-mode gradient, AdamW step, clipping) runs
  in one Numba-compiled loop in float64, instead of ~300 eager autograd ops per iteration;
- GetRef is the compiled, exact one of fish_core.getref (blocks of path points with bounding
  circles), a few dozen operations instead of two passes over the whole path;
- warm start from the previous solution shifted by one step, plus a cold start from the
  configured initial action; the lower final cost wins;
- early stop when the best cost falls by less than `tolerance` (relative) over `patience`
  iterations, with N as the cap, and the lowest-cost sequence evaluated is returned (the cost is
  not monotone in the iterations: GetRef's choice of reference point jumps).

The kernels read their inputs as a few named structures: the model's Net (fish_gmpc.dynamics), the
path's PathData, the cost's CostInputs (fish_gmpc.costs; its `kind` picks the compiled rollout of
that cost) and the optimiser's Adam. The gradient is checked against autograd in the tests
(src/fish_gmpc/test/test_gmpc_fast.py). Compiled code is cached on disk (Numba cache=True), so only
the very first start compiles.
"""

import math
import time
from collections import namedtuple

import numpy as np
from numba import njit

from fish_core import getref
from fish_core.fdm import ACTION_OFFSET_MS, ACTION_SCALE_MS, normalize_action
from fish_core.getref import BlockGetRef, nearest, path_blocks, reference, wrap

from .contouring import PathGeometry
from .costs import COSTS, CostInputs, LookaheadCost
from .dynamics import Net
from .gmpc import GmpcResult, GmpcSolver

# One path as the kernels read it: its points (M, 3), GetRef's block circles (fish_core.getref) and the
# contouring geometry's segments (fish_gmpc.contouring.PathGeometry: start, unit tangent, length, arc length).
PathData = namedtuple('PathData', 'points block_x block_y block_r seg_start seg_tangent seg_length seg_arc')
# The optimiser: N, AdamW's learning rate and weight decay, the normalised action bounds, the early stop
# (tolerance, patience) and `behind`: a restart still above this cost after `patience` iterations stops (inf: never).
Adam = namedtuple('Adam', 'iterations learning_rate weight_decay lo hi tolerance patience behind')
# What one rollout fills: dJ/da' (H, 2), the reference index per predicted state (H,), the states (H + 1, 6).
Rollout = namedtuple('Rollout', 'grad refs states')


def rollout_buffers(horizon):
    return Rollout(np.zeros((horizon, 2)), np.empty(horizon, dtype=np.int64), np.empty((horizon + 1, 6)))


@njit(cache=True)
def _workspace(H, nh):
    """Scratch arrays of one rollout, allocated once per solve: per step the FDM's input, layers and
    output, the path errors (3) and their cost gradient on (x, y, theta) (3), cos/sin of the heading,
    the segment (contouring); then the backward pass's vectors."""
    return (np.empty((H, 8)), np.empty((H, nh)), np.empty((H, nh)), np.empty((H, nh)), np.empty((H, nh)),
            np.empty((H, 6)), np.empty((H, 3)), np.empty((H, 2)), np.empty(nh), np.empty(nh), np.empty(8),
            np.empty(6), np.empty((H, 3)), np.empty(H, dtype=np.int64))


@njit(cache=True)
def _fdm_forward(j, a, states, net, work):
    """states[j + 1] = FDM step from states[j] with the normalised action a[j] (keeps what backward needs)."""
    zin, pre1, pre2, h1, h2, nxt, _, cs, _, _, _, _, _, _ = work
    w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd = net
    nh = w1.shape[0]
    x, y, th, vx, vy, om = (states[j, 0], states[j, 1], states[j, 2], states[j, 3], states[j, 4], states[j, 5])
    c = math.cos(th)
    sn = math.sin(th)
    cs[j, 0] = c
    cs[j, 1] = sn
    u = c * vx + sn * vy
    v = -sn * vx + c * vy
    zin[j, 0] = (0.0 - smu[0]) / ssd[0]
    zin[j, 1] = (0.0 - smu[1]) / ssd[1]
    zin[j, 2] = (0.0 - smu[2]) / ssd[2]
    zin[j, 3] = (u - smu[3]) / ssd[3]
    zin[j, 4] = (v - smu[4]) / ssd[4]
    zin[j, 5] = (om - smu[5]) / ssd[5]
    zin[j, 6] = a[j, 0]
    zin[j, 7] = a[j, 1]
    for r in range(nh):
        acc = b1[r]
        for q in range(8):
            acc += w1[r, q] * zin[j, q]
        pre1[j, r] = acc
        h1[j, r] = acc if acc > 0.0 else 0.0
    for r in range(nh):
        acc = b2[r]
        for q in range(nh):
            acc += w2[r, q] * h1[j, q]
        pre2[j, r] = acc
        h2[j, r] = acc if acc > 0.0 else 0.0
    for r in range(6):
        acc = b3[r]
        for q in range(nh):
            acc += w3[r, q] * h2[j, q]
        nxt[j, r] = acc * nsd[r] + nmu[r]
    n0, n1, n2, n3, n4, n5 = nxt[j, 0], nxt[j, 1], nxt[j, 2], nxt[j, 3], nxt[j, 4], nxt[j, 5]
    states[j + 1, 0] = x + c * n0 - sn * n1
    states[j + 1, 1] = y + sn * n0 + c * n1
    states[j + 1, 2] = th + n2
    states[j + 1, 3] = c * n3 - sn * n4
    states[j + 1, 4] = sn * n3 + c * n4
    states[j + 1, 5] = n5


@njit(cache=True)
def _fdm_backward(j, g, out, net, work):
    """Reverse mode through step j: g = dJ/ds_{j+1} in, dJ/ds_j (through the dynamics) out; grad[j] = dJ/da_j."""
    _, pre1, pre2, _, _, nxt, _, cs, gpre2, gpre1, gz, _, _, _ = work
    w1, w2, w3, ssd, nsd = net.w1, net.w2, net.w3, net.state_std, net.next_std
    grad, states = out.grad, out.states
    nh = w1.shape[0]
    c, sn = cs[j, 0], cs[j, 1]
    n0, n1, n3, n4 = nxt[j, 0], nxt[j, 1], nxt[j, 3], nxt[j, 4]
    # compose: s_{j+1} = f(s_j, n)
    gn0 = g[0] * c + g[1] * sn
    gn1 = -g[0] * sn + g[1] * c
    gn2 = g[2]
    gn3 = g[3] * c + g[4] * sn
    gn4 = -g[3] * sn + g[4] * c
    gn5 = g[5]
    gth = (g[0] * (-sn * n0 - c * n1) + g[1] * (c * n0 - sn * n1) + g[2]
           + g[3] * (-sn * n3 - c * n4) + g[4] * (c * n3 - sn * n4))
    gx = g[0]
    gy = g[1]
    go0, go1, go2 = gn0 * nsd[0], gn1 * nsd[1], gn2 * nsd[2]
    go3, go4, go5 = gn3 * nsd[3], gn4 * nsd[4], gn5 * nsd[5]
    for q in range(nh):
        acc = (w3[0, q] * go0 + w3[1, q] * go1 + w3[2, q] * go2 + w3[3, q] * go3 + w3[4, q] * go4
               + w3[5, q] * go5)
        gpre2[q] = acc if pre2[j, q] > 0.0 else 0.0
    for q in range(nh):
        acc = 0.0
        for r in range(nh):
            acc += w2[r, q] * gpre2[r]
        gpre1[q] = acc if pre1[j, q] > 0.0 else 0.0
    for q in range(8):
        acc = 0.0
        for r in range(nh):
            acc += w1[r, q] * gpre1[r]
        gz[q] = acc
    grad[j, 0] = gz[6]
    grad[j, 1] = gz[7]
    gu = gz[3] / ssd[3]
    gv = gz[4] / ssd[4]
    vx, vy = states[j, 3], states[j, 4]
    g[0] = gx
    g[1] = gy
    g[2] = gth + gu * (-sn * vx + c * vy) + gv * (-c * vx - sn * vy)
    g[3] = gu * c - gv * sn
    g[4] = gu * sn + gv * c
    g[5] = gz[5] / ssd[5]


@njit(cache=True)
def _fraction(gstart, gtan, glen, k, x, y):
    return ((x - gstart[k, 0]) * gtan[k, 0] + (y - gstart[k, 1]) * gtan[k, 1]) / glen[k]


@njit(cache=True)
def _walk(gstart, gtan, glen, k, x, y):
    """fish_gmpc.contouring.PathGeometry.walk: the segment (x, y) projects onto, walking from segment k."""
    n = glen.shape[0]
    k = min(max(k, 0), n - 1)
    k0 = k
    while k < n - 1 and _fraction(gstart, gtan, glen, k, x, y) > 1.0:
        k += 1
    if k == k0:
        while k > 0 and _fraction(gstart, gtan, glen, k, x, y) < 0.0:
            k -= 1
    return k


@njit(cache=True)
def _backward(a, gstage, out, net, work):
    """dJ/da (H, 2) into out.grad, from each predicted state's cost gradient on its (x, y, theta), gstage (H, 3)."""
    g = work[11]
    g[:] = 0.0               # dJ/ds_{j+1} from the steps after j
    for j in range(a.shape[0] - 1, -1, -1):
        g[0] += gstage[j, 0]
        g[1] += gstage[j, 1]
        g[2] += gstage[j, 2]
        _fdm_backward(j, g, out, net, work)


@njit(cache=True)
def _rollout_lookahead(s0, a, path, net, cost_in, want_grad, out, work):
    """Algorithm 1's J of the action sequence a (H, 2, normalised) from world state s0 (LookaheadCost); fills
    out.refs, out.states and, when want_grad, out.grad = dJ/da by reverse mode."""
    H = a.shape[0]
    err, gstage = work[6], work[12]
    states, refs = out.states, out.refs
    points = path.points
    cw = cost_in.weights
    for d in range(6):
        states[0, d] = s0[d]
    cost = 0.0
    hint_n = 0
    hint_r = 0
    for j in range(H):
        x, y, th = states[j, 0], states[j, 1], states[j, 2]
        i_near = nearest(points, path.block_x, path.block_y, path.block_r, x, y, th, cost_in.heading_weight, hint_n)
        i_ref = reference(points, path.block_x, path.block_y, path.block_r, x, y, i_near, cost_in.lookahead,
                          hint_r + i_near - hint_n)
        hint_n = i_near
        hint_r = i_ref
        refs[j] = i_ref
        _fdm_forward(j, a, states, net, work)
        e0 = states[j + 1, 0] - points[i_ref, 0]
        e1 = states[j + 1, 1] - points[i_ref, 1]
        e2 = wrap(states[j + 1, 2] - points[i_ref, 2])
        err[j, 0] = e0
        err[j, 1] = e1
        err[j, 2] = e2
        cost += cw[0] * e0 * e0 + cw[1] * e1 * e1 + cw[2] * e2 * e2
    if not want_grad:
        return cost
    for j in range(H):
        gstage[j, 0] = 2.0 * cw[0] * err[j, 0]
        gstage[j, 1] = 2.0 * cw[1] * err[j, 1]
        gstage[j, 2] = 2.0 * cw[2] * err[j, 2]
    _backward(a, gstage, out, net, work)
    return cost


@njit(cache=True)
def _rollout_contouring(s0, a, path, net, cost_in, want_grad, out, work):
    """The contouring J (fish_gmpc.contouring) of a (H, 2, normalised) from s0, whose segment is cost_in.k0 and
    arc length cost_in.sigma0, with cost_in.weights = (w_c, w_theta, w_p, w_r, nominal step b + d in ms); fills
    out.refs with the path point nearest each predicted state's projection, out.states and, when want_grad,
    out.grad = dJ/da by reverse mode."""
    H = a.shape[0]
    err, gstage, seg = work[6], work[12], work[13]
    states, refs, grad = out.states, out.refs, out.grad
    points, gstart, gtan, glen, garc = path.points, path.seg_start, path.seg_tangent, path.seg_length, path.seg_arc
    ccw = cost_in.weights
    wc, wth, wp, wr, t_mid = ccw[0], ccw[1], ccw[2], ccw[3], ccw[4]
    sigma0 = cost_in.sigma0
    m = points.shape[0]
    for d in range(6):
        states[0, d] = s0[d]
    cost = 0.0
    k = cost_in.k0
    sigma = sigma0
    for j in range(H):
        _fdm_forward(j, a, states, net, work)
        x, y = states[j + 1, 0], states[j + 1, 1]
        k = _walk(gstart, gtan, glen, k, x, y)
        seg[j] = k
        tx, ty = gtan[k, 0], gtan[k, 1]
        dx = x - gstart[k, 0]
        dy = y - gstart[k, 1]
        f = (dx * tx + dy * ty) / glen[k]
        ec = tx * dy - ty * dx
        dth = points[k + 1, 2] - points[k, 2]
        fc = min(max(f, 0.0), 1.0)
        eh = wrap(states[j + 1, 2] - (points[k, 2] + fc * dth))
        err[j, 0] = ec
        err[j, 1] = eh
        err[j, 2] = f
        cost += wc * ec * ec + wth * eh * eh
        sigma = garc[k] + f * glen[k]
        refs[j] = min(max(k + (1 if f >= 0.5 else 0), 0), m - 1)
    duration = 0.0                      # the horizon's duration, sum of b_j + d_j (ms)
    for j in range(H):
        duration += (a[j, 0] + a[j, 1]) * ACTION_SCALE_MS + 2.0 * ACTION_OFFSET_MS
    scale = H * t_mid / duration        # progress per time, as progress in H nominal steps
    cost -= wp * (sigma - sigma0) * scale
    for j in range(1, H):
        da0 = a[j, 0] - a[j - 1, 0]
        da1 = a[j, 1] - a[j - 1, 1]
        cost += wr * (da0 * da0 + da1 * da1)
    if not want_grad:
        return cost
    for j in range(H):
        k = seg[j]
        tx, ty = gtan[k, 0], gtan[k, 1]
        ec, eh, f = err[j, 0], err[j, 1], err[j, 2]
        # d e_c / dp = (-t_y, t_x); d theta_path / dp = dtheta / len * t inside the segment
        dthp = (points[k + 1, 2] - points[k, 2]) / glen[k] if 0.0 < f < 1.0 else 0.0
        gstage[j, 0] = 2.0 * wc * ec * (-ty) - 2.0 * wth * eh * dthp * tx
        gstage[j, 1] = 2.0 * wc * ec * tx - 2.0 * wth * eh * dthp * ty
        gstage[j, 2] = 2.0 * wth * eh
    k = seg[H - 1]                      # the progress reward: d sigma_H / dp_H = t
    gstage[H - 1, 0] -= wp * scale * gtan[k, 0]
    gstage[H - 1, 1] -= wp * scale * gtan[k, 1]
    _backward(a, gstage, out, net, work)
    dt = wp * (sigma - sigma0) * scale / duration * ACTION_SCALE_MS    # the progress term through the duration
    for j in range(H):
        grad[j, 0] += dt
        grad[j, 1] += dt
    for j in range(H):                  # the action rate
        for d in range(2):
            r = 0.0
            if j > 0:
                r += 2.0 * wr * (a[j, d] - a[j - 1, d])
            if j < H - 1:
                r -= 2.0 * wr * (a[j + 1, d] - a[j, d])
            grad[j, d] += r
    return cost


@njit(cache=True)
def _cost(s0, a, path, net, cost_in, want_grad, out, work):
    """J of a from s0 by the compiled rollout of cost_in.kind (fish_gmpc.costs: 0 lookahead, 1 contouring)."""
    if cost_in.kind == 0:
        return _rollout_lookahead(s0, a, path, net, cost_in, want_grad, out, work)
    return _rollout_contouring(s0, a, path, net, cost_in, want_grad, out, work)


@njit(cache=True)
def _optimise(s0, a0, path, net, cost_in, adam):
    """AdamW (PyTorch's update: betas 0.9/0.999, eps 1e-8, decoupled weight decay) with clipping, on the
    cost cost_in (_cost).

    Returns (the lowest-cost sequence evaluated, its cost, iterations run). Stops early when the
    best cost fell by less than `tolerance` (relative) over the last `patience` iterations, or (with
    tolerance > 0) when after `patience` iterations its best cost is still above `behind` (a restart
    that has not caught up with an earlier start; inf: never).
    """
    H = a0.shape[0]
    iterations, lr, wd, lo, hi = adam.iterations, adam.learning_rate, adam.weight_decay, adam.lo, adam.hi
    tolerance, patience, behind = adam.tolerance, adam.patience, adam.behind
    a = a0.copy()
    best_a = a0.copy()
    best = np.inf
    m = np.zeros((H, 2))
    v = np.zeros((H, 2))
    out = Rollout(np.empty((H, 2)), np.empty(H, dtype=np.int64), np.empty((H + 1, 6)))
    grad = out.grad
    history = np.empty(patience + 1)   # best cost so far, ring buffer
    work = _workspace(H, net.w1.shape[0])
    b1m, b2m, eps = 0.9, 0.999, 1e-8
    it = 0
    for t in range(1, iterations + 1):
        cost = _cost(s0, a, path, net, cost_in, True, out, work)
        if cost < best:
            best = cost
            best_a[:, :] = a
        bc1 = 1.0 - b1m ** t
        bc2 = 1.0 - b2m ** t
        for j in range(H):
            for d in range(2):
                a[j, d] *= 1.0 - lr * wd
                m[j, d] = b1m * m[j, d] + (1.0 - b1m) * grad[j, d]
                v[j, d] = b2m * v[j, d] + (1.0 - b2m) * grad[j, d] * grad[j, d]
                a[j, d] -= (lr / bc1) * m[j, d] / (math.sqrt(v[j, d]) / math.sqrt(bc2) + eps)
                a[j, d] = min(max(a[j, d], lo), hi)
        it = t
        history[t % (patience + 1)] = best
        if tolerance > 0.0 and t == patience and best > behind:
            break
        if tolerance > 0.0 and t > patience:
            before = history[(t + 1) % (patience + 1)]   # best cost `patience` iterations ago
            if before - best <= tolerance * abs(before):
                break
    if iterations == 0 or it == iterations:
        cost = _cost(s0, a, path, net, cost_in, False, out, work)
        if cost < best:
            best = cost
            best_a[:, :] = a
    return best_a, best, it


def path_data(path):
    """The PathData of one checked, contiguous float64 path (M, 3), and its PathGeometry."""
    g = PathGeometry(path)
    return PathData(path, *path_blocks(path), g.start, g.tangent, g.length, g.arc), g


class FastGmpcSolver(GmpcSolver):
    """The G-MPC with GmpcSolver's interface; see the module docstring for what differs."""

    mode = 'fast'

    def __init__(self, model, config):
        super().__init__(model, config)
        self._path_key = None

    def _path(self, path):
        """(PathData, PathGeometry, compiled GetRef) of `path`, once per path."""
        key = hash(path.tobytes())  # ~2 us for a 600-point path; recomputing the blocks costs ~100 us
        if key != self._path_key:
            data, geometry = path_data(path)
            self._path_key, self._path_of = key, (data, geometry, BlockGetRef(path))
        return self._path_of

    def _cost_inputs(self, state_world, path):
        """(PathData, the cost's CostInputs at state_world, the compiled GetRef on path)."""
        c = self.config
        data, geometry, path_getref = self._path(path)
        i_near = path_getref.nearest(state_world[:3], c.cost.heading_weight)
        return data, c.cost.kernel_inputs(state_world, geometry, i_near, c.nominal_step_ms), path_getref

    def rollout(self, state_world, path, actions_ms, want_grad=True):
        """(J, dJ/da' for normalised actions (H, 2), reference indices, states): for tests and tools."""
        state_world, path, _ = self.checked_inputs(state_world, path, None)
        a = np.ascontiguousarray(normalize_action(np.asarray(actions_ms, dtype=np.float64)))
        data, cost_in, _ = self._cost_inputs(state_world, path)
        out = rollout_buffers(len(a))
        cost = _cost(state_world, a, data, self.model.kernel, cost_in, want_grad, out,
                     _workspace(len(a), self.model.kernel.w1.shape[0]))
        return cost, out.grad, out.refs, out.states

    def solve(self, state_world, path, initial_actions_ms=None):
        c = self.config
        net = self.model.kernel         # the model of this solve, whatever set_model does meanwhile
        state_world, path, warm = self.checked_inputs(state_world, path, initial_actions_ms)
        starts = [] if warm is None else [warm]
        if warm is None or c.cold_restart:
            starts.append(self.initial_actions())
        data, cost_in, path_getref = self._cost_inputs(state_world, path)
        out = rollout_buffers(c.horizon)
        work = _workspace(c.horizon, net.w1.shape[0])

        def evaluate(actions_ms):
            a = np.ascontiguousarray(normalize_action(actions_ms), dtype=np.float64)
            return _cost(state_world, a, data, net, cost_in, False, out, work)

        best = None
        total = 0
        initial_cost = None
        for init in starts:
            init = self.clip_actions(init)
            if initial_cost is None:
                initial_cost = evaluate(init)
            # a restart still behind an earlier start's result after `patience` iterations stops (contouring)
            behind = best[0] if best is not None and c.cost.restart_stops_behind else np.inf
            adam = Adam(c.iterations, c.learning_rate, c.weight_decay, self._lo, self._hi, c.tolerance, c.patience,
                        behind)
            a, _, it = _optimise(state_world, np.ascontiguousarray(normalize_action(init), dtype=np.float64), data,
                                 net, cost_in, adam)
            total += it
            actions_ms = self.clip_actions(a * ACTION_SCALE_MS + ACTION_OFFSET_MS)
            cost = evaluate(actions_ms)
            # a start that went non-finite (NaN actions can still give a finite cost: the ReLU maps NaN to 0)
            # never wins over one that did not; the controller refuses a non-finite result
            finite = bool(np.isfinite(cost) and np.all(np.isfinite(actions_ms)))
            if best is None or (finite and (not best[4] or cost < best[0])):
                best = (cost, actions_ms, out.refs.copy(), out.states.copy(), finite)
        cost, actions_ms, refs, states, _ = best
        i_near, i_ref = c.cost.reference_indices(state_world, refs, path_getref)
        return GmpcResult(actions_ms=actions_ms, cost=float(cost), initial_cost=float(initial_cost),
                          iterations=total, plan=states, references=path[refs], nearest_index=int(i_near),
                          reference_index=int(i_ref), extra={'starts': len(starts)})


KERNELS = (_optimise, _cost, _workspace) + getref.KERNELS      # the ones called from Python


def kernel_cache():
    """(cached, folder) of every kernel warm_up() prepares (fish_core.getref.kernel_cache)."""
    return getref.kernel_cache(KERNELS)


def warm_up():
    """Compile the kernels, or load them from Numba's on-disk cache, for every entry solve() uses, with every
    cost of fish_gmpc.costs.COSTS; returns (seconds, compiled)."""
    t0 = time.perf_counter()
    path = np.column_stack([np.arange(40.0), np.zeros(40), np.zeros(40)])
    data, geometry = path_data(path)
    net = Net(np.zeros((8, 8)), np.zeros(8), np.zeros((8, 8)), np.zeros(8), np.zeros((6, 8)), np.zeros(6),
              np.zeros(6), np.ones(6), np.zeros(6), np.ones(6))
    s0, a0 = np.zeros(6), np.zeros((2, 2))
    for cost in COSTS.values():
        cost_in = CostInputs(cost.kernel, 5.0, 1.0, np.ones(3 if cost is LookaheadCost else 5), 0, 0.0)
        _optimise(s0, a0, data, net, cost_in, Adam(2, 0.005, 0.01, 0.0, 1.0, 1e-4, 1, np.inf))
        _cost(s0, a0, data, net, cost_in, False, rollout_buffers(2), _workspace(2, 8))
    BlockGetRef(path)((0.0, 0.0, 0.0), 5.0, 1.0)
    return time.perf_counter() - t0, getref.compiled_any(KERNELS)
