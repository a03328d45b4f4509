"""Target path geometry: the paper's Bezier turn, CSV waypoints, densifying, GetRef, cross-track error.

A path is an (M, 3) array of points p_i = (x_i, y_i, theta_i), where theta_i is the angle of the
tangent (the paper's Sec. 3.3). Functions here are unit-agnostic: the caller keeps lengths in one
unit (metres on topics, millimetres inside G-MPC).
"""

import csv
import io
import math
import os
import re

import numpy as np

from .frames import TANK_FRAME, wrap_angle
from .schema import Param, Schema

# The paper's target (Sec. 4.2): a cubic Bezier 90-degree right turn, in metres.
PAPER_BEZIER_M = ((0.05, 0.40), (0.35, 0.40), (0.50, 0.35), (0.50, 0.10))
# Paths of our own that differ from the paper's turn (docs/results.md, Three robots), cubic Beziers too:
# an S-bend (a left turn to +72 degrees, then right back to 0; tightest radius ~137 mm) and a tighter
# 90-degree right turn (both inner control points at the corner: tightest radius ~86 mm, the paper's ~197 mm).
S_BEND_M = ((0.05, 0.15), (0.45, 0.15), (0.15, 0.45), (0.55, 0.45))
TIGHT_TURN_M = ((0.05, 0.40), (0.40, 0.40), (0.40, 0.40), (0.40, 0.10))
NAMED_PATHS = {'paper': PAPER_BEZIER_M, 's_bend': S_BEND_M, 'tight_turn': TIGHT_TURN_M}
DEFAULT_SPACING_M = 0.001


class PathError(ValueError):
    """A path that cannot be used: too short, not finite, or unreadable."""


def bezier(control_points, t):
    """Cubic Bezier points and first derivatives at parameters t: ((n, 2), (n, 2))."""
    p0, p1, p2, p3 = (np.asarray(p, dtype=float) for p in control_points)
    t = np.asarray(t, dtype=float)[:, None]
    u = 1.0 - t
    point = u**3 * p0 + 3 * u**2 * t * p1 + 3 * u * t**2 * p2 + t**3 * p3
    tangent = 3 * u**2 * (p1 - p0) + 6 * u * t * (p2 - p1) + 3 * t**2 * (p3 - p2)
    return point, tangent


def bezier_path(control_points=PAPER_BEZIER_M, spacing=DEFAULT_SPACING_M):
    """Sample a cubic Bezier at (nearly) uniform arc length with exact tangent headings."""
    if spacing <= 0:
        raise PathError(f'path spacing must be positive, got {spacing}')
    t_fine = np.linspace(0.0, 1.0, 20001)
    pts, _ = bezier(control_points, t_fine)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    n = max(2, int(round(arc[-1] / spacing)) + 1)
    t = np.interp(np.linspace(0.0, arc[-1], n), arc, t_fine)
    point, tangent = bezier(control_points, t)
    theta = np.unwrap(np.arctan2(tangent[:, 1], tangent[:, 0]))
    return np.column_stack([point, theta])


def named_path(name, spacing=DEFAULT_SPACING_M):
    """The (M, 3) path of one of NAMED_PATHS ('paper', 's_bend', 'tight_turn'); PathError for another name."""
    if name not in NAMED_PATHS:
        raise PathError(f'unknown path {name!r}: one of {", ".join(NAMED_PATHS)}')
    return bezier_path(NAMED_PATHS[name], spacing)


def min_radius(path):
    """The tightest radius of curvature along a path with headings (M, 3), in its length unit."""
    s = arc_length(path)
    curvature = np.abs(np.diff(path[:, 2])) / np.maximum(np.diff(s), 1e-12)
    return float(1.0 / max(float(np.max(curvature)), 1e-12))


def offset_starts(path, along=0.05, offset=0.05):
    """Three start poses like the paper's: `along` down the path from its first point, on it and `offset`
    to its left and right, heading along the tangent there. {'left', 'on', 'right'} -> (x, y, yaw); on the
    paper's turn left is the paper's 'above' and right its 'below'."""
    s = arc_length(path)
    i = int(np.searchsorted(s, along))
    x, y, theta = (float(v) for v in path[min(i, len(path) - 1)])
    nx, ny = -math.sin(theta), math.cos(theta)
    return {name: (x + k * offset * nx, y + k * offset * ny, theta)
            for name, k in (('left', 1.0), ('on', 0.0), ('right', -1.0))}


def polyline_path(waypoints, spacing=DEFAULT_SPACING_M):
    """Densify (K, 2) waypoints linearly at `spacing`; headings are the smoothed tangent direction."""
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or wp.shape[1] != 2:
        raise PathError(f'waypoints must be an (K, 2) array of x, y, got shape {wp.shape}')
    if not np.all(np.isfinite(wp)):
        raise PathError('waypoints contain NaN or infinite values')
    if spacing <= 0:
        raise PathError(f'path spacing must be positive, got {spacing}')
    keep = np.concatenate([[True], np.linalg.norm(np.diff(wp, axis=0), axis=1) > 1e-12])
    wp = wp[keep]
    if len(wp) < 2:
        raise PathError('a path needs at least two distinct waypoints')
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(wp, axis=0), axis=1))])
    n = max(2, int(round(arc[-1] / spacing)) + 1)
    s = np.linspace(0.0, arc[-1], n)
    xy = np.column_stack([np.interp(s, arc, wp[:, 0]), np.interp(s, arc, wp[:, 1])])
    d = np.gradient(xy, axis=0)
    theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    return np.column_stack([xy, theta])


