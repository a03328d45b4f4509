"""The tank's walls, one model for both robots fdm_sim_node simulates (the reference plant and the learned
FDM). No ROS; SI units.

The tank is the TANK_SIZE_M square of fish_core.tank (tank frame: origin at an inner corner, walls at
x = 0, x = size, y = 0, y = size). The body centre stays BODY_RADIUS_M from every wall: a centre beyond
that is put back on it (the robot stops at the wall), and the velocity component into that wall is lost;
the component along the wall, and one pointing away from it, are kept. A corner does both axes.
"""

import math

from fish_core.schema import Param, Schema
from fish_core.tank import TANK_SIZE_M
from fish_core.validation import ODOMETRY_RULES

BODY_RADIUS_M = 0.025      # the centre stays this far from each wall (a ~5 cm robot)
_ODOMETRY = ODOMETRY_RULES.check({})    # the defaults every controller applies to the odometry it is given

# Where and how a simulated robot starts: the parameters fdm_sim_node (SIM) and robot_emulator's plant
# (DRIVER) share, checked by validate_start.
PLANT_START = Schema('plant start', [
    Param('seed', 0, 'seed of the plant noise', lo=0, hi=2**31 - 1, read_only=True),
    Param('initial_pose', [0.10, 0.45, 0.0], f'start pose x, y, yaw in the tank frame (x, y in [{BODY_RADIUS_M}, '
          f'{TANK_SIZE_M - BODY_RADIUS_M}]: the centre stays the body radius from the walls)', unit='m, m, rad',
          read_only=True),
    Param('initial_twist', [0.0, 0.0, 0.0], "start body twist v_x, v_y, omega (within the odometry rules' "
          'max_speed and max_turn_rate)', unit='m/s, m/s, rad/s', read_only=True),
    Param('min_subscribers', 1, 'publish the first state only once this many subscribers listen on fish/odom (so '
          'none misses the start)', lo=0, hi=100, read_only=True),
])


def inner_range(tank_size_m=TANK_SIZE_M, body_radius_m=BODY_RADIUS_M):
    """[lo, hi] (m) the body centre can be in, on each axis."""
    return body_radius_m, tank_size_m - body_radius_m


def keep_inside(x, y, vx, vy, tank_size_m=TANK_SIZE_M, body_radius_m=BODY_RADIUS_M):
    """(x, y, vx, vy, contact): the centre (x, y) put back inside inner_range on each axis, and a wall it was
    put back on takes the world-frame velocity component (vx, vy) into it. contact: a wall was touched."""
    lo, hi = inner_range(tank_size_m, body_radius_m)
    contact = False
    if x < lo or x > hi:
        contact = True
        into = vx < 0.0 if x < lo else vx > 0.0
        x = lo if x < lo else hi
        vx = 0.0 if into else vx
    if y < lo or y > hi:
        contact = True
        into = vy < 0.0 if y < lo else vy > 0.0
        y = lo if y < lo else hi
        vy = 0.0 if into else vy
    return x, y, vx, vy, contact


def keep_inside_body(x, y, yaw, u, v, tank_size_m=TANK_SIZE_M, body_radius_m=BODY_RADIUS_M):
    """keep_inside for a body-frame velocity (u surge, v sway) at heading yaw: (x, y, u, v, contact)."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, vx, vy, contact = keep_inside(x, y, c * u - s * v, s * u + c * v, tank_size_m, body_radius_m)
    if contact:
        u, v = c * vx + s * vy, -s * vx + c * vy
    return x, y, u, v, contact


def validate_start(pose, twist):
    """ValueError unless the start pose is finite with its centre inside the walls (fish_fdm_sim.walls) and the
    start twist finite and within the odometry rules' speed limits (so no controller refuses the first state)."""
    values = list(pose) + list(twist)
    if len(pose) != 3 or len(twist) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f'start pose/twist must be 3 finite values each, got {list(pose)}, {list(twist)}')
    lo, hi = inner_range()
    for axis, v in zip('xy', pose[:2]):
        if not lo <= v <= hi:
            raise ValueError(f'start position {axis} = {v} m is outside [{lo}, {hi:g}] m: the {TANK_SIZE_M} m '
                             f'tank, less the body radius {BODY_RADIUS_M} m at each wall')
    speed = math.hypot(twist[0], twist[1])
    if speed > _ODOMETRY['max_speed'] or abs(twist[2]) > _ODOMETRY['max_turn_rate']:
        raise ValueError(f'start twist {list(twist)} is faster than the odometry rules allow (max_speed '
                         f'{_ODOMETRY["max_speed"]} m/s, max_turn_rate {_ODOMETRY["max_turn_rate"]} rad/s)')
