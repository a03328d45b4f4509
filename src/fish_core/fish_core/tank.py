"""The square tank (tank frame, REP 105: origin at an inner corner, walls along x and y), in m."""

import math

TANK_SIZE_M = 0.6


def near_wall(xy, margin_m, tank_size_m=TANK_SIZE_M):
    """True when the point (x, y) is closer than margin_m to a wall (or outside the tank)."""
    lo, hi = margin_m, tank_size_m - margin_m
    return not (lo <= xy[0] <= hi and lo <= xy[1] <= hi)


def random_pose_away_from_walls(rng, margin_m, tank_size_m=TANK_SIZE_M):
    """A uniform random pose (x, y, yaw) at least margin_m + 5 cm from every wall: where a robot is
    put back during data collection (fish_fdm_sim.collect, excitation_node)."""
    lo, hi = margin_m + 0.05, tank_size_m - margin_m - 0.05
    return float(rng.uniform(lo, hi)), float(rng.uniform(lo, hi)), float(rng.uniform(-math.pi, math.pi))
