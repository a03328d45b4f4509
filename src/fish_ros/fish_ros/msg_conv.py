"""Conversions between ROS 2 messages and the plain arrays of the core (SI units, REP 103/105).

This is the only fish_core module that touches ROS message types; it does not import rclpy.
The topic contract is in docs/interfaces.md.
"""

import math
import struct

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Quaternion
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from fish_core import validation
from fish_core.episode import Command
from fish_core.frames import BODY_FRAME, TANK_FRAME, body_twist_to_world_state
from fish_core.validation import MessageError  # noqa: F401  (re-exported: the nodes catch it from here)

COIL_CMD_LABEL = 'on_time_s:left,right'
_ODOMETRY_DEFAULTS = validation.ODOMETRY_RULES.defaults()
_PATH_DEFAULTS = validation.PATH_RULES.defaults()


def stamp_to_ns(stamp):
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns):
    ns = int(ns)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def yaw_to_quaternion(yaw):
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def quaternion_to_yaw(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def make_odometry(stamp_ns, pose, twist_body, pose_std=(0.0, 0.0, 0.0), twist_std=(0.0, 0.0, 0.0),
                  frame_id=TANK_FRAME, child_frame_id=BODY_FRAME):
    """Odometry with pose (x, y, yaw) in the tank frame and twist (v_x, v_y, omega) in the body frame.

    Covariances are diagonal from the given standard deviations; z, roll and pitch are fixed
    (the robot swims in the plane) and get a small variance so consumers do not invert zeros.
    """
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(pose[0])
    msg.pose.pose.position.y = float(pose[1])
    msg.pose.pose.orientation = yaw_to_quaternion(float(pose[2]))
    msg.twist.twist.linear.x = float(twist_body[0])
    msg.twist.twist.linear.y = float(twist_body[1])
    msg.twist.twist.angular.z = float(twist_body[2])
    fixed = 1e-9
    msg.pose.covariance = _diag6((pose_std[0] ** 2, pose_std[1] ** 2, fixed, fixed, fixed, pose_std[2] ** 2))
    msg.twist.covariance = _diag6((twist_std[0] ** 2, twist_std[1] ** 2, fixed, fixed, fixed, twist_std[2] ** 2))
    return msg


def _diag6(values):
    cov = [0.0] * 36
    for i, v in enumerate(values):
        cov[7 * i] = float(v)
    return cov


def odometry_to_state(msg, rules=None):
    """Odometry -> (stamp ns, world state s^W in SI: x, y, theta, v_x^W, v_y^W, omega), checked by
    fish_core.validation.check_odometry with `rules` (ODOMETRY_RULES values; None: the defaults).
    validation.Refusal (a MessageError) names the field and value of a refused message."""
    p, t = msg.pose.pose, msg.twist.twist
    q = p.orientation
    pose, twist = validation.check_odometry(
        rules or _ODOMETRY_DEFAULTS, msg.header.frame_id, msg.child_frame_id, (p.position.x, p.position.y),
        (q.x, q.y, q.z, q.w), (t.linear.x, t.linear.y, t.angular.z))
    return stamp_to_ns(msg.header.stamp), body_twist_to_world_state(pose, twist)


def make_path(points, stamp_ns=0, frame_id=TANK_FRAME):
    """(M, 3) points (x, y, theta) in metres -> nav_msgs/Path, each pose's yaw the tangent heading."""
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    for x, y, th in np.asarray(points, dtype=float):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = yaw_to_quaternion(float(th))
        msg.poses.append(ps)
    return msg


def path_to_points(msg, rules=None):
    """nav_msgs/Path -> (M, 3) array of (x, y, theta) in metres; theta unwrapped along the path. Checked by
    fish_core.validation.check_path with `rules` (PATH_RULES values; None: the defaults): the frame and the
    pose count before any pose is converted. validation.Refusal (a MessageError) names field and value."""
    rules = rules or _PATH_DEFAULTS
    validation.check_frame('header.frame_id', msg.header.frame_id, rules['world_frame'])
    validation.check_path_size(rules, len(msg.poses))
    for i, ps in enumerate(msg.poses):
        q = ps.pose.orientation
        validation.check_orientation(rules, f'poses[{i}].pose.orientation', (q.x, q.y, q.z, q.w))
        if ps.header.frame_id not in ('', msg.header.frame_id):
            validation.check_frame(f'poses[{i}].header.frame_id', ps.header.frame_id, msg.header.frame_id)
    pts = np.array([(ps.pose.position.x, ps.pose.position.y, quaternion_to_yaw(ps.pose.orientation))
                    for ps in msg.poses], dtype=float)
    validation.check_path(rules, pts)
    pts[:, 2] = np.unwrap(pts[:, 2])
    return pts


def serialized_path_to_points(raw, rules=None):
    """A serialized nav_msgs/Path (CDR, as a raw subscription gets it) -> path_to_points(): the pose count is
    read from the bytes and checked first, so a path of a million poses is refused in microseconds instead
    of after seconds of building Python messages. MessageError for bytes that are no Path."""
    from rclpy.serialization import deserialize_message
    validation.check_path_size(rules or _PATH_DEFAULTS, serialized_path_pose_count(raw))
    try:
        msg = deserialize_message(raw, Path)
    except Exception as e:      # rclpy raises a bare RuntimeError for bytes it cannot read
        raise MessageError(f'path cannot be deserialized: {e}') from None
    return path_to_points(msg, rules)


def serialized_path_pose_count(raw):
    """The number of poses of a CDR-serialized nav_msgs/Path: after the 4-byte encapsulation header come
    header.stamp (2 x 4 bytes), header.frame_id (u32 length with the NUL, the characters) and, aligned to 4,
    the u32 length of poses."""
    try:
        order = '<I' if raw[1] & 1 else '>I'
        frame_len = struct.unpack_from(order, raw, 12)[0]
        offset = 16 + frame_len
        offset += -(offset - 4) % 4
        return struct.unpack_from(order, raw, offset)[0]
    except (IndexError, struct.error):
        raise MessageError(f'path of {len(raw)} bytes is truncated') from None


def make_pose_stamped(stamp_ns, pose, frame_id=TANK_FRAME):
    msg = PoseStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.pose.position.x, msg.pose.position.y = float(pose[0]), float(pose[1])
    msg.pose.orientation = yaw_to_quaternion(float(pose[2]))
    return msg


def make_coil_command(left_s, right_s):
    """Float64MultiArray data = [b, d], the left and right coil on-time in seconds."""
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=COIL_CMD_LABEL, size=2, stride=2)]
    msg.data = [float(left_s), float(right_s)]
    return msg


