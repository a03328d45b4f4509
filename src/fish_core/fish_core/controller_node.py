"""The shell every path-following controller node shares (gmpc_node, ilc_node).

It subscribes to fish/odom and fish/path, validates both, applies the planning rule
(fish_core.planning), stops at the path end, hands each step to the controller's compute() on a
worker thread (so the node's other callbacks are served while it runs), publishes the command and
the reference point, and reports every step and every rejected input on /diagnostics. A solve
longer than the step it plans is a WARN. Subclasses implement compute(). A subclass that does not
follow a path (excitation_node) sets follows_path = False: no path, no path end, no reference.
"""

import concurrent.futures
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from .msg_conv import (
    MessageError,
    diagnostic_status,
    make_coil_command,
    make_pose_stamped,
    odometry_to_state,
    path_to_points,
)
from .path import reached_end
from .planning import StepGate
from .ros_node import declare
from .units import pose_si_to_paper

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ControllerNode(Node):
    follows_path = True

    def __init__(self, name):
        super().__init__(name)
        self.goal_tolerance = 0.0
        if self.follows_path:
            self.goal_tolerance = declare(self, 'goal_tolerance', 0.025, 'stop commanding once within this '
                                          'distance of the path end (m); 0 never stops', 0.0, 1.0, read_only=True)
        gate_tol = declare(self, 'step_end_tolerance', 0.005, 'odometry this much before the expected step '
                           'end still counts as the step end (s)', 0.0, 1.0, read_only=True)
        settle = declare(self, 'settle_time', 0.0, 'plan from the first odometry at or after send time + b + d + '
                         'this (s): the radio and firmware delay before the coils start (0 in simulation)',
                         0.0, 1.0, read_only=True)
        start_age = declare(self, 'max_start_age', 0.1, 'plan the first step only from odometry at most this old '
                            'on arrival (s), else wait for the next; later steps wait for the step end. 0: no '
                            'bound', 0.0, 60.0, read_only=True)
        self.gate = StepGate(gate_tol, settle, start_age)
        self.min_command_subscribers = declare(
            self, 'min_command_subscribers', 1, 'hold until this many subscribers listen on fish/coil_cmd (the '
            'simulation or the bridge, plus any recorder or monitor that must not miss a step)', 1, 100,
            read_only=True)
        self.path_si = None
        self.path_mm = None
        self.busy = threading.Lock()
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self.steps = 0
        self.done = False
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'fish/coil_cmd', RELIABLE)
        self.ref_pub = self.create_publisher(PoseStamped, 'fish/reference', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)

    def start_listening(self):
        """Subscribe to path and odometry; call once the subclass is configured."""
        if self.follows_path:
            self.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)

    # --- to implement -------------------------------------------------------------------
    def compute(self, stamp_ns, state_si, path_si, path_mm):
        """One control step: return (left_s, right_s, reference_index, diagnostic values dict), or None
        to send nothing for this state. reference_index is None when the controller follows no path."""
        raise NotImplementedError

    def path_changed(self):
        """Called after a new valid path arrived (e.g. to drop a warm start)."""

    # --- shell --------------------------------------------------------------------------
    def on_path(self, msg):
        try:
            points = path_to_points(msg)
        except MessageError as e:
            keep = 'keeping the previous path' if self.path_si is not None else 'no command until a valid path'
            self.report_error(f'rejected path: {e}; {keep}')
            return
        # a running step keeps the path it was given; the next one uses this
        self.path_si = points
        self.path_mm = pose_si_to_paper(points)
        self.done = False
        self.path_changed()
        self.get_logger().info(f'path with {len(points)} points')

    def on_odom(self, msg):
        try:
            stamp_ns, state = odometry_to_state(msg)
        except MessageError as e:
            self.report_error(f'rejected odometry: {e}; no command')
            return
        if (self.follows_path and self.path_mm is None) or self.done:
            return
        # the gate is read under the lock: a step finishing on the worker between the check and the
        # hand-over would otherwise let one odometry start a second plan from the same state
        if not self.busy.acquire(blocking=False):
            return  # still computing; the next fresh odometry will be used
        now_ns = self.get_clock().now().nanoseconds
        if not self.gate.ready(stamp_ns, now_ns):
            self.busy.release()
            if self.gate.step_end_ns is None:
                age = (now_ns - stamp_ns) * 1e-9
                text = f'start odometry {age:.3f} s old on arrival (max_start_age): waiting for a fresher one'
                if age > 5.0:
                    self.get_logger().warning(f'{text}; is use_sim_time as in the rest of the graph?',
                                              throttle_duration_sec=5.0)
                else:
                    self.get_logger().info(text, throttle_duration_sec=5.0)
            return
        if self.goal_tolerance > 0 and reached_end(self.path_si, state[:2], self.goal_tolerance):
            self.done = True
            self.busy.release()
            self.get_logger().info(f'path end reached after {self.steps} steps; no further commands')
            self.publish_diagnostics(DiagnosticStatus.OK, 'path end reached', {'steps': self.steps})
            return
        if self.cmd_pub.get_subscription_count() < self.min_command_subscribers:
            self.busy.release()
            self.get_logger().warning(f'waiting for {self.min_command_subscribers} subscriber(s) on fish/coil_cmd; '
                                      'holding', throttle_duration_sec=5.0)
            return
        self.pool.submit(self._step, stamp_ns, state, self.path_si, self.path_mm)

    def _step(self, stamp_ns, state_si, path_si, path_mm):
        try:
            t0 = time.perf_counter()
            result = self.compute(stamp_ns, state_si, path_si, path_mm)
            if result is None:
                return
            left, right, ref_index, values = result
            solve_ms = (time.perf_counter() - t0) * 1e3
            send_ns = max(self.get_clock().now().nanoseconds, stamp_ns)
            step_end_ns = self.gate.commanded(send_ns, left, right)
            self.cmd_pub.publish(make_coil_command(left, right))
            self.steps += 1
            if ref_index is not None:
                self.ref_pub.publish(make_pose_stamped(stamp_ns, path_si[ref_index]))
            step_s = left + right
            overrun = solve_ms * 1e-3 > step_s
            if overrun:
                self.get_logger().warning(f'solve took {solve_ms:.0f} ms, longer than the {step_s * 1e3:.0f} ms '
                                          'step it plans: too slow for the real robot', throttle_duration_sec=10.0)
            self.publish_diagnostics(DiagnosticStatus.WARN if overrun else DiagnosticStatus.OK,
                                     'solve overran the step' if overrun else 'solved', {
                                         'step': self.steps, 'solve_ms': f'{solve_ms:.3f}', **values,
                                         'on_time_s': f'{left:.4f},{right:.4f}',
                                         'reference_index': '' if ref_index is None else ref_index,
                                         'state_stamp_ns': stamp_ns, 'send_ns': send_ns,
                                         'step_end_ns': step_end_ns})
        except Exception as e:  # a failed step must not kill the node silently
            self.report_error(f'control step failed: {e!r}; no command')
        finally:
            self.busy.release()

    def report_error(self, text):
        self.get_logger().error(text)
        self.publish_diagnostics(DiagnosticStatus.ERROR, text, {'steps': self.steps})

    def publish_diagnostics(self, level, message, values):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [diagnostic_status(f'{self.get_name()}: controller', self.get_name(), level, message, values)]
        self.diag_pub.publish(arr)

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)
