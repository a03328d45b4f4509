"""What every node checks before it computes from a message: odometry and paths (ROS-free).

One rule, one place. A node converts the message's fields to plain values (fish_ros.msg_conv) and
calls check_odometry / check_path with its checked rule values (ODOMETRY_RULES, PATH_RULES: the
thresholds are parameters, declared by the node; docs/interfaces.md, "Validation", lists each rule).
A refused input raises Refusal, a ValueError that names the field and the value; the node computes
nothing from it, logs one ERROR line (rate-limited), publishes an ERROR status and takes the next
good message as usual. Coil commands are checked by fish_ros.msg_conv (their form) and against a
range by fish_core.limits.check_on_times (bridge_node, fdm_sim_node), where the on-time limits are;
model files by fish_core.fdm.load.

Odometry (nav_msgs/Odometry, REP 105: pose in world_frame, twist in body_frame):
  finite         every pose, orientation and twist value is a finite number
  frames         header.frame_id == world_frame, child_frame_id == body_frame
  orientation    | |q| - 1 | <= quaternion_tolerance (a zero or unnormalised quaternion has no yaw),
                 tilt out of the plane <= max_tilt (the robot swims flat)
  position       inside the tank, widened by tank_margin on every side
  speed          |(v_x, v_y)| <= max_speed, |omega| <= max_turn_rate
  (stamps: fish_core.planning.StepGate; ahead of the clock is held, then refused; stale is dropped)
Path (nav_msgs/Path, poses in world_frame):
  frame          header.frame_id == world_frame
  size           2 <= poses <= max_path_poses
  finite         every coordinate is a finite number (orientation too)
  orientation    every pose's quaternion of norm 1 within quaternion_tolerance, tilted at most max_tilt
  frames         a pose's own header.frame_id empty or the path's
  position       every pose inside the tank widened by tank_margin; values that are 10-1000x too
                 large for the tank get the hint that they look like millimetres (topics are in m)
  spacing        consecutive poses at most max_path_spacing apart; a path at least
                 MIN_PATH_LENGTH_M long (not all poses on one spot)
"""

import math

import numpy as np

from .frames import BODY_FRAME, TANK_FRAME
from .schema import Param, Schema
from .tank import TANK_SIZE_M

MIN_PATH_LENGTH_M = 1e-3        # a path shorter than this has no direction to follow


class MessageError(ValueError):
    """A message whose content cannot be used (NaN, wrong length, empty, refused by a rule)."""


class Refusal(MessageError):
    """An input refused by a rule: `field` (as the message names it), the offending `value` and why."""

    def __init__(self, field, value, reason):
        self.field, self.value, self.reason = field, value, reason
        super().__init__(f'{field} = {_show(value)}: {reason}')


def _show(value):
    if isinstance(value, float):
        return f'{value:.6g}'
    if isinstance(value, (tuple, list)):
        return '(' + ', '.join(_show(v) for v in value) + ')'
    return repr(value)


_WORLD = Param('world_frame', TANK_FRAME, 'header.frame_id odometry and paths must have (the tank frame)',
               read_only=True)
_MARGIN = Param('tank_margin', 0.05, f'positions up to this far outside the {TANK_SIZE_M} m tank are accepted '
                '(tracker noise at a wall); farther ones are refused', unit='m', lo=0.0, hi=1.0, read_only=True)

_QTOL = Param('quaternion_tolerance', 0.01, 'refuse an orientation whose quaternion norm differs from 1 by more',
              lo=0.0, hi=0.5, read_only=True)

_TILT = Param('max_tilt', 0.2, 'refuse an orientation tilted more than this out of the horizontal plane', unit='rad',
              lo=0.0, hi=math.pi, read_only=True)