def coil_command_to_on_times(msg):
    """Float64MultiArray -> (b, d) in seconds; MessageError when not two finite values."""
    data = list(msg.data)
    if len(data) != 2:
        raise MessageError(f'coil command needs 2 values [left, right] in s, got {len(data)}')
    if not all(math.isfinite(v) for v in data):
        raise MessageError(f'coil command has NaN or infinite values: {data}')
    return float(data[0]), float(data[1])


def coil_sent_to_commands(msg):
    """fish/coil_sent (DiagnosticArray) -> [fish_core.episode.Command], one per status of kind `command`
    (stops are not steps), in order: values `sent_ns` (int ns; empty: never sent, sent_ns None),
    `left_on_time_s`, `right_on_time_s` (s; empty: NaN) and `result`. Also takes the messages rosbags
    deserializes from a bag (the same fields). MessageError when a value is not a number."""
    out = []
    for status in msg.status:
        values = {kv.key: kv.value for kv in status.values}
        if values.get('kind') != 'command':
            continue
        try:
            sent = values.get('sent_ns', '')
            out.append(Command(int(sent) if sent != '' else None,
                               *(float(values.get(k) or 'nan') for k in ('left_on_time_s', 'right_on_time_s')),
                               values.get('result', '')))
        except ValueError as e:
            raise MessageError(f'fish/coil_sent {status.name!r}: {e}') from None
    return out


def diagnostic_status(name, hardware_id, level, message, values):
    """DiagnosticStatus with key/values (values rendered with str)."""
    return DiagnosticStatus(level=level, name=name, hardware_id=hardware_id, message=message,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
