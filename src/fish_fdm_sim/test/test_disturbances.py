"""The plant's disturbances (PLANT.md, Disturbances): off by default, each on by its parameter, doing what it says."""

import math
from dataclasses import replace

import numpy as np
import pytest

from fish_fdm_sim.plant import DISTURBANCES, ROBOTS, SESSION_S, Plant, PlantParams, disturbed, with_disturbances
from fish_fdm_sim.simulator import SIM, make_robot

CALM = replace(PlantParams().noiseless(), tank_size_m=100.0)     # far from every wall
CENTRE = 50.0


def test_every_disturbance_is_off_by_default_and_on_by_name():
    assert not any(disturbed(p) for p in ROBOTS.values())
    for name in DISTURBANCES:
        assert disturbed(with_disturbances(PlantParams(), [name]))
    with pytest.raises(ValueError, match='unknown disturbance .*current, circulation, battery, thrust_step'):
        with_disturbances(PlantParams(), ['wind'])


@pytest.mark.parametrize('yaw', [0.0, math.pi / 2, 2.5])
def test_a_robot_at_rest_drifts_with_a_uniform_current_whatever_its_heading(yaw):
    plant = Plant(replace(CALM, current_x_m_s=0.005, current_y_m_s=-0.002))
    plant.reset((CENTRE, CENTRE, yaw))
    plant.coast(30.0)
    u, v = plant.state.u, plant.state.v
    c, s = math.cos(plant.state.yaw), math.sin(plant.state.yaw)
    ground = np.array([c * u - s * v, s * u + c * v])           # the velocity over the ground, tank frame
    np.testing.assert_allclose(ground, (0.005, -0.002), atol=2e-4)   # drag on the velocity through the water


def test_a_current_changes_a_swimming_step_and_no_current_changes_nothing():
    def travel(params):
        plant = Plant(params)
        plant.reset((CENTRE, CENTRE, 0.0))
        for _ in range(5):
            r = plant.step(0.55, 0.55)
        return r.pose
    still = travel(CALM)
    assert np.array_equal(still, travel(replace(CALM, current_x_m_s=0.0)))
    with_current = travel(replace(CALM, current_y_m_s=0.005))
    assert with_current[1] - still[1] > 0.01                     # pushed along +y over ~5.5 s
    assert abs(with_current[0] - still[0]) < 0.5 * (with_current[1] - still[1])


def test_the_circulation_turns_counter_clockwise_around_the_tank_centre():
    p = replace(PlantParams(), circulation_m_s=0.005, circulation_radius_m=0.2)
    c = 0.5 * p.tank_size_m
    assert p.water(c, c) == (0.0, 0.0)
    np.testing.assert_allclose(p.water(c + 0.2, c), (0.0, 0.005), atol=1e-12)     # east of the centre: north
    np.testing.assert_allclose(p.water(c, c + 0.1), (-0.0025, 0.0), atol=1e-12)   # rigid inside the radius
    np.testing.assert_allclose(p.water(c - 0.25, c), (0.0, -0.004), atol=1e-12)   # 1/r beyond it


def test_the_battery_fades_linearly_to_its_floor_and_the_thrust_step_cuts_from_its_step():
    battery = with_disturbances(PlantParams(), ['battery'])
    assert battery.battery_fade_s == SESSION_S and battery.battery_floor == 0.6
    assert [battery.thrust_factor(t, 1) for t in (0.0, SESSION_S / 2, SESSION_S, 3 * SESSION_S)] == \
        pytest.approx([1.0, 0.8, 0.6, 0.6])
    step = with_disturbances(PlantParams(), ['thrust_step'])
    assert [step.thrust_factor(0.0, k) for k in (1, 9, 10, 50)] == pytest.approx([1.0, 1.0, 0.6, 0.6])


def test_weaker_thrust_swims_shorter_steps_and_a_reset_keeps_the_session_going():
    def last_travel(params, steps):
        plant = Plant(params)
        plant.reset((CENTRE, CENTRE, 0.0))
        for _ in range(steps - 1):
            plant.step(0.55, 0.55)
        plant.reset((CENTRE, CENTRE, 0.0), plant.state.twist())     # re-placed, as between episodes
        before = plant.state.pose()
        return float(np.hypot(*(plant.step(0.55, 0.55).pose - before)[:2])), plant
    full, _ = last_travel(CALM, 12)
    cut, plant = last_travel(replace(CALM, thrust_step_at=10, thrust_step_factor=0.6), 12)
    assert plant.steps == 12 and cut < 0.85 * full
    faded, plant = last_travel(replace(CALM, battery_fade_s=5.0, battery_floor=0.6), 12)
    assert plant.time_s > 5.0 and faded < 0.85 * full


def test_the_simulator_takes_them_for_the_plant_and_refuses_them_for_the_fdm():
    robot = make_robot(SIM.check({'model': 'plant', 'disturbances': ['current', 'battery']}))
    assert robot.plant.params.current_x_m_s == 0.005 and robot.plant.params.battery_fade_s == SESSION_S
    with pytest.raises(ValueError, match='need model: plant'):
        make_robot(SIM.check({'model': 'fdm', 'disturbances': ['current']}))
    with pytest.raises(ValueError, match='unknown disturbance'):
        make_robot(SIM.check({'model': 'plant', 'disturbances': ['wind']}))
