"""The excitation policy of data collection (Sec. 4.1): random on-times, seeded. No ROS.

A controller object (the fish_core.control protocol) that follows no path: each step draws b and d
uniformly from [on_time_min, on_time_max]. When the robot comes within wall_margin of a wall, or
after max_episode_steps steps of one chained episode, it holds (step() returns None) and asks for
the robot to be put back away from the walls: take_placement() gives the suggested pose (random,
from the same seeded generator) once, and again every placement_retry s while the hold lasts. It
resumes once the state shows the robot moved placement_move from where the hold began, away from
the walls and at rest. The tank is fish_core.tank's (TANK_SIZE_M), as for the odometry rules. After
`steps` commands (0: no limit) it is done.

EXCITATION is the schema of its parameters; SHELL_PARAMETERS the controller shell's as
excitation_node declares them (no path: no goal_tolerance, no path rules; a tighter max_state_age).
"""

import dataclasses
import time

import numpy as np

from fish_core.control import Step
from fish_core.limits import CONTROL_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MAX_S, PAPER_ON_TIME_RANGE_S, on_time_range_rule
from fish_core.planning import SHELL
from fish_core.schema import Param, Schema
from fish_core.tank import near_wall, random_pose_away_from_walls
from fish_core.validation import ODOMETRY_RULES, PATH_RULES

EXCITATION = Schema('excitation', [
    Param('on_time_min', PAPER_ON_TIME_RANGE_S[0], 'shortest on-time drawn', unit='s', lo=CONTROL_ON_TIME_MIN_S,
          hi=FIRMWARE_ON_TIME_MAX_S, read_only=True),
    Param('on_time_max', PAPER_ON_TIME_RANGE_S[1], 'longest on-time drawn', unit='s', lo=CONTROL_ON_TIME_MIN_S,
          hi=FIRMWARE_ON_TIME_MAX_S, read_only=True),
    Param('seed', 0, 'seed of the on-times and of the suggested placements', lo=0, hi=2**31 - 1, read_only=True),
    Param('steps', 0, 'stop after this many commands; 0: no limit', lo=0, hi=10**7, read_only=True),
    Param('wall_margin', 0.08, 'hold and ask for a placement closer than this to a wall', unit='m', lo=0.0,
          hi=0.3, read_only=True),
    Param('max_episode_steps', 0, 'ask for a placement after this many steps of one episode; 0: only at the '
          'walls', lo=0, hi=10**6, read_only=True),
    Param('placement_move', 0.03, 'resume only once the robot is this far from where the hold began: it was '
          'put back', unit='m', lo=0.0, hi=1.0, read_only=True),
    Param('rest_speed', 0.02, 'and moves slower than this', unit='m/s', lo=0.0, hi=1.0, read_only=True),
    Param('placement_retry', 5.0, 'repeat the placement request this often while holding', unit='wall s',
          lo=0.1, hi=600.0, read_only=True),
], rules=[on_time_range_rule])

# the bag cut (bag_to_dataset) drops a step whose start state is older than 0.1 s at the command
SHELL_PARAMETERS = Schema('excitation_shell', [
    dataclasses.replace(p, default=0.1) if p.name == 'max_state_age' else p
    for p in SHELL if p.name != 'goal_tolerance' and (p.name in ODOMETRY_RULES or p.name not in PATH_RULES)])


class ExcitationPolicy:
    """Seeded random on-times with holds for placement; `clock` (wall s) paces the placement requests."""

    schema = EXCITATION

    def __init__(self, values=None, clock=time.monotonic):
        self.values = EXCITATION.check(values)
        self.clock = clock
        self.rng = np.random.default_rng(self.values['seed'])
        self.sent = 0                # commands so far
        self.in_episode = 0          # steps of the current episode
        self.episodes = 0
        self.holding_at = None       # position where the current hold began
        self.hold_reason = None
        self.last_request = -float('inf')
        self.placement = None        # (pose, why) not yet taken
        self.done = False

    def prepare(self, values):
        """`values` (EXCITATION Values, or a dict checked here; ValueError if bad) for apply()."""
        return EXCITATION.check(values)

    def apply(self, prepared):
        self.values = prepared

    def configure(self, changes):
        """Change some values (checked with the current ones; ValueError if bad, nothing changed)."""
        self.apply(self.prepare(EXCITATION.check(changes, base=self.values)))

    def reset(self):
        """Nothing is carried between steps but the episode count and the generator, which a reset keeps."""

    def step(self, state_si, path_si=None):
        v = self.values
        xy = np.asarray(state_si[:2], dtype=float)
        if self.holding_at is not None:
            placed = (np.hypot(*(xy - self.holding_at)) >= v['placement_move']
                      and not near_wall(xy, v['wall_margin'])
                      and np.hypot(*state_si[3:5]) <= v['rest_speed'])
            if not placed:
                return self._hold(None, 'waiting for the robot to be put back')
            self.holding_at = None
        elif near_wall(xy, v['wall_margin']):
            return self._hold(xy, 'near a wall')
        elif v['max_episode_steps'] and self.in_episode >= v['max_episode_steps']:
            return self._hold(xy, f'{self.in_episode} steps in this episode')
        if self.in_episode == 0:
            self.episodes += 1
        self.in_episode += 1
        self.sent += 1
        b, d = (float(x) for x in self.rng.uniform(v['on_time_min'], v['on_time_max'], size=2))
        self.done = bool(v['steps']) and self.sent >= v['steps']
        return Step(action=(b, d), diagnostics={'episode': self.episodes, 'episode_step': self.in_episode})

    def _hold(self, begins_at, why):
        """No command; a placement request when one is due. begins_at: where a new hold begins."""
        if begins_at is not None:
            self.holding_at, self.hold_reason, self.last_request = begins_at, why, -float('inf')
        self.in_episode = 0
        now = self.clock()
        if now - self.last_request >= self.values['placement_retry']:
            self.last_request = now
            pose = random_pose_away_from_walls(self.rng, self.values['wall_margin'])
            self.placement = (pose, why)
        return None

    def take_placement(self):
        """The placement request made since the last call, (pose (x, y, yaw) m, rad, why), or None."""
        request, self.placement = self.placement, None
        return request
