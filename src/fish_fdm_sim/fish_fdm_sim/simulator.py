"""The two robots fdm_sim_node can stand in for: the learned FDM (the paper's simulation) or the
reference plant, the node's parameters (SIM) and its lockstep sim time (Lockstep). No ROS here; SI
units in and out (fish_core.units converts for the FDM).

Both robots stay in the tank (fish_fdm_sim.walls: the same wall model, contact reported per step), and
neither hands out a non-finite state: a step that would gives NonFiniteState, the robot keeps its last
good state, and Lockstep reports the command failed instead of a step.
"""

import collections
import copy
import math
from dataclasses import dataclass

import numpy as np
import torch

from fish_core import assets
from fish_core import fdm as fdm_model
from fish_core.fdm import normalize_action
from fish_core.frames import BODY_FRAME, body_twist_to_world_state, world_state_to_body_twist
from fish_core.limits import FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MIN_S, check_on_time_range
from fish_core.schema import Param, Schema
from fish_core.units import s_to_ms, state_paper_to_si, state_si_to_paper
from fish_core.validation import ODOMETRY_RULES, check_odometry

from .plant import DEFAULT_ROBOT, DISTURBANCES, ROBOTS, Plant, PlantParams, robot_params, with_disturbances
from .walls import PLANT_START, keep_inside, validate_start

STATE_FIELDS = ('x', 'y', 'yaw', 'v_x', 'v_y', 'omega')     # pose (tank frame) and body twist, as published
MAX_QUEUED_COMMANDS = 10     # commands waiting behind a running step; more are rejected (a flood, not a controller)
_RULES = ODOMETRY_RULES.check({})    # the defaults every controller applies to the odometry this node publishes

SIM = Schema('fdm_sim', [
    Param('model', 'fdm', "robot to simulate: 'fdm' (the learned FDM, the paper's simulation) or 'plant' (the "
          "reference plant)", choices=('fdm', 'plant'), read_only=True),
    Param('robot', DEFAULT_ROBOT, 'robot variant (fish_fdm_sim.plant.ROBOTS, PLANT.md): the plant of model plant, '
          "and for model fdm the FDM learned on it (fdm_<robot>.pt; 'default': fdm.pt) unless fdm_file is given",
          choices=tuple(ROBOTS), read_only=True),
    Param('fdm_file', '', "FDM model file for model fdm; empty: the one shipped in fish_core for the robot",
          unit='path', read_only=True),
    *PLANT_START,
    Param('disturbances', [], "model plant: disturbances switched on, each with its documented magnitude (PLANT.md, "
          f"Disturbances): {', '.join(DISTURBANCES)}", items='str', any_length=True, read_only=True),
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
    Param('min_sent_subscribers', 0, 'and this many on fish/coil_sent (a recorder)', lo=0, hi=100, read_only=True),
])


def make_robot(values):
    """The robot of checked SIM values; ValueError for a start state outside the tank or disturbances that are
    unknown or asked of the FDM, fish_core.fdm.ModelError for an FDM file that cannot be loaded."""
    check_on_time_range(values['on_time_min'], values['on_time_max'], controller=False)
    validate_start(values['initial_pose'], values['initial_twist'])
    params = with_disturbances(robot_params(values['robot']), values['disturbances'])
    if values['disturbances'] and values['model'] == 'fdm':
        raise ValueError(f"disturbances {values['disturbances']} need model: plant (the learned FDM is the "
                         'undisturbed robot it was fitted to)')
    if values['model'] == 'fdm':
        return FdmRobot(fdm_model.load(values['fdm_file'] or assets.shipped(assets.fdm_for(values['robot']))))
    return PlantRobot(seed=values['seed'], params=params)


@dataclass
class SimStep:
    duration_s: float
    pose: np.ndarray          # as measured (x, y, yaw), tank frame
    twist: np.ndarray         # as measured (v_x, v_y, omega), body frame
    true_pose: np.ndarray
    true_twist: np.ndarray
    wall_contact: bool = False   # the body touched a wall in this step (fish_fdm_sim.walls)


class NonFiniteState(ArithmeticError):
    """A step whose state is not finite: nothing of it is published, the robot keeps its last good state."""


def non_finite_fields(pose, twist, prefix=''):
    """The names (STATE_FIELDS) of the pose and twist values that are NaN or infinite."""
    return [prefix + name for name, v in zip(STATE_FIELDS, [*pose, *twist]) if not math.isfinite(float(v))]


def _non_finite(kind, left_s, right_s, fields):
    return NonFiniteState(f'the {kind} step with on-times ({left_s:g}, {right_s:g}) s gave a non-finite '
                          f'{", ".join(fields)}; nothing published for it, the last good state kept')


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
        """One FDM step, then the walls; NonFiniteState (the state unchanged) if the FDM's output is not finite."""
        a = torch.as_tensor(normalize_action(s_to_ms(np.array([left_s, right_s]))), dtype=torch.float32)
        with torch.no_grad():
            nxt = self.fdm.step_world(torch.as_tensor(self.state_paper, dtype=torch.float32), a)
        x, y, yaw, vx, vy, omega = state_paper_to_si(nxt.numpy().astype(float))
        bad = [name for name, v in zip(('x', 'y', 'yaw', 'v_x^W', 'v_y^W', 'omega'), (x, y, yaw, vx, vy, omega))
               if not math.isfinite(v)]
        if bad:
            raise _non_finite('FDM', left_s, right_s, bad)
        x, y, vx, vy, contact = keep_inside(x, y, vx, vy)
        self.state_paper = state_si_to_paper(np.array([x, y, yaw, vx, vy, omega]))
        pose, twist = self.observe()
        return SimStep(left_s + right_s, pose, twist, pose, twist, contact)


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
        """One plant step; NonFiniteState (the plant's state and time put back) if its state is not finite."""
        before, time_s = copy.copy(self.plant.state), self.plant.time_s
        r = self.plant.step(left_s, right_s)
        bad = non_finite_fields(r.pose, r.twist) + non_finite_fields(r.measured_pose, r.measured_twist, 'measured ')
        if bad:
            self.plant.state, self.plant.time_s = before, time_s
            raise _non_finite('plant', left_s, right_s, bad)
        return SimStep(r.duration_s, r.measured_pose, r.measured_twist, r.pose, r.twist, r.wall_contact)


