"""A data set is checked at load for values no robot gives (fish_core.dataset.check_values: on-times of the
firmware's range, positions inside the tank plus margin, speeds and turn rates within the odometry rules), and
training needs enough tuples to fit and validate (fish_core.fdm_train.split_problem); both sides of each bound."""

import numpy as np
import pytest

from fish_core import assets, dataset
from fish_core.fdm_train import MIN_TRAIN_TUPLES, split_problem, train


@pytest.fixture(scope='module')
def shipped():
    return dataset.load(assets.shipped(assets.DATASET))


# (array, tuple, column (None: the whole row), value, fragment of the refusal or None: loads); mm, ms, rad
CASES = [
    ('action', 0, 0, 1500.0, None),                  # the firmware's longest on-time
    ('action', 0, 1, 0.0, None),                     # a coil left off
    ('action', 0, 0, 1500.01, 'action of tuple 0 = (1500.01, '),
    ('action', 3, 1, -0.01, 'action of tuple 3 = '),
    ('action', 0, None, [769289.0, 838929.0], "outside the firmware's on-time range [0, 1500] ms"),   # in us
    ('world_state', 5, 0, -50.0, None),              # the 50 mm margin of the odometry rules
    ('world_state', 5, 0, -50.01, 'world_state of tuple 5 position (-50.01, '),
    ('world_state', 5, 1, 650.0, None),
    ('world_state', 5, 1, 650.01, 'is outside the tank [-50, 650] mm'),
    ('next_world_state', 7, 0, 0.3, None),
    ('next_world_state', 7, 1, 5000.0, 'next_world_state of tuple 7 position (105.902, 5000) mm'),
    ('world_state', 2, None, [300.0, 300.0, 0.0, 500.0, 0.0, 0.0], None),      # max_speed 0.5 m/s
    ('world_state', 2, None, [300.0, 300.0, 0.0, 500.01, 0.0, 0.0],
     'world_state of tuple 2 speed 500.01 mm/s is above max_speed 500 mm/s'),
    ('next_state', 2, None, [1.0, 1.0, 0.0, 300.0, 400.0, 0.0], None),         # 500 mm/s
    ('next_state', 2, None, [1.0, 1.0, 0.0, 300.0, 400.01, 0.0], 'next_state of tuple 2 speed 500.008 mm/s'),
    ('state', 4, 5, -10.0, None),                     # max_turn_rate 10 rad/s
    ('state', 4, 5, -10.01, 'state of tuple 4 turn rate -10.01 rad/s is beyond max_turn_rate 10 rad/s'),
    ('next_world_state', 4, 5, 10.01, 'next_world_state of tuple 4 turn rate 10.01 rad/s'),
    ('state', 1, 0, 1e-7, None),
    ('state', 1, 0, 0.01, 'state of tuple 1 has a pose other than (0, 0, 0)'),
    ('next_state', 9, 0, 999.0, 'next_state of tuple 9 moves 999'),
    ('duration_ms', 0, None, 0.001, None),
    ('duration_ms', 0, None, 0.0, 'duration_ms of tuple 0 = 0 ms'),
    ('episode', 0, None, 0.0, None),
    ('episode', 0, None, -1.0, 'episode of tuple 0 = -1'),
]


@pytest.mark.parametrize('name, row, column, value, refused', CASES,
                         ids=[f'{i}-{c[0]}' for i, c in enumerate(CASES)])
def test_a_value_no_robot_gives_is_refused_at_load(tmp_path, shipped, name, row, column, value, refused):
    data, meta = shipped
    arrays = {k: v.copy().astype(float) if k in ('episode', 'duration_ms') else v.copy() for k, v in data.items()}
    if column is None:
        arrays[name][row] = value
    else:
        arrays[name][row, column] = value
    path = str(tmp_path / 'd.npz')
    dataset.save(path, arrays, meta)           # written as given: the file format is not the robot's limits
    if refused is None:
        assert len(dataset.load(path)[0]['state']) == len(data['state'])
        return
    with pytest.raises(dataset.DatasetError) as e:
        dataset.load(path)
    assert str(e.value).startswith(f'{path}: ') and refused in str(e.value), e.value


def test_a_fractional_episode_is_refused(tmp_path, shipped):
    data, meta = shipped
    arrays = {**data, 'episode': data['episode'].astype(float)}
    arrays['episode'][3] = 1.5
    dataset.save(str(tmp_path / 'd.npz'), arrays, meta)
    with pytest.raises(dataset.DatasetError, match='episode of tuple 3 = 1.5'):
        dataset.load(str(tmp_path / 'd.npz'))


def test_the_shipped_data_sets_pass(shipped):
    assert len(shipped[0]['state']) == 300


# (tuples, val_fraction, the least that trains, or None when `tuples` are enough)
COUNTS = [(1, 0.2, 3), (2, 0.2, 3), (3, 0.2, None), (300, 0.2, None), (1, 0.0, 2), (2, 0.0, None),
          (15, 0.9, 16), (16, 0.9, None)]


@pytest.mark.parametrize('n, val_fraction, least', COUNTS)
def test_training_needs_enough_tuples_to_fit_and_validate(shipped, n, val_fraction, least):
    data, _ = shipped
    small = {k: v[:n] for k, v in data.items()}
    problem = split_problem(n, val_fraction)
    if least is None:
        assert problem is None
        model, report = train(small, epochs=1, val_fraction=val_fraction, progress=False)
        assert report['n_train'] >= MIN_TRAIN_TUPLES and (report['n_val'] >= 1 or val_fraction == 0)
        assert val_fraction == 0 or np.isfinite(report['val_mse'])
        return
    assert problem.startswith(f'{n} tuple(s) are too few: training needs at least {least} ')
    with pytest.raises(ValueError, match='too few'):
        train(small, epochs=1, val_fraction=val_fraction, progress=False)
