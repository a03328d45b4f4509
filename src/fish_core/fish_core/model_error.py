"""Live model error: how well the FDM a controller plans with predicts the steps that happen. No ROS here.

Every step k gives a transition (s^W_k, a_k, s^W_{k+1}): the state the controller planned step k from,
the action it sent, and the state it planned step k+1 from, which the planning rule takes at the end
of step k (fish_core.planning.StepGate; fish_core.episode measures the step at the same boundaries).
The FDM's prediction of s_{k+1} is compared with the one observed, in the robot coordinate of step k
(fish_core.frames.relative_state), component by component in units of the model's own validation RMSE
(the file's meta `val_rmse`, held-out tuples of the robot it was fitted to). The rolling ratio is, over the
last `window` steps, the largest of the six components' RMS error in those units: 1-2 when the robot
behaves as the data the FDM was fitted on (the largest of six noisy components is above their typical one),
and growing as it drifts away. (The largest component, not
their mean: a robot with less thrust is wrong mostly in x and v_x, and a mean over six would dilute it.)

The alarm is decided by that number alone (never by which robot it is): `lost` once at least
`min_steps` transitions are in the window and the ratio is above `warn_ratio`. The defaults were set
from the shipped FDMs on the reference plant (docs/method.md, "Live model error"): the largest rolling
ratio of the default FDM on its own robot over 10 episodes, and the first steps on the slow and fast
robots, which it does not fit.
"""

import collections
import math

import numpy as np
import torch

from .fdm import normalize_action
from .frames import relative_state
from .schema import Param, Schema
from .units import s_to_ms, state_si_to_paper

COMPONENTS = ('x', 'y', 'theta', 'v_x', 'v_y', 'omega')

MODEL_ERROR = Schema('model_error', [
    Param('model_error_window', 10, 'live model error: transitions in its rolling window', unit='steps',
          lo=1, hi=1000, read_only=True),
    Param('model_error_warn', 3.0, "live model error: WARN (\"model ...\") above this ratio of the FDM's one-step "
          'error to its validation error', lo=1.0, hi=1000.0, read_only=True),
    Param('model_error_min_steps', 5, 'live model error: transitions needed before it can warn', unit='steps',
          lo=1, hi=1000, read_only=True),
])


def validation_scale(model):
    """The model's validation RMSE per state component (paper units), from its file's meta; ones where unrecorded."""
    rmse = (model.meta or {}).get('val_rmse', {})
    return np.array([max(float(rmse.get(c, 1.0)), 1e-9) for c in COMPONENTS])


def predicted_next(model, state_si, action_s):
    """The FDM's s_{k+1} in the robot coordinate of step k (paper units) from s^W_k (SI) and a_k (s)."""
    s = torch.as_tensor(state_si_to_paper(state_si), dtype=next(model.parameters()).dtype)
    a = torch.as_tensor(normalize_action(s_to_ms(np.asarray(action_s, dtype=float))), dtype=s.dtype)
    with torch.no_grad():
        nxt = model.step_world(s, a)
        return relative_state(s, nxt).numpy().astype(float)


def observed_next(state_si, next_si):
    """The observed s_{k+1} in the robot coordinate of step k (paper units)."""
    return relative_state(state_si_to_paper(state_si), state_si_to_paper(next_si))


class ModelErrorMonitor:
    """The rolling ratio of `model`'s one-step error to its validation error (module docstring)."""

    def __init__(self, model, values=None):
        v = MODEL_ERROR.check(values)
        self.model = model
        self.scale = validation_scale(model)
        self.window = collections.deque(maxlen=v['model_error_window'])
        self.warn_ratio, self.min_steps = v['model_error_warn'], v['model_error_min_steps']
        self.last = None             # the last transition's error per component, in validation RMSE units

    def set_model(self, model):
        """Judge a new model from its own validation error, with an empty window."""
        self.model, self.scale = model, validation_scale(model)
        self.reset()

    def reset(self):
        self.window.clear()
        self.last = None

    def observe(self, state_si, action_s, next_si):
        """Add the transition (s^W_k, a_k, s^W_{k+1}) in SI; returns the rolling ratio. A non-finite one is left out."""
        err = (predicted_next(self.model, state_si, action_s) - observed_next(state_si, next_si)) / self.scale
        err[2] = math.remainder(err[2] * self.scale[2], 2 * math.pi) / self.scale[2]      # a heading, wrapped
        if np.all(np.isfinite(err)):
            self.last = err
            self.window.append(err * err)
        return self.ratio

    @property
    def ratio(self):
        """The largest component's RMS error over the window, in validation RMSE units; nan before the first
        transition."""
        return float(np.sqrt(np.max(np.mean(self.window, axis=0)))) if self.window else math.nan

    @property
    def lost(self):
        """True when the model no longer fits: enough transitions, and the ratio above warn_ratio."""
        return len(self.window) >= self.min_steps and self.ratio > self.warn_ratio
