"""The fast G-MPC: the same problem as Algorithm 1, solved in compiled code. No ROS here.

Same cost, same FDM, same GetRef, same AdamW update and projection as fish_gmpc.gmpc; what
differs is how it is computed and how much of it is needed:

- the whole iteration (rollout, hand-written reverse-mode gradient, AdamW step, clipping) runs
  in one Numba-compiled loop in float64, instead of ~300 eager autograd ops per iteration;
- GetRef is exact but skips blocks of path points that cannot hold the answer (each block of
  BLOCK points has a bounding circle: a lower bound on E(i) and on | |p_i - s| - L | for all its
  points), so it costs a few dozen operations instead of two passes over the whole path;
- warm start from the previous solution shifted by one step, plus a cold start from the
  configured initial action; the lower final cost wins;
- early stop when the best cost falls by less than `tolerance` (relative) over `patience`
  iterations, with N as the cap, and the lowest-cost sequence evaluated is returned (the cost is
  not monotone in the iterations: GetRef's choice of reference point jumps).

The gradient is checked against autograd in the tests (src/fish_gmpc/test/test_gmpc_fast.py).
Compiled code is cached on disk (Numba cache=True), so only the very first start compiles.
"""

import math
import os
import time

import numpy as np
from numba import njit

from fish_core.fdm import ACTION_OFFSET_MS, ACTION_SCALE_MS, normalize_action
from fish_core.path import validate_path

from .contouring import PathGeometry
from .gmpc import COSTS, GmpcResult, GmpcSolver

BLOCK = 16
TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _wrap(a):
    """Wrap to [-pi, pi); its derivative is 1, as for atan2(sin a, cos a)."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@njit(cache=True)
def _nearest(path, bcx, bcy, brad, px, py, pth, wh, hint):
    """argmin_i E(i) with the lowest index on ties, exactly as numpy.argmin over the whole path."""
    m = path.shape[0]
    nb = bcx.shape[0]
    best = np.inf
    bi = -1
    h = min(max(hint, 0) // BLOCK, nb - 1)
    for k in range(nb + 1):
        b = h if k == 0 else k - 1
        if k > 0 and b == h:
            continue
        dc = math.sqrt((bcx[b] - px) ** 2 + (bcy[b] - py) ** 2) - brad[b]
        lb = dc * dc if dc > 0.0 else 0.0
        if lb > best:
            continue
        for i in range(b * BLOCK, min(m, (b + 1) * BLOCK)):
            dx = path[i, 0] - px
            dy = path[i, 1] - py
            dh = _wrap(path[i, 2] - pth)
            e = dx * dx + dy * dy + wh * dh * dh
            if e < best or (e == best and i < bi):
                best = e
                bi = i
    return bi


@njit(cache=True)
def _reference(path, bcx, bcy, brad, px, py, i0, lookahead, hint):
    """argmin_{i >= i0} | |p_i - s| - L | with the lowest index on ties (GetRef step 2)."""
    m = path.shape[0]
    nb = bcx.shape[0]
    best = np.inf
    bi = -1
    first = i0 // BLOCK
    h = min(max(hint, i0) // BLOCK, nb - 1)
    for k in range(nb + 1):
        b = h if k == 0 else first + k - 1
        if k > 0 and b == h:
            continue
        if b >= nb:
            break
        dc = math.sqrt((bcx[b] - px) ** 2 + (bcy[b] - py) ** 2)
        lo = dc - brad[b]
        hi = dc + brad[b]
        if lo > lookahead:
            lb = lo - lookahead
        elif hi < lookahead:
            lb = lookahead - hi
        else:
            lb = 0.0
        if lb > best:
            continue
        for i in range(max(i0, b * BLOCK), min(m, (b + 1) * BLOCK)):
            err = abs(math.sqrt((path[i, 0] - px) ** 2 + (path[i, 1] - py) ** 2) - lookahead)
            if err < best or (err == best and i < bi):
                best = err
                bi = i
    return bi


@njit(cache=True)
def _workspace(H, nh):
    """Scratch arrays of one rollout, allocated once per solve: per step the FDM's input, layers and
    output, the path errors (3) and their cost gradient on (x, y, theta) (3), cos/sin of the heading,
    the segment (contouring); then the backward pass's vectors."""
    return (np.empty((H, 8)), np.empty((H, nh)), np.empty((H, nh)), np.empty((H, nh)), np.empty((H, nh)),
            np.empty((H, 6)), np.empty((H, 3)), np.empty((H, 2)), np.empty(nh), np.empty(nh), np.empty(8),
            np.empty(6), np.empty((H, 3)), np.empty(H, dtype=np.int64))


