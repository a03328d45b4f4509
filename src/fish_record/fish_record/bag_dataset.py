"""Bag -> transition data set: (s_k, a_k, s_{k+1}) tuples in the robot coordinate from recorded runs.

    bag_to_dataset out/collect/bag [more bags ...] --out transitions.npz
    train_fdm --data transitions.npz --out fdm.pt

The commands are taken as the robot ran them: fish/coil_sent (bridge_node in the lab, fdm_sim_node
in simulation: stamped when sent, with the ack result), else fish/coil_cmd at the time the recorder
received it. Each command is cut against the odometry (any rate, e.g. a 30 Hz tracker) by
fish_core.transitions.cut (the live learner's cut too) with the planning rule (fish_core.episode.bracket,
the same boundaries report_run and the start scripts measure with): s_k is the last odometry stamped at
or before the send time, s_{k+1} the first one stamped at or after send time + b + d (+ settle_time). A
step is dropped, and listed in the report with the reason, when:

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

A bag that cannot be read whole (a damaged chunk, a truncated or missing file, messages that do not
deserialize: fish_record.bag.ReadLoss), a needed topic missing, of another type or without one
valid message, the same bag twice, an existing --out or report (without --force), a non-finite or
out-of-range option: one `[fatal] ...` line, exit 2, nothing written. --allow-partial uses what is
readable, prints how much was skipped and keeps it in the data set's meta ('skipped'). Every step
dropped: exit 1, the report written, no data set.
"""

import argparse
import json
import math
import os
import sys
from collections import Counter
from dataclasses import asdict

import numpy as np

from fish_core import dataset, startup
from fish_core.episode import Command
from fish_core.transitions import REASONS, CutSettings, cut
from fish_ros.msg_conv import MessageError, coil_command_to_on_times, coil_sent_to_commands, odometry_to_state

from .bag import BagError, BagReader, warn_read_losses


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


# the type each topic the tools read must have (relative names: in the robot's namespace)
TOPIC_TYPES = {'fish/odom': 'nav_msgs/msg/Odometry', 'fish/coil_cmd': 'std_msgs/msg/Float64MultiArray',
               'fish/coil_sent': 'diagnostic_msgs/msg/DiagnosticArray', 'fish/path': 'nav_msgs/msg/Path',
               'fish/reference': 'geometry_msgs/msg/PoseStamped'}


def require_topic(path, topics, topic, kind):
    """BagError unless `topic` is in the bag with the type `kind` (a TOPIC_TYPES key) needs."""
    if topic not in topics:
        raise BagError(f'{path}: no {topic} in the bag (it has {sorted(topics)})')
    want = TOPIC_TYPES[kind]
    if topics[topic].msgtype != want:
        raise BagError(f'{path}: {topic} is recorded as {topics[topic].msgtype}, not {want}')


