"""G-MPC as one controller object (the fish_core.control protocol), from one parameter schema. No ROS.

GMPC is the schema of the G-MPC's parameters (SI, Table 2 defaults): gmpc_node declares them from
it, and gmpc_config() is the one place they become the solver's paper-unit GmpcConfig (mm, ms).
GmpcController owns the warm start (the previous solution shifted by one step, fast mode) so that
gmpc_node, closed_loop, the ILC's demonstrations and evaluation and the benches behave the same
for the same parameters.

    controller = GmpcController(fdm.load(...), {'lookahead': 0.02})
    step = controller.step(state_si, path_si)       # Step: action (b, d) s, reference, plan, diagnostics

A solve whose cost, actions or plan are not finite raises fish_core.control.NonFiniteStep (no command)
after dropping the warm start.
"""

import numpy as np

from fish_core.control import NonFiniteStep, PathController, Step, require_finite
from fish_core.limits import CONTROL_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MAX_S, PAPER_ON_TIME_RANGE_S, on_time_range_rule
from fish_core.model_error import MODEL_ERROR, ModelErrorMonitor
from fish_core.path import GETREF
from fish_core.schema import Param, Schema
from fish_core.units import getref_si_to_paper, ms_to_s, pose_paper_to_si, s_to_ms, state_si_to_paper

from .costs import COSTS, make_cost
from .gmpc import GmpcConfig, GmpcSolver
from .solvers import MODES, make_solver


def _weights_rule(values):
    """Algorithm 1's Cost must depend on the tracking error (the look-ahead cost's diag(W) not all zero)."""
    if values['cost'] == 'lookahead' and not any(values['cost_weights']):
        raise ValueError(f'cost_weights {list(values["cost_weights"])} are all zero: the cost would not depend on '
                         'the tracking error (at least one weight must be positive)')


GMPC = Schema('gmpc', [
    Param('mode', 'fast', "solver: 'fast' (compiled, warm-started, early stop) or 'faithful' (Algorithm 1 "
          'exactly: eager autograd, cold start, all N iterations)', choices=MODES),
    Param('horizon', 10, 'prediction horizon H', unit='steps', lo=1, hi=100, read_only=True),
    Param('iterations', 1000, 'optimisation iterations N per step', lo=0, hi=100000),
    Param('learning_rate', 0.005, 'AdamW learning rate on normalised actions', lo=1e-6, hi=10.0),
    Param('weight_decay', 0.01, 'AdamW weight decay', lo=0.0, hi=1.0),
    GETREF['lookahead'],
    GETREF['heading_weight'],
    Param('cost_weights', [5.0, 5.0, 1.0], 'diag(W) on the x, y error in mm and the yaw error in rad (Table 2); '
          'not all zero', lo=0.0),
    Param('cost', 'lookahead', "objective: 'lookahead' (Algorithm 1: Cost against GetRef's point L ahead) or "
          "'contouring' (contour, heading, progress and action-rate terms at each predicted state's own path "
          'parameter; docs/method.md)', choices=tuple(COSTS)),
    Param('contouring_weights', [1.0, 2500.0, 2.0, 0.0], 'contouring: weights on the contour error (per mm^2), the '
          'heading error (per rad^2), the progress reward (per mm) and the action rate (per normalised '
          'on-time^2); derived once, docs/method.md', lo=0.0),
    Param('on_time_min', PAPER_ON_TIME_RANGE_S[0], 'shortest on-time the solver may choose', unit='s',
          lo=CONTROL_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S),
    Param('on_time_max', PAPER_ON_TIME_RANGE_S[1], "longest on-time the solver may choose (at most the firmware's "
          'limit)', unit='s',
          lo=CONTROL_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S),
    Param('initial_on_time', [0.55, 0.55], 'cold-start action (left, right) for every horizon step, clipped to '
          '[on_time_min, on_time_max]', unit='s', lo=CONTROL_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S),
    Param('warm_start', True, 'fast mode: start from the previous solution shifted by one step'),
    Param('cold_restart', True, 'fast mode: also solve from the cold start and keep the lower cost (contouring: '
          'the cold solve stops when still behind the warm one after `patience` iterations)'),
    Param('tolerance', 1e-4, 'fast mode: early stop when the best cost falls by less than this share over '
          '`patience` iterations; 0 runs all N', lo=0.0, hi=1.0),
    Param('patience', 50, 'fast mode: window of the early stop', unit='iterations', lo=1, hi=10000),
    *MODEL_ERROR,
], rules=[on_time_range_rule, _weights_rule])


