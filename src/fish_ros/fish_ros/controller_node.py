"""The shell every controller node shares (gmpc_node, ilc_node, excitation_node).

A node declares its parameters (fish_core.planning.SHELL plus its controller's schema) here, builds
its controller object (fish_core.control) and hands it to start(). The shell converts fish/odom and
fish/path, asks fish_core.planning.Planner what to do (plan, hold, drop, wait, end: what to log and
what status to publish), runs each controller.step(state, path) on a one-thread worker and publishes
the Step: fish/coil_cmd, fish/reference, fish/plan (gmpc_node), /diagnostics. Run-time changes of the
controller's parameters are checked when set, queued on the same worker and applied by configure()
between steps, never during one. excitation_node sets follows_path = False (no path, no path end).
"""

import concurrent.futures
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from fish_core.planning import HOLD, INFO, PLAN, WARNING, Moment, Planner
from fish_core.validation import ODOMETRY_RULES, PATH_RULES, Refusal, check_rule_values, check_state

from . import msg_conv
from .diagnostics import status_name
from .params import checked_changes, declare_schema
from .ros_node import LATCHED, RELIABLE, ConfigError, diagnostic_array

HOLD_POLL_S = 0.005        # how often odometry held for the clock is looked at again (wall s)


class ControllerNode(Node):
    follows_path = True
    publishes_plan = False

    def __init__(self, name, parameters):
        super().__init__(name)
        self.params = declare_schema(self, parameters)      # ConfigError: [fatal], exit 2
        try:
            check_rule_values(self.params)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.odometry_rules = {n: self.params[n] for n in ODOMETRY_RULES.names()}
        self.path_rules = {n: self.params[n] for n in PATH_RULES.names()} if self.follows_path else None
        self.planner = Planner(self.params, time.monotonic(), self.follows_path)
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix=name)
        self.running = None                     # the Future of the step being computed
        self.cmd_pub = self.ref_pub = self.plan_pub = None      # made by start(), once the controller is ready
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.hold_timer = self.create_timer(HOLD_POLL_S, self.on_hold_timer, clock=steady, autostart=False)
        self.create_timer(1.0, lambda: self.act(self.planner.status(self.moment())), clock=steady)

    steps = property(lambda self: self.planner.steps)

    def start(self, controller):
        """Run `controller`: its parameters change at run time through configure(); then subscribe."""
        self.controller = controller
        # the topics appear when the node can serve them: a graph that waits for the controller's publishers
        # (run_sim.py, the tests) does not start its clocks while the controller still compiles its kernels
        self.cmd_pub = self.create_publisher(Float64MultiArray, 'fish/coil_cmd', RELIABLE)
        if self.follows_path:
            self.ref_pub = self.create_publisher(PoseStamped, 'fish/reference', RELIABLE)
        if self.publishes_plan:
            self.plan_pub = self.create_publisher(Path, 'fish/plan', RELIABLE)
        self.add_on_set_parameters_callback(checked_changes(self, controller.schema, self.queue_changes,
                                                            controller.values))
        if self.follows_path:
            # raw: the pose count is checked before rclpy builds a Python message of each pose
            self.create_subscription(Path, 'fish/path', self.on_path, LATCHED, raw=True)
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)

    def on_step(self, stamp_ns, step):
        """After a Step was published (worker thread)."""

    def on_no_command(self, stamp_ns):
        """After the controller sent nothing for a state (worker thread)."""

    def queue_changes(self, values):
        """A run-time change, checked (`values`: the controller's after it): prepared now (ValueError refuses
        it), applied on the worker between steps."""
        self.pool.submit(self._configure, self.controller.prepare(values))

    def _configure(self, prepared):
        try:
            before = dict(self.controller.values)
            self.controller.apply(prepared)
            changed = {k: v for k, v in self.controller.values.items() if before.get(k) != v}
            self.get_logger().info(f'applied before step {self.steps + 1}: '
                                   + ', '.join(f'{k} = {v!r}' for k, v in changed.items()))
        except Exception as e:
            self.report_error(f'parameter change not applied: {e!r}')

    def moment(self):
        # running is read before the clock: a step finishing on the worker moves the step end before it is done
        running = self.running is not None and not self.running.done()
        return Moment(self.get_clock().now().nanoseconds, time.monotonic(), running,
                      self.cmd_pub.get_subscription_count() if self.cmd_pub is not None else 0)

    def on_path(self, raw):
        try:
            points = msg_conv.serialized_path_to_points(raw, self.path_rules)
        except msg_conv.MessageError as e:
            keep = 'keeping the previous path' if self.planner.path is not None else 'no command until a valid path'
            self.report_error(f'rejected path: {e}; {keep}')
            return
        # a running step keeps its path; the next one gets this new array (the controller resets its warm start)
        self.planner.new_path(points, time.monotonic())
        self.get_logger().info(f'path with {len(points)} points')

    def on_odom(self, msg):
        self.planner.received()
        try:
            stamp_ns, state = msg_conv.odometry_to_state(msg, self.odometry_rules)
        except msg_conv.MessageError as e:
            self.report_error(f'rejected odometry: {e}; no command')
            return
        self.act(self.planner.odometry(stamp_ns, state, self.moment()))

    def act(self, decision):
        """Log and publish what the planner decided; submit a planned step; poll odometry held for the clock."""
        log = self.get_logger()
        for severity, text in decision.logs:     # one call per severity: rclpy fixes a call site's severity
            log.info(text) if severity == INFO else log.warning(text) if severity == WARNING else log.error(text)
        if decision.status is not None:
            self.publish_diagnostics(*decision.status)
        if decision.kind == PLAN:
            self.running = self.pool.submit(self._step, decision.plan, self.planner.path)
        elif decision.kind == HOLD and self.hold_timer.is_canceled():
            self.hold_timer.reset()

    def on_hold_timer(self):
        self.act(self.planner.poll(self.moment()))
        if self.planner.held is None:
            self.hold_timer.cancel()

    def _step(self, plan, path_si):
        try:
            t0 = time.perf_counter()
            state, ahead_s = self.planner.planning_state(*plan)
            try:
                check_state(self.odometry_rules, 'predicted state', state)
            except Refusal as e:
                self.report_error(f'rejected odometry: predicted {ahead_s:.3f} s ahead to the command time, {e}; '
                                  'no command')
                return
            if hasattr(self.controller, 'observe'):
                self.controller.observe(plan[1])        # the measured state, before the prediction
            step = self.controller.step(state, path_si)
            if step is None:
                self.on_no_command(plan[0])
                return
            solve_ms = (time.perf_counter() - t0) * 1e3
            decision = self.planner.commanded(step, plan, self.get_clock().now().nanoseconds, solve_ms, ahead_s,
                                              time.monotonic(), self.controller.done)
            self.cmd_pub.publish(msg_conv.make_coil_command(*step.action))
            if step.reference is not None and self.ref_pub is not None:
                self.ref_pub.publish(msg_conv.make_pose_stamped(plan[0], step.reference))
            if step.plan is not None and self.plan_pub is not None:
                self.plan_pub.publish(msg_conv.make_path(step.plan, plan[0], msg_conv.TANK_FRAME))
            self.act(decision)
            self.on_step(plan[0], step)
        except Exception as e:  # a failed step must not kill the node silently
            self.report_error(f'control step failed: {e!r}; no command')

    def report_error(self, text):
        self.act(self.planner.error(text, time.monotonic()))

    def publish_diagnostics(self, level, message, values):
        level = bytes([level]) if isinstance(level, int) else level   # planning.OK.. or a byte
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().nanoseconds, status_name(self, 'controller'),
                                               self.get_name(), level, message, values))

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)
