"""fish/coil_sent -> commands: one parser for the live message (rclpy) and the one a bag gives back (rosbags)."""

import math

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from fish_core.episode import Command
from fish_record.bag import jazzy_typestore
from fish_ros.msg_conv import MessageError, coil_sent_to_commands, diagnostic_status
from synthetic_bags import sent_cdr

BRIDGE_ACKED = {'seq': 3, 'kind': 'command', 'result': 'acked', 'detail': '', 'left_on_time_s': '0.250',
                'right_on_time_s': '0.400', 'sent_ns': 1_500_000_000, 'acked_ns': 1_520_000_000}
BRIDGE_REJECTED = {'seq': 4, 'kind': 'command', 'result': 'failed', 'detail': 'not finite', 'left_on_time_s': '',
                   'right_on_time_s': '', 'sent_ns': ''}
BRIDGE_STOP = {'seq': 5, 'kind': 'stop', 'result': 'acked', 'sent_ns': 1_900_000_000}


def live(*value_dicts):
    return DiagnosticArray(status=[diagnostic_status('bridge_node: command', 'dongle', DiagnosticStatus.OK, '', v)
                                   for v in value_dicts])


def test_a_sent_command_gives_its_send_time_on_times_and_result():
    assert coil_sent_to_commands(live(BRIDGE_ACKED)) == [Command(1_500_000_000, 0.25, 0.4, 'acked')]


def test_stops_are_not_commands_and_a_rejected_command_has_no_send_time():
    (rejected,) = coil_sent_to_commands(live(BRIDGE_STOP, BRIDGE_REJECTED))
    assert not rejected.sent and not rejected.acked and math.isnan(rejected.left_s)


def test_a_value_that_is_not_a_number_is_a_message_error():
    with pytest.raises(MessageError, match='bridge_node: command'):
        coil_sent_to_commands(live(dict(BRIDGE_ACKED, sent_ns='soon')))


def test_the_bag_message_parses_the_same():
    ts = jazzy_typestore()
    msg = ts.deserialize_cdr(sent_cdr(1_500_000_000, BRIDGE_ACKED), 'diagnostic_msgs/msg/DiagnosticArray')
    assert coil_sent_to_commands(msg) == coil_sent_to_commands(live(BRIDGE_ACKED))
