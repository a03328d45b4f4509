"""The forward dynamics model (FDM), Sec. 3.2 and Table 1: s_hat_{k+1} = FDM(s_k, a_k).

An MLP of three fully connected layers with 8 units and ReLU: the input layer takes the
concatenated (s_k, a_k) (6 + 2 values), the output layer produces s_hat_{k+1} (6 values), both
in the robot coordinate of step k (fish_core.frames) and in the paper's units (mm, rad, mm/s,
rad/s; on-times in ms). Actions are normalised as a' = (a - 200) / 700 (Sec. 3.1). States are
standardised with the training set's per-component mean and std (a detail the paper leaves
open; the first three input components are zero by construction and pass through as zeros).

The model file (torch.save of a plain dict, loadable with weights_only=True) holds the weights,
the normalisation constants, the units, the data set's SHA-256 and the validation error. load()
refuses (ModelError, fish_core.model_file) any file it cannot use as that.
"""

import math

import torch
from torch import nn

from . import model_file
from .frames import compose, world_to_robot
from .model_file import ModelError

FORMAT = 'fish-fdm/1'
ACTION_OFFSET_MS = 200.0   # (a - 200) / 700, Sec. 3.1
ACTION_SCALE_MS = 700.0
STATE_DIM = 6
ACTION_DIM = 2
HIDDEN_UNITS = 8
UNITS = {'state': ['mm', 'mm', 'rad', 'mm/s', 'mm/s', 'rad/s'], 'action': ['ms', 'ms']}


def normalize_action(action_ms):
    return (action_ms - ACTION_OFFSET_MS) / ACTION_SCALE_MS


def denormalize_action(action_norm):
    return action_norm * ACTION_SCALE_MS + ACTION_OFFSET_MS


class FDM(nn.Module):
    def __init__(self, hidden=HIDDEN_UNITS):
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(STATE_DIM + ACTION_DIM, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, STATE_DIM))
        # standardisation of the state input and of the predicted next state
        self.register_buffer('state_mean', torch.zeros(STATE_DIM))
        self.register_buffer('state_std', torch.ones(STATE_DIM))
        self.register_buffer('next_mean', torch.zeros(STATE_DIM))
        self.register_buffer('next_std', torch.ones(STATE_DIM))
        self.meta = {}

    def set_normalization(self, state, next_state):
        """Fit the standardisation to training tensors (N, 6); zero-variance components keep std 1."""
        def std(x):
            s = x.std(dim=0)
            return torch.where(s > 1e-9, s, torch.ones_like(s))
        self.state_mean.copy_(state.mean(dim=0))
        self.state_std.copy_(std(state))
        self.next_mean.copy_(next_state.mean(dim=0))
        self.next_std.copy_(std(next_state))

    def forward_normalized(self, state_robot, action_norm):
        """(…, 6) robot-coordinate state, (…, 2) normalised action -> standardised next state."""
        x = torch.cat([(state_robot - self.state_mean) / self.state_std, action_norm], dim=-1)
        return self.net(x)

    def forward(self, state_robot, action_ms):
        """(…, 6) s_k (robot coordinate), (…, 2) a_k in ms -> (…, 6) s_hat_{k+1} in robot coordinate k."""
        return self.predict_from_normalized_action(state_robot, normalize_action(action_ms))

    def predict_from_normalized_action(self, state_robot, action_norm):
        return self.forward_normalized(state_robot, action_norm) * self.next_std + self.next_mean

    def step_world(self, state_world, action_norm):
        """One simulated step in the tank frame: s^W_k, normalised a_k -> s^W_{k+1} (paper units)."""
        return compose(state_world, self.predict_from_normalized_action(world_to_robot(state_world), action_norm))

    def save(self, filename, meta):
        self.meta = dict(meta)
        torch.save({'format': FORMAT, 'hidden_units': self.net[0].out_features,
                    'state_dict': self.state_dict(), 'units': UNITS,
                    'action_normalization': {'offset_ms': ACTION_OFFSET_MS, 'scale_ms': ACTION_SCALE_MS},
                    'meta': self.meta}, filename)


MAX_HIDDEN_UNITS = 1024     # a file asking for more is not one of ours


def load(filename):
    """Load a saved FDM in eval mode; ModelError naming the file and what is wrong for an unreadable file
    (fish_core.model_file.read), a wrong structure (keys, types, tensor names, shapes, dtypes), units or
    action normalisation other than this module's, or a weight or normalisation constant that is not finite."""
    blob = model_file.read(filename, FORMAT, 'FDM')
    hidden = model_file.int_in(filename, blob, 'hidden_units', 1, MAX_HIDDEN_UNITS, 'FDM')
    shapes = {'state_mean': (STATE_DIM,), 'state_std': (STATE_DIM,), 'next_mean': (STATE_DIM,),
              'next_std': (STATE_DIM,), 'net.0.weight': (hidden, STATE_DIM + ACTION_DIM), 'net.0.bias': (hidden,),
              'net.2.weight': (hidden, hidden), 'net.2.bias': (hidden,), 'net.4.weight': (STATE_DIM, hidden),
              'net.4.bias': (STATE_DIM,)}
    model_file.check_tensors(filename, model_file.field(filename, blob, 'state_dict', dict, 'FDM'), shapes)
    units = model_file.field(filename, blob, 'units', dict, 'FDM')
    if units != UNITS:
        raise ModelError(f"{filename!r}: 'units' {units!r} differ from this FDM's {UNITS!r}")
    norm = model_file.field(filename, blob, 'action_normalization', dict, 'FDM')
    expected = {'offset_ms': ACTION_OFFSET_MS, 'scale_ms': ACTION_SCALE_MS}
    if norm != expected:
        raise ModelError(f"{filename!r}: 'action_normalization' {norm!r} differs from this FDM's {expected!r}")
    meta = model_file.field(filename, blob, 'meta', dict, 'FDM', default={}, required=False)
    rmse = meta.get('val_rmse', {})
    if not isinstance(rmse, dict) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
            for v in rmse.values()):
        raise ModelError(f"{filename!r}: meta 'val_rmse' must map state components to finite non-negative "
                         f'numbers, got {rmse!r}'[:300])
    model = FDM(hidden=hidden)
    model.load_state_dict(blob['state_dict'])
    model_file.check_finite(filename, model, positive=('state_std', 'next_std'))
    model.meta = meta
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model