MAX_ROW_BYTES = 100     # a CSV row of x,y is far shorter: bounds a path file's size before it is read


def load_waypoints_csv(filename, max_rows=None):
    """Read x,y waypoints (metres) from a CSV file; a first row that is not two numbers and has no digit in
    it is taken as a header ('x,y'; a first row like 'O.1,0.1' is a typo of a waypoint, refused, not dropped),
    lines starting with # are comments. PathError, naming the file (and the line), for a file that is
    missing, a directory or not a regular file (a FIFO would block the reader), empty, binary (not UTF-8
    text), larger than max_rows rows can be, with a row that is not two numbers or not finite, with fewer
    than two or more than max_rows rows. The size is checked before the file is read, so a huge file is
    refused at once."""
    if os.path.isdir(filename):
        raise PathError(f'{filename}: cannot read it: a directory, not a CSV file')
    if os.path.exists(filename) and not os.path.isfile(filename):
        raise PathError(f'{filename}: cannot read it: not a regular file (a FIFO, a device or a socket)')
    limit = None if max_rows is None else MAX_ROW_BYTES * (max_rows + 1) + 4096
    try:
        with open(filename, 'rb') as f:
            data = f.read(limit + 1) if limit is not None else f.read()
    except OSError as e:
        raise PathError(f'{filename}: cannot read it: {e.strerror}') from e
    if limit is not None and len(data) > limit:
        raise PathError(f'{filename}: larger than {limit} bytes, more than a path of max_path_poses {max_rows} '
                        'rows of x,y can be')
    if not data.strip():
        raise PathError(f'{filename}: empty, not a CSV of x,y rows')
    if b'\0' in data:
        raise PathError(f'{filename}: a binary file, not a CSV of x,y rows')
    try:
        text = data.decode('utf-8-sig')
    except UnicodeDecodeError as e:
        raise PathError(f'{filename}: not a text CSV (byte {e.start} is not UTF-8)') from None
    rows = [(n, r) for n, r in enumerate(csv.reader(io.StringIO(text, newline='')), 1)
            if r and ''.join(r).strip() and not r[0].lstrip().startswith('#')]
    if max_rows is not None and len(rows) > max_rows + 1:
        raise PathError(f'{filename}: {len(rows)} lines of values, more than max_path_poses {max_rows} rows of x,y '
                        '(and a header)')
    points = []
    for k, (line, row) in enumerate(rows):
        cells = [c.strip() for c in row]
        while cells and not cells[-1]:
            cells.pop()                           # 'x,y,' has an empty third cell
        try:
            if len(cells) != 2:
                raise ValueError
            x, y = float(cells[0]), float(cells[1])
        except ValueError:
            if k == 0 and not any(ch.isdigit() for ch in ''.join(cells)):
                continue  # header
            raise PathError(f'{filename}: row {line} is not "x,y" in metres: {row!r}'
                            + (' (a header row has no digits)' if k == 0 else '')) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise PathError(f'{filename}: row {line} is not finite: {row!r}')
        points.append((x, y))
    if len(points) < 2:
        raise PathError(f'{filename}: a path needs at least two x,y rows, it has {len(points)}')
    if max_rows is not None and len(points) > max_rows:
        raise PathError(f'{filename}: {len(points)} rows, more than max_path_poses {max_rows}')
    return np.array(points)


def validate_path(path):
    """Raise PathError unless `path` is a finite (M >= 2, 3) array; return it as float array."""
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise PathError(f'path must be (M, 3) points (x, y, theta), got shape {path.shape}')
    if len(path) < 2:
        raise PathError(f'path has {len(path)} point(s); at least 2 are needed')
    if not np.all(np.isfinite(path)):
        raise PathError('path contains NaN or infinite values')
    return path


def nearest_index(path, pose, heading_weight):
    """GetRef step 1: i' = argmin_i E(i), E(i) = |p_i,xy - s_xy|^2 + w_h (p_i,theta - s_theta)^2.

    The heading difference is wrapped to (-pi, pi], so a heading of 2 pi counts as 0.
    """
    d2 = np.sum((path[:, :2] - pose[:2]) ** 2, axis=1)
    e = d2 + heading_weight * wrap_angle(path[:, 2] - pose[2]) ** 2
    return int(np.argmin(e))


def get_ref(path, pose, lookahead, heading_weight):
    """GetRef of Algorithm 1. Returns (i', i*): the nearest index and the reference index.

    i* = argmin_{i >= i'} | |p_i,xy - s_xy| - L |: forward from the nearest point, the point whose
    distance from the robot is closest to the look-ahead distance L.
    """
    i_near = nearest_index(path, pose, heading_weight)
    dist = np.linalg.norm(path[i_near:, :2] - pose[:2], axis=1)
    return i_near, i_near + int(np.argmin(np.abs(dist - lookahead)))


