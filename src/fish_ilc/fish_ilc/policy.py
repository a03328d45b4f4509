"""The imitation-learning controller (ILC), Sec. 3.4 and Table 3: a_k = ILC(s_k, p_ref,k+1).

Inputs are in the robot coordinate of step k (fish_core.frames), in the paper's units:
  (v_x, v_y, omega) of s_k = (0, 0, 0, v_x, v_y, omega), and the reference point p_ref,k+1 as
  seen from the robot: (x, y, theta) of p_ref relative to the robot's pose.
The three zeros of s_k carry nothing and are left out. Because nothing in the input says where
the robot or the path is in the tank, the policy does not depend on the path's placement: what
it has learned is "given how I move and where my look-ahead point is relative to me, which
on-times". The FDM it imitates through G-MPC is robot-frame too, so these are the coordinates in
which the closed loop is the same everywhere in the tank (walls aside).

Network (Table 3): 2 fully connected layers with 8 units: Linear(6, 8), ReLU, Linear(8, 2), then a
sigmoid scaled onto the allowed on-time range, so every output is a valid on-time. Inputs are
standardised with the training set's mean and std.

IlcPolicy runs the forward pass in NumPy (a few microseconds); IlcNet is the torch twin for training.
"""

import math

import numpy as np
import torch
from torch import nn

from fish_core import model_file
from fish_core.frames import relative_state, world_to_robot, wrap_angle
from fish_core.model_file import ModelError
from fish_core.path import get_ref

FORMAT = 'fish-ilc/1'
FEATURES = ('v_x', 'v_y', 'omega', 'ref_x', 'ref_y', 'ref_theta')
FEATURE_UNITS = ('mm/s', 'mm/s', 'rad/s', 'mm', 'mm', 'rad')
HIDDEN_UNITS = 8


def features(state_world, reference_pose):
    """(…, 6) world states s^W (paper units) and (…, 3) reference poses -> (…, 6) robot-frame inputs."""
    state_world = np.asarray(state_world, dtype=float)
    if state_world.ndim == 1:
        return _features_one(state_world, reference_pose)
    reference_pose = np.asarray(reference_pose, dtype=float)
    robot = world_to_robot(state_world)
    ref_world = np.concatenate([reference_pose, np.zeros(reference_pose.shape[:-1] + (3,))], axis=-1)
    ref = relative_state(state_world, ref_world)
    return np.concatenate([robot[..., 3:6], ref[..., 0:3]], axis=-1)


def _features_one(s, ref):
    """features() for one state, in scalar math: the control step's hot path (tested equal)."""
    c, sn = math.cos(s[2]), math.sin(s[2])
    dx, dy = ref[0] - s[0], ref[1] - s[1]
    return np.array([c * s[3] + sn * s[4], -sn * s[3] + c * s[4], s[5],
                     c * dx + sn * dy, -sn * dx + c * dy, wrap_angle(float(ref[2] - s[2]))])


class IlcNet(nn.Module):
    def __init__(self, on_time_min_ms, on_time_max_ms, hidden=HIDDEN_UNITS):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(len(FEATURES), hidden), nn.ReLU(), nn.Linear(hidden, 2))
        self.register_buffer('x_mean', torch.zeros(len(FEATURES)))
        self.register_buffer('x_std', torch.ones(len(FEATURES)))
        self.on_time_min_ms = float(on_time_min_ms)
        self.on_time_max_ms = float(on_time_max_ms)

    def set_normalization(self, x):
        self.x_mean.copy_(x.mean(dim=0))
        s = x.std(dim=0)
        self.x_std.copy_(torch.where(s > 1e-9, s, torch.ones_like(s)))

    def forward_unit(self, x):
        """Features -> action in [0, 1] of the on-time range (the training target's scale)."""
        return torch.sigmoid(self.net((x - self.x_mean) / self.x_std))

    def to_ms(self, unit):
        return self.on_time_min_ms + (self.on_time_max_ms - self.on_time_min_ms) * unit

    def to_unit(self, action_ms):
        return (action_ms - self.on_time_min_ms) / (self.on_time_max_ms - self.on_time_min_ms)

    def save(self, filename, meta):
        torch.save({'format': FORMAT, 'state_dict': self.state_dict(), 'hidden_units': self.net[0].out_features,
                    'on_time_range_ms': [self.on_time_min_ms, self.on_time_max_ms],
                    'features': list(FEATURES), 'feature_units': list(FEATURE_UNITS), 'meta': dict(meta)}, filename)


