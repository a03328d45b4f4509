"""gmpc_node: G-MPC on fish/odom and fish/path, publishing fish/coil_cmd, fish/reference, fish/plan.

Plans on the first odometry at or after the end of its previous command (fish_core.planning).
The solve runs on a worker thread, so odometry, path and parameter callbacks are served while
it runs. Parameters are SI (m, s, rad); the conversion into the paper's mm and ms for the
solver happens once, in config_from_parameters().
"""

import concurrent.futures
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from fish_core import assets, fdm
from fish_core.msg_conv import (
    TANK_FRAME,
    MessageError,
    diagnostic_status,
    make_coil_command,
    make_path,
    make_pose_stamped,
    odometry_to_state,
    path_to_points,
)
from fish_core.path import reached_end
from fish_core.planning import StepGate
from fish_core.ros_node import ConfigError, declare, run
from fish_core.units import m_to_mm, ms_to_s, pose_paper_to_si, pose_si_to_paper, s_to_ms, state_si_to_paper

from .gmpc import GmpcConfig, GmpcSolver
from .gmpc_fast import warm_up
from .solvers import FAST_DEFAULTS, make_solver

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def declare_gmpc_parameters(node):
    """Declare the G-MPC parameters (Table 2 defaults) and return their values by name."""
    d = {}
    d['mode'] = declare(node, 'mode', 'fast', "solver: 'fast' (compiled, warm-started, early stop) or "
                        "'faithful' (Algorithm 1 exactly: eager autograd, cold start, all N iterations)")
    d['horizon'] = declare(node, 'horizon', 10, 'prediction horizon H (steps)', 1, 100, read_only=True)
    d['iterations'] = declare(node, 'iterations', 1000, 'optimisation iterations N per step', 0, 100000)
    d['learning_rate'] = declare(node, 'learning_rate', 0.005, 'AdamW learning rate on normalised actions',
                                 1e-6, 10.0)
    d['weight_decay'] = declare(node, 'weight_decay', 0.01, 'AdamW weight decay', 0.0, 1.0)
    d['lookahead'] = declare(node, 'lookahead', 0.05, 'look-ahead distance L of GetRef (m)', 1e-3, 1.0)
    d['heading_weight'] = declare(node, 'heading_weight', 1e-4, 'w_h of GetRef\'s E(i) (m^2/rad^2)', 0.0, 10.0)
    d['cost_weights'] = declare(node, 'cost_weights', [5.0, 5.0, 1.0],
                                'diag(W) on the x, y error in mm and the yaw error in rad (Table 2)')
    d['on_time_min'] = declare(node, 'on_time_min', 0.2, 'shortest on-time the solver may choose (s)', 0.0, 2.0)
    d['on_time_max'] = declare(node, 'on_time_max', 0.9, 'longest on-time the solver may choose (s)', 0.0, 2.0)
    d['initial_on_time'] = declare(node, 'initial_on_time', [0.55, 0.55],
                                   'cold-start action (left, right) in s for every horizon step')
    d['warm_start'] = declare(node, 'warm_start', True, 'fast mode: start from the previous solution shifted '
                              'by one step')
    d['cold_restart'] = declare(node, 'cold_restart', True, 'fast mode: also solve from the cold start and keep '
                                'the lower cost')
    d['tolerance'] = declare(node, 'tolerance', FAST_DEFAULTS['tolerance'], 'fast mode: early stop when the best '
                             'cost falls by less than this share over `patience` iterations; 0 runs all N',
                             0.0, 1.0)
    d['patience'] = declare(node, 'patience', FAST_DEFAULTS['patience'], 'fast mode: window of the early stop '
                            '(iterations)', 1, 10000)
    return d


def solver_from_parameters(model, p):
    """SI parameters -> a solver of the chosen mode, configured in the paper's units (mm, ms)."""
    try:
        config = GmpcConfig(horizon=p['horizon'], iterations=p['iterations'], learning_rate=p['learning_rate'],
                          weight_decay=p['weight_decay'], lookahead_mm=m_to_mm(p['lookahead']),
                          heading_weight=m_to_mm(m_to_mm(p['heading_weight'])),
                          cost_weights=tuple(p['cost_weights']), on_time_min_ms=s_to_ms(p['on_time_min']),
                          on_time_max_ms=s_to_ms(p['on_time_max']),
                          initial_on_time_ms=tuple(s_to_ms(np.asarray(p['initial_on_time'], float))),
                            tolerance=p['tolerance'], patience=p['patience'])
        solver = make_solver(p['mode'], model, config)
    except (ValueError, TypeError) as e:
        raise ConfigError(f'invalid G-MPC parameters: {e}') from e
    if p['mode'] == 'fast':
        solver.cold_restart = p['cold_restart']
    return solver


