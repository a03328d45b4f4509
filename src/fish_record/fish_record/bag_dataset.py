"""Bag -> transition data set: (s_k, a_k, s_{k+1}) tuples in the robot coordinate from recorded runs.

    bag_to_dataset out/collect/bag [more bags ...] --out transitions.npz
    train_fdm --data transitions.npz --out fdm.pt

The commands are taken as the robot ran them: fish/coil_sent (bridge_node in the lab, fdm_sim_node
in simulation: stamped when sent, with the ack result), else fish/coil_cmd at the time the recorder
received it. Each command is cut against the odometry (any rate, e.g. a 30 Hz tracker) by the
planning rule (fish_core.episode.bracket, the same boundaries report_run and the start scripts
measure with): s_k is the last odometry stamped at or before the send time, s_{k+1} the first one
stamped at or after send time + b + d (+ settle_time). A step is dropped, and listed in the report
with the reason, when:

| reason            | meaning                                                               |
|-------------------|-----------------------------------------------------------------------|
| not_acked         | the bridge reported the command failed: the robot may not have run it |
| no_start_state    | no odometry before the command                                         |
| stale_start_state | the last odometry before the command is older than max_start_age       |
| no_end_state      | the bag ends before an odometry after the step end                     |
| late_end_state    | the first odometry after the step end is later than max_end_lag (track lost) |
| overlapped        | the next command was sent before this step ended                       |
| near_wall         | start or end closer than wall_margin to a wall (the wall took part)    |
| implausible       | speed or turn beyond max_speed / max_turn: a tracking glitch           |

A jump between one step's end and the next step's start (the robot was put back) starts a new
chained episode; it is counted, not dropped. Output: the fish_core.dataset format, with a report
(JSON) beside it.
"""

import argparse
import json
import math
import os
import sys
from dataclasses import asdict, dataclass

import numpy as np

from fish_core import dataset
from fish_core.episode import SETTLE_TIME, STEP_END_TOLERANCE, Command, bracket, seconds_to_ns
from fish_core.frames import relative_state, world_to_robot, wrap_angle
from fish_core.tank import near_wall
from fish_core.units import s_to_ms, state_si_to_paper
from fish_ros.msg_conv import MessageError, coil_command_to_on_times, coil_sent_to_commands, odometry_to_state

from .bag import BagError, BagReader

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


# --- reading a bag --------------------------------------------------------------------------------
def bag_namespace(path, topics, namespace=None):
    """The robot namespace the bag's fish/* topics are under ('' for the root, '/fish1' for a run with
    --namespace /fish1): the one given, or the only one recorded; BagError when several are and none is
    given."""
    if namespace is not None:
        return '/' + namespace.strip('/') if namespace.strip('/') else ''
    found = sorted({t[:-len('/fish/odom')] for t in topics if t.endswith('/fish/odom')})
    if len(found) > 1:
        raise BagError(f'{path}: robots under {", ".join(n or "/" for n in found)} in one bag: '
                       'give --namespace')
    return found[0] if found else ''


def resolve(name, namespace):
    """A topic name as recorded: relative names (fish/odom) in the robot's namespace, /absolute ones as they are."""
    return name if name.startswith('/') else f'{namespace}/{name}'


def read_bag(path, odom_topic='fish/odom', command_source='auto', namespace=None):
    """(commands, odom_ns, odom_states, info) from one bag. command_source: auto | sent | cmd; namespace:
    the robot's (default: the only one in the bag)."""
    with BagReader(path) as bag:
        topics = bag.topics()
        ns = bag_namespace(path, topics, namespace)
        odom_topic = resolve(odom_topic, ns)
        if odom_topic not in topics:
            raise BagError(f'{path}: no {odom_topic} in the bag (it has {sorted(topics)})')
        sent_topic = resolve('fish/coil_sent', ns)
        has_sent = topics.get(sent_topic, None) is not None and topics[sent_topic].count > 0
        if command_source == 'auto':
            command_source = 'sent' if has_sent else 'cmd'
        command_topic = sent_topic if command_source == 'sent' else resolve('fish/coil_cmd', ns)
        if command_topic not in topics:
            raise BagError(f'{path}: no {command_topic} in the bag (it has {sorted(topics)})')
        odom, commands, bad = [], [], 0
        for m, msg in bag.decoded([odom_topic, command_topic]):
            if m.topic == odom_topic:
                try:
                    odom.append(odometry_to_state(msg))
                except MessageError:
                    bad += 1
            elif command_source == 'sent':
                try:   # a command that never went out (rejected before sending) has no send time
                    commands += [c for c in coil_sent_to_commands(msg) if c.sent]
                except MessageError:
                    bad += 1
            else:
                try:
                    commands.append(Command(m.timestamp_ns, *coil_command_to_on_times(msg)))
                except MessageError:
                    bad += 1
    order = sorted(range(len(odom)), key=lambda n: odom[n][0])  # stable: ties keep arrival order
    odom_ns = np.array([odom[n][0] for n in order], dtype=np.int64)
    states = np.array([odom[n][1] for n in order], dtype=float).reshape(-1, 6)
    commands.sort(key=lambda c: c.sent_ns)
    info = {'bag': os.path.abspath(path), 'namespace': ns or '/', 'command_topic': command_topic,
            'odom_topic': odom_topic, 'odometry': len(odom_ns), 'undecodable': bad}
    return commands, odom_ns, states, info