def gmpc_config(values=None):
    """SI parameter values (GMPC; checked once: Values pass through, a dict is checked, ValueError if bad) ->
    the solver's GmpcConfig in the paper's units (mm, ms)."""
    p = GMPC.check(values)
    cost = make_cost(p['cost'], *getref_si_to_paper(p['lookahead'], p['heading_weight']), p['cost_weights'],
                     p['contouring_weights'])
    return GmpcConfig(horizon=p['horizon'], iterations=p['iterations'], learning_rate=p['learning_rate'],
                      weight_decay=p['weight_decay'], on_time_min_ms=s_to_ms(p['on_time_min']),
                      on_time_max_ms=s_to_ms(p['on_time_max']),
                      initial_on_time_ms=tuple(s_to_ms(np.asarray(p['initial_on_time'], float))),
                      tolerance=p['tolerance'], patience=p['patience'], cold_restart=p['cold_restart'], cost=cost)


class GmpcController(PathController):
    """G-MPC on the learned FDM `model`, configured by SI `values` (GMPC; ValueError if bad)."""

    schema = GMPC

    def __init__(self, model, values=None):
        super().__init__()
        self.model = model
        self.previous = None           # the last optimised sequence (ms): the next warm start
        self.measured = None           # observe(): the measured state of this step
        self.transition = None         # (measured state, action) of the last step: its transition ends at the next
        self.apply(self.prepare(values))
        self.model_error = ModelErrorMonitor(model, MODEL_ERROR.part(self.values))

    @property
    def config(self):
        return self.solver.config

    def reset(self):
        """Drop the warm start and the step in flight (a new path or episode: the robot may be put elsewhere); the
        model error's window stays, it is about the robot."""
        self.previous = None
        self.transition = None

    def observe(self, state_si):
        self.measured = np.asarray(state_si, dtype=float)

    def set_model(self, model):
        """Plan the next step through `model` (an FDM or a fish_gmpc.dynamics object): the solver, its
        configuration and the warm start (a sequence of actions, valid under any model) stay; the model error
        judges the new model from its own validation error."""
        self.model = model
        self.solver.model = model
        self.model_error.set_model(model)

    def prepare(self, values):
        """(values, config) for apply(): `values` (GMPC Values, or a dict checked here) and the solver's config,
        built once; ValueError if bad."""
        values = GMPC.check(values)
        return values, gmpc_config(values)

    def apply(self, prepared):
        """Run with prepare()'s result from the next step on (between steps): a new solver, a cold start."""
        values, config = prepared
        self.solver = make_solver(values['mode'], self.model, config)
        self.values = values
        self.reset()

    def configure(self, changes):
        """Change some values (checked with the current ones; ValueError if bad, nothing changed)."""
        self.apply(self.prepare(GMPC.check(changes, base=self.values)))

    def step(self, state_si, path_si):
        path_mm = self.path_mm(path_si)
        measured, self.measured = (state_si if self.measured is None else self.measured), None
        if self.transition is not None:
            self.model_error.observe(*self.transition, measured)
        self.transition = None
        v = self.values
        warm = v['mode'] == 'fast' and v['warm_start'] and self.previous is not None
        result = self.solver.solve(state_si_to_paper(state_si), path_mm,
                                   GmpcSolver.shift(self.previous) if warm else None)
        try:
            require_finite(cost=result.cost, actions=result.actions_ms, plan=result.plan)
        except NonFiniteStep:
            self.reset()           # a non-finite warm start would poison every later step
            raise
        self.previous = result.actions_ms
        b, d = (float(x) for x in ms_to_s(result.actions_ms[0]))
        self.transition = (measured, (b, d))
        me = self.model_error
        return Step(action=(b, d), reference_index=result.reference_index,
                    reference=self.reference(path_si, result.reference_index),
                    plan=pose_paper_to_si(result.plan[:, :3]),
                    diagnostics={'mode': v['mode'], 'iterations': result.iterations, 'cost': result.cost,
                                 'initial_cost': result.initial_cost, 'nearest_index': result.nearest_index,
                                 'model_error_ratio': '' if not me.window else me.ratio},
                    warning=(f'model no longer fits the robot: its one-step error is {me.ratio:.1f}x its validation '
                             f'error over the last {len(me.window)} steps') if me.lost else '')