ODOMETRY_RULES = Schema('odometry_rules', [
    _WORLD,
    Param('body_frame', BODY_FRAME, 'child_frame_id odometry must have (the frame of its twist)', read_only=True),
    _QTOL,
    _TILT,
    _MARGIN,
    Param('max_speed', 0.5, 'refuse odometry faster than this (about 10x the fastest robot)', unit='m/s', lo=0.0,
          hi=100.0, read_only=True),
    Param('max_turn_rate', 10.0, 'refuse odometry turning faster than this', unit='rad/s', lo=0.0, hi=1000.0,
          read_only=True),
])

PATH_RULES = Schema('path_rules', [
    _WORLD,
    _QTOL,
    _TILT,
    _MARGIN,
    Param('max_path_poses', 5000, 'refuse a path of more poses (5 m at the default 1 mm spacing)', lo=2,
          hi=1_000_000, read_only=True),
    Param('max_path_spacing', 0.1, 'refuse a path whose consecutive poses are farther apart (twice '
          "path_publisher's largest spacing: densifying may stretch a gap by up to half)", unit='m', lo=1e-4,
          hi=1.0, read_only=True),
])

# every rule's parameters once: what a node that takes both odometry and paths declares
INPUT_RULES = Schema('input_rules', list(ODOMETRY_RULES) + [p for p in PATH_RULES if p.name not in ODOMETRY_RULES])


def check_frame(field, frame, expected):
    if frame != expected:
        raise Refusal(field, frame, f'expected {expected!r}')


def check_odometry(rules, frame_id, child_frame_id, position, quaternion, twist):
    """The planar pose (x, y, yaw) and body twist (v_x, v_y, omega) of an odometry message, or Refusal.

    position (x, y), quaternion (x, y, z, w), twist (linear x, linear y, angular z) as in the message;
    rules: checked ODOMETRY_RULES values (or INPUT_RULES')."""
    for field, values in (('pose.position', position), ('pose.orientation', quaternion), ('twist', twist)):
        if not all(math.isfinite(v) for v in values):
            raise Refusal(field, tuple(values), 'not finite')
    check_frame('header.frame_id', frame_id, rules['world_frame'])
    check_frame('child_frame_id', child_frame_id, rules['body_frame'])
    check_orientation(rules, 'pose.orientation', quaternion)
    qx, qy, qz, qw = quaternion
    _check_inside('pose.position', position, rules['tank_margin'])
    speed = math.hypot(twist[0], twist[1])
    if speed > rules['max_speed']:
        raise Refusal('twist.linear', tuple(twist[:2]), f'speed {speed:.3g} m/s above max_speed '
                      f'{rules["max_speed"]:g} m/s')
    if abs(twist[2]) > rules['max_turn_rate']:
        raise Refusal('twist.angular.z', twist[2], f'above max_turn_rate {rules["max_turn_rate"]:g} rad/s')
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return (float(position[0]), float(position[1]), yaw), tuple(float(v) for v in twist)


def check_orientation(rules, field, quaternion):
    """Refusal unless the quaternion (x, y, z, w) has norm 1 within quaternion_tolerance (a zero quaternion
    has no heading) and tilts at most max_tilt out of the horizontal plane."""
    qx, qy, qz, qw = (float(v) for v in quaternion)
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if not abs(norm - 1.0) <= rules['quaternion_tolerance']:
        raise Refusal(field, tuple(quaternion),
                      f'quaternion norm {norm:.4g} is not 1 (tolerance {rules["quaternion_tolerance"]:g})')
    tilt = 2.0 * math.asin(min(1.0, math.hypot(qx, qy) / norm))
    if tilt > rules['max_tilt']:
        raise Refusal(field, tuple(quaternion),
                      f'tilted {tilt:.3g} rad out of the plane (max_tilt {rules["max_tilt"]:g} rad)')


