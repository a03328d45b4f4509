"""GetRef of Algorithm 1 (fish_core.path.get_ref), exactly, in compiled code. No ROS here.

The same indices as fish_core.path.get_ref and nearest_index, with the lowest index on ties, but each
block of BLOCK path points has a bounding circle: a lower bound on E(i) and on | |p_i - s| - L | for all
its points, so a block that cannot hold the answer is skipped and a query costs a few dozen operations
(~2 us) instead of two passes over the whole path (~60 us). The fast G-MPC (fish_gmpc.gmpc_fast) calls
nearest() and reference() inside its compiled loop; the ILC calls BlockGetRef once per step.
Compiled code is cached on disk (Numba cache=True), so only the very first start compiles.
"""

import math
import os
import time

import numpy as np
from numba import njit

from .path import validate_path

BLOCK = 16
TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap(a):
    """Wrap to [-pi, pi); its derivative is 1, as for atan2(sin a, cos a)."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@njit(cache=True)
def nearest(path, bcx, bcy, brad, px, py, pth, wh, hint):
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
            dh = wrap(path[i, 2] - pth)
            e = dx * dx + dy * dy + wh * dh * dh
            if e < best or (e == best and i < bi):
                best = e
                bi = i
    return bi


@njit(cache=True)
def reference(path, bcx, bcy, brad, px, py, i0, lookahead, hint):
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
    """fish_core.path.get_ref, exactly, for one path (M, 3), in compiled code: getref(pose, L, w_h) -> (i', i*)."""

    def __init__(self, path):
        self.path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        self.blocks = path_blocks(self.path)
        self.hint = 0

    def nearest(self, pose, heading_weight):
        """fish_core.path.nearest_index: i'."""
        i = nearest(self.path, *self.blocks, float(pose[0]), float(pose[1]), float(pose[2]), float(heading_weight),
                    self.hint)
        self.hint = i
        return int(i)

    def __call__(self, pose, lookahead, heading_weight):
        i_near = self.nearest(pose, heading_weight)
        i_ref = reference(self.path, *self.blocks, float(pose[0]), float(pose[1]), i_near, float(lookahead), i_near)
        return i_near, int(i_ref)


KERNELS = (nearest, reference)   # the ones called from Python


def kernel_cache(kernels=KERNELS):
    """(cached, folder): whether Numba's on-disk cache holds every one of `kernels` (None: cannot tell), and
    where that cache is. For the start-up message: loading takes ~1 s, compiling tens of s."""
    try:
        files = [f._cache._cache_file._index_path for f in kernels]
        return all(os.path.exists(p) for p in files), os.path.dirname(files[0])
    except AttributeError:      # Numba's cache internals moved: say nothing we do not know
        return None, ''


def compiled_any(kernels):
    """Whether any of `kernels` was compiled (not loaded from the cache) in this process."""
    return any(sum(f.stats.cache_misses.values()) for f in kernels)


def warm_up():
    """Compile GetRef's kernels, or load them from Numba's on-disk cache; returns (seconds, compiled)."""
    t0 = time.perf_counter()
    BlockGetRef(np.column_stack([np.arange(40.0), np.zeros(40), np.zeros(40)]))((0.0, 0.0, 0.0), 5.0, 1.0)
    return time.perf_counter() - t0, compiled_any(KERNELS)