class PathGetRef:
    """get_ref and nearest_index bound to one path: getref(pose, L, w_h) -> (i', i*), getref.nearest(pose, w_h)
    -> i' (the interface of the compiled fish_core.getref.BlockGetRef, which gives the same indices)."""

    def __init__(self, path):
        self.path = validate_path(path)

    def nearest(self, pose, heading_weight):
        return nearest_index(self.path, np.asarray(pose, dtype=float), heading_weight)

    def __call__(self, pose, lookahead, heading_weight):
        return get_ref(self.path, np.asarray(pose, dtype=float), lookahead, heading_weight)


def _project(path_xy, points):
    """Nearest points on the polyline: (distance (K,), segment index (K,), fraction along it (K,))."""
    a = path_xy[:-1]
    ab = path_xy[1:] - a
    ab2 = np.maximum(np.sum(ab**2, axis=1), 1e-30)
    ap = points[:, None, :] - a[None, :, :]
    f = np.clip(np.sum(ap * ab[None], axis=2) / ab2, 0.0, 1.0)
    d = np.linalg.norm(ap - f[..., None] * ab[None], axis=2)
    seg = np.argmin(d, axis=1)
    rows = np.arange(len(points))
    return d[rows, seg], seg, f[rows, seg]


def cross_track_distance(path, points):
    """Distance from each point (K, 2) to the path polyline (nearest point on the densified path)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    return _project(np.asarray(path)[:, :2], points)[0]


def arc_length(path):
    """Cumulative arc length at each path point, (M,)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1))])


def progress(path, points):
    """Arc length along the path of the nearest point of the polyline to each point, (K,)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))[:, :2]
    _, seg, f = _project(np.asarray(path)[:, :2], points)
    s = arc_length(path)
    return s[seg] + f * (s[seg + 1] - s[seg])


def reached_end(path, point, goal_tolerance):
    """True when `point` is within goal_tolerance of the path's last point."""
    return bool(np.linalg.norm(np.asarray(point, dtype=float)[:2] - path[-1, :2]) <= goal_tolerance)


# GetRef's parameters (SI; fish_core.units.getref_si_to_paper gives the paper's mm): G-MPC's (fish_gmpc.controller.GMPC)
# and the defaults of an ILC whose model file does not record its demonstrator's (fish_ilc.controller)
GETREF = Schema('getref', [
    Param('lookahead', 0.05, 'look-ahead distance L of GetRef', unit='m', lo=1e-3, hi=1.0),
    Param('heading_weight', 1e-4, "w_h of GetRef's E(i)", unit='m^2/rad^2', lo=0.0, hi=10.0),
])

# path_publisher's parameters (fish_gmpc): which path, how dense, in which frame
PATH = Schema('path', [
    Param('path_file', '', "CSV of x,y waypoints (m); empty: the paper's Bezier turn", unit='path', read_only=True),
    Param('spacing', DEFAULT_SPACING_M, 'distance between path points', unit='m', lo=1e-4, hi=0.05, read_only=True),
    Param('frame_id', TANK_FRAME, 'frame of the path (the tank frame, docs/interfaces.md)', read_only=True),
])


def densified_count(waypoints, spacing):
    """How many points polyline_path(waypoints, spacing) makes, without making them."""
    wp = np.asarray(waypoints, dtype=float)
    return max(2, int(round(float(np.sum(np.linalg.norm(np.diff(wp, axis=0), axis=1))) / spacing)) + 1)


def path_from(values, rules=None):
    """The (M, 3) path of checked PATH values: the CSV's waypoints or the paper's Bezier turn, densified to
    spacing. PathError for a file that cannot be used. With `rules` (checked fish_core.validation.PATH_RULES
    values: max_path_poses, tank_margin, max_path_spacing) the file and its waypoints are checked before
    anything is densified, so a file in mm, a huge or a far-away one is refused at once (validation.Refusal
    names the rule; the waypoints' spacing is not a rule, the densified path's is), and the path too."""
    from . import validation
    if not values['path_file']:
        path = bezier_path(spacing=values['spacing'])
    else:
        waypoints = load_waypoints_csv(values['path_file'], None if rules is None else rules['max_path_poses'])
        if rules is not None:
            try:
                validation.check_path({**rules, 'max_path_spacing': math.inf}, waypoints)
            except validation.Refusal as e:         # poses[i] of the waypoints: the CSV's i+1-th x,y row
                field = re.sub(r'^poses\[(\d+)\](\.position)?', lambda m: f'waypoint {int(m[1]) + 1}', e.field)
                raise validation.Refusal(field, e.value, e.reason) from None
            n = densified_count(waypoints, values['spacing'])
            if n > rules['max_path_poses']:
                raise validation.Refusal('poses', n, f'at spacing {values["spacing"]:g} m the path is {n} poses, '
                                         f'more than max_path_poses {rules["max_path_poses"]} (raise spacing or '
                                         'max_path_poses)')
        path = polyline_path(waypoints, values['spacing'])
    if rules is not None:
        validation.check_path(rules, path)
    return path