class GmpcNode(Node):
    def __init__(self):
        super().__init__('gmpc_node')
        fdm_file = declare(self, 'fdm_file', '', 'FDM model file; empty: the shipped one', read_only=True)
        self.params = declare_gmpc_parameters(self)
        self.goal_tolerance = declare(self, 'goal_tolerance', 0.025, 'stop commanding once within this '
                                      'distance of the path end (m); 0 never stops', 0.0, 1.0,
                                      read_only=True)
        gate_tol = declare(self, 'step_end_tolerance', 0.005, 'odometry this much before the expected step '
                           'end still counts as the step end (s)', 0.0, 1.0, read_only=True)
        try:
            model = fdm.load(fdm_file or assets.shipped(assets.FDM))
        except fdm.ModelError as e:
            raise ConfigError(str(e)) from e
        if self.params['mode'] == 'fast':
            self.get_logger().info('loading the fast G-MPC kernels (the very first start compiles them, ~10 s)')
            seconds, compiled = warm_up()
            self.get_logger().info(f'G-MPC kernels {"compiled" if compiled else "loaded from cache"} in '
                                   f'{seconds:.1f} s')
        self.solver = solver_from_parameters(model, self.params)
        self.gate = StepGate(gate_tol)
        self.path_si = None
        self.path_mm = None
        self.previous = None          # last optimised sequence (ms), for warm starts
        self.busy = threading.Lock()
        self.pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix='gmpc')
        self.steps = 0
        self.done = False

        self.cmd_pub = self.create_publisher(Float64MultiArray, 'fish/coil_cmd', RELIABLE)
        self.ref_pub = self.create_publisher(PoseStamped, 'fish/reference', RELIABLE)
        self.plan_pub = self.create_publisher(Path, 'fish/plan', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        c = self.solver.config
        self.get_logger().info(f'G-MPC {self.params["mode"]}: H={c.horizon} N={c.iterations} L={c.lookahead_mm} mm, '
                               f'on-times [{c.on_time_min_ms}, {c.on_time_max_ms}] ms, FDM {fdm_file or "shipped"}')

    def on_set_parameters(self, changes):
        from rcl_interfaces.msg import SetParametersResult
        p = dict(self.params)
        p.update({c.name: c.value for c in changes if c.name in p})
        try:
            solver = solver_from_parameters(self.solver.fdm, p)
        except ConfigError as e:
            return SetParametersResult(successful=False, reason=str(e))
        with self.busy:
            self.params = p
            self.solver = solver
            self.previous = None
        return SetParametersResult(successful=True)

    def on_path(self, msg):
        try:
            points = path_to_points(msg)
        except MessageError as e:
            keep = 'keeping the previous path' if self.path_si is not None else 'no command until a valid path'
            self.report_error(f'rejected path: {e}; {keep}')
            return
        self.path_si = points
        self.path_mm = pose_si_to_paper(points)
        self.previous = None
        self.done = False
        self.get_logger().info(f'path with {len(points)} points')

    def on_odom(self, msg):
        try:
            stamp_ns, state = odometry_to_state(msg)
        except MessageError as e:
            self.report_error(f'rejected odometry: {e}; no command')
            return
        if self.path_mm is None or self.done or not self.gate.ready(stamp_ns):
            return
        if self.goal_tolerance > 0 and reached_end(self.path_si, state[:2], self.goal_tolerance):
            self.done = True
            self.get_logger().info(f'path end reached after {self.steps} steps; no further commands')
            self.publish_diagnostics(DiagnosticStatus.OK, 'path end reached', {'steps': self.steps})
            return
        if self.cmd_pub.get_subscription_count() == 0:
            self.get_logger().warning('nobody subscribes to fish/coil_cmd yet; holding',
                                      throttle_duration_sec=5.0)
            return
        if not self.busy.acquire(blocking=False):
            return  # still solving; the next fresh odometry will be used
        self.pool.submit(self.plan, stamp_ns, state, self.path_si, self.path_mm)

    def plan(self, stamp_ns, state_si, path_si, path_mm):
        try:
            warm = self.params['mode'] == 'fast' and self.params['warm_start'] and self.previous is not None
            init = GmpcSolver.shift(self.previous) if warm else None
            t0 = time.perf_counter()
            result = self.solver.solve(state_si_to_paper(state_si), path_mm, init)
            solve_ms = (time.perf_counter() - t0) * 1e3
            self.previous = result.actions_ms
            left, right = (float(v) for v in ms_to_s(result.actions_ms[0]))
            send_ns = max(self.get_clock().now().nanoseconds, stamp_ns)
            self.gate.commanded(send_ns, left, right)
            self.cmd_pub.publish(make_coil_command(left, right))
            self.steps += 1
            self.ref_pub.publish(make_pose_stamped(stamp_ns, path_si[result.reference_index]))
            plan = pose_paper_to_si(result.plan[:, :3])
            self.plan_pub.publish(make_path(plan, stamp_ns, TANK_FRAME))
            step_s = left + right
            overrun = solve_ms * 1e-3 > step_s
            if overrun:
                self.get_logger().warning(f'solve took {solve_ms:.0f} ms, longer than the {step_s * 1e3:.0f} ms step '
                                          'it plans: too slow for the real robot', throttle_duration_sec=10.0)
            self.publish_diagnostics(DiagnosticStatus.WARN if overrun else DiagnosticStatus.OK,
                                     'solve overran the step' if overrun else 'solved', {
                'mode': self.params['mode'], 'step': self.steps, 'solve_ms': f'{solve_ms:.2f}',
                'iterations': result.iterations,
                'cost': f'{result.cost:.6g}', 'initial_cost': f'{result.initial_cost:.6g}',
                'on_time_s': f'{left:.4f},{right:.4f}', 'reference_index': result.reference_index,
                'nearest_index': result.nearest_index, 'state_stamp_ns': stamp_ns})
        except Exception as e:  # a failed solve must not kill the node silently
            self.report_error(f'solve failed: {e!r}; no command')
        finally:
            self.busy.release()

    def report_error(self, text):
        self.get_logger().error(text)
        self.publish_diagnostics(DiagnosticStatus.ERROR, text, {'steps': self.steps})

    def publish_diagnostics(self, level, message, values):
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [diagnostic_status('gmpc_node: solver', 'gmpc', level, message, values)]
        self.diag_pub.publish(arr)

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


def main(args=None):
    return run(GmpcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