@njit(cache=True)
def _fdm_forward(j, a, states, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, zin, pre1, pre2, h1, h2, nxt, cs):
    """states[j + 1] = FDM step from states[j] with the normalised action a[j] (keeps what backward needs)."""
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
def _fdm_backward(j, g, grad, states, w1, w2, w3, ssd, nsd, pre1, pre2, nxt, cs, gpre2, gpre1, gz):
    """Reverse mode through step j: g = dJ/ds_{j+1} in, dJ/ds_j (through the dynamics) out; grad[j] = dJ/da_j."""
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
def _rollout(s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd,
             lookahead, wh, cw, want_grad, grad, refs, states, work):
    """Algorithm 1's J of the action sequence a (H, 2, normalised) from world state s0; fills refs (H,),
    states (H + 1, 6) and, when want_grad, grad (H, 2) = dJ/da by reverse mode."""
    H = a.shape[0]
    zin, pre1, pre2, h1, h2, nxt, err, cs, gpre2, gpre1, gz, g, gstage, _ = work
    for d in range(6):
        states[0, d] = s0[d]
    cost = 0.0
    hint_n = 0
    hint_r = 0
    for j in range(H):
        x, y, th = states[j, 0], states[j, 1], states[j, 2]
        i_near = _nearest(path, bcx, bcy, brad, x, y, th, wh, hint_n)
        i_ref = _reference(path, bcx, bcy, brad, x, y, i_near, lookahead, hint_r + i_near - hint_n)
        hint_n = i_near
        hint_r = i_ref
        refs[j] = i_ref
        _fdm_forward(j, a, states, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, zin, pre1, pre2, h1, h2, nxt, cs)
        e0 = states[j + 1, 0] - path[i_ref, 0]
        e1 = states[j + 1, 1] - path[i_ref, 1]
        e2 = _wrap(states[j + 1, 2] - path[i_ref, 2])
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
    _backward(a, gstage, grad, states, w1, w2, w3, ssd, nsd, work)
    return cost


@njit(cache=True)
def _backward(a, gstage, grad, states, w1, w2, w3, ssd, nsd, work):
    """dJ/da (H, 2) into grad, from each predicted state's cost gradient on its (x, y, theta), gstage (H, 3)."""
    zin, pre1, pre2, h1, h2, nxt, err, cs, gpre2, gpre1, gz, g, _, _ = work
    g[:] = 0.0               # dJ/ds_{j+1} from the steps after j
    for j in range(a.shape[0] - 1, -1, -1):
        g[0] += gstage[j, 0]
        g[1] += gstage[j, 1]
        g[2] += gstage[j, 2]
        _fdm_backward(j, g, grad, states, w1, w2, w3, ssd, nsd, pre1, pre2, nxt, cs, gpre2, gpre1, gz)


