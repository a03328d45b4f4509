"""The tank walls (fish_fdm_sim.walls), one model for the plant and the FDM robot: the centre stops the body
radius from each wall, the velocity into the wall is lost, the one along it (or away from it) kept."""

import math

import numpy as np
import pytest

from fish_core import assets, fdm
from fish_core.tank import TANK_SIZE_M
from fish_fdm_sim.plant import Plant, PlantParams
from fish_fdm_sim.simulator import FdmRobot, PlantRobot
from fish_fdm_sim.walls import BODY_RADIUS_M, inner_range, keep_inside, keep_inside_body

LO, HI = inner_range()
EPS = 1e-9

# (case, (x, y, vx, vy) after an unconstrained step, expected (x, y, vx, vy, contact))
CASES = [
    ('inside', (0.3, 0.3, 0.1, -0.1), (0.3, 0.3, 0.1, -0.1, False)),
    ('on the inner line x lo', (LO, 0.3, -0.1, 0.05), (LO, 0.3, -0.1, 0.05, False)),   # not beyond: no contact
    ('just inside x hi', (HI - EPS, 0.3, 0.1, 0.0), (HI - EPS, 0.3, 0.1, 0.0, False)),
    ('west wall', (0.01, 0.3, -0.1, 0.05), (LO, 0.3, 0.0, 0.05, True)),
    ('east wall', (0.7, 0.2, 0.2, -0.03), (HI, 0.2, 0.0, -0.03, True)),
    ('south wall', (0.4, -0.2, 0.02, -0.3), (0.4, LO, 0.02, 0.0, True)),
    ('north wall', (0.4, HI + EPS, -0.02, 0.01), (0.4, HI, -0.02, 0.0, True)),
    ('far beyond (the campaign: x = 3.2 m)', (3.2, 0.3, 0.05, 0.01), (HI, 0.3, 0.0, 0.01, True)),
    ('south-west corner', (-0.1, 0.0, -0.1, -0.2), (LO, LO, 0.0, 0.0, True)),
    ('south-east corner', (0.6, 0.0, 0.1, -0.2), (HI, LO, 0.0, 0.0, True)),
    ('north-west corner', (0.0, 0.6, -0.1, 0.2), (LO, HI, 0.0, 0.0, True)),
    ('north-east corner', (0.9, 0.9, 0.1, 0.2), (HI, HI, 0.0, 0.0, True)),
    ('beyond east, moving away', (0.58, 0.3, -0.05, 0.02), (HI, 0.3, -0.05, 0.02, True)),
    ('beyond south, moving away', (0.3, 0.0, 0.0, 0.04), (0.3, LO, 0.0, 0.04, True)),
    ('beyond east, at rest', (0.59, 0.3, 0.0, 0.0), (HI, 0.3, 0.0, 0.0, True)),
]


def test_the_walls_come_from_the_tank():
    assert (LO, HI) == (BODY_RADIUS_M, TANK_SIZE_M - BODY_RADIUS_M)
    assert PlantParams().tank_size_m == TANK_SIZE_M and PlantParams().body_radius_m == BODY_RADIUS_M


@pytest.mark.parametrize('case, before, after', CASES, ids=[c[0] for c in CASES])
def test_keep_inside(case, before, after):
    assert keep_inside(*before) == pytest.approx(after, abs=0.0)


