#!/usr/bin/env python3
"""The data-collection chain of Sec. 4.1 on recorded topics: collect, record, extract, train, evaluate.

    python ros2_ws/run_collect.py --steps 300 --seed 0 --out out/collect

1. collect: excitation_node (random on-times, seeded) drives fdm_sim_node on the reference plant;
   near a wall it asks for the robot to be put back (initialpose, which fdm_sim_node obeys);
   recorder_node records everything into --out/bag.
2. extract: bag_to_dataset cuts the bag at the command boundaries into transitions.npz, with a
   report of the dropped and suspicious steps (transitions.report.json).
3. train: the FDM trainer (Table 1) on the extracted tuples -> fdm.pt.
4. evaluate: its validation error next to the FDM shipped in fish_core (trained on the data set
   collect_dataset generates directly from the plant), and both models on each other's held-out
   tuples; written to evaluation.json.

--bags skips step 1 and extracts from bags recorded elsewhere (e.g. in the lab: run excitation_node
with tracker_node and bridge_node and record with recorder_node).
DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set it.
"""

import argparse
import json
import os
import sys
import time

from fish_core import startup
from fish_core.limits import PAPER_ON_TIME_RANGE_S, check_on_time_range

from . import cli
from .graphs import collect_graph, graph_params, put_param
from .runner import Graph, LaunchError, ros_env, use_env_here
from .session import prepare_bag, write_params


def on_time_range(text):
    try:
        lo, hi = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'--on-time-range needs MIN,MAX in s, got {text!r}') from None
    try:
        return check_on_time_range(lo, hi, names=('MIN', 'MAX'))
    except ValueError as e:
        raise argparse.ArgumentTypeError(f'--on-time-range {text!r}: {e}') from None


def build_parser():
    ap = cli.parser(__doc__)
    ap.add_argument('--steps', type=startup.number(int, lo=1), default=300, help='commands of the collection session')
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=0,
                    help='seed of the on-times, placements and plant noise')
    ap.add_argument('--on-time-range', type=on_time_range, default=PAPER_ON_TIME_RANGE_S, metavar='MIN,MAX',
                    help='on-times in s (Sec. 4.1; default %s,%s)' % PAPER_ON_TIME_RANGE_S)
    ap.add_argument('--bags', nargs='+', default=None, help='extract from these bags instead of collecting')
    ap.add_argument('--epochs', type=startup.number(int, lo=1), default=100, help='FDM training epochs (Table 1: 100)')
    ap.add_argument('--timeout', type=startup.number(above=0.0), default=1800.0,
                    help='wall-clock limit of the collection (s)')
    cli.add_graph_options(ap, 'out/collect', 'excitation_node.wall_margin=0.1', 'no progress bars')
    return ap


def collect_params(args):
    lo, hi = args.on_time_range
    params = {}
    for node, name, value in (
            ('excitation_node', 'on_time_min', lo), ('excitation_node', 'on_time_max', hi),
            ('excitation_node', 'seed', args.seed), ('excitation_node', 'steps', args.steps),
            ('excitation_node', 'wall_margin', 0.08), ('excitation_node', 'max_episode_steps', 60),
            ('excitation_node', 'min_command_subscribers', 2),   # the simulation and the recorder
            ('excitation_node', 'use_sim_time', True),
            ('fdm_sim_node', 'model', 'plant'), ('fdm_sim_node', 'seed', args.seed),
            ('fdm_sim_node', 'initial_pose', [0.3, 0.3, 0.0]),
            ('fdm_sim_node', 'min_subscribers', 2),
            ('fdm_sim_node', 'min_sent_subscribers', 2),   # the recorder and this script's monitor: it counts the steps
            ('recorder_node', 'use_sim_time', True)):
        put_param(params, node, name, value)
    return graph_params(collect_graph(), params, args.set)