def extract(paths, settings=CutSettings(), odom_topic='fish/odom', command_source='auto', namespace=None):
    """One data set from one or more bags (episodes numbered across them): (arrays, meta, report)."""
    parts, reports = [], []
    for path in paths:
        commands, odom_ns, states, info = read_bag(path, odom_topic, command_source, namespace)
        arrays, report = cut(commands, odom_ns, states, settings)
        reports.append(dict(info, **report))
        parts.append(arrays)
    offset, merged = 0, {k: [] for k in dataset.ARRAYS}
    for arrays in parts:
        for k in dataset.ARRAYS:
            merged[k].append(arrays[k] + (offset if k == 'episode' else 0))
        offset += int(arrays['episode'].max()) + 1 if len(arrays['episode']) else 0
    arrays = {k: np.concatenate(v) for k, v in merged.items()}
    summary = {'bags': reports, 'commands': sum(r['commands'] for r in reports),
               'tuples': int(len(arrays['state'])), 'dropped': sum(r['dropped'] for r in reports),
               'dropped_by_reason': {r: sum(x['dropped_by_reason'][r] for x in reports) for r in REASONS}}
    on_times = arrays['action']
    meta = {'source': 'rosbag2 recording (fish_record.bag_dataset)', 'bags': [r['bag'] for r in reports],
            'command_topics': sorted({r['command_topic'] for r in reports}), 'cut_settings': asdict(settings),
            'episodes': offset, 'dropped': summary['dropped'], 'dropped_by_reason': summary['dropped_by_reason'],
            'on_time_range_ms': [float(on_times.min()), float(on_times.max())] if len(on_times) else []}
    return arrays, meta, summary


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('bags', nargs='+', help='rosbag2 directories (mcap or sqlite3)')
    ap.add_argument('--out', required=True, help='data set file to write (.npz)')
    ap.add_argument('--report', default=None, help='report JSON (default: <out>.report.json)')
    ap.add_argument('--odom-topic', default='fish/odom', help='relative: in the robot\'s namespace')
    ap.add_argument('--namespace', default=None, help='the robot\'s, for bags of several (default: the only one)')
    ap.add_argument('--commands', choices=('auto', 'sent', 'cmd'), default='auto',
                    help='fish/coil_sent (as sent, stamped) or fish/coil_cmd (as received); auto: sent if recorded')
    d = CutSettings()
    for name, help_text in (('settle_time', 's added to b + d for the step end'),
                            ('tolerance', 's an odometry may precede the step end'),
                            ('max_start_age', 's'), ('max_end_lag', 's'), ('wall_margin', 'm'), ('tank_size', 'm'),
                            ('max_speed', 'm/s'), ('max_turn', 'rad per step')):
        ap.add_argument('--' + name.replace('_', '-'), type=float, default=getattr(d, name),
                        help=f'{help_text} (default {getattr(d, name):.4g})')
    args = ap.parse_args(argv)
    settings = CutSettings(**{k: getattr(args, k) for k in asdict(d) if hasattr(args, k)})
    try:
        arrays, meta, summary = extract(args.bags, settings, args.odom_topic, args.commands, args.namespace)
    except (BagError, ValueError) as e:
        print(f'bag_to_dataset: {e}', file=sys.stderr)
        return 2
    report_file = args.report or os.path.splitext(args.out)[0] + '.report.json'
    with open(report_file, 'w') as f:
        json.dump(summary, f, indent=1)
    reasons = ', '.join(f'{r} {n}' for r, n in summary['dropped_by_reason'].items() if n) or 'none'
    print(f'{summary["commands"]} commands -> {summary["tuples"]} tuples in {meta["episodes"]} episodes; '
          f'dropped {summary["dropped"]} ({reasons}); report {report_file}')
    if not summary['tuples']:
        print('bag_to_dataset: no usable step in the bag(s); nothing written', file=sys.stderr)
        return 1
    dataset.save(args.out, arrays, meta)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
