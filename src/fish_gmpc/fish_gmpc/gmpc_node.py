"""gmpc_node: G-MPC on fish/odom and fish/path, publishing fish/coil_cmd, fish/reference, fish/plan.

The controller shell (fish_ros.controller_node) applies the planning rule and runs each solve on
a worker thread. Parameters are SI (m, s, rad); the conversion into the paper's mm and ms for the
solver happens once, in solver_from_parameters().
"""

import numpy as np
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult

from fish_core import assets, fdm
from fish_core.units import m_to_mm, ms_to_s, pose_paper_to_si, s_to_ms, state_si_to_paper
from fish_ros.controller_node import RELIABLE, ControllerNode
from fish_ros.msg_conv import TANK_FRAME, make_path
from fish_ros.ros_node import ConfigError, declare, run

from .gmpc import GmpcConfig, GmpcSolver
from .gmpc_fast import warm_up
from .solvers import FAST_DEFAULTS, make_solver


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


class GmpcNode(ControllerNode):
    def __init__(self):
        super().__init__('gmpc_node')
        fdm_file = declare(self, 'fdm_file', '', 'FDM model file; empty: the shipped one', read_only=True)
        self.params = declare_gmpc_parameters(self)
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
        self.previous = None          # last optimised sequence (ms), for warm starts
        self.plan_pub = self.create_publisher(Path, 'fish/plan', RELIABLE)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.start_listening()
        c = self.solver.config
        self.get_logger().info(f'G-MPC {self.params["mode"]}: H={c.horizon} N={c.iterations} L={c.lookahead_mm} mm, '
                               f'on-times [{c.on_time_min_ms}, {c.on_time_max_ms}] ms, FDM {fdm_file or "shipped"}')

    def on_set_parameters(self, changes):
        p = dict(self.params)
        p.update({c.name: c.value for c in changes if c.name in p})
        try:
            solver = solver_from_parameters(self.solver.fdm, p)
        except ConfigError as e:
            return SetParametersResult(successful=False, reason=str(e))
        self.params, self.solver, self.previous = p, solver, None
        return SetParametersResult(successful=True)

    def path_changed(self):
        self.previous = None

    def compute(self, stamp_ns, state_si, path_si, path_mm):
        warm = self.params['mode'] == 'fast' and self.params['warm_start'] and self.previous is not None
        init = GmpcSolver.shift(self.previous) if warm else None
        result = self.solver.solve(state_si_to_paper(state_si), path_mm, init)
        self.previous = result.actions_ms
        left, right = (float(v) for v in ms_to_s(result.actions_ms[0]))
        self.plan_pub.publish(make_path(pose_paper_to_si(result.plan[:, :3]), stamp_ns, TANK_FRAME))
        return left, right, result.reference_index, {
            'mode': self.params['mode'], 'iterations': result.iterations, 'cost': f'{result.cost:.6g}',
            'initial_cost': f'{result.initial_cost:.6g}', 'nearest_index': result.nearest_index}


def main(args=None):
    return run(GmpcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
