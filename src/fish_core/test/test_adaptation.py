"""Online adaptation's core (fish_core.adaptation): live tuples cut as bag_to_dataset cuts them, and a refit
that is taken only when it predicts the newest live tuples better."""

import numpy as np
import pytest
import torch

from fish_core import adaptation, assets, dataset, fdm
from fish_core.adaptation import Adapter, LiveTuples, mse_on
from fish_core.episode import Command
from fish_core.frames import body_twist_to_world_state
from fish_core.transitions import CutSettings, cut
from fish_fdm_sim.collect import collect
from fish_fdm_sim.plant import ROBOTS
from fish_fdm_sim.simulator import PlantRobot

S = 10**9


def plant_stream(n, seed=0):
    """A plant run with seeded random actions: odometry at 30 Hz stamps (ns) and the commands as sent."""
    rng = np.random.default_rng(seed)
    robot = PlantRobot(seed=seed)
    pose, twist = robot.reset((0.3, 0.3, float(rng.uniform(-3, 3))), (0.0, 0.0, 0.0))
    t = S
    odom, commands = [(t, body_twist_to_world_state(pose, twist))], []
    for _ in range(n):
        b, d = (float(v) for v in rng.uniform(0.2, 0.9, 2))
        commands.append(Command(t, b, d))
        step = robot.step(b, d)
        t += int(round(step.duration_s * S))
        odom.append((t, body_twist_to_world_state(step.pose, step.twist)))
    return odom, commands


def test_live_tuples_are_the_tuples_bag_to_dataset_cuts_from_the_same_stream():
    odom, commands = plant_stream(12)
    live, got = LiveTuples(), []
    for k, (stamp, state) in enumerate(odom):          # as they arrive: a command after the odometry it follows
        live.odometry(stamp, state)
        if k < len(commands):
            live.command(commands[k])
        got.append(live.take())
    whole, _ = cut(commands, [o[0] for o in odom], [o[1] for o in odom], CutSettings())
    for key in adaptation.TUPLE_KEYS:
        np.testing.assert_array_equal(np.concatenate([g[key] for g in got]), whole[key])
    assert len(whole['state']) > 5 and not live.pending


def test_reordered_odometry_and_failed_commands_are_never_learned():
    odom, commands = plant_stream(6)
    live = LiveTuples()
    for k, (stamp, state) in enumerate(odom):
        live.odometry(stamp, state)
        live.odometry(stamp - 1, state + 1.0)           # stamped before the last one: refused
        if k < len(commands):
            c = commands[k]
            live.command(Command(c.sent_ns, c.left_s, c.right_s, 'failed' if k == 2 else 'acked'))
    tuples = live.take()
    assert live.reordered == len(odom) and live.dropped['not_acked'] == 1
    assert len(tuples['state']) == len(commands) - sum(live.dropped.values()) and not live.pending


@pytest.fixture(scope='module')
def default_fdm():
    return fdm.load(assets.shipped(assets.FDM))


@pytest.fixture(scope='module')
def shipped():
    return dataset.load(assets.shipped(assets.DATASET))[0]


def test_a_refit_on_another_robots_tuples_is_taken_and_fits_it_better(default_fdm, shipped):
    torch.manual_seed(0)
    slow, _ = collect(60, seed=3, params=ROBOTS['slow'], progress=False)
    fresh, _ = collect(40, seed=4, params=ROBOTS['slow'], progress=False)
    adapter = Adapter(default_fdm, shipped, {'adapt_min_live': 30, 'adapt_holdout': 10, 'adapt_refit_every': 10})
    adapter.add({k: slow[k][:25] for k in adaptation.TUPLE_KEYS})
    assert not adapter.due()                            # 25 < adapt_min_live
    adapter.add({k: slow[k][25:] for k in adaptation.TUPLE_KEYS})
    assert adapter.due()
    taken, report = adapter.refit()
    assert taken and adapter.version == 1 and adapter.model is not default_fdm and not adapter.due()
    assert report['held_out_mse_candidate'] < report['held_out_mse_current']
    assert mse_on(adapter.model, fresh, default_fdm) < 0.5 * mse_on(default_fdm, fresh)    # tuples it never saw
    meta = adapter.model.meta['adapted']
    assert meta == {**meta, 'version': 1, 'live_tuples': 60, 'shipped_tuples': 300}
    assert set(adapter.model.meta['val_rmse']) == {'x', 'y', 'theta', 'v_x', 'v_y', 'omega'}


def test_a_candidate_that_is_not_finite_or_not_better_is_refused(default_fdm, shipped, monkeypatch):
    live, _ = collect(30, seed=5, progress=False)         # the robot the shipped FDM was fitted to
    adapter = Adapter(default_fdm, shipped, {'adapt_min_live': 20, 'adapt_holdout': 10})
    adapter.add(live)
    real = adaptation.fdm_train.train

    def broken(*args, **kwargs):
        model, report = real(*args, **{**kwargs, 'epochs': 1})
        with torch.no_grad():
            model.net[4].bias.fill_(float('nan'))
        return model, report
    monkeypatch.setattr(adaptation.fdm_train, 'train', broken)
    taken, report = adapter.refit()
    assert not taken and adapter.model is default_fdm and adapter.refused == 1 and adapter.version == 0

    def same(*args, **kwargs):                           # a candidate exactly as good is not better
        import copy
        return copy.deepcopy(default_fdm), {'val_rmse': {}, 'val_mse': 0.0}
    monkeypatch.setattr(adaptation.fdm_train, 'train', same)
    assert adapter.refit()[0] is False and adapter.refused == 2


def test_the_holdout_must_leave_tuples_to_train_on(default_fdm, shipped):
    with pytest.raises(ValueError, match='adapt_min_live 10 must exceed adapt_holdout 10'):
        Adapter(default_fdm, shipped, {'adapt_min_live': 10, 'adapt_holdout': 10})