@njit(cache=True)
def _rollout_contouring(s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd,
                        gstart, gtan, glen, garc, k0, sigma0, ccw, want_grad, grad, refs, states, work):
    """The contouring J (fish_gmpc.contouring) of a (H, 2, normalised) from s0, whose segment is k0 and arc
    length sigma0, with ccw = (w_c, w_theta, w_p, w_r, nominal step duration b + d in ms); fills refs (H,)
    with the path point nearest each predicted state's projection, states (H + 1, 6) and, when want_grad,
    grad (H, 2) = dJ/da by reverse mode."""
    H = a.shape[0]
    zin, pre1, pre2, h1, h2, nxt, err, cs, gpre2, gpre1, gz, g, gstage, seg = work
    wc, wth, wp, wr, t_mid = ccw[0], ccw[1], ccw[2], ccw[3], ccw[4]
    m = path.shape[0]
    for d in range(6):
        states[0, d] = s0[d]
    cost = 0.0
    k = k0
    sigma = sigma0
    for j in range(H):
        _fdm_forward(j, a, states, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, zin, pre1, pre2, h1, h2, nxt, cs)
        x, y = states[j + 1, 0], states[j + 1, 1]
        k = _walk(gstart, gtan, glen, k, x, y)
        seg[j] = k
        tx, ty = gtan[k, 0], gtan[k, 1]
        dx = x - gstart[k, 0]
        dy = y - gstart[k, 1]
        f = (dx * tx + dy * ty) / glen[k]
        ec = tx * dy - ty * dx
        dth = path[k + 1, 2] - path[k, 2]
        fc = min(max(f, 0.0), 1.0)
        eh = _wrap(states[j + 1, 2] - (path[k, 2] + fc * dth))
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
        dthp = (path[k + 1, 2] - path[k, 2]) / glen[k] if 0.0 < f < 1.0 else 0.0
        gstage[j, 0] = 2.0 * wc * ec * (-ty) - 2.0 * wth * eh * dthp * tx
        gstage[j, 1] = 2.0 * wc * ec * tx - 2.0 * wth * eh * dthp * ty
        gstage[j, 2] = 2.0 * wth * eh
    k = seg[H - 1]                      # the progress reward: d sigma_H / dp_H = t
    gstage[H - 1, 0] -= wp * scale * gtan[k, 0]
    gstage[H - 1, 1] -= wp * scale * gtan[k, 1]
    _backward(a, gstage, grad, states, w1, w2, w3, ssd, nsd, work)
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
def _cost(kind, s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, lookahead, wh, cw,
          gstart, gtan, glen, garc, k0, sigma0, ccw, want_grad, grad, refs, states, work):
    """kind 0: Algorithm 1's look-ahead cost (_rollout); 1: the contouring cost (_rollout_contouring)."""
    if kind == 0:
        return _rollout(s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd,
                        lookahead, wh, cw, want_grad, grad, refs, states, work)
    return _rollout_contouring(s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd,
                               gstart, gtan, glen, garc, k0, sigma0, ccw, want_grad, grad, refs, states, work)


@njit(cache=True)
def _optimise(kind, s0, a0, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd,
              lookahead, wh, cw, gstart, gtan, glen, garc, k0, sigma0, ccw, iterations, lr, wd, lo, hi,
              tolerance, patience, behind):
    """AdamW (PyTorch's update: betas 0.9/0.999, eps 1e-8, decoupled weight decay) with clipping, on the
    cost `kind` (_cost).

    Returns (the lowest-cost sequence evaluated, its cost, iterations run). Stops early when the
    best cost fell by less than `tolerance` (relative) over the last `patience` iterations, or (with
    tolerance > 0) when after `patience` iterations its best cost is still above `behind` (a restart
    that has not caught up with an earlier start; inf: never).
    """
    H = a0.shape[0]
    a = a0.copy()
    best_a = a0.copy()
    best = np.inf
    m = np.zeros((H, 2))
    v = np.zeros((H, 2))
    grad = np.empty((H, 2))
    refs = np.empty(H, dtype=np.int64)
    states = np.empty((H + 1, 6))
    history = np.empty(patience + 1)   # best cost so far, ring buffer
    work = _workspace(H, w1.shape[0])
    b1m, b2m, eps = 0.9, 0.999, 1e-8
    it = 0
    for t in range(1, iterations + 1):
        cost = _cost(kind, s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, lookahead, wh,
                     cw, gstart, gtan, glen, garc, k0, sigma0, ccw, True, grad, refs, states, work)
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
        cost = _cost(kind, s0, a, path, bcx, bcy, brad, w1, b1, w2, b2, w3, b3, smu, ssd, nmu, nsd, lookahead, wh,
                     cw, gstart, gtan, glen, garc, k0, sigma0, ccw, False, grad, refs, states, work)
        if cost < best:
            best = cost
            best_a[:, :] = a
    return best_a, best, it


def path_blocks(path):
    """Bounding circles of the path's blocks of BLOCK points: (centre x, centre y, radius) arrays."""
    n = (len(path) + BLOCK - 1) // BLOCK
    cx, cy, rad = np.empty(n), np.empty(n), np.empty(n)
    for b in range(n):
        pts = path[b * BLOCK:(b + 1) * BLOCK, :2]
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        cx[b], cy[b] = 0.5 * (lo + hi)
        rad[b] = np.max(np.hypot(pts[:, 0] - cx[b], pts[:, 1] - cy[b])) * (1 + 1e-12) + 1e-12
    return cx, cy, rad