class IlcPolicy:
    """NumPy inference of a trained ILC; also knows the GetRef settings it was trained with."""

    def __init__(self, net, meta=None):
        f64 = lambda t: t.detach().numpy().astype(np.float64)  # noqa: E731
        self.w1, self.b1 = f64(net.net[0].weight), f64(net.net[0].bias)
        self.w2, self.b2 = f64(net.net[2].weight), f64(net.net[2].bias)
        self.mean, self.std = f64(net.x_mean), f64(net.x_std)
        self.lo, self.hi = net.on_time_min_ms, net.on_time_max_ms
        self.meta = dict(meta or {})

    def action_ms(self, x):
        """(6,) or (N, 6) features -> (2,) or (N, 2) on-times in ms, inside the trained range."""
        z = (np.asarray(x, dtype=np.float64) - self.mean) / self.std
        h = np.maximum(z @ self.w1.T + self.b1, 0.0)
        logit = np.clip(h @ self.w2.T + self.b2, -500.0, 500.0)   # no overflow in exp for wild inputs
        return self.lo + (self.hi - self.lo) / (1.0 + np.exp(-logit))

    def act(self, state_world, path, lookahead_mm, heading_weight, getref=None):
        """GetRef at s^W_k, then one forward pass: (on-times (2,) in ms, reference index).

        getref(pose, L, w_h), if given, replaces fish_core.path.get_ref on `path`: the nodes pass
        the compiled equivalent (fish_core.getref.BlockGetRef), same indices, faster."""
        if getref is None:
            _, i_ref = get_ref(path, state_world[:3], lookahead_mm, heading_weight)
        else:
            _, i_ref = getref(state_world[:3], lookahead_mm, heading_weight)
        return self.action_ms(features(state_world, path[i_ref])), i_ref


MAX_HIDDEN_UNITS = 1024


def load(filename):
    """(IlcNet, IlcPolicy) from a model file; ModelError naming the file and what is wrong for an unreadable
    file (fish_core.model_file.read), a wrong structure (keys, types, tensor names, shapes, dtypes), an
    on-time range that is not 0 <= lo < hi, features other than FEATURES, or a non-finite weight or
    normalisation constant."""
    blob = model_file.read(filename, FORMAT, 'ILC')
    hidden = model_file.int_in(filename, blob, 'hidden_units', 1, MAX_HIDDEN_UNITS, 'ILC')
    n = len(FEATURES)
    shapes = {'x_mean': (n,), 'x_std': (n,), 'net.0.weight': (hidden, n), 'net.0.bias': (hidden,),
              'net.2.weight': (2, hidden), 'net.2.bias': (2,)}
    model_file.check_tensors(filename, model_file.field(filename, blob, 'state_dict', dict, 'ILC'), shapes)
    lo, hi = model_file.finite_numbers(filename, 'on_time_range_ms',
                                       model_file.field(filename, blob, 'on_time_range_ms', (list, tuple), 'ILC'), 2)
    if not 0.0 <= lo < hi:
        raise ModelError(f"{filename!r}: 'on_time_range_ms' [{lo}, {hi}] is not a range 0 <= lo < hi")
    names = model_file.field(filename, blob, 'features', (list, tuple), 'ILC', default=FEATURES, required=False)
    if tuple(names) != FEATURES:
        raise ModelError(f"{filename!r}: 'features' {list(names)!r} differ from this ILC's {list(FEATURES)!r}")
    meta = model_file.field(filename, blob, 'meta', dict, 'ILC', default={}, required=False)
    net = IlcNet(lo, hi, hidden)
    net.load_state_dict(blob['state_dict'])
    model_file.check_finite(filename, net, positive=('x_std',))
    net.eval()
    return net, IlcPolicy(net, meta)