def check_placement(frame_id, position, quaternion):
    """The pose (x, y, yaw) of an initialpose message (header.frame_id, position (x, y), orientation
    (x, y, z, w)), checked like odometry (fish_core.validation: finite, the tank frame, a unit quaternion lying
    flat) and then as a start pose (validate_start); ValueError (a validation.Refusal or not) naming why."""
    pose, _ = check_odometry(_RULES, frame_id, BODY_FRAME, position, quaternion, (0.0, 0.0, 0.0))
    validate_start(pose, (0.0, 0.0, 0.0))
    return pose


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
        self.commands = 0            # commands taken from the queue: the seq of the latest
        self.non_finite = 0          # of them, failed with a non-finite state (no step)
        self.wall_contacts = 0       # steps that touched a wall
        self.wall_contact = False    # the last step did
        self.queue = collections.deque()
        self.pending = None          # (end_ns, step) of the step being paced
        self.pose, self.twist = robot.reset(pose, twist)
        self.true_pose, self.true_twist = self.pose, self.twist

    @property
    def busy(self):
        return self.pending is not None or bool(self.queue)

    def submit(self, left_s, right_s):
        """Queue a command; True when it waits behind a running step. ValueError when MAX_QUEUED_COMMANDS
        already wait (nothing queued)."""
        waits = self.pending is not None
        if len(self.queue) >= MAX_QUEUED_COMMANDS:
            raise ValueError(f'{len(self.queue)} commands already wait behind the running step '
                             f'(at most {MAX_QUEUED_COMMANDS}); this one is dropped')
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
            self.commands += 1
            try:
                step = self.robot.step(left, right)
            except NonFiniteState as e:     # no step: sim time stays, the last good state is kept
                self.non_finite += 1
                events.append(('failed', self.sim_ns, (left, right, str(e), self.commands)))
                continue
            end_ns = self.sim_ns + int(round(step.duration_s * 1e9))
            events.append(('sent', self.sim_ns, (left, right, step.duration_s, self.commands)))
            if self.rtf <= 0.0:
                events.append(self._finish(end_ns, step))
            else:
                self.pending = (end_ns, step)
        return events

    def _finish(self, end_ns, step):
        self.sim_ns = end_ns
        self.steps += 1
        self.wall_contact = bool(step.wall_contact)
        self.wall_contacts += self.wall_contact
        self.pose, self.twist = step.pose, step.twist
        self.true_pose, self.true_twist = step.true_pose, step.true_twist
        return ('done', end_ns, step)

    def status(self, error='', last_step_s=None):
        """(level, message, values) of fdm_sim_node's /diagnostics: ERROR with the error (a rejected command or
        placement, a non-finite step), else WARN when the last step touched a wall, else OK stepping;
        last_step_s, the step that just ended."""
        values = {'model': self.robot.kind, 'steps': self.steps, 'sim_time_s': f'{self.sim_ns * 1e-9:.3f}',
                  'wall_contact': self.wall_contact}
        if last_step_s is not None:
            values['last_step_s'] = f'{last_step_s:.3f}'
        if error:
            return 'ERROR', error, values
        if self.wall_contact:
            x, y = (float(v) for v in self.true_pose[:2])
            return 'WARN', f'wall contact: the robot is at the tank wall (x {x:.3f}, y {y:.3f} m)', values
        return 'OK', 'stepping', values

    def place(self, pose):
        """Put the robot at pose, at rest (a hand between steps); ValueError during a step or outside the
        walls (validate_start)."""
        validate_start(pose, (0.0, 0.0, 0.0))
        if self.busy:
            raise ValueError('a step is running')
        self.pose, self.twist = self.robot.reset(pose, (0.0, 0.0, 0.0))
        self.true_pose, self.true_twist = tuple(pose), (0.0, 0.0, 0.0)
        self.wall_contact = False


def coil_sent_values(sim_ns, left_s, right_s, duration_s, seq):
    """The fish/coil_sent values of a step started at sim_ns, with the keys bridge_node uses: the command as
    the robot ran it (Lockstep.advance's 'sent' event gives the rest)."""
    return {'seq': seq, 'kind': 'command', 'result': 'acked', 'left_on_time_s': f'{left_s:.6f}',
            'right_on_time_s': f'{right_s:.6f}', 'sent_ns': sim_ns, 'duration_s': f'{duration_s:.6f}'}


def coil_failed_values(left_s, right_s, detail, seq):
    """The fish/coil_sent values of a command that gave no step (Lockstep.advance's 'failed' event): result
    failed with the reason as bridge_node reports one, sent_ns empty (no step: the episode measure skips it)."""
    return {'seq': seq, 'kind': 'command', 'result': 'failed', 'detail': detail, 'left_on_time_s': f'{left_s:.6f}',
            'right_on_time_s': f'{right_s:.6f}', 'sent_ns': '', 'duration_s': ''}


def startup_text(values, kind):
    """fdm_sim_node's start-up log line for checked SIM values and the robot's kind."""
    return (f'simulating the {kind} from pose {list(values["initial_pose"])}, real_time_factor '
            f'{values["real_time_factor"]}; waiting for {values["min_subscribers"]} subscriber(s) on fish/odom')
