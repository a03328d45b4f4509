"""What recorder_node and player_node share on the ROS side: message classes by type name, the
QoS that matches recorded publishers (their parameters: bag_params)."""

import importlib

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from .bag import make_qos


def message_class(msgtype):
    """'nav_msgs/msg/Odometry' -> the Python message class."""
    package, kind, name = msgtype.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)


def offered_qos(info):
    """rosbags Qos of one publisher (rclpy TopicEndpointInfo)."""
    q = info.qos_profile
    return make_qos(q.history.value, q.depth, q.reliability.value, q.durability.value, q.deadline.nanoseconds,
                    q.lifespan.nanoseconds, q.liveliness.value, q.liveliness_lease_duration.nanoseconds,
                    q.avoid_ros_namespace_conventions)


def matching_qos(offered, depth):
    """The QoS to subscribe to (or replay) a topic whose publishers offer `offered` (rosbags Qos):
    reliable only when all of them are, transient local only when all of them are."""
    reliable = bool(offered) and all(q.reliability.value == ReliabilityPolicy.RELIABLE.value for q in offered)
    latched = bool(offered) and all(q.durability.value == DurabilityPolicy.TRANSIENT_LOCAL.value for q in offered)
    return QoSProfile(depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

