"""The tank's walls, one model for both robots fdm_sim_node simulates (the reference plant and the learned
FDM). No ROS; SI units.

The tank is the TANK_SIZE_M square of fish_core.tank (tank frame: origin at an inner corner, walls at
x = 0, x = size, y = 0, y = size). The body centre stays BODY_RADIUS_M from every wall: a centre beyond
that is put back on it (the robot stops at the wall), and the velocity component into that wall is lost;
the component along the wall, and one pointing away from it, are kept. A corner does both axes.
"""

import math

from fish_core.tank import TANK_SIZE_M

BODY_RADIUS_M = 0.025      # the centre stays this far from each wall (a ~5 cm robot)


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
