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

import argparse
import os
import sys
import time

import yaml

from . import launch as fish_launch
from .launch import CONTROLLERS, STARTS, add_recording, parse_set, parse_start, put_param
from .paths import params_file


def build_parser():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--controller', choices=sorted(CONTROLLERS), default='gmpc')
    ap.add_argument('--model', choices=('fdm', 'plant'), default='fdm',
                    help='robot stand-in: the learned FDM (paper) or the reference plant')
    ap.add_argument('--start', type=parse_start, default=STARTS['above'], metavar='X,Y,YAW',
                    help='start pose in m, m, rad, or above|on|below (the paper\'s three starts)')
    ap.add_argument('--path', default='', metavar='FILE', help='CSV of x,y waypoints in m (default: paper\'s turn)')
    ap.add_argument('--out', default='out/sim', metavar='DIR')
    ap.add_argument('--params', default=params_file('sim'), help='base params YAML')
    ap.add_argument('--set', type=parse_set, action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='override one parameter, e.g. gmpc_node.iterations=100 (repeatable)')
    add_recording(ap)
    ap.add_argument('--max-steps', type=int, default=150, help='step budget of the episode')
    ap.add_argument('--seed', type=int, default=None, help='plant noise seed (default: params file)')
    ap.add_argument('--real-time-factor', type=float, default=None, help='0: fast as possible; 1: live')
    ap.add_argument('--timeout', type=float, default=3600.0, help='wall-clock limit (s)')
    ap.add_argument('--stall-timeout', type=float, default=120.0,
                    help='give up when nothing moves for this long (wall s)')
    ap.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: environment or 0)')
    ap.add_argument('--install', default=None, help='colcon install dir (default: sourced or ros2_ws/install)')
    ap.add_argument('--quiet', action='store_true', help='do not print the summary')
    return ap


def merged_params(args):
    with open(args.params) as f:
        params = yaml.safe_load(f) or {}
    controller_node = CONTROLLERS[args.controller][1]

    def put(node, name, value):
        put_param(params, node, name, value)

    put('fdm_sim_node', 'model', args.model)
    # on fish/odom and fish/coil_cmd: the controller or the simulation, this script's monitor, the recorder
    listeners = 2 + bool(args.record)
    put('fdm_sim_node', 'min_subscribers', listeners)
    # on fish/coil_sent (the step boundaries): this script's monitor and the recorder
    put('fdm_sim_node', 'min_sent_subscribers', 1 + bool(args.record))
    put(controller_node, 'min_command_subscribers', listeners)
    put('fdm_sim_node', 'initial_pose', [float(v) for v in args.start])
    if args.seed is not None:
        put('fdm_sim_node', 'seed', args.seed)
    if args.real_time_factor is not None:
        put('fdm_sim_node', 'real_time_factor', float(args.real_time_factor))
    if args.path:
        put('path_publisher', 'path_file', os.path.abspath(args.path))
    for node, name, value in args.set:
        put(node, name, value)
    keep = ('fdm_sim_node', 'path_publisher', controller_node) + (('recorder_node',) if args.record else ())
    return {k: v for k, v in params.items() if k in keep}


def run(args):
    if args.path and not os.path.isfile(args.path):
        raise SystemExit(f'run_sim.py: --path {args.path!r}: no such file')
    env = fish_launch.ros_env(args.install, args.domain_id)
    fish_launch.use_env_here(env)
    import rclpy

    from .monitor import EpisodeMonitor, show_exited_logs, wait_for_controller, wait_for_episode, write_outputs

    os.makedirs(args.out, exist_ok=True)
    params = merged_params(args)
    bag = fish_launch.prepare_bag(params, args.out, args.storage) if args.record else None
    params_file = os.path.abspath(os.path.join(args.out, 'params.yaml'))
    with open(params_file, 'w') as f:
        yaml.safe_dump(params, f, sort_keys=False)
    package, executable = CONTROLLERS[args.controller]
    t0 = time.monotonic()
    rclpy.init(args=[])
    node = rclpy.create_node('run_sim_monitor')
    try:
        monitor = EpisodeMonitor.for_controller(node, params[executable]['ros__parameters'], args.max_steps)
        with fish_launch.Graph(env, os.path.join(args.out, 'logs'), params_file) as graph:
            if bag:
                graph.start('fish_record', 'recorder_node')
            graph.start('fish_gmpc', 'path_publisher')
            graph.start(package, executable)
            # the simulation starts last, once this monitor hears the controller, so no step is missed
            reason = wait_for_controller(node, monitor, graph, 60.0)
            if reason is None:
                graph.start('fish_fdm_sim', 'fdm_sim_node')
                reason = wait_for_episode(node, monitor, graph, args.timeout, args.stall_timeout)
            show_exited_logs(graph, reason)
        info = {'controller': args.controller, 'model': args.model, 'start': list(args.start),
                'path': args.path or 'paper_bezier', 'domain_id': env.get('ROS_DOMAIN_ID', '0')}
        if bag:
            info['bag'] = {'path': bag, 'messages': fish_launch.bag_counts(bag)}
        summary = write_outputs(args.out, monitor, info, time.monotonic() - t0,
                                f'{args.controller} on {args.model}, start {tuple(args.start)}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return summary


def main(argv=None):
    return fish_launch.script_main('run_sim.py', build_parser, run, argv)


if __name__ == '__main__':
    sys.exit(main())