class BlockGetRef:
    """fish_core.path.get_ref, exactly, for one path, in compiled code (~2 us instead of ~60 us)."""

    def __init__(self, path):
        self.path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        self.blocks = path_blocks(self.path)
        self.hint = 0

    def __call__(self, pose, lookahead, heading_weight):
        i_near = _nearest(self.path, *self.blocks, float(pose[0]), float(pose[1]), float(pose[2]),
                          float(heading_weight), self.hint)
        i_ref = _reference(self.path, *self.blocks, float(pose[0]), float(pose[1]), i_near, float(lookahead), i_near)
        self.hint = i_near
        return int(i_near), int(i_ref)


class FastGmpcSolver(GmpcSolver):
    """The G-MPC with GmpcSolver's interface; see the module docstring for what differs."""

    mode = 'fast'

    def __init__(self, fdm, config):
        super().__init__(fdm, config)
        net = fdm.net
        f64 = lambda t: np.ascontiguousarray(t.detach().numpy(), dtype=np.float64)  # noqa: E731
        self._net = (f64(net[0].weight), f64(net[0].bias), f64(net[2].weight), f64(net[2].bias),
                     f64(net[4].weight), f64(net[4].bias), f64(fdm.state_mean), f64(fdm.state_std),
                     f64(fdm.next_mean), f64(fdm.next_std))
        self._cw = np.asarray(self.config.cost_weights, dtype=np.float64)
        c = self.config
        self._ccw = np.array([*c.contouring_weights, c.on_time_min_ms + c.on_time_max_ms], dtype=np.float64)
        self._kind = COSTS.index(self.config.cost)
        self._path_key = None

    def _blocks(self, path):
        self._path_data(path)
        return self._block_data

    def _path_data(self, path):
        """The path's GetRef blocks and its contouring geometry (start, tangent, length, arc), once per path."""
        key = hash(path.tobytes())  # ~2 us for a 600-point path; recomputing the blocks costs ~100 us
        if key != self._path_key:
            g = PathGeometry(path)
            self._path_key, self._block_data = key, path_blocks(path)
            self._geometry_data = (g.start, g.tangent, g.length, g.arc)
        return self._block_data, self._geometry_data

    def _start(self, state_world, path, blocks, geometry):
        """(i', the current state's segment, its arc length): GetRef's nearest point, then the walk."""
        c = self.config
        x, y = float(state_world[0]), float(state_world[1])
        i_near = _nearest(path, *blocks, x, y, float(state_world[2]), c.heading_weight, 0)
        start, tangent, length, arc = geometry
        k0 = _walk(start, tangent, length, min(i_near, len(length) - 1), x, y)
        return i_near, k0, float(arc[k0] + _fraction(start, tangent, length, k0, x, y) * length[k0])

    def rollout(self, state_world, path, actions_ms, want_grad=True):
        """(J, dJ/da' for normalised actions (H, 2), reference indices, states): for tests and tools."""
        path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        state_world = np.asarray(state_world, dtype=np.float64)
        a = np.ascontiguousarray(normalize_action(np.asarray(actions_ms, dtype=np.float64)))
        grad = np.zeros_like(a)
        refs = np.empty(len(a), dtype=np.int64)
        states = np.empty((len(a) + 1, 6))
        c = self.config
        blocks, geometry = self._path_data(path)
        _, k0, sigma0 = self._start(state_world, path, blocks, geometry)
        cost = _cost(self._kind, state_world, a, path, *blocks, *self._net, c.lookahead_mm, c.heading_weight,
                     self._cw, *geometry, k0, sigma0, self._ccw, want_grad, grad, refs, states,
                     _workspace(len(a), self._net[0].shape[0]))
        return cost, grad, refs, states

    def solve(self, state_world, path, initial_actions_ms=None):
        c = self.config
        state_world = np.asarray(state_world, dtype=np.float64)
        if state_world.shape != (6,) or not np.all(np.isfinite(state_world)):
            raise ValueError(f'state must be 6 finite values, got {state_world!r}')
        path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        starts = []
        if initial_actions_ms is not None:
            init = np.asarray(initial_actions_ms, dtype=float)
            if init.shape != (c.horizon, 2) or not np.all(np.isfinite(init)):
                raise ValueError(f'initial actions must be finite, shape ({c.horizon}, 2), got {init.shape}')
            starts.append(init)
        if initial_actions_ms is None or c.cold_restart:
            starts.append(self.initial_actions())
        blocks, geometry = self._path_data(path)
        i_near, k0, sigma0 = self._start(state_world, path, blocks, geometry)
        best = None
        total = 0
        initial_cost = None
        for init in starts:
            a0 = np.ascontiguousarray(normalize_action(self.clip_actions(init)), dtype=np.float64)
            if initial_cost is None:
                initial_cost = self.rollout(state_world, path, self.clip_actions(init), want_grad=False)[0]
            # contouring: a restart still behind the warm start's result after `patience` iterations stops
            behind = best[0] if best is not None and self._kind == 1 else np.inf
            a, _, it = _optimise(self._kind, state_world, a0, path, *blocks, *self._net, c.lookahead_mm,
                                 c.heading_weight, self._cw, *geometry, k0, sigma0, self._ccw, c.iterations,
                                 c.learning_rate, c.weight_decay, self._lo, self._hi, c.tolerance, c.patience,
                                 behind)
            total += it
            actions_ms = self.clip_actions(a * ACTION_SCALE_MS + ACTION_OFFSET_MS)
            cost, _, refs, states = self.rollout(state_world, path, actions_ms, want_grad=False)
            # a start that went non-finite (NaN actions can still give a finite cost: the ReLU maps NaN to 0)
            # never wins over one that did not; the controller refuses a non-finite result
            finite = bool(np.isfinite(cost) and np.all(np.isfinite(actions_ms)))
            if best is None or (finite and (not best[4] or cost < best[0])):
                best = (cost, actions_ms, refs, states, finite)
        cost, actions_ms, refs, states, _ = best
        if self._kind == 0:
            i_ref = _reference(path, *blocks, state_world[0], state_world[1], i_near, c.lookahead_mm, i_near)
        else:                           # the path point at the first predicted state's projection
            i_ref = refs[0]
        return GmpcResult(actions_ms=actions_ms, cost=float(cost), initial_cost=float(initial_cost),
                          iterations=total, plan=states, references=path[refs], nearest_index=int(i_near),
                          reference_index=int(i_ref), extra={'starts': len(starts)})