def collect(args, env):
    """Run the collection graph until excitation_node has sent --steps commands; returns the bag path."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from tqdm import tqdm

    params = collect_params(args)
    bag = prepare_bag(params, args.out)
    params_file = write_params(params, args.out)
    spec = collect_graph()
    rclpy.init(args=[])
    node = rclpy.create_node('run_collect_monitor', namespace=args.namespace)
    sent = []
    node.create_subscription(DiagnosticArray, 'fish/coil_sent', lambda m: sent.extend(m.status),
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    bar = tqdm(total=args.steps, desc='collecting', unit='step', disable=args.quiet)
    try:
        with Graph.for_spec(spec, env, os.path.join(args.out, 'logs'), params_file, args.namespace) as graph:
            graph.start_spec(spec)
            t0 = last = time.monotonic()
            while len(sent) < args.steps:
                rclpy.spin_once(node, timeout_sec=0.05)
                if len(sent) > bar.n:
                    bar.update(len(sent) - bar.n)
                    last = time.monotonic()
                dead = graph.dead()
                if dead:
                    logs = '\n'.join(f'--- {n.name} ---\n{n.log_tail()}' for n in dead)
                    raise LaunchError(f'{", ".join(n.name for n in dead)} exited during the collection\n{logs}')
                if time.monotonic() - t0 > args.timeout or time.monotonic() - last > 120.0:
                    raise LaunchError(f'collection stalled or timed out after {len(sent)} of {args.steps} steps '
                                      f'(logs in {os.path.join(args.out, "logs")})')
            bar.update(len(sent) - bar.n)
            time.sleep(0.5)  # the last step's end state reaches the recorder
    finally:
        bar.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return bag


def evaluate(data_file, model_file):
    """Validation errors of the bag-trained FDM and the shipped one, own splits and crossed."""
    from fish_core import assets, dataset, fdm
    from fish_core.fdm_train import evaluate as eval_model
    from fish_core.fdm_train import split

    def held_out(data, meta_model):   # the tuples the model was validated on when it was trained
        return split(data, meta_model.get('val_fraction', 0.2), meta_model.get('seed', 0))[1]

    bag_data, _ = dataset.load(data_file)
    direct_data, _ = dataset.load(assets.shipped(assets.DATASET))
    bag_model, direct_model = fdm.load(model_file), fdm.load(assets.shipped(assets.FDM))
    out = {}
    for name, model in (('bag', bag_model), ('direct', direct_model)):
        out[name] = {'tuples_trained_on': model.meta.get('n_train'), 'val_mse': model.meta.get('val_mse'),
                     'val_baseline_mse': model.meta.get('val_baseline_mse'), 'val_rmse': model.meta.get('val_rmse')}
        for which, data, owner in (('on_bag_held_out', bag_data, bag_model.meta),
                                   ('on_direct_held_out', direct_data, direct_model.meta)):
            mse, rmse = eval_model(model, **held_out(data, owner))
            out[name][which] = {'mse': mse, 'rmse': rmse}
    out['val_mse_ratio'] = out['bag']['val_mse'] / out['direct']['val_mse']
    out['cross_mse_ratio_on_direct'] = (out['bag']['on_direct_held_out']['mse']
                                        / out['direct']['on_direct_held_out']['mse'])
    out['within_20_percent'] = bool(out['val_mse_ratio'] <= 1.2)
    return out


def run(args):
    env = ros_env(args.install, args.domain_id)
    use_env_here(env)
    from fish_core import dataset
    from fish_core.fdm_train import train
    from fish_record.bag import BagError
    from fish_record.bag_dataset import extract

    os.makedirs(args.out, exist_ok=True)
    bags = args.bags or [collect(args, env)]
    try:
        arrays, meta, summary = extract(bags)
    except BagError as e:
        raise LaunchError(str(e)) from None
    data_file = os.path.join(args.out, 'transitions.npz')
    with open(os.path.join(args.out, 'transitions.report.json'), 'w') as f:
        json.dump(summary, f, indent=1)
    if not summary['tuples']:
        raise LaunchError('no usable step in the bag(s)')
    dataset.save(data_file, arrays, meta)
    reasons = ', '.join(f'{r} {n}' for r, n in summary['dropped_by_reason'].items() if n) or 'none'
    print(f'{summary["commands"]} commands -> {summary["tuples"]} tuples in {meta["episodes"]} episodes; '
          f'dropped {summary["dropped"]} ({reasons})')
    try:
        model, report = train(arrays, epochs=args.epochs, seed=args.seed, progress=not args.quiet)
    except ValueError as e:          # too few tuples to train and validate on
        raise LaunchError(f'{data_file}: {e}') from None
    report['datasets'] = [{'file': 'transitions.npz', 'sha256': dataset.file_sha256(data_file),
                           'count': summary['tuples'], 'bags': meta['bags']}]
    model_file = os.path.join(args.out, 'fdm.pt')
    model.save(model_file, report)
    evaluation = evaluate(data_file, model_file)
    evaluation.update({'steps': args.steps, 'seed': args.seed, 'commands': summary['commands'],
                       'tuples': summary['tuples'], 'dropped_by_reason': summary['dropped_by_reason']})
    with open(os.path.join(args.out, 'evaluation.json'), 'w') as f:
        json.dump(evaluation, f, indent=1)
    print(f'validation MSE (standardised): FDM from the bag {evaluation["bag"]["val_mse"]:.4f}, shipped FDM '
          f'(direct data set) {evaluation["direct"]["val_mse"]:.4f}: ratio {evaluation["val_mse_ratio"]:.2f}; '
          f'on the shipped FDM\'s held-out tuples: ratio {evaluation["cross_mse_ratio_on_direct"]:.2f}')
    print(f'wrote {data_file}, {model_file} and evaluation.json in {args.out}')
    return evaluation


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        cli.check_sets(collect_graph(), args.set)
        run(args)
    except startup.Fatal as e:
        return startup.fatal(f'run_collect.py: {e}')
    except LaunchError as e:
        first, _, rest = str(e).partition('\n')
        return startup.fatal(f'run_collect.py: {first}', details=rest)
    return 0


if __name__ == '__main__':
    sys.exit(main())
