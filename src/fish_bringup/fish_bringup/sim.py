#!/usr/bin/env python3
"""Run the simulation graph for one episode: path_publisher, fdm_sim_node and a controller, each
its own process with one params YAML, then stop them all and write the results.

    python ros2_ws/run_sim.py --controller gmpc --model fdm --start 0.10,0.45,0 --out out/sim

Writes into --out: summary.json, trajectory.csv, trajectory.png (drawn like the paper's Fig. 6),
params.yaml (the merged parameters the nodes ran with), logs/<node>.log, and bag/: a rosbag2 bag
of every topic (mcap; recorder_node, --no-record to skip), which `report_run out/sim/bag` turns
into the same plot and RMSE. Files of an earlier run in --out are replaced.
DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set it.
"""

import os
import sys

from fish_core import assets, startup
from fish_fdm_sim.plant import DEFAULT_ROBOT, DISTURBANCES, ROBOTS

from . import cli
from .graphs import CONTROLLERS, graph_params, load_params, put_param, sim_graph
from .paths import params_file
from .session import run_episode


def build_parser():
    ap = cli.parser(__doc__)
    cli.add_episode_options(ap, params_file('sim'), "start pose in m, m, rad, or above|on|below (the paper's "
                            'three starts)', timeout=3600.0, stall_timeout=120.0)
    ap.add_argument('--model', choices=('fdm', 'plant'), default='fdm',
                    help='robot stand-in: the learned FDM (paper) or the reference plant')
    ap.add_argument('--robot', choices=tuple(ROBOTS), default=None,
                    help='robot variant (src/fish_fdm_sim/PLANT.md): the simulation runs its plant or its FDM and '
                         "gmpc_node plans with its FDM (the ILC has none); default: the params file's "
                         f'({DEFAULT_ROBOT})')
    ap.add_argument('--disturbance', type=disturbance_names, default=None, metavar='NAME[,NAME]',
                    help=f'with --model plant: disturbances on, at their documented magnitudes (src/fish_fdm_sim/'
                         f'PLANT.md, Disturbances): {", ".join(DISTURBANCES)}')
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=None,
                    help='plant noise seed (default: params file)')
    ap.add_argument('--real-time-factor', type=startup.number(lo=0.0), default=None,
                    help='0: fast as possible; 1: live')
    cli.add_graph_options(ap, 'out/sim', 'gmpc_node.iterations=100')
    return ap


def disturbance_names(text):
    """argparse type of --disturbance: comma-separated names of fish_fdm_sim.plant.DISTURBANCES."""
    import argparse
    names = [n.strip() for n in text.split(',') if n.strip()]
    unknown = [n for n in names if n not in DISTURBANCES]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f'--disturbance {text!r}: names among {", ".join(DISTURBANCES)}, '
                                         'comma-separated')
    return names


def merged_params(args, spec):
    params = load_params(args.params)

    def put(node, name, value):
        put_param(params, node, name, value)

    put('fdm_sim_node', 'model', args.model)
    if args.robot is not None:
        put('fdm_sim_node', 'robot', args.robot)
        put('gmpc_node', 'fdm_file', robot_fdm_file(args.robot))
    # on fish/odom and fish/coil_cmd: the controller or the simulation, this script's monitor, the recorder
    listeners = 2 + bool(args.record)
    put('fdm_sim_node', 'min_subscribers', listeners)
    # on fish/coil_sent (the step boundaries): this script's monitor and the recorder
    put('fdm_sim_node', 'min_sent_subscribers', 1 + bool(args.record))
    put(CONTROLLERS[args.controller][1], 'min_command_subscribers', listeners)
    put('fdm_sim_node', 'initial_pose', [float(v) for v in args.start])
    if args.disturbance:
        put('fdm_sim_node', 'disturbances', args.disturbance)
    if args.seed is not None:
        put('fdm_sim_node', 'seed', args.seed)
    if args.real_time_factor is not None:
        put('fdm_sim_node', 'real_time_factor', float(args.real_time_factor))
    if args.path:
        put('path_publisher', 'path_file', os.path.abspath(args.path))
    return graph_params(spec, params, args.set)


def robot_fdm_file(robot):
    """gmpc_node's fdm_file for a robot variant: '' (the shipped default) or the variant's shipped FDM."""
    return '' if robot == DEFAULT_ROBOT else assets.shipped(assets.fdm_for(robot))


def run(args):
    cli.check_files('run_sim.py', path=args.path)
    spec = sim_graph(args.controller, args.record)
    cli.check_sets(spec, args.set)
    cli.check_sections('--params', args.params, spec)
    if args.disturbance and args.model != 'plant':
        raise startup.Fatal('--disturbance needs --model plant: the learned FDM is the undisturbed robot')
    info = {'controller': args.controller, 'model': args.model, 'robot': args.robot or DEFAULT_ROBOT,
            'disturbances': args.disturbance or [], 'start': list(args.start),
            'path': args.path or 'paper_bezier'}
    return run_episode('run_sim.py', args, spec, merged_params(args, spec), info,
                       f'{args.controller} on {args.model}, start {tuple(args.start)}', args.out)


def main(argv=None):
    return cli.script_main('run_sim.py', build_parser, run, argv)


if __name__ == '__main__':
    sys.exit(main())
