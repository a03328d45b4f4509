"""The two robots fdm_sim_node can stand in for: the learned FDM (the paper's simulation) or the
reference plant, the node's parameters (SIM) and its lockstep sim time (Lockstep). No ROS here; SI
units in and out (fish_core.units converts for the FDM).
"""

import collections
import math
from dataclasses import dataclass

import numpy as np
import torch

from fish_core import assets
from fish_core import fdm as fdm_model
from fish_core.fdm import normalize_action
from fish_core.frames import body_twist_to_world_state, world_state_to_body_twist
from fish_core.limits import FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MIN_S, check_on_time_range
from fish_core.schema import Param, Schema
from fish_core.units import s_to_ms, state_paper_to_si, state_si_to_paper

from .plant import Plant, PlantParams

SIM = Schema('fdm_sim', [
    Param('model', 'fdm', "robot to simulate: 'fdm' (the learned FDM, the paper's simulation) or 'plant' (the "
          "reference plant)", choices=('fdm', 'plant'), read_only=True),
    Param('fdm_file', '', 'FDM model file for model fdm; empty: the one shipped in fish_core', unit='path',
          read_only=True),
    Param('seed', 0, 'seed of the plant noise', lo=0, hi=2**31 - 1, read_only=True),
    Param('initial_pose', [0.10, 0.45, 0.0], 'start pose x, y, yaw in the tank frame (inside the tank)',
          unit='m, m, rad', read_only=True),
    Param('initial_twist', [0.0, 0.0, 0.0], 'start body twist v_x, v_y, omega', unit='m/s, m/s, rad/s',
          read_only=True),
    Param('real_time_factor', 0.0, 'sim seconds per wall second; 0 = as fast as the controller allows',
          lo=0.0, hi=100.0, read_only=True),
    Param('clock_rate', 50.0, 'wall rate of /clock ticks inside a paced step', unit='Hz', lo=1.0, hi=1000.0,
          read_only=True),
    Param('on_time_min', FIRMWARE_ON_TIME_MIN_S, 'shortest on-time accepted; commands outside are rejected (ERROR '
          'diagnostic, no step)', unit='s', lo=FIRMWARE_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S, read_only=True),
    Param('on_time_max', FIRMWARE_ON_TIME_MAX_S, "longest on-time accepted (the firmware's limit)", unit='s',
          lo=FIRMWARE_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S, read_only=True),
    Param('idle_publish_period', 1.0, 'while no step runs, re-publish the last odometry (same stamp) this often, so '
          'a late or restarted controller gets a state', unit='wall s', lo=0.05, hi=60.0, read_only=True),
    Param('min_subscribers', 1, 'publish the first state only once this many subscribers listen on fish/odom (so '
          'none misses the start)', lo=0, hi=100, read_only=True),
    Param('min_sent_subscribers', 0, 'and this many on fish/coil_sent (a recorder)', lo=0, hi=100, read_only=True),
])


def make_robot(values):
    """The robot of checked SIM values; ValueError for a start state outside the tank, fish_core.fdm.ModelError
    for an FDM file that cannot be loaded."""
    check_on_time_range(values['on_time_min'], values['on_time_max'], controller=False)
    validate_start(values['initial_pose'], values['initial_twist'])
    if values['model'] == 'fdm':
        return FdmRobot(fdm_model.load(values['fdm_file'] or assets.shipped(assets.FDM)))
    return PlantRobot(seed=values['seed'])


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


