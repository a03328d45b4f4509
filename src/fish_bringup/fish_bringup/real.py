#!/usr/bin/env python3
"""Run the lab graph for one episode: overhead camera -> tracker_node -> controller -> bridge_node
-> radio -> robot, with path_publisher, each node its own process with one params YAML.

    python ros2_ws/run_real.py --controller gmpc --camera camera:0 --calibration cal.yaml --port /dev/ttyUSB0
    python ros2_ws/run_real.py --emulate --controller ilc --start on --out out/real

--emulate points the unchanged graph at an emulated robot: robot_emulator (the robot's firmware on
a pty, which bridge_node opens as its serial port, swimming the reference plant in real time) and
camera_emulator (the synthetic overhead camera rendering the plant's true state at 30 Hz on
image_raw, which tracker_node reads). The camera's calibration is done as in a lab: the lens from
rendered checkerboard views, then calibrate_camera on the corner markers (or --calibration FILE).

Writes into --out the same files as run_sim.py: summary.json, trajectory.csv, trajectory.png,
params.yaml, logs/<node>.log, and bag/ (recorder_node; the topics listed in the params file, not
the camera images; --no-record to skip); `report_run out/real/bag --settle-time 0.04` redraws it.
Time is the wall clock (no /clock). --start places the emulated robot; in the lab the robot
starts where it is (the option is only recorded).
DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set it; for
a camera PC and a control PC, set SUBNET and the same ROS_DOMAIN_ID on both (README).
"""

import argparse
import os
import sys
import time

import yaml

from . import launch as fish_launch
from .launch import CONTROLLERS, STARTS, add_recording, parse_set, parse_start, put_param
from .paths import params_file

LAB_NODES = ('tracker_node', 'bridge_node', 'path_publisher')
EMULATED_NODES = ('robot_emulator', 'camera_emulator')


def build_parser():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--controller', choices=sorted(CONTROLLERS), default='gmpc')
    ap.add_argument('--emulate', action='store_true', help='run against the emulated robot and camera')
    ap.add_argument('--start', type=parse_start, default=STARTS['above'], metavar='X,Y,YAW',
                    help='--emulate: start pose in m, m, rad, or above|on|below')
    ap.add_argument('--path', default='', metavar='FILE', help='CSV of x,y waypoints in m (default: paper\'s turn)')
    ap.add_argument('--out', default='out/real', metavar='DIR')
    ap.add_argument('--params', default=params_file('real'), help='base params YAML')
    ap.add_argument('--set', type=parse_set, action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help='override one parameter, e.g. gmpc_node.lookahead=0.02 (repeatable)')
    ap.add_argument('--camera', help='tracker_node source (lab), e.g. camera:0 or a video file')
    ap.add_argument('--calibration', help='calibration YAML for tracker_node (with --emulate: skip the set-up)')
    ap.add_argument('--port', help='bridge_node serial port (lab), e.g. /dev/ttyUSB0')
    ap.add_argument('--seed', type=int, default=None, help='--emulate: seed of the plant and camera noise')
    add_recording(ap)
    ap.add_argument('--max-steps', type=int, default=150, help='step budget of the episode')
    ap.add_argument('--timeout', type=float, default=600.0, help='wall-clock limit (s)')
    ap.add_argument('--stall-timeout', type=float, default=30.0,
                    help='give up when no step ends for this long (s)')
    ap.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: environment or 0)')
    ap.add_argument('--install', default=None, help='colcon install dir (default: sourced or ros2_ws/install)')
    ap.add_argument('--quiet', action='store_true', help='do not print the summary')
    return ap


def merged_params(args, calibration_file, link_path):
    with open(args.params) as f:
        params = yaml.safe_load(f) or {}
    controller = CONTROLLERS[args.controller][1]

    def put(node, name, value):
        put_param(params, node, name, value)

    # on fish/coil_cmd: bridge_node, this script's monitor and the recorder; the controller waits for them
    put(controller, 'min_command_subscribers', 2 + bool(args.record))
    if args.path:
        put('path_publisher', 'path_file', os.path.abspath(args.path))
    if calibration_file:
        put('tracker_node', 'calibration_file', os.path.abspath(calibration_file))
    if args.camera:
        put('tracker_node', 'source', args.camera)
    if args.port:
        put('bridge_node', 'port', args.port)
    if args.emulate:
        put('robot_emulator', 'link_path', link_path)
        put('robot_emulator', 'initial_pose', [float(v) for v in args.start])
        put('bridge_node', 'port', link_path)
        put('tracker_node', 'source', 'topic')
        if args.seed is not None:
            put('robot_emulator', 'seed', args.seed)
            put('camera_emulator', 'seed', args.seed)
    for node, name, value in args.set:
        put(node, name, value)
    keep = LAB_NODES + (controller,) + (EMULATED_NODES if args.emulate else ()) + (
        ('recorder_node',) if args.record else ())
    return {k: v for k, v in params.items() if k in keep}


