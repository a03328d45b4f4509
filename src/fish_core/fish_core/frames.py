"""World <-> robot coordinate math (Sec. 3.1), the one implementation every part uses.

A world state is s^W = (x, y, theta, v_x^W, v_y^W, omega): position and heading in the tank
frame, velocity in the tank frame, angular velocity.

The robot coordinate at step k has its origin at (x_k, y_k) and its x-axis along theta_k.
In it the current state is s_k = (0, 0, 0, v_x, v_y, omega) (velocity in the body frame, which
is also the Odometry twist), and the next state s_{k+1} = (x, y, theta, v_x, v_y, omega) holds
the pose reached after the step and the velocity there, all expressed in the robot coordinate
of step k. The FDM learns exactly this map, so it never sees where in the tank the robot is.

All functions work on the last axis of numpy arrays or torch tensors (so the G-MPC can
backpropagate through them) and are unit-agnostic (any consistent length unit).

The frames' names on topics (header.frame_id, child_frame_id; docs/interfaces.md) are written here once.
"""

import math

import numpy as np

TANK_FRAME = 'tank'       # the world frame: the tank, z up (docs/interfaces.md, REP 105)
BODY_FRAME = 'fish'       # the robot's body frame: x forward, y to its left; the Odometry twist is in it
CAMERA_FRAME = 'camera'   # header.frame_id of the overhead camera's images (image_raw)


def _is_torch(a):
    return type(a).__module__.startswith('torch')


def _ops(a):
    if _is_torch(a):
        import torch
        return torch.sin, torch.cos, torch.atan2, torch.stack
    return np.sin, np.cos, np.arctan2, np.stack


def wrap_angle(angle):
    """Wrap to (-pi, pi]; differentiable for torch tensors (through atan2)."""
    if isinstance(angle, (float, int)):
        return math.atan2(math.sin(angle), math.cos(angle))
    sin, cos, atan2, _ = _ops(angle)
    return atan2(sin(angle), cos(angle))


def rotate(theta, vx, vy):
    """Rotate the vector (vx, vy) by theta: body -> world when theta is the heading."""
    sin, cos, _, _ = _ops(theta)
    c, s = cos(theta), sin(theta)
    return c * vx - s * vy, s * vx + c * vy


def world_to_robot(state_world):
    """s^W_k -> s_k = (0, 0, 0, v_x, v_y, omega) with the velocity in the body frame."""
    _, _, _, stack = _ops(state_world)
    theta = state_world[..., 2]
    vx, vy = rotate(-theta, state_world[..., 3], state_world[..., 4])
    zero = 0.0 * theta
    return stack([zero, zero, zero, vx, vy, state_world[..., 5]], -1)


def relative_state(state_world, next_world):
    """(s^W_k, s^W_{k+1}) -> s_{k+1} in the robot coordinate of step k."""
    _, _, _, stack = _ops(state_world)
    theta = state_world[..., 2]
    dx = next_world[..., 0] - state_world[..., 0]
    dy = next_world[..., 1] - state_world[..., 1]
    x, y = rotate(-theta, dx, dy)
    vx, vy = rotate(-theta, next_world[..., 3], next_world[..., 4])
    dtheta = wrap_angle(next_world[..., 2] - theta)
    return stack([x, y, dtheta, vx, vy, next_world[..., 5]], -1)


def compose(state_world, next_robot):
    """(s^W_k, s_{k+1} in robot coordinate k) -> s^W_{k+1}: the inverse of relative_state.

    The heading is not wrapped, so a trajectory's heading stays continuous.
    """
    _, _, _, stack = _ops(state_world)
    theta = state_world[..., 2]
    dx, dy = rotate(theta, next_robot[..., 0], next_robot[..., 1])
    vx, vy = rotate(theta, next_robot[..., 3], next_robot[..., 4])
    return stack([state_world[..., 0] + dx, state_world[..., 1] + dy, theta + next_robot[..., 2],
                  vx, vy, next_robot[..., 5]], -1)


def body_twist_to_world_state(pose, twist_body):
    """Odometry-style (x, y, theta) and body twist (v_x, v_y, omega) -> world state s^W."""
    pose = np.asarray(pose, dtype=float)
    twist_body = np.asarray(twist_body, dtype=float)
    vx, vy = rotate(pose[..., 2], twist_body[..., 0], twist_body[..., 1])
    return np.stack([pose[..., 0], pose[..., 1], pose[..., 2], vx, vy, twist_body[..., 2]], -1)


def world_state_to_body_twist(state_world):
    """World state s^W -> (pose (x, y, theta), body twist (v_x, v_y, omega))."""
    state_world = np.asarray(state_world, dtype=float)
    robot = world_to_robot(state_world)
    return state_world[..., :3].copy(), robot[..., 3:].copy()
