"""The contouring objective's path geometry: each predicted state's own path parameter. No ROS here.

`cost: contouring` (fish_gmpc.controller.GMPC) replaces Algorithm 1's look-ahead point by the path
parameter of every predicted state: its projection onto the path polyline (the path's points joined
by straight segments). Per predicted state ŝ_j (j = 1..H) the stage cost is

    w_c e_c,j^2 + w_theta wrap(theta_j - theta_path(sigma_j))^2

with e_c the signed lateral (contour) distance to the segment the state projects onto and
theta_path the path heading interpolated along that segment; the horizon adds a linear progress
reward - w_p (sigma_H - sigma_0) (sigma: arc length of the projection) and an action-rate term
w_r sum_j |a'_j - a'_{j-1}|^2 on the normalised actions. docs/method.md says why these terms and
where the weights come from.

Why the projection and not a path parameter carried as a decision variable (MPCC's usual form):
MPCC carries it because its solvers want smooth problems; its lag term only keeps the carried
parameter at the projection. Here the projection is computed exactly at every rollout, so the lag
error is zero by construction and progress is the projection's own arc length; the decision
variables stay the H actions, and nothing about the optimiser (AdamW on normalised actions, the
clip, the warm start) changes.

The projection is local: from a start segment, walk forward while the state lies beyond the
segment's end (fraction f > 1), and only if it did not move forward, backward while f < 0. The
first predicted state walks from the current state's segment, which starts at GetRef's nearest
point i' (E(i) with w_h); each next one walks from its predecessor's segment, so on a path that
comes back near itself the parameter follows the horizon and does not jump across. The path
continues straight beyond its two ends (the first and last segment are lines: f unbounded there;
the heading stays the end heading), so progress does not stop and no cost appears at the end of
the path. The walk stops at the first segment that holds the projection: inside a bend two
neighbouring segments may both hold it, and in the thin outer wedge of a vertex neither does (there f
is slightly negative and e_c the line distance). Either way |e_c| differs from the distance to the
polyline by less than 1e-3 mm on the 1 mm paths used here (the tests check it).

The gradient: d e_c / d p = n (the segment's left normal), d sigma / d p = t (its tangent),
d theta_path / d p = (theta_{k+1} - theta_k) / len_k * t inside the segment, 0 beyond the path's ends.
The segment index is a discrete choice, constant within one rollout, as GetRef's index is.
"""

import numpy as np

from fish_core.path import nearest_index, validate_path


class PathGeometry:
    """The segments of one path (M, 3) in mm, rad: start points, unit tangents, lengths, arc length."""

    def __init__(self, path):
        path = np.ascontiguousarray(validate_path(path), dtype=np.float64)
        self.path = path
        d = np.diff(path[:, :2], axis=0)
        length = np.hypot(d[:, 0], d[:, 1])
        tangent = np.zeros_like(d)
        ok = length > 1e-9
        tangent[ok] = d[ok] / length[ok, None]
        # a zero-length segment (a repeated point) takes its neighbour's direction; walks pass over it
        for k in np.flatnonzero(~ok):
            near = np.flatnonzero(ok)
            tangent[k] = tangent[near[np.argmin(np.abs(near - k))]] if len(near) else (1.0, 0.0)
        self.start = np.ascontiguousarray(path[:-1, :2])
        self.tangent = np.ascontiguousarray(tangent)
        self.length = np.maximum(length, 1e-9)
        self.arc = np.concatenate([[0.0], np.cumsum(length)])
        self.theta = np.ascontiguousarray(path[:, 2])

    @property
    def segments(self):
        return len(self.length)

    def fraction(self, k, x, y):
        return ((x - self.start[k, 0]) * self.tangent[k, 0] + (y - self.start[k, 1]) * self.tangent[k, 1]) \
            / self.length[k]

    def walk(self, k, x, y):
        """The segment the point (x, y) projects onto, walking from segment k (module docstring)."""
        n = self.segments
        k = min(max(int(k), 0), n - 1)
        k0 = k
        while k < n - 1 and self.fraction(k, x, y) > 1.0:
            k += 1
        if k == k0:
            while k > 0 and self.fraction(k, x, y) < 0.0:
                k -= 1
        return k

    def first_segment(self, pose, heading_weight):
        """The current state's segment: GetRef's nearest point i' (E(i) with w_h), then the walk."""
        i = nearest_index(self.path, np.asarray(pose, dtype=float), heading_weight)
        return self.walk(min(i, self.segments - 1), float(pose[0]), float(pose[1])), i

    def measure(self, k, x, y):
        """(e_c, sigma, theta_path, f, in_segment) of the point (x, y) on segment k."""
        f = self.fraction(k, x, y)
        dx, dy = x - self.start[k, 0], y - self.start[k, 1]
        e_c = self.tangent[k, 0] * dy - self.tangent[k, 1] * dx
        sigma = self.arc[k] + f * self.length[k]
        fc = min(max(f, 0.0), 1.0)
        theta = self.theta[k] + fc * (self.theta[k + 1] - self.theta[k])
        return e_c, sigma, theta, f, 0.0 < f < 1.0

    def point_index(self, k, x, y):
        """The path point nearest the projection of (x, y) on segment k (for the reported reference)."""
        f = self.fraction(k, x, y)
        return int(min(max(k + (1 if f >= 0.5 else 0), 0), len(self.path) - 1))