def run(args):
    if args.path and not os.path.isfile(args.path):
        raise SystemExit(f'run_real.py: --path {args.path!r}: no such file')
    if args.calibration and not os.path.isfile(args.calibration):
        raise SystemExit(f'run_real.py: --calibration {args.calibration!r}: no such file')
    env = fish_launch.ros_env(args.install, args.domain_id)
    fish_launch.use_env_here(env)
    import rclpy

    from .monitor import EpisodeMonitor, show_exited_logs, wait_for_controller, wait_for_episode, write_outputs

    os.makedirs(args.out, exist_ok=True)
    out = os.path.abspath(args.out)
    calibration = args.calibration
    seed = args.seed if args.seed is not None else 0
    if args.emulate and not calibration:
        from fish_emulation.lens import emulated_calibration
        if not args.quiet:
            print('calibrating the emulated camera (lens from checkerboard views, then the corner markers) ...')
        calibration, _ = emulated_calibration(os.path.join(out, 'calibration'), seed=seed)
    params = merged_params(args, calibration, os.path.join(out, 'robot_link'))
    bag = fish_launch.prepare_bag(params, out, args.storage) if args.record else None
    if not params.get('tracker_node', {}).get('ros__parameters', {}).get('calibration_file'):
        raise SystemExit('run_real.py: tracker_node needs a calibration file: --calibration FILE (calibrate_camera)')
    params_file = os.path.join(out, 'params.yaml')
    with open(params_file, 'w') as f:
        yaml.safe_dump(params, f, sort_keys=False)
    package, executable = CONTROLLERS[args.controller]
    t0 = time.monotonic()
    rclpy.init(args=[])
    node = rclpy.create_node('run_real_monitor')
    try:
        monitor = EpisodeMonitor.for_controller(node, params[executable]['ros__parameters'], args.max_steps)
        graph = fish_launch.Graph(env, os.path.join(out, 'logs'), params_file)
        try:
            if bag:
                graph.start('fish_record', 'recorder_node')
            if args.emulate:
                emulator = graph.start('fish_emulation', 'robot_emulator')
                graph.start('fish_emulation', 'camera_emulator')
                # the bridge opens the emulator's pty: start it once the link exists, as a dongle would
                link = params['robot_emulator']['ros__parameters']['link_path']
                deadline = time.monotonic() + 120.0
                while not os.path.exists(link) and emulator.alive() and time.monotonic() < deadline:
                    time.sleep(0.05)
            graph.start('fish_tracker', 'tracker_node')
            graph.start('fish_bridge', 'bridge_node')
            graph.start('fish_gmpc', 'path_publisher')
            graph.start(package, executable)
            reason = wait_for_controller(node, monitor, graph, 120.0)
            if reason is None:
                reason = wait_for_episode(node, monitor, graph, args.timeout, args.stall_timeout)
            show_exited_logs(graph, reason)
        finally:
            # the controller first, then the bridge (its shutdown stop still reaches the robot), then the rest
            graph.stop(order=[(executable,), ('bridge_node',)])
        info = {'controller': args.controller, 'graph': 'emulated' if args.emulate else 'lab',
                'model': 'emulated plant' if args.emulate else 'robot', 'start': list(args.start),
                'path': args.path or 'paper_bezier', 'domain_id': env.get('ROS_DOMAIN_ID', '0'),
                'stop_seconds': {n.name: round(n.stop_seconds, 3) for n in graph.nodes},
                'exit_codes': {n.name: n.proc.returncode for n in graph.nodes}}
        if bag:
            info['bag'] = {'path': bag, 'messages': fish_launch.bag_counts(bag)}
        summary = write_outputs(out, monitor, info, time.monotonic() - t0,
                                f'{args.controller}, {info["graph"]} lab graph, start {tuple(args.start)}')
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return summary


def main(argv=None):
    return fish_launch.script_main('run_real.py', build_parser, run, argv)


if __name__ == '__main__':
    sys.exit(main())
