"""Online FDM adaptation, the ROS-free core: tuples cut live from the odometry and the commands streaming
past, a refit on the shipped tuples plus the live ones, and a new model only when it predicts the newest
live tuples better than the one in use. No ROS here; the learner's shell (a node or a worker beside the
controller) feeds LiveTuples, asks Adapter.due() and runs Adapter.refit() off the control thread.

LiveTuples cuts each command with fish_core.transitions.cut, the code bag_to_dataset cuts recorded runs
with, once its step can be decided: its end state is in (the first odometry after the step end) or the
next command has arrived. A command the bridge reports failed, a step whose start state is stale or whose
end is late, an overlapped one, one at a wall or a tracking glitch is not a tuple (cut's reasons); an
odometry stamped before the last one (reordered) is not used at all.

Adapter keeps the shipped tuples and at most `adapt_max_live` live ones (the oldest go). A refit trains a
fresh FDM (fish_core.fdm_train.train, Table 1's optimiser) on the shipped tuples and the live ones but the
newest `adapt_holdout`, each live tuple repeated `adapt_live_weight` times (the robot now counts more than
the robot of the data set); the candidate replaces the model in use only when its mean square error on the
held-out newest live tuples (standardised by the model in use, so both are judged on one scale) is finite
and lower. Its file's meta records the version, the tuples it saw and its validation error.
"""

import collections
import math

import numpy as np
import torch

from . import fdm_train
from .fdm import normalize_action
from .schema import Param, Schema
from .transitions import CutSettings, cut

ADAPTATION = Schema('adaptation', [
    Param('adapt_max_live', 300, 'live tuples kept (the oldest go)', lo=10, hi=100000, read_only=True),
    Param('adapt_live_weight', 3, 'each live tuple counts this many times in a refit', lo=1, hi=100,
          read_only=True),
    Param('adapt_holdout', 10, 'the newest live tuples held out of a refit to judge its candidate', lo=2, hi=1000,
          read_only=True),
    Param('adapt_min_live', 20, 'live tuples before the first refit', lo=2, hi=100000, read_only=True),
    Param('adapt_refit_every', 10, 'refit after this many new live tuples', lo=1, hi=100000, read_only=True),
    Param('adapt_epochs', 40, 'epochs of a refit', lo=1, hi=1000, read_only=True),
])

TUPLE_KEYS = ('state', 'action', 'next_state')


class LiveTuples:
    """Odometry and commands as they arrive, cut into (s, a, s') tuples once each step can be decided."""

    def __init__(self, settings=CutSettings(), keep_s=60.0):
        self.settings = settings
        self.keep_ns = int(keep_s * 1e9)
        self.odom_ns, self.odom_states = collections.deque(), collections.deque()
        self.pending = collections.deque()       # commands not yet decided
        self.reordered = 0                       # odometry refused: stamped before the last one
        self.dropped = collections.Counter()     # commands that gave no tuple, by cut's reason

    def odometry(self, stamp_ns, state_si):
        if self.odom_ns and stamp_ns < self.odom_ns[-1]:
            self.reordered += 1
            return
        self.odom_ns.append(int(stamp_ns))
        self.odom_states.append(np.asarray(state_si, dtype=float))

    def command(self, command):
        """A command as the robot ran it (fish_core.episode.Command, from fish/coil_sent); unsent ones are ignored."""
        if command.sent:
            self.pending.append(command)

    def _decidable(self, k):
        """The next command is known, or odometry has reached the step's end (cut then decides it, late or not)."""
        c = self.pending[k]
        end_ns = c.sent_ns + int(round((self.settings.settle_time + c.left_s + c.right_s) * 1e9))
        return k + 1 < len(self.pending) or bool(self.odom_ns) and \
            self.odom_ns[-1] >= end_ns - int(self.settings.tolerance * 1e9)

    def take(self):
        """The tuples of the commands decided since the last call: arrays by TUPLE_KEYS (paper units)."""
        rows = {k: [] for k in TUPLE_KEYS}
        odom_ns, states = np.array(self.odom_ns, dtype=np.int64), np.array(self.odom_states).reshape(-1, 6)
        while self.pending and self._decidable(0):
            window = [self.pending[0]] + ([self.pending[1]] if len(self.pending) > 1 else [])
            arrays, report = cut(window, odom_ns, states, self.settings)
            first = [d for d in report['dropped_steps'] if d['command'] == 0]
            if first:
                self.dropped[first[0]['reason']] += 1
            else:
                for k in TUPLE_KEYS:
                    rows[k].append(arrays[k][0])
            self.pending.popleft()
        self._forget()
        return {k: np.array(v, dtype=float).reshape(-1, 6 if k != 'action' else 2) for k, v in rows.items()}

    def _forget(self):
        """Drop odometry no pending command can need (older than keep_s before the oldest pending send)."""
        horizon = (self.pending[0].sent_ns if self.pending else (self.odom_ns[-1] if self.odom_ns else 0)) \
            - self.keep_ns
        while len(self.odom_ns) > 1 and self.odom_ns[1] <= horizon:
            self.odom_ns.popleft()
            self.odom_states.popleft()


