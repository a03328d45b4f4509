"""bridge_node: fish/coil_cmd to the robot's serial radio, acknowledged, retried, watched.

Every command on fish/coil_cmd is validated (two finite on-times inside [on_time_min,
on_time_max]; clamped instead of rejected only with clamp_to_range), converted to integer ms
and sent over the port (protocol.py), then retried until the robot ACKs it or the retries are
spent (link.py). Each one ends on fish/coil_sent as acked or failed, stamped; a rejected one gets
an ERROR on /diagnostics and is never sent. A watchdog sends stop when no command arrived for
watchdog_period; stop is also sent on shutdown and by the fish/estop service (latched until
fish/estop_release). A lost port is reported and reopened every reconnect_period.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from fish_ros.msg_conv import MessageError, coil_command_to_on_times, diagnostic_status, ns_to_stamp
from fish_ros.ros_node import ConfigError, declare, run

from . import protocol
from .link import ACKED, DRY_RUN, FAILED, CommandError, LinkCore, LinkRefused, check_on_times
from .serial_link import SerialLink

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LEVEL = {ACKED: DiagnosticStatus.OK, DRY_RUN: DiagnosticStatus.OK, FAILED: DiagnosticStatus.ERROR}


class BridgeNode(Node):
    def __init__(self):
        super().__init__('bridge_node')
        self.port = declare(self, 'port', '/dev/ttyUSB0', 'the radio dongle as a pyserial URL: a device or pty '
                            'path, loop://, socket://HOST:PORT, ...', read_only=True)
        baudrate = declare(self, 'baudrate', 115200, 'UART speed (bit/s); ptys and sockets ignore it',
                           1200, 4_000_000, read_only=True)
        self.dry_run = declare(self, 'dry_run', False, 'open no port: validate, log and report each command '
                               'as dry_run on fish/coil_sent', read_only=True)
        ack_timeout = declare(self, 'ack_timeout', 0.05, 'wait this long for the ACK of an attempt (s)',
                              0.001, 5.0, read_only=True)
        max_retries = declare(self, 'max_retries', 3, 'attempts after the first before a command is reported '
                              'failed', 0, 20, read_only=True)
        self.watchdog_period = declare(self, 'watchdog_period', 2.0, 'send stop when no command arrived for '
                                       'this long (s); default a little over the longest step, 0.9 + 0.9 s',
                                       0.05, 60.0, read_only=True)
        lead = declare(self, 'watchdog_lead', 0.025, 'send the watchdog stop this much before watchdog_period '
                       'runs out (s), so that it reaches the robot within watchdog_period of the controller\'s '
                       'last command despite DDS delivery and thread wake-up delays', 0.0, 1.0, read_only=True)
        reconnect = declare(self, 'reconnect_period', 0.5, 'try to reopen a lost port this often (s)',
                            0.01, 60.0, read_only=True)
        self.on_time_min = declare(self, 'on_time_min', 0.0, 'shortest on-time forwarded (s)', 0.0, 60.0,
                                   read_only=True)
        self.on_time_max = declare(self, 'on_time_max', 1.5, 'longest on-time forwarded (s); the firmware '
                                   'refuses more than 1.5 s', 0.0, 60.0, read_only=True)
        self.clamp = declare(self, 'clamp_to_range', False, 'clamp out-of-range on-times into [on_time_min, '
                             'on_time_max] (with a warning) instead of rejecting them; NaN, infinite and '
                             'wrong-length commands are always rejected', read_only=True)
        diag_period = declare(self, 'diagnostics_period', 1.0, 'publish the link status on /diagnostics this '
                              'often (s)', 0.1, 60.0, read_only=True)
        if lead >= self.watchdog_period:
            raise ConfigError(f'watchdog_lead {lead} s must be shorter than watchdog_period {self.watchdog_period} s')
        if self.on_time_min > self.on_time_max:
            raise ConfigError(f'on_time_min {self.on_time_min} s > on_time_max {self.on_time_max} s')
        if not self.dry_run and not self.port:
            raise ConfigError('port is empty: give the dongle (e.g. /dev/ttyUSB0) or set dry_run: true')
        self.hardware_id = 'dry_run' if self.dry_run else self.port
        self.frame_time_s = protocol.frame_time_s(protocol.Command(0, 0, 0), baudrate)
        self.counts = {'received': 0, 'rejected': 0, 'clamped': 0}
        self.last_rtt_ms = None
        self.closing = False

        self.sent_pub = self.create_publisher(DiagnosticArray, 'fish/coil_sent', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        core = LinkCore(ack_timeout_s=ack_timeout, max_retries=max_retries,
                        watchdog_s=self.watchdog_period - lead, dry_run=self.dry_run)
        self.link = SerialLink(self.port, core, baudrate=baudrate, reconnect_period_s=reconnect,
                               on_outcome=self.on_outcome, on_late_ack=self.on_late_ack, on_port=self.on_port)
        self.stop_budget_s = (1 + max_retries) * ack_timeout + 0.2
        self.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE,
                                 callback_group=MutuallyExclusiveCallbackGroup())
        services = ReentrantCallbackGroup()
        self.create_service(Trigger, 'fish/estop', self.on_estop, callback_group=services)
        self.create_service(Trigger, 'fish/estop_release', self.on_estop_release, callback_group=services)
        self.create_timer(diag_period, self.publish_link_status, callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f'bridge on {"no port (dry run)" if self.dry_run else self.port} at {baudrate} bit/s: ack timeout '
            f'{ack_timeout} s x {1 + max_retries} attempts, watchdog {self.watchdog_period} s (stop sent '
            f'{lead} s early), on-times '
            f'[{self.on_time_min}, {self.on_time_max}] s{" clamped" if self.clamp else ""}')
        self.link.start()

    # --- commands in ------------------------------------------------------------------------
    def on_command(self, msg):
        self.counts['received'] += 1
        try:
            left_s, right_s = coil_command_to_on_times(msg)
            left_s, right_s, note = check_on_times(left_s, right_s, self.on_time_min, self.on_time_max, self.clamp)
            left_ms, right_ms = protocol.on_time_ms(left_s), protocol.on_time_ms(right_s)
        except (MessageError, CommandError, ValueError) as e:
            self.reject(f'rejected command {list(msg.data)}: {e}; not forwarded')
            return
        if note:
            self.counts['clamped'] += 1
            text = f'command {list(msg.data)} clamped ({note})'
            self.get_logger().warning(text)
            self.publish_status('bridge_node: command', DiagnosticStatus.WARN, text,
                                {'clamped': self.counts['clamped']})
        if left_s + right_s > self.watchdog_period:
            self.get_logger().warning(f'step of {left_s + right_s:.3f} s is longer than watchdog_period '
                                      f'{self.watchdog_period} s: the watchdog will cut it short',
                                      throttle_duration_sec=10.0)
        try:
            self.link.command(left_ms, right_ms)
        except LinkRefused as e:
            self.reject(f'rejected command {list(msg.data)}: {e}')

    def reject(self, text):
        self.counts['rejected'] += 1
        self.get_logger().error(text)
        self.publish_status('bridge_node: command', DiagnosticStatus.ERROR, text, {'rejected': self.counts['rejected']})

    # --- outcomes out (link threads) --------------------------------------------------------
    def on_outcome(self, o):
        if o.rtt_s is not None:
            self.last_rtt_ms = o.rtt_s * 1e3
        what = f'{o.kind} seq {o.seq}' + (f' [{o.left_ms}, {o.right_ms}] ms' if o.kind == 'command' else
                                           f' ({o.reason})')
        if self.closing:                  # the node is being destroyed: no topics (close() prints)
            return
        benign = o.kind == 'stop' and o.detail.startswith('superseded')   # the controller came back
        if o.result == FAILED and not benign:
            self.get_logger().error(f'{what} failed: {o.detail}')
        elif o.kind == 'stop' or o.result == DRY_RUN:
            self.get_logger().info(f'{what} {o.result} ({o.detail})')
        else:
            self.get_logger().debug(f'{what} acked after {o.attempts} attempt(s)')
        self.sent_pub.publish(self.sent_message(o))
        if o.result == FAILED and not benign:
            self.publish_status(f'bridge_node: {o.kind}', DiagnosticStatus.ERROR, f'{what} failed: {o.detail}',
                                {'seq': o.seq, 'attempts': o.attempts})

    def sent_message(self, o):
        """fish/coil_sent: one DiagnosticStatus per command or stop, stamped when it was (last) sent."""
        mono_now, ros_now = time.monotonic(), self.get_clock().now().nanoseconds

        def ros_ns(t):
            return '' if t is None else ros_now - int(round((mono_now - t) * 1e9))

        when = o.sent_at if o.sent_at is not None else o.submitted_at
        values = {
            'seq': o.seq, 'kind': o.kind, 'result': o.result, 'detail': o.detail,
            'left_on_time_s': '' if o.left_ms is None else f'{protocol.on_time_s(o.left_ms):.3f}',
            'right_on_time_s': '' if o.right_ms is None else f'{protocol.on_time_s(o.right_ms):.3f}',
            'stop_reason': o.reason,
            'robot_status': '' if o.robot_status is None else protocol.AckStatus(o.robot_status).name.lower(),
            'attempts': o.attempts,
            'rtt_ms': '' if o.rtt_s is None else f'{o.rtt_s * 1e3:.3f}',
            'submitted_ns': ros_ns(o.submitted_at), 'first_sent_ns': ros_ns(o.first_sent_at),
            'sent_ns': ros_ns(o.sent_at), 'acked_ns': ros_ns(o.acked_at),
        }
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(ros_ns(when))
        arr.status = [diagnostic_status(f'bridge_node: {o.kind}', self.hardware_id, LEVEL[o.result],
                                        o.result if o.result != FAILED else f'failed: {o.detail}', values)]
        return arr

    def on_late_ack(self, la):
        if self.closing:
            return
        text = (f'{la.kind} seq {la.seq} was reported failed ({la.previous_detail}) but the robot acknowledged '
                f'it late: it did run')
        self.get_logger().warning(text)
        self.publish_status('bridge_node: command', DiagnosticStatus.WARN, text, {'seq': la.seq})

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
        out = self.link.wait(seq, self.stop_budget_s)
        response.success = out is not None and out.result in (ACKED, DRY_RUN)
        if out is None:
            response.message = f'stop seq {seq} sent, no outcome yet; commands refused until fish/estop_release'
        else:
            response.message = (f'stop seq {seq} {out.result} ({out.detail}); commands refused until '
                                'fish/estop_release')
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
        if self.dry_run:
            level, message = DiagnosticStatus.OK, 'dry run: no port'
        elif not s['connected']:
            level, message = DiagnosticStatus.ERROR, f'disconnected: {self.link.last_port_error}'
        elif s['estop_latched']:
            level, message = DiagnosticStatus.WARN, 'connected, e-stop latched'
        else:
            level, message = DiagnosticStatus.OK, 'connected'
        values = {'port': self.port, 'dry_run': self.dry_run, **self.counts,
                  **{k: s.get(k, 0) for k in ('connected', 'commands', 'acked', 'failed', 'stops',
                                              'watchdog_stops', 'retries', 'late_acks', 'stale_acks', 'rx_errors',
                                              'not_written', 'connects', 'disconnects', 'estop_latched')},
                  'last_rtt_ms': '' if self.last_rtt_ms is None else f'{self.last_rtt_ms:.3f}',
                  'frame_time_ms': f'{self.frame_time_s * 1e3:.3f}', 'watchdog_period_s': self.watchdog_period}
        self.publish_status('bridge_node: link', level, message, values)

    def publish_status(self, name, level, message, values):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [diagnostic_status(name, self.hardware_id, level, message, values)]
        self.diag_pub.publish(arr)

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
