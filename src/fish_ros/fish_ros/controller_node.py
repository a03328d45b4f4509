"""The shell every controller node shares (gmpc_node, ilc_node, excitation_node).

A node declares its parameters (fish_core.planning.SHELL, the shell's own, plus its controller's
schema) with ControllerNode.__init__, builds its controller object (the fish_core.control protocol)
and hands it to start(). The shell subscribes to fish/odom and fish/path, validates both, applies
the planning rule (fish_core.planning: when to plan, which odometry is usable, the state predicted
to the command's effect time) and stops at the path end. Checks first, then one submit: each step
runs controller.step(state, path) on a one-thread worker (the node's other callbacks are served
meanwhile), and the Step is published: fish/coil_cmd, fish/reference (with a reference), fish/plan
(with a plan, gmpc_node) and /diagnostics. Run-time parameter changes of the controller's schema
are checked when set (fish_ros.params.checked_changes logs them, old and new, at INFO), queued on
the same worker and applied by controller.configure() between steps, never during one.

A solve longer than the step it plans is a WARN; no usable odometry for stale_timeout is a WARN in
the log and an ERROR on /diagnostics until good odometry comes back. A node that follows no path
(excitation_node) sets follows_path = False: no path, no path end, no reference.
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

from .msg_conv import (
    TANK_FRAME,
    MessageError,
    diagnostic_status,
    make_coil_command,
    make_path,
    make_pose_stamped,
    odometry_to_state,
    path_to_points,
)
from .params import checked_changes, declare_schema

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
HOLD_POLL_S = 0.005        # how often odometry held for the clock is looked at again (wall s)


def render(value):
    """A controller's diagnostic value as /diagnostics shows it (floats to 6 significant digits)."""
    return f'{value:.6g}' if isinstance(value, float) else value


class ControllerNode(Node):
    follows_path = True
    publishes_plan = False

    def __init__(self, name, parameters):
        super().__init__(name)
        self.params = p = declare_schema(self, parameters)      # ConfigError: [fatal], exit 2
        self.goal_tolerance = p.get('goal_tolerance', 0.0)
        self.future_hold, self.predict = p['future_hold'], p['predict_state']
        self.stale_timeout, self.min_command_subscribers = p['stale_timeout'], p['min_command_subscribers']
        self.gate = StepGate(p['step_end_tolerance'], p['settle_time'], p['max_state_age'], p['future_tolerance'])
        self.controller = None
        self.accepted = {}                      # run-time changes accepted so far (queued or applied)
        self.path_si = None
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
        self.plan_pub = self.create_publisher(Path, 'fish/plan', RELIABLE) if self.publishes_plan else None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.hold_timer = self.create_timer(HOLD_POLL_S, self.on_hold_timer, clock=steady)
        self.hold_timer.cancel()
        self.create_timer(1.0, self.on_status_timer, clock=steady)

    def start(self, controller):
        """Run `controller`: its parameters change at run time through configure(); then subscribe."""
        self.controller = controller
        self.add_on_set_parameters_callback(checked_changes(self, controller.schema, self.queue_changes))
        if self.follows_path:
            self.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)

    # --- hooks ------------------------------------------------------------------------------
    def on_step(self, stamp_ns, step):
        """After a Step was published (worker thread)."""

    def on_no_command(self, stamp_ns):
        """After the controller sent nothing for a state (worker thread)."""

    # --- shell ------------------------------------------------------------------------------
    def active(self):
        return not self.done and (self.path_si is not None or not self.follows_path)

    def queue_changes(self, changes):
        """Check run-time changes now (ValueError refuses them), apply them on the worker between steps."""
        self.controller.check({**self.accepted, **changes})
        self.accepted.update(changes)
        self.pool.submit(self._configure, dict(changes))

    def _configure(self, changes):
        try:
            self.controller.configure(changes)
            self.get_logger().info(f'applied before step {self.steps + 1}: '
                                   + ', '.join(f'{k} = {v!r}' for k, v in changes.items()))
        except Exception as e:
            self.report_error(f'parameter change {changes!r} not applied: {e!r}')

    def on_path(self, msg):
        try:
            points = path_to_points(msg)
        except MessageError as e:
            keep = 'keeping the previous path' if self.path_si is not None else 'no command until a valid path'
            self.report_error(f'rejected path: {e}; {keep}')
            return
        # a running step keeps the path it was given; the next one uses this (a new array: the
        # controller resets its warm start when it first sees it)
        self.path_si = points
        self.done = False
        self.usable_at = time.monotonic()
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
        self.running = self.pool.submit(self._step, stamp_ns, state, now_ns, self.path_si)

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

    def _step(self, stamp_ns, state_si, now_ns, path_si):
        try:
            t0 = time.perf_counter()
            ahead_s = (self.gate.effect_ns(now_ns) - stamp_ns) * 1e-9 if self.predict else 0.0
            step = self.controller.step(predict_state(state_si, ahead_s), path_si)
            if step is None:
                self.on_no_command(stamp_ns)
                return
            left, right = step.action
            solve_ms = (time.perf_counter() - t0) * 1e3
            # the simulation's /clock may trail its odometry a little (within future_tolerance)
            send_ns = max(self.get_clock().now().nanoseconds, stamp_ns)
            step_end_ns = self.gate.commanded(send_ns, left, right)
            self.cmd_pub.publish(make_coil_command(left, right))
            self.steps += 1
            if step.reference is not None:
                self.ref_pub.publish(make_pose_stamped(stamp_ns, step.reference))
            if step.plan is not None and self.plan_pub is not None:
                self.plan_pub.publish(make_path(step.plan, stamp_ns, TANK_FRAME))
            overrun = solve_ms * 1e-3 > left + right
            if overrun:
                self.get_logger().warning(f'solve took {solve_ms:.0f} ms, longer than the {(left + right) * 1e3:.0f} '
                                          'ms step it plans: too slow for the real robot', throttle_duration_sec=10.0)
            ref = step.reference_index
            self.publish_diagnostics(DiagnosticStatus.WARN if overrun else DiagnosticStatus.OK,
                                     'solve overran the step' if overrun else 'solved', {
                                         'step': self.steps, 'solve_ms': f'{solve_ms:.3f}',
                                         **{k: render(v) for k, v in step.diagnostics.items()},
                                         'on_time_s': f'{left:.4f},{right:.4f}',
                                         'reference_index': '' if ref is None else ref,
                                         'state_stamp_ns': stamp_ns, 'state_received_ns': now_ns,
                                         'predicted_s': f'{max(ahead_s, 0.0):.4f}',
                                         'send_ns': send_ns, 'step_end_ns': step_end_ns})
            self.done = self.done or self.controller.done
            self.on_step(stamp_ns, step)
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