def mse_on(model, tuples, scale_model=None):
    """Mean square one-step error of `model` on tuples (paper units), standardised by scale_model's output std."""
    ref = scale_model or model
    s, a, n = (torch.as_tensor(tuples[k], dtype=torch.float32) for k in TUPLE_KEYS)
    with torch.no_grad():
        pred = model.predict_from_normalized_action(s, normalize_action(a))
        return float(torch.mean(((pred - n) / ref.next_std) ** 2))


class Adapter:
    """The shipped tuples plus the live ones, refitted into candidates that replace `model` only when better."""

    def __init__(self, model, shipped, values=None, seed=0):
        self.values = ADAPTATION.check(values)
        v = self.values
        if v['adapt_min_live'] <= v['adapt_holdout']:
            raise ValueError(f"adapt_min_live {v['adapt_min_live']} must exceed adapt_holdout {v['adapt_holdout']}: "
                             'a refit needs live tuples to train on besides the held-out ones')
        self.model, self.version, self.seed = model, 0, seed
        self.shipped = {k: np.asarray(shipped[k], dtype=float) for k in TUPLE_KEYS}
        self.live = collections.deque(maxlen=v['adapt_max_live'])
        self.since_refit = 0
        self.refused = 0            # candidates not taken (worse or not finite)

    def add(self, tuples):
        for row in zip(*(tuples[k] for k in TUPLE_KEYS)):
            self.live.append(row)
            self.since_refit += 1

    def due(self):
        v = self.values
        return len(self.live) >= v['adapt_min_live'] and self.since_refit >= v['adapt_refit_every']

    def _live(self, rows):
        return {k: np.array([r[i] for r in rows], dtype=float) for i, k in enumerate(TUPLE_KEYS)}

    def refit(self):
        """Train a candidate on what is there now; take it when it is better. Returns (taken, report)."""
        v = self.values
        rows = list(self.live)
        train_live, held = self._live(rows[:-v['adapt_holdout']]), self._live(rows[-v['adapt_holdout']:])
        data = {k: np.concatenate([self.shipped[k], np.repeat(train_live[k], v['adapt_live_weight'], axis=0)])
                for k in TUPLE_KEYS}
        self.since_refit = 0
        candidate, report = fdm_train.train(data, epochs=v['adapt_epochs'], seed=self.seed + self.version + 1,
                                            progress=False)
        current, new = mse_on(self.model, held), mse_on(candidate, held, scale_model=self.model)
        out = {'held_out_mse_current': current, 'held_out_mse_candidate': new, 'live': len(rows),
               'version': self.version}
        if not (math.isfinite(new) and all(torch.isfinite(p).all() for p in candidate.parameters())) \
                or not new < current:
            self.refused += 1
            return False, {**out, 'taken': False}
        self.version += 1
        candidate.meta = {'val_rmse': report['val_rmse'], 'val_mse': report['val_mse'],
                          'adapted': {'version': self.version, 'live_tuples': len(rows),
                                      'shipped_tuples': len(self.shipped['state']),
                                      'held_out_mse': new, 'held_out_mse_before': current}}
        self.model = candidate
        return True, {**out, 'taken': True, 'version': self.version}
