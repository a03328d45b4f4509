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

import os
import sys
import time

from fish_core import startup

from . import cli
from .graphs import CONTROLLERS, graph_params, lab_graph, load_params, put_param
from .paths import params_file
from .runner import ros_env
from .session import run_episode, writing


def build_parser():
    ap = cli.parser(__doc__)
    cli.add_episode_options(ap, params_file('real'), '--emulate: start pose in m, m, rad, or above|on|below',
                            timeout=600.0, stall_timeout=30.0)
    ap.add_argument('--emulate', action='store_true', help='run against the emulated robot and camera')
    ap.add_argument('--camera', help='tracker_node source (lab), e.g. camera:0 or a video file')
    ap.add_argument('--calibration', help='calibration YAML for tracker_node (with --emulate: skip the set-up)')
    ap.add_argument('--port', help='bridge_node serial port (lab), e.g. /dev/ttyUSB0')
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=None,
                    help='--emulate: seed of the plant and camera noise')
    cli.add_graph_options(ap, 'out/real', 'gmpc_node.lookahead=0.02')
    return ap


def merged_params(args, spec, calibration_file, link_path):
    params = load_params(args.params)

    def put(node, name, value):
        put_param(params, node, name, value)

    # on fish/coil_cmd: bridge_node, this script's monitor and the recorder; graph_params adds one, the hold (the
    # monitor's gate, made once every subscription of the monitor is matched)
    put(CONTROLLERS[args.controller][1], 'min_command_subscribers', 2 + bool(args.record))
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
    return graph_params(spec, params, args.set)


def wait_for_file(path, timeout_s=120.0):
    """A wait for Graph.start_spec: None once `path` exists, else why not (a node exited, time-out)."""
    def wait(graph):
        deadline = time.monotonic() + timeout_s
        while not os.path.exists(path):
            if graph.dead() or time.monotonic() > deadline:
                return f'{path} did not appear (' + (', '.join(f'{n.name} exited' for n in graph.dead())
                                                     or f'{timeout_s:.0f} s') + ')'
            time.sleep(0.02)
        return None
    return wait


def check_start(args, spec):
    """startup.Fatal unless --start, and with --emulate the emulated robot's start after --params and --set, is
    one fdm_sim_node would take (fish_fdm_sim.walls.validate_start: finite, the centre inside the walls): checked
    before the emulated camera is calibrated (minutes) and before any node starts."""
    from fish_emulation.emulator import DRIVER, check_plant_start
    from fish_fdm_sim.walls import validate_start
    try:
        validate_start(args.start, (0.0, 0.0, 0.0))
    except ValueError as e:
        raise startup.Fatal(f'--start {",".join(f"{v:g}" for v in args.start)}: {e}') from None
    if not args.emulate:
        return
    given = merged_params(args, spec, None, '').get('robot_emulator', {}).get('ros__parameters', {})
    try:
        check_plant_start(DRIVER.check({k: v for k, v in given.items() if k in DRIVER.names()}))
    except ValueError as e:
        raise startup.Fatal(f'robot_emulator {e} (after --params and --set)') from None


def run(args):
    cli.check_files('run_real.py', path=args.path, calibration=args.calibration)
    spec = lab_graph(args.controller, args.emulate, args.record)
    cli.check_sets(spec, args.set)
    cli.check_sections('--params', args.params, spec)
    check_start(args, spec)
    env = ros_env(args.install, args.domain_id)
    out = os.path.abspath(args.out)
    with writing(out):
        os.makedirs(out, exist_ok=True)
    calibration = args.calibration
    if args.emulate and not calibration:
        from fish_emulation.lens import emulated_calibration
        if not args.quiet:
            print('calibrating the emulated camera (lens from checkerboard views, then the corner markers) ...')
        calibration, _ = emulated_calibration(os.path.join(out, 'calibration'),
                                              seed=args.seed if args.seed is not None else 0)
    link = os.path.join(out, 'robot_link')
    params = merged_params(args, spec, calibration, link)
    if not params.get('tracker_node', {}).get('ros__parameters', {}).get('calibration_file'):
        raise startup.Fatal('tracker_node needs a calibration file: --calibration FILE (calibrate_camera)')
    info = {'controller': args.controller, 'graph': spec.name,
            'model': 'emulated plant' if args.emulate else 'robot', 'start': list(args.start),
            'path': args.path or 'paper_bezier'}
    # the emulated robot's pty: the bridge opens it once it exists, as it would a dongle
    return run_episode('run_real.py', args, spec, params, info,
                       f'{args.controller}, {spec.name} lab graph, start {tuple(args.start)}', out,
                       waits={'link': wait_for_file(link)}, env=env)


def main(argv=None):
    return cli.script_main('run_real.py', build_parser, run, argv)


if __name__ == '__main__':
    sys.exit(main())