class Lockstep:
    """fdm_sim_node's sim time: commands queue, one step runs at a time, and sim time advances only while it runs.

    Unpaced (real_time_factor 0) a step ends as soon as it starts; paced, tick() moves sim time on by
    tick_period_s x real_time_factor. advance() returns what happened, in order: ('sent', sim_ns, (left, right,
    duration_s, seq)) when a step starts, ('clock', sim_ns, None) for a tick inside a step, ('done', sim_ns, step)
    when it ends.
    """

    def __init__(self, robot, pose, twist, real_time_factor=0.0, tick_period_s=0.02):
        self.robot, self.rtf, self.tick_period_s = robot, real_time_factor, tick_period_s
        self.sim_ns = 0
        self.steps = 0
        self.queue = collections.deque()
        self.pending = None          # (end_ns, step) of the step being paced
        self.pose, self.twist = robot.reset(pose, twist)
        self.true_pose, self.true_twist = self.pose, self.twist

    @property
    def busy(self):
        return self.pending is not None or bool(self.queue)

    def submit(self, left_s, right_s):
        """Queue a command; True when it waits behind a running step."""
        waits = self.pending is not None
        self.queue.append((left_s, right_s))
        return waits

    def advance(self, tick=False):
        events = []
        if tick and self.pending is not None:
            end_ns, step = self.pending
            self.sim_ns = min(end_ns, self.sim_ns + int(self.tick_period_s * self.rtf * 1e9))
            if self.sim_ns < end_ns:
                return [('clock', self.sim_ns, None)]
            self.pending = None
            events.append(self._finish(end_ns, step))
        while self.queue and self.pending is None:
            left, right = self.queue.popleft()
            step = self.robot.step(left, right)
            end_ns = self.sim_ns + int(round(step.duration_s * 1e9))
            events.append(('sent', self.sim_ns, (left, right, step.duration_s, self.steps + 1)))
            if self.rtf <= 0.0:
                events.append(self._finish(end_ns, step))
            else:
                self.pending = (end_ns, step)
        return events

    def _finish(self, end_ns, step):
        self.sim_ns = end_ns
        self.steps += 1
        self.pose, self.twist = step.pose, step.twist
        self.true_pose, self.true_twist = step.true_pose, step.true_twist
        return ('done', end_ns, step)

    def status(self, error='', last_step_s=None):
        """(level, message, values) of fdm_sim_node's /diagnostics: ERROR with the error (a rejected command),
        else OK stepping; last_step_s, the step that just ended."""
        values = {'model': self.robot.kind, 'steps': self.steps, 'sim_time_s': f'{self.sim_ns * 1e-9:.3f}'}
        if last_step_s is not None:
            values['last_step_s'] = f'{last_step_s:.3f}'
        return ('ERROR', error, values) if error else ('OK', 'stepping', values)

    def place(self, pose):
        """Put the robot at pose, at rest (a hand between steps); ValueError during a step or outside the tank."""
        validate_start(pose, (0.0, 0.0, 0.0))
        if self.busy:
            raise ValueError('a step is running')
        self.pose, self.twist = self.robot.reset(pose, (0.0, 0.0, 0.0))
        self.true_pose, self.true_twist = tuple(pose), (0.0, 0.0, 0.0)


def check_on_times(left_s, right_s, values):
    """ValueError unless both on-times are inside the SIM values' [on_time_min, on_time_max]."""
    lo, hi = values['on_time_min'], values['on_time_max']
    for side, t in (('left', left_s), ('right', right_s)):
        if not lo <= t <= hi:
            raise ValueError(f'{side} on-time {t} s outside [{lo}, {hi}] s')


def coil_sent_values(sim_ns, left_s, right_s, duration_s, seq):
    """The fish/coil_sent values of a step started at sim_ns, with the keys bridge_node uses: the command as
    the robot ran it (Lockstep.advance's 'sent' event gives the rest)."""
    return {'seq': seq, 'kind': 'command', 'result': 'acked', 'left_on_time_s': f'{left_s:.6f}',
            'right_on_time_s': f'{right_s:.6f}', 'sent_ns': sim_ns, 'duration_s': f'{duration_s:.6f}'}


def startup_text(values, kind):
    """fdm_sim_node's start-up log line for checked SIM values and the robot's kind."""
    return (f'simulating the {kind} from pose {list(values["initial_pose"])}, real_time_factor '
            f'{values["real_time_factor"]}; waiting for {values["min_subscribers"]} subscriber(s) on fish/odom')