def check_state(rules, field, state):
    """Refusal unless a world state (x, y, theta, v_x, v_y, omega), e.g. one predicted from odometry, is inside
    the tank plus margin and within the speed and turn-rate bounds (ODOMETRY_RULES values)."""
    x, y, _, vx, vy, omega = (float(v) for v in state)
    if not all(math.isfinite(v) for v in (x, y, vx, vy, omega)):
        raise Refusal(field, tuple(state), 'not finite')
    _check_inside(f'{field} position', (x, y), rules['tank_margin'])
    if math.hypot(vx, vy) > rules['max_speed'] or abs(omega) > rules['max_turn_rate']:
        raise Refusal(f'{field} twist', (vx, vy, omega), f'beyond max_speed {rules["max_speed"]:g} m/s or '
                      f'max_turn_rate {rules["max_turn_rate"]:g} rad/s')


def check_rule_values(values):
    """ValueError for rule values no message could pass: an empty frame name."""
    for name in ('world_frame', 'body_frame'):
        if name in values and not str(values[name]).strip():
            raise ValueError(f'{name} is empty: give the frame id messages must have ({_WORLD.default!r}, '
                             f'{BODY_FRAME!r})')


def check_path_size(rules, count):
    """Refusal unless 2 <= count <= max_path_poses: asked before converting the poses."""
    if count < 2:
        raise Refusal('poses', count, 'a path needs at least 2 poses')
    if count > rules['max_path_poses']:
        raise Refusal('poses', count, f'more than max_path_poses {rules["max_path_poses"]}')


def check_path(rules, points, frame_id=None):
    """(M, 2+) path points (x, y[, theta]) in metres, or Refusal; frame_id checked when given."""
    if frame_id is not None:
        check_frame('header.frame_id', frame_id, rules['world_frame'])
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] < 2:
        raise Refusal('poses', pts.shape, 'expected (M, 2) or (M, 3) points')
    check_path_size(rules, len(pts))
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        raise Refusal(f'poses[{i}]', tuple(pts[i]), 'not finite')
    margin = rules['tank_margin']
    outside = ~np.all((pts[:, :2] >= -margin) & (pts[:, :2] <= TANK_SIZE_M + margin), axis=1)
    if outside.any():
        i = int(np.argmax(outside))
        _check_inside(f'poses[{i}].position', pts[i, :2], margin, looks_mm=_looks_mm(pts[:, :2], margin))
    gaps = np.linalg.norm(np.diff(pts[:, :2], axis=0), axis=1)
    over = np.flatnonzero(gaps > rules['max_path_spacing'] * (1.0 + 1e-9))   # a gap of exactly the limit passes
    if len(over):
        i = int(over[0])                # the first pose too far from its predecessor, as the other rules name one
        raise Refusal(f'poses[{i + 1}].position', tuple(pts[i + 1, :2]), f'{gaps[i]:.4g} m from the pose before, '
                      f'more than max_path_spacing {rules["max_path_spacing"]:g} m (densify the path)')
    if gaps.sum() < MIN_PATH_LENGTH_M:
        raise Refusal('poses', len(pts), f'the path is {gaps.sum():.3g} m long: all poses on one spot')
    return pts


def _check_inside(field, xy, margin, looks_mm=None):
    lo, hi = -margin, TANK_SIZE_M + margin
    if all(lo <= float(v) <= hi for v in xy[:2]):
        return
    if looks_mm is None:
        looks_mm = _looks_mm(np.asarray(xy[:2], dtype=float), margin)
    hint = '; the values look like millimetres: topics are in metres' if looks_mm else ''
    raise Refusal(field, tuple(float(v) for v in xy[:2]),
                  f'outside the {TANK_SIZE_M:g} m tank (margin {margin:g} m){hint}')


def _looks_mm(xy, margin):
    """Values that are inside the tank once divided by 1000, and too large for metres by a factor of 10."""
    xy = np.asarray(xy, dtype=float)
    hi = TANK_SIZE_M + margin
    return bool(np.all((xy >= -1000.0 * margin) & (xy <= 1000.0 * hi)) and np.abs(xy).max() >= 10.0 * hi)
