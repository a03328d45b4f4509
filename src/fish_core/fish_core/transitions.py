"""Transitions (s_k, a_k, s_{k+1}) cut from commands and odometry by the planning rule. No ROS here.

One cut for every place that makes tuples: bag_to_dataset (fish_record.bag_dataset: recorded runs, its
docstring has the table of reasons a step is dropped) and the live learner (fish_core.adaptation:
the messages streaming past while the robot swims). s_k is the last odometry stamped at or before the
send time, s_{k+1} the first one stamped at or after send time + b + d (+ settle_time): the boundaries
of fish_core.episode.bracket, which the episode measure and the controllers' planning rule use too.
"""

import math
from dataclasses import asdict, dataclass

import numpy as np

from . import dataset
from .episode import SETTLE_TIME, STEP_END_TOLERANCE, bracket, seconds_to_ns
from .frames import relative_state, world_to_robot, wrap_angle
from .tank import near_wall
from .units import s_to_ms, state_si_to_paper

REASONS = ('not_acked', 'no_start_state', 'stale_start_state', 'no_end_state', 'late_end_state', 'overlapped',
           'near_wall', 'implausible')


@dataclass
class CutSettings:
    settle_time: float = SETTLE_TIME         # s added to b + d before the step end (radio + firmware delay)
    tolerance: float = STEP_END_TOLERANCE    # s: odometry this much before the step end still counts
    max_start_age: float = 0.1     # s
    max_end_lag: float = 0.1       # s
    wall_margin: float = 0.03      # m (the plant's body radius is 25 mm)
    tank_size: float = 0.6         # m
    max_speed: float = 0.3         # m/s, mean over the step and measured
    max_turn: float = math.pi / 2  # rad per step
    placement_jump: float = 0.01   # m between a step's end and the next start: a new episode


def cut(commands, odom_ns, odom_states, settings=CutSettings()):
    """Cut commands against odometry. odom_ns (M,) sorted (ties in arrival order), odom_states (M, 6)
    world states in SI. Returns (arrays for fish_core.dataset.save, report dict)."""
    odom_ns = np.asarray(odom_ns, dtype=np.int64)
    odom_states = np.asarray(odom_states, dtype=float).reshape(-1, 6)
    if np.any(np.diff(odom_ns) < 0):
        raise ValueError('odometry stamps must be sorted')
    s = settings
    tol = seconds_to_ns(s.tolerance)
    rows = {k: [] for k in dataset.ARRAYS}
    dropped = []
    episode, last_end_index, placements = -1, None, 0
    for k, c in enumerate(commands):
        i, j, end_ns = bracket(c, odom_ns, s.settle_time, s.tolerance)
        reason, detail = None, ''
        if not c.acked:
            reason = 'not_acked'
        elif i < 0:
            reason = 'no_start_state'
        elif c.sent_ns - odom_ns[i] > s.max_start_age * 1e9:
            reason, detail = 'stale_start_state', f'{(c.sent_ns - odom_ns[i]) * 1e-6:.0f} ms old'
        elif j >= len(odom_ns):
            reason = 'no_end_state'
        elif odom_ns[j] - end_ns > s.max_end_lag * 1e9:
            reason, detail = 'late_end_state', f'{(odom_ns[j] - end_ns) * 1e-6:.0f} ms after the step end'
        elif k + 1 < len(commands) and commands[k + 1].sent_ns < end_ns - tol:
            reason = 'overlapped'
        if reason is None:
            start, end = odom_states[i], odom_states[j]
            step_s = (odom_ns[j] - odom_ns[i]) * 1e-9
            travel = math.hypot(*(end[:2] - start[:2]))
            turn = abs(wrap_angle(float(end[2] - start[2])))
            if near_wall(start[:2], s.wall_margin, s.tank_size) or near_wall(end[:2], s.wall_margin, s.tank_size):
                reason = 'near_wall'
            elif (travel > s.max_speed * max(step_s, 1e-3) or turn > s.max_turn
                  or max(math.hypot(*start[3:5]), math.hypot(*end[3:5])) > s.max_speed):
                reason, detail = 'implausible', f'{travel * 1e3:.0f} mm, {math.degrees(turn):.0f} deg in {step_s:.2f} s'
        if reason is not None:
            dropped.append({'command': k, 'sent_ns': int(c.sent_ns), 'reason': reason, 'detail': detail})
            last_end_index = None
            continue
        if last_end_index is None or (i != last_end_index and math.hypot(
                *(odom_states[i][:2] - odom_states[last_end_index][:2])) > s.placement_jump):
            placements += last_end_index is not None
            episode += 1
        last_end_index = j
        world, next_world = state_si_to_paper(start), state_si_to_paper(end)
        for key, v in (('state', world_to_robot(world)), ('action', s_to_ms(np.array([c.left_s, c.right_s]))),
                       ('next_state', relative_state(world, next_world)), ('world_state', world),
                       ('next_world_state', next_world), ('duration_ms', (odom_ns[j] - c.sent_ns) * 1e-6),
                       ('episode', episode)):
            rows[key].append(v)
    arrays = {k: np.array(v, dtype=float if k != 'episode' else int) for k, v in rows.items()}
    if not rows['state']:
        arrays = {k: np.zeros((0,) + dataset._SHAPES[k]) for k in dataset.ARRAYS}
    by_reason = {r: sum(d['reason'] == r for d in dropped) for r in REASONS}
    report = {'commands': len(commands), 'tuples': len(rows['state']), 'dropped': len(dropped),
              'dropped_by_reason': by_reason, 'episodes': episode + 1, 'placements': placements,
              'settings': asdict(s), 'dropped_steps': dropped}
    return arrays, report
