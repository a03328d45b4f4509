"""bridge_node: fish/coil_cmd to the robot's serial radio, acknowledged, retried, watched.

Every command on fish/coil_cmd is validated against [on_time_min, on_time_max] (clamped only with
clamp_to_range), converted to integer ms and sent (protocol.py), then retried until the robot
ACKs it or the retries are spent (link.py, ROS-free, as are the parameters: link.BRIDGE, and what the node
says: reports.py). Each one
ends on fish/coil_sent as acked or failed, stamped (one superseded by a newer command waits for its last
attempt's ACK: acked if it comes); a rejected one gets an ERROR on /diagnostics and is never sent; so does a
command whose answer the bridge cannot interpret (failed, with the reason). One reported failed that the robot
acknowledged later gets a second fish/coil_sent status, kind late_ack, saying it ran.
A watchdog sends stop watchdog_period after the end of the last step sent (never inside a legal step), or after
the last command if later; stop is also sent on shutdown (not
confirmed: an ERROR and exit status 1) and by fish/estop (latched until fish/estop_release). A lost port
is reopened. Errors of one kind are logged at most every reports.LOG_EVERY_S.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from fish_ros.diagnostics import Updater
from fish_ros.msg_conv import MessageError, coil_command_to_on_times
from fish_ros.params import declare_schema
from fish_ros.ros_node import RELIABLE, ConfigError, diagnostic_array, run

from .link import BRIDGE, CommandError, LinkRefused, check_bridge, link_core, stop_budget_s
from .reports import BridgeReports, estop_reply, port_say, release_reply, shutdown_report, startup_text
from .serial_link import SerialLink

PARAMETERS = BRIDGE


class BridgeNode(Node):
    def __init__(self):
        super().__init__('bridge_node')
        try:
            self.p = p = check_bridge(declare_schema(self, PARAMETERS))
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.reports = BridgeReports(p)
        self.closing = False
        self.exit_status = 0                # fish_ros.ros_node.run exits with it: 1 when the shutdown stop failed
        self.sent_pub = self.create_publisher(DiagnosticArray, 'fish/coil_sent', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.link = SerialLink(p['port'], link_core(p), baudrate=p['baudrate'],
                               reconnect_period_s=p['reconnect_period'], on_outcome=self.on_outcome,
                               on_late_ack=self.on_late_ack, on_port=self.on_port, on_notice=self.on_notice)
        self.stop_budget_s = stop_budget_s(p)
        self.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        services = ReentrantCallbackGroup()
        self.create_service(Trigger, 'fish/estop', self.on_estop, callback_group=services)
        self.create_service(Trigger, 'fish/estop_release', self.on_estop_release, callback_group=services)
        self.updater = Updater(self, 'link', self.reports.hardware_id, self.link_status, p['diagnostics_period'],
                               publisher=self.diag_pub, callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(startup_text(p))
        self.link.start()

    # --- commands in ------------------------------------------------------------------------
    def on_command(self, msg):
        data = self.reports.received(msg.data)
        try:
            left_ms, right_ms, says = self.reports.prepare(data, *coil_command_to_on_times(msg))
        except (MessageError, CommandError, ValueError) as e:
            self.say(self.reports.rejected(data, f'{e}; not forwarded', time.monotonic()))
            return
        for s in says:
            self.say(s)
        try:
            self.link.command(left_ms, right_ms)
        except LinkRefused as e:
            self.say(self.reports.rejected(data, e, time.monotonic()))

    # --- outcomes out (link threads) --------------------------------------------------------
    def on_outcome(self, o):
        if self.closing:                  # the node is being destroyed: no topics (close() prints)
            return
        log, sent, failure = self.reports.outcome(o, time.monotonic(), self.get_clock().now().nanoseconds)
        if log is not None:
            self.say(log)
        self.sent_pub.publish(diagnostic_array(*sent))
        if failure is not None:
            self.publish_status(*failure.status)

    def on_late_ack(self, la):
        if self.closing:
            return
        say, sent = self.reports.late_ack(la, time.monotonic(), self.get_clock().now().nanoseconds)
        self.say(say)
        if sent is not None:
            self.sent_pub.publish(diagnostic_array(*sent))

    def on_notice(self, n):
        if not self.closing:
            s = self.reports.notice(n)
            if s is not None:
                self.say(s)

    def on_port(self, event):
        if not self.closing:
            self.say(port_say(event))
            self.updater.update()

    # --- safety -----------------------------------------------------------------------------
    def on_estop(self, request, response):
        seq = self.link.estop()
        response.success, response.message = estop_reply(seq, self.link.wait(seq, self.stop_budget_s))
        self.get_logger().warning(f'e-stop: {response.message}')
        return response

    def on_estop_release(self, request, response):
        response.success, response.message = release_reply(self.link.release_estop())
        self.get_logger().info(response.message)
        return response

    # --- status -----------------------------------------------------------------------------
    def link_status(self):
        return self.reports.link(self.link.stats(), self.link.last_port_error)[1:]

    def publish_status(self, name, level, message, values):
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().nanoseconds, name, self.reports.hardware_id,
                                               level, message, values))

    def say(self, s):
        """Log Say s and publish its status. One call site per level: rclpy's logger refuses another level, or
        another throttle, at a call site it has seen."""
        log = self.get_logger()
        if s.log == 'error':
            log.error(s.text)
        elif s.log == 'warning':
            log.warning(s.text)
        elif s.log == 'info':
            log.info(s.text)
        elif s.log == 'debug':
            log.debug(s.text)
        if s.status is not None:
            self.publish_status(*s.status)

    def close(self):
        # the context is still up (fish_ros.ros_node.run): the shutdown stop is reported on fish/coil_sent
        out = self.link.close(stop=True, timeout=self.stop_budget_s)
        self.closing = True
        confirmed, s = shutdown_report(out)
        self.say(s)
        if not confirmed:
            self.exit_status = 1


def main(args=None):
    return run(BridgeNode, args, multithreaded=True)


if __name__ == '__main__':
    raise SystemExit(main())
