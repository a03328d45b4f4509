"""A small stand-in for `ros2 launch`: find node executables the way `ros2 run` does, start them as
separate processes with a params file, and stop them all cleanly.

Executables are looked up as <prefix>/lib/<package>/<executable> for each prefix on
AMENT_PREFIX_PATH, which is what `ros2 run` does. When AMENT_PREFIX_PATH does not hold our packages
(this workspace not sourced), the colcon install next to this file is used: its prefixes are put on
AMENT_PREFIX_PATH and its site-packages on PYTHONPATH, the same as sourcing install/setup.bash.

DDS discovery stays on this machine unless the user chose otherwise:
ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST for every process started here, and with it
Fast DDS gets fastdds_localhost.xml (shared memory large enough for camera frames, UDP on
127.0.0.1 only) unless FASTRTPS_DEFAULT_PROFILES_FILE is set.
"""

import argparse
import glob
import math
import os
import signal
import subprocess
import sys
import time

from .paths import DEFAULT_INSTALL, FASTDDS_LOCALHOST

PACKAGES = ('fish_core', 'fish_fdm_sim', 'fish_gmpc', 'fish_ilc', 'fish_tracker', 'fish_bridge', 'fish_record')


CONTROLLERS = {'gmpc': ('fish_gmpc', 'gmpc_node'), 'ilc': ('fish_ilc', 'ilc_node')}
STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}  # Sec. 4.2


class LaunchError(RuntimeError):
    pass


# --- what the start scripts (run_sim.py, run_real.py) share ---------------------------------
def parse_start(text):
    """X,Y,YAW (m, m, rad) or one of the paper's starts: above, on, below."""
    if text in STARTS:
        return STARTS[text]
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'--start needs X,Y,YAW (m, m, rad) or one of {sorted(STARTS)}, '
                                         f'got {text!r}')
    return values


def parse_set(text):
    """NODE.PARAM=VALUE with VALUE in YAML syntax."""
    import yaml
    try:
        key, value = text.split('=', 1)
        node, param = key.split('.', 1)
        return node, param, yaml.safe_load(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'--set needs NODE.PARAM=VALUE, got {text!r}') from None


def script_main(name, build_parser, run, argv=None):
    """main() of a start script: parse, run, print the summary; exit 0 when the episode ended well."""
    import json
    args = build_parser().parse_args(argv)
    try:
        summary = run(args)
    except LaunchError as e:
        print(f'{name}: {e}', file=sys.stderr)
        return 2
    if not args.quiet:
        short = {k: v for k, v in summary.items() if k != 'solve_ms'}
        if summary['solve_ms']:
            short['solve_ms_median'] = sorted(summary['solve_ms'])[len(summary['solve_ms']) // 2]
        print(json.dumps(short, indent=2))
        print(f'wrote {os.path.join(args.out, "summary.json")} and trajectory.png')
    return 0 if summary['end_reason'] in ('reached_end', 'step_budget') else 1


def add_recording(ap):
    """The recording options both start scripts have."""
    ap.add_argument('--no-record', dest='record', action='store_false',
                    help='do not record the run (default: a rosbag2 bag in --out/bag, replaced on a rerun)')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default=None, help='bag storage (default: params)')


def prepare_bag(params, out_dir, storage=None):
    """Point recorder_node at <out_dir>/bag, removing the bag an earlier run left there (only a bag)."""
    import shutil
    path = os.path.join(os.path.abspath(out_dir), 'bag')
    if os.path.exists(path):
        names = os.listdir(path) if os.path.isdir(path) else []
        if not all(n == 'metadata.yaml' or n.endswith(('.mcap', '.db3', '.db3-shm', '.db3-wal')) for n in names):
            raise LaunchError(f'{path} exists and is not a bag: move it away')
        shutil.rmtree(path)
    put_param(params, 'recorder_node', 'output', path)
    if storage:
        put_param(params, 'recorder_node', 'storage', storage)
    return path


def bag_counts(path):
    """{topic: message count} of a closed bag (its metadata); {} if it cannot be read."""
    from fish_record.bag import BagError, BagReader
    try:
        with BagReader(path) as bag:
            return {t: i.count for t, i in sorted(bag.topics().items())}
    except BagError as e:
        print(f'warning: {e}', file=sys.stderr)
        return {}


def put_param(params, node, name, value):
    """Set one parameter in a params-file dict ({node: {'ros__parameters': {...}}})."""
    params.setdefault(node, {}).setdefault('ros__parameters', {})[name] = value


def install_prefixes(install_dir):
    """Package prefixes of a colcon install (isolated or merged layout)."""
    if not os.path.isdir(install_dir):
        return []
    layout_file = os.path.join(install_dir, '.colcon_install_layout')
    if os.path.exists(layout_file) and open(layout_file).read().strip() == 'merged':
        return [install_dir]
    return sorted(p for p in glob.glob(os.path.join(install_dir, '*'))
                  if os.path.isdir(os.path.join(p, 'share', 'ament_index')))