def read_bag(path, odom_topic='fish/odom', command_source='auto', namespace=None, allow_partial=False):
    """(commands, odom_ns, odom_states, info) from one bag. command_source: auto | sent | cmd; namespace:
    the robot's (default: the only one in the bag). A bag that could not be read whole raises
    BagIncomplete (a BagError) unless allow_partial; then info['loss'] says what was skipped.
    Messages the validation refuses (fish_core.validation) are counted in info['refused']."""
    with BagReader(path, allow_partial=allow_partial) as bag:
        topics = bag.topics()
        ns = bag_namespace(path, topics, namespace)
        odom_topic = resolve(odom_topic, ns)
        require_topic(path, topics, odom_topic, 'fish/odom')
        sent_topic = resolve('fish/coil_sent', ns)
        has_sent = topics.get(sent_topic, None) is not None and topics[sent_topic].count > 0
        if command_source == 'auto':
            command_source = 'sent' if has_sent else 'cmd'
        command_topic = sent_topic if command_source == 'sent' else resolve('fish/coil_cmd', ns)
        require_topic(path, topics, command_topic, 'fish/coil_sent' if command_source == 'sent' else 'fish/coil_cmd')
        odom, commands, refused, first_refusal, received = [], [], Counter(), {}, Counter()
        for m, msg in bag.decoded([odom_topic, command_topic]):
            received[m.topic] += 1
            try:
                if m.topic == odom_topic:
                    odom.append(odometry_to_state(msg))
                elif command_source == 'sent':
                    # a command that never went out (rejected before sending) has no send time
                    commands += [c for c in coil_sent_to_commands(msg) if c.sent]
                else:
                    commands.append(Command(m.timestamp_ns, *coil_command_to_on_times(msg)))
            except MessageError as e:
                refused[m.topic] += 1
                first_refusal.setdefault(m.topic, str(e))
        loss = bag.loss
    for topic in (odom_topic, command_topic):
        if not received[topic]:
            listed = topics[topic].count
            why = (f' could be read (the bag lists {listed}): {loss.describe()}' if listed
                   else ' (it was recorded empty)')
            raise BagError(f'{path}: no message on {topic}{why}')
    if not odom:
        raise BagError(f'{path}: none of the {received[odom_topic]} messages on {odom_topic} is a valid '
                       f'odometry ({first_refusal.get(odom_topic)})')
    if not commands:
        raise BagError(f'{path}: no command in the {received[command_topic]} messages on {command_topic}'
                       + (f' ({first_refusal[command_topic]})' if command_topic in first_refusal else ''))
    order = sorted(range(len(odom)), key=lambda n: odom[n][0])  # stable: ties keep arrival order
    odom_ns = np.array([odom[n][0] for n in order], dtype=np.int64)
    states = np.array([odom[n][1] for n in order], dtype=float).reshape(-1, 6)
    commands.sort(key=lambda c: c.sent_ns)
    info = {'bag': os.path.abspath(path), 'namespace': ns or '/', 'command_topic': command_topic,
            'odom_topic': odom_topic, 'odometry': len(odom_ns), 'refused': dict(refused),
            'first_refusal': first_refusal, 'loss': loss.as_dict(),
            'skipped': '' if loss.complete and not loss.notes else loss.describe('skipped')}
    return commands, odom_ns, states, info


def extract(paths, settings=CutSettings(), odom_topic='fish/odom', command_source='auto', namespace=None,
            allow_partial=False):
    """One data set from one or more bags (episodes numbered across them): (arrays, meta, report).
    allow_partial: a bag that could not be read whole gives what was readable (its report entry and
    meta['skipped'] say what was not) instead of BagIncomplete."""
    parts, reports = [], []
    seen = {}
    for path in paths:
        try:
            real = os.path.realpath(path)
        except ValueError as e:     # an embedded NUL byte
            raise BagError(f'{path!r}: not a path ({e})') from None
        if real in seen:
            raise BagError(f'{path}: given twice (as {seen[real]} too): its steps would be counted twice')
        seen[real] = path
        commands, odom_ns, states, info = read_bag(path, odom_topic, command_source, namespace, allow_partial)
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
    skipped = {r['bag']: r['skipped'] for r in reports if r['skipped']}
    if skipped:
        meta['skipped'] = skipped
    return arrays, meta, summary


def number_option(lo, strict=False):
    """argparse type: a finite float >= lo (> lo if strict)."""
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
        if not math.isfinite(value) or value < lo or (strict and value == lo):
            raise argparse.ArgumentTypeError(f'{text!r}: must be a finite number {">" if strict else ">="} {lo:g}')
        return value
    return parse


CUT_OPTIONS = (('settle_time', 's added to b + d for the step end', 0.0, False),
               ('tolerance', 's an odometry may precede the step end', 0.0, False),
               ('max_start_age', 's', 0.0, True), ('max_end_lag', 's', 0.0, True), ('wall_margin', 'm', 0.0, False),
               ('tank_size', 'm', 0.0, True), ('max_speed', 'm/s', 0.0, True), ('max_turn', 'rad per step', 0.0, True))


def is_bag_like(folder):
    """A directory with metadata.yaml or a storage file in it."""
    try:
        return os.path.isdir(folder) and any(n == 'metadata.yaml' or n.endswith(('.mcap', '.db3'))
                                             for n in os.listdir(folder))
    except (OSError, ValueError):
        return False


