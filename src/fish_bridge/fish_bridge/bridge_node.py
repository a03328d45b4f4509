"""bridge_node: fish/coil_cmd to the robot's serial radio, acknowledged, retried, watched.

Every command on fish/coil_cmd is validated against [on_time_min, on_time_max] (clamped only with
clamp_to_range), converted to integer ms and sent (protocol.py), then retried until the robot
ACKs it or the retries are spent (link.py, ROS-free, as are the parameters: link.BRIDGE). Each one
ends on fish/coil_sent as acked or failed, stamped; a rejected one gets an ERROR on /diagnostics
and is never sent. A watchdog sends stop when no command arrived for watchdog_period; stop is also
sent on shutdown and by fish/estop (latched until fish/estop_release). A lost port is reopened.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from fish_ros.msg_conv import MessageError, coil_command_to_on_times
from fish_ros.params import declare_schema
from fish_ros.ros_node import ConfigError, diagnostic_array, run

from . import protocol
from .link import (
    BRIDGE,
    FAILED,
    LINK_COUNTS,
    CommandError,
    LinkRefused,
    check_bridge,
    estop_reply,
    link_core,
    link_status,
    outcome_report,
    prepare_command,
    ros_stamps,
    sent_values,
    stop_budget_s,
)
from .serial_link import SerialLink

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
PARAMETERS = BRIDGE


class BridgeNode(Node):
    def __init__(self):
        super().__init__('bridge_node')
        try:
            self.p = p = check_bridge(declare_schema(self, PARAMETERS))
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.port, self.dry_run, self.watchdog_period = p['port'], p['dry_run'], p['watchdog_period']
        self.hardware_id = 'dry_run' if self.dry_run else self.port
        self.frame_time_s = protocol.frame_time_s(protocol.Command(0, 0, 0), p['baudrate'])
        self.counts = {'received': 0, 'rejected': 0, 'clamped': 0}
        self.last_rtt_ms = None
        self.closing = False

        self.sent_pub = self.create_publisher(DiagnosticArray, 'fish/coil_sent', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.link = SerialLink(self.port, link_core(p), baudrate=p['baudrate'],
                               reconnect_period_s=p['reconnect_period'], on_outcome=self.on_outcome,
                               on_late_ack=self.on_late_ack, on_port=self.on_port)
        self.stop_budget_s = stop_budget_s(p)
        self.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        services = ReentrantCallbackGroup()
        self.create_service(Trigger, 'fish/estop', self.on_estop, callback_group=services)
        self.create_service(Trigger, 'fish/estop_release', self.on_estop_release, callback_group=services)
        self.create_timer(p['diagnostics_period'], self.publish_link_status,
                          callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f'bridge on {"no port (dry run)" if self.dry_run else self.port} at {p["baudrate"]} bit/s: ack timeout '
            f'{p["ack_timeout"]} s x {1 + p["max_retries"]} attempts, watchdog {self.watchdog_period} s (stop sent '
            f'{p["watchdog_lead"]} s early), on-times [{p["on_time_min"]}, {p["on_time_max"]}] s'
            f'{" clamped" if p["clamp_to_range"] else ""}')
        self.link.start()

    # --- commands in ------------------------------------------------------------------------
    def on_command(self, msg):
        self.counts['received'] += 1
        try:
            left_ms, right_ms, note = prepare_command(*coil_command_to_on_times(msg), self.p)
        except (MessageError, CommandError, ValueError) as e:
            self.reject(f'rejected command {list(msg.data)}: {e}; not forwarded')
            return
        if note:
            self.counts['clamped'] += 1
            text = f'command {list(msg.data)} clamped ({note})'
            self.get_logger().warning(text)
            self.publish_status('bridge_node: command', 'WARN', text, {'clamped': self.counts['clamped']})
        step_s = protocol.on_time_s(left_ms) + protocol.on_time_s(right_ms)
        if step_s > self.watchdog_period:
            self.get_logger().warning(f'step of {step_s:.3f} s is longer than watchdog_period '
                                      f'{self.watchdog_period} s: the watchdog will cut it short',
                                      throttle_duration_sec=10.0)
        try:
            self.link.command(left_ms, right_ms)
        except LinkRefused as e:
            self.reject(f'rejected command {list(msg.data)}: {e}')

    def reject(self, text):
        self.counts['rejected'] += 1
        self.get_logger().error(text)
        self.publish_status('bridge_node: command', 'ERROR', text, {'rejected': self.counts['rejected']})

    # --- outcomes out (link threads) --------------------------------------------------------
    def on_outcome(self, o):
        if o.rtt_s is not None:
            self.last_rtt_ms = o.rtt_s * 1e3
        if self.closing:                  # the node is being destroyed: no topics (close() prints)
            return
        level, text, failed = outcome_report(o)
        getattr(self.get_logger(), level)(text)
        ros_ns = ros_stamps(time.monotonic(), self.get_clock().now().nanoseconds)
        when = o.sent_at if o.sent_at is not None else o.submitted_at     # stamped when it was (last) sent
        status = ('ERROR', f'failed: {o.detail}') if o.result == FAILED else ('OK', o.result)
        self.sent_pub.publish(diagnostic_array(ros_ns(when), f'bridge_node: {o.kind}', self.hardware_id, *status,
                                               sent_values(o, ros_ns)))
        if failed:
            self.publish_status(f'bridge_node: {o.kind}', 'ERROR', text, {'seq': o.seq, 'attempts': o.attempts})

    def on_late_ack(self, la):
        if self.closing:
            return
        text = (f'{la.kind} seq {la.seq} was reported failed ({la.previous_detail}) but the robot acknowledged '
                f'it late: it did run')
        self.get_logger().warning(text)
        self.publish_status('bridge_node: command', 'WARN', text, {'seq': la.seq})

    def on_port(self, event):
        up, text = event
        if self.closing:
            return
        if up:
            self.get_logger().info(text)
        else:
            self.get_logger().error(f'{text}; retrying')
        self.publish_link_status()

    # --- safety -----------------------------------------------------------------------------
    def on_estop(self, request, response):
        seq = self.link.estop()
        response.success, response.message = estop_reply(seq, self.link.wait(seq, self.stop_budget_s))
        self.get_logger().warning(f'e-stop: {response.message}')
        return response

    def on_estop_release(self, request, response):
        was = self.link.release_estop()
        response.success = True
        response.message = 'e-stop released: commands are forwarded again' if was else 'e-stop was not latched'
        self.get_logger().info(response.message)
        return response

    # --- status -----------------------------------------------------------------------------
    def publish_link_status(self):
        s = self.link.stats()
        level, message = link_status(s, self.dry_run, self.link.last_port_error)
        values = {'port': self.port, 'dry_run': self.dry_run, **self.counts, **{k: s.get(k, 0) for k in LINK_COUNTS},
                  'last_rtt_ms': '' if self.last_rtt_ms is None else f'{self.last_rtt_ms:.3f}',
                  'frame_time_ms': f'{self.frame_time_s * 1e3:.3f}', 'watchdog_period_s': self.watchdog_period}
        self.publish_status('bridge_node: link', level, message, values)

    def publish_status(self, name, level, message, values):
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().nanoseconds, name, self.hardware_id, level,
                                               message, values))

    def close(self):
        # the context is still up (fish_ros.ros_node.run): the shutdown stop is reported on fish/coil_sent
        out = self.link.close(stop=True, timeout=self.stop_budget_s)
        self.closing = True
        if out is None or out.result == FAILED:
            print(f'[bridge_node] shutdown stop not confirmed: {out.detail if out else "no outcome"}', flush=True)
        else:
            print(f'[bridge_node] shutdown stop seq {out.seq} {out.result}', flush=True)


def main(args=None):
    return run(BridgeNode, args, multithreaded=True)


if __name__ == '__main__':
    raise SystemExit(main())
