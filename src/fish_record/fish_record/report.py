"""report_run: the Fig.-6-style trajectory plot and the RMSE of any recorded run.

    report_run out/sim/bag [--out DIR] [--settle-time 0.0] [--goal-tolerance 0.025]

From the bag: the target path (fish/path), the commands as the robot ran them (fish/coil_sent,
else fish/coil_cmd), the odometry, and the reference points (fish/reference). The robot's position
after step k is the first odometry at or after the step's end: fish_core.episode.measure, the
measure run_sim.py's monitor applies to the same topics live, so the RMSE is the same as that run's
summary.json. Writes report.json and trajectory.png into --out (default: <bag>_report beside the bag).
A bag that cannot be read whole, or without a valid fish/path, command or odometry: one `[fatal] ...`
line, exit 2; --allow-partial reports on what is readable and says (and keeps in report.json,
'skipped') how much was not.
"""

import json
import os
import sys

import numpy as np

from fish_core import startup
from fish_core.episode import GOAL_TOLERANCE, SETTLE_TIME, STEP_END_TOLERANCE, measure
from fish_core.plot import plot_run
from fish_ros.msg_conv import MessageError, path_to_points, quaternion_to_yaw, stamp_to_ns

from .bag import BagError, BagReader, warn_read_losses
from .bag_dataset import inside, is_bag_like, number_option, read_bag, require_topic, resolve


def run_report(bag_path, settle_time=SETTLE_TIME, goal_tolerance=GOAL_TOLERANCE, odom_topic='fish/odom',
               tolerance=STEP_END_TOLERANCE, namespace=None, allow_partial=False):
    """(report dict, path (M, 3), trajectory (K+1, 6) incl. the start, references (R, 3)), all SI.
    A bag that could not be read whole raises BagIncomplete unless allow_partial; then the report's
    'skipped' says what was not read."""
    commands, odom_ns, states, info = read_bag(bag_path, odom_topic, namespace=namespace, allow_partial=allow_partial)
    path, references, refusal = None, [], None
    ns = '' if info['namespace'] == '/' else info['namespace']
    path_topic, reference_topic = resolve('fish/path', ns), resolve('fish/reference', ns)
    with BagReader(bag_path, allow_partial=allow_partial) as bag:
        present = bag.topics()
        require_topic(bag_path, present, path_topic, 'fish/path')
        topics = [path_topic]
        if reference_topic in present:
            require_topic(bag_path, present, reference_topic, 'fish/reference')
            topics.append(reference_topic)
        for m, msg in bag.decoded(topics):
            if m.topic == path_topic:
                try:
                    path = path_to_points(msg)   # the last valid path is the one followed
                except MessageError as e:
                    refusal = str(e)
            else:
                p = msg.pose
                references.append((stamp_to_ns(msg.header.stamp), p.position.x, p.position.y,
                                   quaternion_to_yaw(p.orientation)))
        loss = bag.loss
    if path is None:
        raise BagError(f'{bag_path}: no valid {path_topic} in the bag: nothing to measure against'
                       + (f' ({refusal})' if refusal else ''))
    skipped = '; '.join(s for s in (info['skipped'], '' if loss.complete else loss.describe('skipped')) if s)
    # a last step that had not ended when the recording stopped is not counted
    result = measure(commands, odom_ns, states, path, goal_tolerance, settle_time, tolerance)
    if result.start_state is None:
        raise BagError(f'{bag_path}: no odometry before the first command')
    report = dict(info, **result.summary(), commands=len(commands), duration_s=result.duration_s,
                  goal_tolerance_m=goal_tolerance, settle_time_s=settle_time, skipped=skipped)
    trajectory = np.vstack([result.start_state[None], result.positions])
    refs = np.array([r[1:] for r in sorted(references)]).reshape(-1, 3)
    return report, path, trajectory, refs


def main(argv=None):
    ap = startup.parser(__doc__)
    ap.add_argument('bag', help='rosbag2 directory of a recorded run')
    ap.add_argument('--out', default=None, help='output directory (default: <bag>_report)')
    ap.add_argument('--allow-partial', action='store_true',
                    help='report on what is readable of a damaged bag (and say how much was skipped) instead of '
                    'refusing it')
    ap.add_argument('--settle-time', type=number_option(0.0), default=SETTLE_TIME,
                    help='s added to b + d for the step end (lab: as the controller\'s settle_time)')
    ap.add_argument('--goal-tolerance', type=number_option(0.0, strict=True), default=GOAL_TOLERANCE,
                    help='path end reached within this (m)')
    ap.add_argument('--tolerance', type=number_option(0.0), default=STEP_END_TOLERANCE,
                    help='s an odometry may precede the step end (the controller\'s step_end_tolerance)')
    ap.add_argument('--odom-topic', default='fish/odom', help='relative: in the robot\'s namespace')
    ap.add_argument('--namespace', default=None, help='the robot\'s, for a bag of several (default: the only one)')
    ap.add_argument('--title', default=None)
    args = ap.parse_args(argv)
    out = args.out or os.path.abspath(args.bag).rstrip(os.sep) + '_report'
    if os.path.exists(out) and not os.path.isdir(out):
        return startup.fatal(f'--out {out} is a file, not a directory')
    if is_bag_like(args.bag) and inside(out, args.bag):
        return startup.fatal(f'--out {out} is inside the bag {args.bag}: write the report elsewhere')
    problem = startup.output_problem(os.path.join(out, 'report.json'), makes_folders=True)   # --out is made
    if problem:
        return startup.fatal(f'--out {out}: {problem}')
    try:
        report, path, trajectory, refs = run_report(args.bag, args.settle_time, args.goal_tolerance,
                                                    args.odom_topic, args.tolerance, args.namespace,
                                                    args.allow_partial)
    except BagError as e:
        return startup.fatal(e)
    warn_read_losses(args.bag, report)
    try:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, 'report.json'), 'w') as f:
            json.dump(report, f, indent=2)
        title = args.title or f'{os.path.basename(os.path.abspath(args.bag))}: RMSE {report["rmse_mm"]:.2f} mm'
        plot_run(os.path.join(out, 'trajectory.png'), path, trajectory, refs, title)
    except OSError as e:
        return startup.fatal(f'--out {out}: cannot write it ({e.strerror})')
    print(f'{report["steps"]} steps, RMSE {report["rmse_mm"]:.2f} mm (max {report["max_error_mm"]:.2f} mm), '
          f'path end {"reached" if report["reached_end"] else "not reached"}')
    print(f'wrote {os.path.join(out, "report.json")} and trajectory.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
