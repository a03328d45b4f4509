"""The shell every controller node shares (gmpc_node, ilc_node, excitation_node).

It subscribes to fish/odom and fish/path, validates both, applies the planning rule
(fish_core.planning: when to plan, which odometry is usable, the state predicted to the command's
effect time), stops at the path end, hands each step to the controller's compute() on a worker
thread (so the node's other callbacks are served while it runs), publishes the command and the
reference point, and reports every step, every rejected input and, once a second, its status on
/diagnostics. A solve longer than the step it plans is a WARN; no usable odometry for
stale_timeout is a WARN in the log and an ERROR on /diagnostics until good odometry comes back.
Subclasses implement compute(). A subclass that does not follow a path (excitation_node) sets
follows_path = False: no path, no path end, no reference.
"""

import concurrent.futures
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from fish_core.path import reached_end
from fish_core.planning import AHEAD, EARLY, STALE, StepGate, predict_state
from fish_core.units import pose_si_to_paper

from .msg_conv import (
    MessageError,
    diagnostic_status,
    make_coil_command,
    make_pose_stamped,
    odometry_to_state,
    path_to_points,
)
from .ros_node import declare

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
HOLD_POLL_S = 0.005        # how often odometry held for the clock is looked at again (wall s)


class ControllerNode(Node):
    follows_path = True
    default_max_state_age = 0.5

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
        max_age = declare(self, 'max_state_age', self.default_max_state_age, 'odometry older than this on '
                          'arrival is not planned from (s; dropped and counted); 0: no bound', 0.0, 60.0,
                          read_only=True)
        future = declare(self, 'future_tolerance', 0.05, 'odometry stamped more than this after the clock is '
                         'held until the clock reaches it (s)', 0.0, 10.0, read_only=True)
        self.future_hold = declare(self, 'future_hold', 1.0, 'odometry the clock has not reached after this long '
                                   '(wall s) is rejected', 0.0, 60.0, read_only=True)
        self.predict = declare(self, 'predict_state', True, 'plan from the state predicted (constant body twist) '
                               'to the command\'s effect time, send time + settle_time', read_only=True)
        self.stale_timeout = declare(self, 'stale_timeout', 2.0, 'no usable odometry for this long (wall s, '
                                     'outside a running step) is reported: WARN log, ERROR diagnostics',
                                     0.1, 600.0, read_only=True)
        self.gate = StepGate(gate_tol, settle, max_age, future)
        self.min_command_subscribers = declare(
            self, 'min_command_subscribers', 1, 'hold until this many subscribers listen on fish/coil_cmd (the '
            'simulation or the bridge, plus any recorder or monitor that must not miss a step)', 1, 100,
            read_only=True)
        self.path_si = None
        self.path_mm = None
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self.running = None                     # the Future of the step being computed
        self.held = None                        # (stamp ns, state, wall time received): odometry ahead of the clock
        self.steps = 0
        self.done = False
        self.counts = {'odometry': 0, 'stale_dropped': 0, 'ahead_rejected': 0, 'rejected': 0}
        self.last_age_s = None                  # age on arrival of the last valid odometry
        self.usable_at = time.monotonic()       # wall time of the last usable odometry (or of the start)
        self.stale = False                      # reported as having no usable odometry
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'fish/coil_cmd', RELIABLE)
        self.ref_pub = self.create_publisher(PoseStamped, 'fish/reference', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.hold_timer = self.create_timer(HOLD_POLL_S, self.on_hold_timer, clock=steady)
        self.hold_timer.cancel()
        self.create_timer(1.0, self.on_status_timer, clock=steady)

    def start_listening(self):
        """Subscribe to path and odometry; call once the subclass is configured."""
        if self.follows_path:
            self.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)

    # --- to implement -------------------------------------------------------------------
    def compute(self, stamp_ns, state_si, path_si, path_mm):
        """One control step from state_si (predicted to the command's effect time; stamp_ns is the stamp
        of the odometry it came from): return (left_s, right_s, reference_index, diagnostic values
        dict), or None to send nothing for this state. reference_index is None without a path."""
        raise NotImplementedError

    def path_changed(self):
        """Called after a new valid path arrived (e.g. to drop a warm start)."""

    # --- shell --------------------------------------------------------------------------
    def active(self):
        return not self.done and (self.path_mm is not None or not self.follows_path)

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
        self.usable_at = time.monotonic()
        self.path_changed()
        self.get_logger().info(f'path with {len(points)} points')

    def on_odom(self, msg):
        self.counts['odometry'] += 1
        try:
            stamp_ns, state = odometry_to_state(msg)
        except MessageError as e:
            self.report_error(f'rejected odometry: {e}; no command')
            return
        self.consider(stamp_ns, state, time.monotonic())

    def consider(self, stamp_ns, state, received):
        """Apply the planning rule to valid odometry received at wall time `received`."""
        if not self.active():
            return
        # read before the gate: a step finishing on the worker moves the step end before it is done
        running = self.running is not None and not self.running.done()
        now_ns = self.get_clock().now().nanoseconds
        kind = self.gate.classify(stamp_ns, now_ns)
        if kind == AHEAD:
            if self.held is None or stamp_ns >= self.held[0]:
                self.held = (stamp_ns, state, received)
                self.hold_timer.reset()
            return
        if self.held is not None and self.held[0] <= stamp_ns:
            self.held = None        # superseded
        self.last_age_s = (now_ns - stamp_ns) * 1e-9
        if kind == STALE:
            self.counts['stale_dropped'] += 1
            text = (f'odometry {self.last_age_s:.3f} s old on arrival (max_state_age '
                    f'{self.gate.max_state_age_ns * 1e-9:g} s): not planned from')
            if self.last_age_s > 5.0:
                self.get_logger().warning(f'{text}; is use_sim_time as in the rest of the graph?',
                                          throttle_duration_sec=5.0)
            else:
                self.get_logger().info(text, throttle_duration_sec=5.0)
            return
        self.usable_at = received
        if self.stale:
            self.stale = False
            self.get_logger().info('usable odometry again: planning resumes')
        if running or kind == EARLY:
            return
        if self.goal_tolerance > 0 and reached_end(self.path_si, state[:2], self.goal_tolerance):
            self.done = True
            self.get_logger().info(f'path end reached after {self.steps} steps; no further commands')
            self.publish_diagnostics(DiagnosticStatus.OK, 'path end reached', {'steps': self.steps})
            return
        if self.cmd_pub.get_subscription_count() < self.min_command_subscribers:
            self.get_logger().warning(f'waiting for {self.min_command_subscribers} subscriber(s) on fish/coil_cmd; '
                                      'holding', throttle_duration_sec=5.0)
            return
        self.running = self.pool.submit(self._step, stamp_ns, state, now_ns, self.path_si, self.path_mm)

    def on_hold_timer(self):
        if self.held is None:
            self.hold_timer.cancel()
            return
        stamp_ns, state, received = self.held
        now_ns = self.get_clock().now().nanoseconds
        reached = self.gate.classify(stamp_ns, now_ns) != AHEAD
        if not reached and time.monotonic() - received <= self.future_hold:
            return                  # the clock may still get there
        self.held = None
        self.hold_timer.cancel()
        if reached:
            self.consider(stamp_ns, state, received)
            return
        self.counts['ahead_rejected'] += 1
        self.report_error(f'rejected odometry: stamped {(stamp_ns - now_ns) * 1e-9:.3f} s after the clock '
                          f'(future_tolerance {self.gate.future_tolerance_ns * 1e-9:g} s) and not reached within '
                          f'future_hold {self.future_hold:g} s; no command from it')

    def _step(self, stamp_ns, state_si, now_ns, path_si, path_mm):
        try:
            t0 = time.perf_counter()
            ahead_s = (self.gate.effect_ns(now_ns) - stamp_ns) * 1e-9 if self.predict else 0.0
            result = self.compute(stamp_ns, predict_state(state_si, ahead_s), path_si, path_mm)
            if result is None:
                return
            left, right, ref_index, values = result
            solve_ms = (time.perf_counter() - t0) * 1e3
            # the simulation's /clock may trail its odometry a little (within future_tolerance)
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
                                         'state_stamp_ns': stamp_ns, 'state_received_ns': now_ns,
                                         'predicted_s': f'{max(ahead_s, 0.0):.4f}',
                                         'send_ns': send_ns, 'step_end_ns': step_end_ns})
        except Exception as e:  # a failed step must not kill the node silently
            self.report_error(f'control step failed: {e!r}; no command')

    def on_status_timer(self):
        """Once a second: the stale-odometry check and the node's status on /diagnostics."""
        wall = time.monotonic()
        step_end = self.gate.step_end_ns
        if (self.running is not None and not self.running.done()) or (
                step_end is not None and self.get_clock().now().nanoseconds < step_end):
            self.usable_at = max(self.usable_at, wall)   # a step is running: no new state is due
        quiet_s = wall - self.usable_at
        if self.active() and quiet_s > self.stale_timeout:
            last = 'none yet' if self.last_age_s is None else f'the last was {self.last_age_s:.3f} s old on arrival'
            text = f'no usable odometry for {quiet_s:.1f} s ({last}): not planning'
            self.stale = True
            self.get_logger().warning(text, throttle_duration_sec=5.0)
            level = DiagnosticStatus.ERROR
        else:
            level = DiagnosticStatus.OK
            text = ('path end reached' if self.done else 'running' if self.active() else 'waiting for a path')
        values = {'steps': self.steps, **self.counts,
                  'last_state_age_ms': '' if self.last_age_s is None else f'{self.last_age_s * 1e3:.1f}'}
        self.publish_diagnostics(level, text, values)

    def report_error(self, text):
        self.counts['rejected'] += 1
        self.get_logger().error(text, throttle_duration_sec=1.0)
        self.publish_diagnostics(DiagnosticStatus.ERROR, text, {'steps': self.steps})

    def publish_diagnostics(self, level, message, values):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [diagnostic_status(f'{self.get_name()}: controller', self.get_name(), level, message, values)]
        self.diag_pub.publish(arr)

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)