def inside(path, folder):
    """Whether path is folder or lies in it (symlinks resolved)."""
    path, folder = os.path.realpath(path), os.path.realpath(folder)
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def output_refusal(path, force, what, bags=()):
    """Why `path` cannot be written (None if it can): it is in one of the bags read, exists (without
    force), is a directory, or its folder cannot be written."""
    for bag in bags:
        if is_bag_like(bag) and inside(path, bag):
            return f'{what} {path} is inside the bag {bag}: write it elsewhere'
    if os.path.isdir(path):
        return f'{what} {path} is a directory'
    if os.path.lexists(path) and not force:
        return f'{what} {path} exists already; --force replaces it'
    problem = startup.output_problem(path, makes_folders=True)     # its folder is made
    return f'{what} {path}: {problem}' if problem else None


def write_atomically(path, write):
    """write(tmp) then rename over path: an existing file is replaced only by a complete one."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f'{path}.{os.getpid()}.tmp'
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def main(argv=None):
    ap = startup.parser(__doc__)
    ap.add_argument('bags', nargs='+', help='rosbag2 directories (mcap or sqlite3)')
    ap.add_argument('--out', required=True, help='data set file to write (.npz); never replaced without --force')
    ap.add_argument('--report', default=None, help='report JSON (default: <out>.report.json)')
    ap.add_argument('--force', action='store_true', help='replace an existing --out and report')
    ap.add_argument('--allow-partial', action='store_true',
                    help='use what is readable of a damaged bag (and say how much was skipped) instead of refusing it')
    ap.add_argument('--odom-topic', default='fish/odom', help='relative: in the robot\'s namespace')
    ap.add_argument('--namespace', default=None, help='the robot\'s, for bags of several (default: the only one)')
    ap.add_argument('--commands', choices=('auto', 'sent', 'cmd'), default='auto',
                    help='fish/coil_sent (as sent, stamped) or fish/coil_cmd (as received); auto: sent if recorded')
    d = CutSettings()
    for name, help_text, lo, strict in CUT_OPTIONS:
        ap.add_argument('--' + name.replace('_', '-'), type=number_option(lo, strict), default=getattr(d, name),
                        help=f'{help_text} (default {getattr(d, name):.4g})')
    args = ap.parse_args(argv)
    settings = CutSettings(**{k: getattr(args, k) for k in asdict(d) if hasattr(args, k)})
    report_file = args.report or os.path.splitext(args.out)[0] + '.report.json'
    refusal = (output_refusal(args.out, args.force, '--out', args.bags)
               or output_refusal(report_file, args.force, 'report', args.bags)
               or (f'--out and the report are the same file, {args.out}'
                   if os.path.abspath(args.out) == os.path.abspath(report_file) else None))
    if refusal:
        return startup.fatal(refusal)
    try:
        arrays, meta, summary = extract(args.bags, settings, args.odom_topic, args.commands, args.namespace,
                                        args.allow_partial)
    except (BagError, ValueError) as e:
        return startup.fatal(e)
    for r in summary['bags']:
        warn_read_losses(r['bag'], r)
    try:
        write_atomically(report_file, lambda tmp: _write_json(tmp, summary))
    except OSError as e:
        return startup.fatal(f'report {report_file}: cannot write it ({e.strerror})')
    reasons = ', '.join(f'{r} {n}' for r, n in summary['dropped_by_reason'].items() if n) or 'none'
    print(f'{summary["commands"]} commands -> {summary["tuples"]} tuples in {meta["episodes"]} episodes; '
          f'dropped {summary["dropped"]} ({reasons}); report {report_file}')
    if not summary['tuples']:
        print('bag_to_dataset: no usable step in the bag(s) (every step dropped, reasons in the report); '
              'nothing written', file=sys.stderr)
        return 1
    try:
        write_atomically(args.out, lambda tmp: dataset.save(tmp, arrays, meta))
    except OSError as e:
        return startup.fatal(f'--out {args.out}: cannot write it ({e.strerror})')
    print(f'wrote {args.out}')
    return 0


def _write_json(path, data):
    with open(path, 'w') as f:
        json.dump(data, f, indent=1)


if __name__ == '__main__':
    sys.exit(main())
