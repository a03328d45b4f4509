"""The robot variants (PLANT.md, Robot variants): one parameter, the measured speed ratios, and the
data set and FDM each ships with."""

from dataclasses import fields

import pytest

from fish_core import assets, dataset, fdm
from fish_core.fdm_train import evaluate, split
from fish_fdm_sim.collect import collect
from fish_fdm_sim.plant import (
    DEFAULT_ROBOT,
    DISTURBANCE_FIELDS,
    ROBOTS,
    PlantParams,
    disturbed,
    robot_params,
    steady_step,
)
from fish_fdm_sim.simulator import SIM, FdmRobot, make_robot

# variant -> (lowest, highest) steady-speed ratio to the reference plant under a repeated action
SPEED = {'slow': (0.45, 0.55), 'fast': (1.8, 2.2)}
ACTIONS = ((0.2, 0.2), (0.55, 0.55), (0.9, 0.9), (0.9, 0.2))


def test_the_default_robot_is_the_reference_plant():
    assert ROBOTS[DEFAULT_ROBOT] == PlantParams()
    assert set(ROBOTS) == {DEFAULT_ROBOT, *SPEED}


@pytest.mark.parametrize('robot', sorted(SPEED))
def test_a_variant_differs_in_the_thrust_gain_only(robot):
    ref, variant = PlantParams(), ROBOTS[robot]
    differ = [f.name for f in fields(PlantParams) if getattr(ref, f.name) != getattr(variant, f.name)]
    assert differ == ['thrust_gain']


@pytest.mark.parametrize('robot', sorted(SPEED))
@pytest.mark.parametrize('action', ACTIONS)
def test_steady_speed_ratio_is_about_half_or_double(robot, action):
    lo, hi = SPEED[robot]
    _, ref_speed, _ = steady_step(PlantParams(), *action)
    _, speed, _ = steady_step(ROBOTS[robot], *action)
    assert lo <= speed / ref_speed <= hi


def test_unknown_robot_is_refused_by_name():
    with pytest.raises(ValueError, match="unknown robot 'medium'"):
        robot_params('medium')
    with pytest.raises(ValueError, match='robot'):
        SIM.check({'robot': 'medium'})


@pytest.mark.parametrize('robot', sorted(ROBOTS))
def test_the_simulation_runs_the_variant_for_either_model(robot):
    plant = make_robot(SIM.check({'model': 'plant', 'robot': robot}))
    assert plant.plant.params == ROBOTS[robot]
    learned = make_robot(SIM.check({'model': 'fdm', 'robot': robot}))
    assert isinstance(learned, FdmRobot)
    assert learned.fdm.meta['datasets'][0]['file'] == assets.dataset_for(robot)


def test_an_fdm_file_given_wins_over_the_robots():
    other = assets.shipped(assets.fdm_for('fast'))
    sim = make_robot(SIM.check({'model': 'fdm', 'robot': 'slow', 'fdm_file': other}))
    assert sim.fdm.meta['datasets'][0]['file'] == assets.dataset_for('fast')


@pytest.mark.parametrize('robot', sorted(ROBOTS))
def test_shipped_data_and_fdm_are_the_variants(robot):
    data, meta = dataset.load(assets.shipped(assets.dataset_for(robot)))
    assert meta['count'] == 300
    # the data sets predate the disturbance parameters (PLANT.md): every other one is recorded, and they are off
    recorded, now = meta['plant_params'], ROBOTS[robot].as_dict()
    assert set(now) - set(recorded) <= set(DISTURBANCE_FIELDS) and not disturbed(ROBOTS[robot])
    assert recorded == {k: v for k, v in now.items() if k in recorded}
    model = fdm.load(assets.shipped(assets.fdm_for(robot)))
    assert model.meta['datasets'][0]['sha256'] == dataset.file_sha256(assets.shipped(assets.dataset_for(robot)))
    _, held_out = split(data, 0.2, model.meta['seed'])      # as fdm_train splits by default
    mse, _ = evaluate(model, **held_out)
    assert mse == pytest.approx(model.meta['val_mse'], rel=1e-4)
    assert mse < 0.5 * model.meta['val_baseline_mse']       # well below predicting the mean


def test_collection_names_the_variant():
    _, meta = collect(5, params=ROBOTS['slow'], progress=False)
    assert meta['robot'] == 'slow' and meta['plant_params']['thrust_gain'] == ROBOTS['slow'].thrust_gain


def test_variant_file_names():
    assert (assets.fdm_for(DEFAULT_ROBOT), assets.dataset_for(DEFAULT_ROBOT)) == (assets.FDM, assets.DATASET)
    assert (assets.fdm_for('slow'), assets.dataset_for('fast')) == ('fdm_slow.pt', 'transitions_fast.npz')