@pytest.mark.parametrize('case, before, after', CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize('yaw', [0.0, 0.7, -2.5])
def test_keep_inside_in_the_body_frame_is_the_same(case, before, after, yaw):
    x, y, vx, vy = before
    c, s = math.cos(yaw), math.sin(yaw)
    u, v = c * vx + s * vy, -s * vx + c * vy
    x2, y2, u2, v2, contact = keep_inside_body(x, y, yaw, u, v)
    assert (x2, y2, contact) == (after[0], after[1], after[4])
    assert (c * u2 - s * v2, s * u2 + c * v2) == pytest.approx(after[2:4], abs=1e-15)


@pytest.mark.parametrize('case, before, after', CASES, ids=[c[0] for c in CASES])
def test_the_fdm_robot_applies_the_walls_to_its_step(case, before, after, fixed_step_fdm):
    x, y, vx, vy = before
    robot = FdmRobot(fixed_step_fdm((x, y, 0.4, vx, vy, 0.1)))
    robot.reset((0.3, 0.3, 0.4), (0.0, 0.0, 0.0))
    step = robot.step(0.5, 0.5)
    assert step.wall_contact is after[4]
    assert tuple(step.pose[:2]) == pytest.approx(after[:2], abs=1e-12) and step.pose[2] == pytest.approx(0.4)
    c, s = math.cos(0.4), math.sin(0.4)
    u, v, omega = step.twist
    assert (c * u - s * v, s * u + c * v) == pytest.approx(after[2:4], abs=1e-12)   # world-frame velocity
    assert omega == pytest.approx(0.1)
    assert np.array_equal(step.pose, step.true_pose)


# (wall, start pose heading straight at it) for full-power driving
WALLS = [('west', (0.08, 0.3, math.pi)), ('east', (0.52, 0.3, 0.0)), ('south', (0.3, 0.08, -math.pi / 2)),
         ('north', (0.3, 0.52, math.pi / 2)), ('north-east corner', (0.5, 0.5, math.pi / 4)),
         ('south-west corner', (0.1, 0.1, -3 * math.pi / 4))]


@pytest.fixture(scope='module')
def shipped_fdm():
    return fdm.load(assets.shipped(assets.FDM))


def robots(shipped_fdm):
    return {'fdm': FdmRobot(shipped_fdm), 'plant': PlantRobot(seed=4, params=PlantParams().noiseless())}


@pytest.mark.parametrize('kind', ['fdm', 'plant'])
@pytest.mark.parametrize('wall, start', WALLS, ids=[w[0] for w in WALLS])
def test_full_power_into_a_wall_stops_there(shipped_fdm, kind, wall, start):
    """The campaign drove the FDM robot to x = 3.2 m with full-power commands; now both robots stay inside
    the walls, report the contact, and lose the velocity into the wall."""
    robot = robots(shipped_fdm)[kind]
    robot.reset(start, (0.0, 0.0, 0.0))
    contacts = 0
    for _ in range(60):
        step = robot.step(1.5, 1.5)
        x, y = step.true_pose[:2]
        assert LO - 1e-12 <= x <= HI + 1e-12 and LO - 1e-12 <= y <= HI + 1e-12, (x, y)
        contacts += step.wall_contact
        if step.wall_contact:
            yaw = step.true_pose[2]
            u, v = step.true_twist[:2]
            vx, vy = math.cos(yaw) * u - math.sin(yaw) * v, math.sin(yaw) * u + math.cos(yaw) * v
            for pos, vel in ((x, vx), (y, vy)):          # on a wall: no velocity into it
                assert not (pos <= LO + 1e-12 and vel < -1e-12) and not (pos >= HI - 1e-12 and vel > 1e-12)
    assert contacts > 0


@pytest.mark.parametrize('kind', ['fdm', 'plant'])
def test_a_robot_in_the_middle_touches_no_wall(shipped_fdm, kind):
    robot = robots(shipped_fdm)[kind]
    robot.reset((0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    assert not any(robot.step(0.5, 0.5).wall_contact for _ in range(3))


def test_the_plant_slides_along_a_wall():
    """Into the east wall at 45 degrees: x stops on the wall, y keeps moving (the tangential velocity is kept)."""
    p = Plant(PlantParams().noiseless())
    p.reset((0.5, 0.2, math.pi / 4))
    ys = []
    for _ in range(12):
        r = p.step(0.6, 0.6)
        ys.append(r.pose[1])
    assert p.state.x == pytest.approx(HI) and ys[-1] > ys[0] + 0.05
