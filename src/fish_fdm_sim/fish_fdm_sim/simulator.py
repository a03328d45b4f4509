"""The two robots fdm_sim_node can stand in for: the learned FDM (the paper's simulation) or the
reference plant. No ROS here; SI units in and out (fish_core.units converts for the FDM).
"""

import math
from dataclasses import dataclass

import numpy as np
import torch

from fish_core.fdm import normalize_action
from fish_core.frames import body_twist_to_world_state, world_state_to_body_twist
from fish_core.units import s_to_ms, state_paper_to_si, state_si_to_paper

from .plant import Plant, PlantParams


@dataclass
class SimStep:
    duration_s: float
    pose: np.ndarray          # as measured (x, y, yaw), tank frame
    twist: np.ndarray         # as measured (v_x, v_y, omega), body frame
    true_pose: np.ndarray
    true_twist: np.ndarray


class FdmRobot:
    """The learned FDM as the robot: deterministic, the step lasts exactly b + d."""

    kind = 'fdm'

    def __init__(self, fdm):
        self.fdm = fdm
        self.state_paper = np.zeros(6)
        # the FDM's own validation error stands in for the measurement uncertainty
        rmse = fdm.meta.get('val_rmse', {})
        mm = max(rmse.get('x', 1.0), rmse.get('y', 1.0))
        self.pose_std = (mm / 1000.0, mm / 1000.0, rmse.get('theta', 0.01))
        vel = max(rmse.get('v_x', 1.0), rmse.get('v_y', 1.0))
        self.twist_std = (vel / 1000.0, vel / 1000.0, rmse.get('omega', 0.01))

    def reset(self, pose, twist):
        self.state_paper = state_si_to_paper(body_twist_to_world_state(pose, twist))
        return self.observe()

    def observe(self):
        pose, twist = world_state_to_body_twist(state_paper_to_si(self.state_paper))
        return pose, twist

    def step(self, left_s, right_s):
        a = torch.as_tensor(normalize_action(s_to_ms(np.array([left_s, right_s]))), dtype=torch.float32)
        with torch.no_grad():
            nxt = self.fdm.step_world(torch.as_tensor(self.state_paper, dtype=torch.float32), a)
        self.state_paper = nxt.numpy().astype(float)
        pose, twist = self.observe()
        return SimStep(left_s + right_s, pose, twist, pose, twist)


class PlantRobot:
    """The reference plant as the robot: hidden fin state, noise, link delay."""

    kind = 'plant'

    def __init__(self, seed=0, params=None):
        self.plant = Plant(params or PlantParams(), seed=seed)
        p = self.plant.params
        self.pose_std = (p.position_noise_m, p.position_noise_m, p.yaw_noise_rad)
        self.twist_std = (p.velocity_noise_m_s, p.velocity_noise_m_s, p.yaw_rate_noise_rad_s)

    def reset(self, pose, twist):
        return self.plant.reset(pose, twist)

    def step(self, left_s, right_s):
        r = self.plant.step(left_s, right_s)
        return SimStep(r.duration_s, r.measured_pose, r.measured_twist, r.pose, r.twist)


def validate_start(pose, twist, tank_size_m=0.6):
    """Raise ValueError unless the start pose is finite and inside the tank."""
    values = list(pose) + list(twist)
    if len(pose) != 3 or len(twist) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f'start pose/twist must be 3 finite values each, got {pose}, {twist}')
    if not (0.0 <= pose[0] <= tank_size_m and 0.0 <= pose[1] <= tank_size_m):
        raise ValueError(f'start position {pose[:2]} m is outside the {tank_size_m} m tank')
