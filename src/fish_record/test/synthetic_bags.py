"""CDR messages for synthetic bags in tests (rosbags' Jazzy type store, no rclpy)."""

import math

import numpy as np

from fish_core.frames import world_state_to_body_twist
from fish_record.bag import jazzy_typestore, make_qos

TS = jazzy_typestore()
T = TS.types
RELIABLE = make_qos(1, 10, 1, 2)
LATCHED = make_qos(1, 1, 1, 1)     # reliable, transient local: how path_publisher offers fish/path


def odom_cdr(stamp_ns, state, frame_id='tank'):
    (x, y, yaw), (u, v, w) = world_state_to_body_twist(state)
    msg = T['nav_msgs/msg/Odometry'](
        header=header(stamp_ns, frame_id),
        child_frame_id='fish',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=T['geometry_msgs/msg/Pose'](
            position=T['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
            orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))),
            covariance=np.zeros(36)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=T['geometry_msgs/msg/Twist'](
            linear=T['geometry_msgs/msg/Vector3'](x=u, y=v, z=0.0),
            angular=T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=w)), covariance=np.zeros(36)))
    return TS.serialize_cdr(msg, 'nav_msgs/msg/Odometry')


def command_cdr(b, d):
    msg = T['std_msgs/msg/Float64MultiArray'](layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                                              data=np.array([b, d]))
    return TS.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray')


def sent_cdr(stamp_ns, values):
    kv = [T['diagnostic_msgs/msg/KeyValue'](key=k, value=str(v)) for k, v in values.items()]
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](level=0, name='bridge_node: command', message='',
                                                       hardware_id='', values=kv)
    msg = T['diagnostic_msgs/msg/DiagnosticArray'](header=header(stamp_ns, ''), status=[status])
    return TS.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray')


def header(stamp_ns, frame_id):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=int(stamp_ns // 10**9), nanosec=int(stamp_ns % 10**9)), frame_id=frame_id)


def empty_path_cdr(stamp_ns):
    return TS.serialize_cdr(T['nav_msgs/msg/Path'](header=header(stamp_ns, 'tank'), poses=[]), 'nav_msgs/msg/Path')


def path_cdr(stamp_ns, points):
    """nav_msgs/Path in the tank frame through (x, y, yaw) points (m, rad)."""
    poses = [T['geometry_msgs/msg/PoseStamped'](header=header(stamp_ns, 'tank'), pose=T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))))
        for x, y, yaw in points]
    return TS.serialize_cdr(T['nav_msgs/msg/Path'](header=header(stamp_ns, 'tank'), poses=poses), 'nav_msgs/msg/Path')
