"""fish_ros.msg_conv applies fish_core.validation to the messages: the fields reach the rules as the message
has them, and a serialized path is refused by its pose count before it is deserialized."""

import numpy as np
import pytest
from nav_msgs.msg import Path
from rclpy.serialization import serialize_message

from fish_core.path import bezier_path
from fish_core.validation import PATH_RULES, Refusal
from fish_ros.msg_conv import (
    MessageError,
    make_odometry,
    make_path,
    odometry_to_state,
    path_to_points,
    serialized_path_pose_count,
    serialized_path_to_points,
)


@pytest.mark.parametrize('frame', ['', 't', 'ta', 'tan', 'tank', 'tank1', 'robot2/tank_frame'])
@pytest.mark.parametrize('poses', [0, 1, 2, 7])
def test_the_pose_count_is_read_from_the_bytes_for_every_frame_length(frame, poses):
    msg = make_path(np.tile([[0.1, 0.2, 0.0]], (poses, 1)), frame_id=frame) if poses else Path()
    msg.header.frame_id = frame
    assert serialized_path_pose_count(serialize_message(msg)) == poses


def test_a_serialized_path_is_checked_like_a_message():
    raw = serialize_message(make_path(bezier_path()))
    assert serialized_path_to_points(raw) == pytest.approx(path_to_points(make_path(bezier_path())))
    rules = {**PATH_RULES.defaults(), 'max_path_poses': 100}
    with pytest.raises(Refusal, match='poses = 629: more than max_path_poses 100'):
        serialized_path_to_points(raw, rules)
    with pytest.raises(MessageError, match='truncated'):
        serialized_path_to_points(raw[:10])
    with pytest.raises(Refusal, match="header.frame_id = 'map'"):
        serialized_path_to_points(serialize_message(make_path(bezier_path(), frame_id='map')))


def test_odometry_fields_reach_the_rules():
    msg = make_odometry(5, (0.2, 0.3, 1.0), (0.01, 0.0, 0.1))
    stamp, state = odometry_to_state(msg)
    assert stamp == 5 and state[:3] == pytest.approx((0.2, 0.3, 1.0))
    msg.child_frame_id = 'base_link'
    with pytest.raises(Refusal, match="child_frame_id = 'base_link'"):
        odometry_to_state(msg)
    msg.child_frame_id = 'fish'
    msg.pose.pose.orientation.z = msg.pose.pose.orientation.w = 0.0
    with pytest.raises(Refusal, match='quaternion norm 0'):
        odometry_to_state(msg)
