"""The forward dynamics model (FDM), Sec. 3.2 and Table 1: s_hat_{k+1} = FDM(s_k, a_k).

An MLP of three fully connected layers with 8 units and ReLU: the input layer takes the
concatenated (s_k, a_k) (6 + 2 values), the output layer produces s_hat_{k+1} (6 values), both
in the robot coordinate of step k (fish_core.frames) and in the paper's units (mm, rad, mm/s,
rad/s; on-times in ms). Actions are normalised as a' = (a - 200) / 700 (Sec. 3.1). States are
standardised with the training set's per-component mean and std (a detail the paper leaves
open; the first three input components are zero by construction and pass through as zeros).

The model file (torch.save of a plain dict, loadable with weights_only=True) holds the weights,
the normalisation constants, the units, the data set's SHA-256 and the validation error.
"""

import pickle

import torch
from torch import nn

from .frames import compose, world_to_robot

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


class ModelError(ValueError):
    pass


def load(filename):
    """Load a saved FDM in eval mode; raises ModelError with the reason."""
    try:
        blob = torch.load(filename, map_location='cpu', weights_only=True)
    except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as e:
        raise ModelError(f'cannot load FDM from {filename!r}: {e}') from e
    if not isinstance(blob, dict) or blob.get('format') != FORMAT:
        raise ModelError(f'{filename!r} is not an FDM file (format {FORMAT})')
    model = FDM(hidden=blob['hidden_units'])
    model.load_state_dict(blob['state_dict'])
    model.meta = blob.get('meta', {})
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model