KERNELS = (_optimise, _cost, _nearest, _reference, _walk, _fraction, _workspace)   # the ones called from Python


def kernel_cache():
    """(cached, folder): whether Numba's on-disk cache holds every kernel warm_up() prepares (None: cannot
    tell), and where that cache is. For the start-up message: loading takes ~1 s, compiling tens of s."""
    try:
        files = [f._cache._cache_file._index_path for f in KERNELS]
        return all(os.path.exists(p) for p in files), os.path.dirname(files[0])
    except AttributeError:      # Numba's cache internals moved: say nothing we do not know
        return None, ''


def warm_up():
    """Compile the kernels, or load them from Numba's on-disk cache, for every entry solve() uses, with both
    costs; returns (seconds, compiled)."""
    t0 = time.perf_counter()
    path = np.column_stack([np.arange(40.0), np.zeros(40), np.zeros(40)])
    blocks = (np.array([7.5, 23.5, 36.0]), np.zeros(3), np.array([7.6, 7.6, 4.1]))
    g = PathGeometry(path)
    geometry = (g.start, g.tangent, g.length, g.arc)
    net = (np.zeros((8, 8)), np.zeros(8), np.zeros((8, 8)), np.zeros(8), np.zeros((6, 8)), np.zeros(6),
           np.zeros(6), np.ones(6), np.zeros(6), np.ones(6))
    s0, a0 = np.zeros(6), np.zeros((2, 2))
    for kind in range(len(COSTS)):
        _optimise(kind, s0, a0, path, *blocks, *net, 5.0, 1.0, np.ones(3), *geometry, 0, 0.0, np.ones(5), 2,
                  0.005, 0.01, 0.0, 1.0, 1e-4, 1, np.inf)
        _cost(kind, s0, a0, path, *blocks, *net, 5.0, 1.0, np.ones(3), *geometry, 0, 0.0, np.ones(5), False,
              np.zeros((2, 2)), np.empty(2, dtype=np.int64), np.empty((3, 6)), _workspace(2, 8))
    i = _nearest(path, *blocks, 0.0, 0.0, 0.0, 1.0, 0)
    _reference(path, *blocks, 0.0, 0.0, i, 5.0, i)
    _walk(*geometry[:3], 0, 0.0, 0.0)
    _fraction(*geometry[:3], 0, 0.0, 0.0)
    compiled = any(sum(f.stats.cache_misses.values()) for f in KERNELS)
    return time.perf_counter() - t0, compiled