def _has_packages(prefixes):
    marker = os.path.join('share', 'ament_index', 'resource_index', 'packages', 'fish_core')
    return any(os.path.exists(os.path.join(p, marker)) for p in prefixes)


def ros_env(install_dir=None, domain_id=None, base=None):
    """Environment for nodes: our install on AMENT_PREFIX_PATH/PYTHONPATH, discovery on loopback."""
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST':
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', FASTDDS_LOCALHOST)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env['PYTHONUNBUFFERED'] = '1'
    current = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    if install_dir is None and _has_packages(current):
        return env
    prefixes = install_prefixes(install_dir or DEFAULT_INSTALL)
    if not _has_packages(prefixes):
        raise LaunchError(f'no built workspace at {install_dir or DEFAULT_INSTALL}: run `make build` '
                          '(or source a workspace that has the fish_* packages)')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes + current)
    site = [s for p in prefixes for s in glob.glob(os.path.join(p, 'lib', 'python3*', 'site-packages'))]
    env['PYTHONPATH'] = os.pathsep.join(site + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
    return env


def use_env_here(env):
    """Give this process's own rclpy (the episode monitor) the graph's domain and DDS settings."""
    for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_DOMAIN_ID', 'AMENT_PREFIX_PATH'):
        if k in env:
            os.environ[k] = env[k]


def find_executable(package, executable, env):
    """<prefix>/lib/<package>/<executable> on AMENT_PREFIX_PATH, as `ros2 run` resolves it."""
    for prefix in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        candidate = os.path.join(prefix, 'lib', package, executable)
        if prefix and os.access(candidate, os.X_OK):
            return candidate
    raise LaunchError(f'executable {executable!r} of package {package!r} not found on AMENT_PREFIX_PATH')


class NodeProcess:
    """One node as a child process; its output goes to a log file."""

    def __init__(self, package, executable, env, params_file=None, ros_args=(), log_dir=None, name=None):
        self.name = name or executable
        cmd = [find_executable(package, executable, env), '--ros-args']
        if params_file:
            cmd += ['--params-file', params_file]
        cmd += list(ros_args)
        self.cmd = cmd
        self.log_path = os.path.join(log_dir, f'{self.name}.log') if log_dir else None
        out = open(self.log_path, 'wb') if self.log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        self.stop_seconds = None
        if self.log_path:
            out.close()

    def alive(self):
        return self.proc.poll() is None

    def log_tail(self, lines=20):
        if not self.log_path or not os.path.exists(self.log_path):
            return ''
        with open(self.log_path, errors='replace') as f:
            return ''.join(f.readlines()[-lines:])

    def signal(self, sig):
        if self.alive():
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass


class Graph:
    """Context manager for a set of node processes: stops all of them on exit, whatever happened.
    Nodes named in stop_last (the recorder) stop after all others, so they miss nothing."""

    def __init__(self, env, log_dir=None, params_file=None, stop_last=('recorder_node',)):
        self.env, self.log_dir, self.params_file = env, log_dir, params_file
        self.stop_last = tuple(stop_last)
        self.nodes = []
        if log_dir:
            os.makedirs(log_dir, exist_ok=True)

    def start(self, package, executable, ros_args=(), name=None):
        node = NodeProcess(package, executable, self.env, self.params_file, ros_args, self.log_dir, name)
        self.nodes.append(node)
        return node

    def dead(self):
        return [n for n in self.nodes if not n.alive()]

    def stop(self, timeout=5.0, order=()):
        """SIGINT the nodes, then SIGTERM, then SIGKILL any still alive; returns their exit codes.

        `order` lists groups of node names stopped one group after the other (e.g. the controller
        before the bridge, so the bridge's shutdown stop still reaches the robot); the nodes not
        named stop next, together, and the stop_last ones (the recorder) after them. Each node's
        time from SIGINT to exit is kept in stop_seconds."""
        named = [[n for n in self.nodes if n.name in group] for group in order]
        last = [n for n in self.nodes if n.name in self.stop_last and not any(n in g for g in named)]
        rest = [n for n in self.nodes if not any(n in g for g in named) and n not in last]
        for group in [g for g in named + [rest, last] if g]:
            self._stop_group(group, timeout)
        return {n.name: n.proc.returncode for n in self.nodes}

    def _stop_group(self, group, timeout):
        t0 = time.monotonic()
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            for n in group:
                n.signal(sig)
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and any(n.alive() for n in group):
                for n in group:
                    if not n.alive() and n.stop_seconds is None:
                        n.stop_seconds = time.monotonic() - t0
                time.sleep(0.01)
            if not any(n.alive() for n in group):
                break
        for n in group:
            if n.stop_seconds is None:
                n.stop_seconds = time.monotonic() - t0

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False
