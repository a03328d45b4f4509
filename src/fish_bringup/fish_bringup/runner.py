"""The process manager, a small stand-in for `ros2 launch`: find node executables the way `ros2 run`
does, start a graph (fish_bringup.graphs) as separate processes with one params file, in its start
order, and stop it in its stop order. No rclpy here: what a node waits for is a callable the script
passes in (e.g. "the episode monitor hears the controller").

Executables are looked up as <prefix>/lib/<package>/<executable> for each prefix on
AMENT_PREFIX_PATH, which is what `ros2 run` does. When AMENT_PREFIX_PATH does not hold our packages
(this workspace not sourced), the colcon install next to this package is used: its prefixes are put on
AMENT_PREFIX_PATH and its site-packages on PYTHONPATH, the same as sourcing install/setup.bash.

DDS discovery stays on this machine unless the user chose otherwise:
ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST for every process started here, and with it
Fast DDS gets fastdds_localhost.xml (shared memory large enough for camera frames, UDP on
127.0.0.1 only) unless FASTRTPS_DEFAULT_PROFILES_FILE is set.
"""

import glob
import os
import signal
import subprocess
import time

from .paths import DEFAULT_INSTALL, FASTDDS_LOCALHOST


class LaunchError(RuntimeError):
    """The graph cannot be started (no install, no executable, a wait that failed)."""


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
    """One node as a child process (its own session, so a signal reaches only it); output to a log file."""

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


def stop_groups(names, order=(), last=()):
    """The groups a graph stops in, one after the other: the groups of `order` (only the names that
    are in `names`), then every name not in any group, together, then the names of `last`."""
    named = [[n for n in names if n in group] for group in order]
    grouped = {n for g in named for n in g}
    final = [n for n in names if n in last and n not in grouped]
    rest = [n for n in names if n not in grouped and n not in final]
    return [g for g in named + [rest, final] if g]


class Graph:
    """Context manager for a set of node processes: stops all of them on exit, whatever happened.
    Nodes named in stop_last (the recorder) stop after all others, so they miss nothing; `order`
    (groups of names) is the default stop order of stop(); `namespace` (e.g. '/fish2') places every
    node it starts there (`-r __ns:=/fish2`), so its relative topics, services and parameters do too."""

    def __init__(self, env, log_dir=None, params_file=None, stop_last=('recorder_node',), order=(), namespace=''):
        self.env, self.log_dir, self.params_file = env, log_dir, params_file
        self.namespace = namespace or ''     # every node started in it (-r __ns:=NS); '' = as built
        self.stop_last = tuple(stop_last)
        self.order = tuple(order)
        self.nodes = []
        if log_dir:
            os.makedirs(log_dir, exist_ok=True)

    @classmethod
    def for_spec(cls, spec, env, log_dir=None, params_file=None, namespace=''):
        """An empty Graph that stops in the order of a fish_bringup.graphs.GraphSpec."""
        return cls(env, log_dir, params_file, stop_last=spec.stop_last, order=spec.stop_order, namespace=namespace)

    def start(self, package, executable, ros_args=(), name=None):
        if self.namespace:
            ros_args = ['-r', f'__ns:={self.namespace}', *ros_args]
        node = NodeProcess(package, executable, self.env, self.params_file, ros_args, self.log_dir, name)
        self.nodes.append(node)
        return node

    def start_spec(self, spec, waits=None):
        """Start the nodes of `spec` in its order. A node with `after` set starts once
        waits[after](self) returned None (it returns why it failed otherwise, and nothing later starts).
        Returns None, or that reason."""
        waits = waits or {}
        for n in spec.nodes:
            if n.after:
                reason = waits[n.after](self)
                if reason is not None:
                    return reason
            self.start(n.package, n.executable, name=n.name)
        return None

    def dead(self):
        return [n for n in self.nodes if not n.alive()]

    def stop(self, timeout=5.0, order=None):
        """SIGINT the nodes, then SIGTERM, then SIGKILL any still alive; returns their exit codes.

        `order` (default: the graph's) lists groups of node names stopped one group after the other
        (e.g. the controller before the bridge, so the bridge's shutdown stop still reaches the
        robot); the nodes not named stop next, together, and the stop_last ones (the recorder) after
        them. Each node's time from SIGINT to exit is kept in stop_seconds."""
        by_name = {}
        for n in self.nodes:
            by_name.setdefault(n.name, []).append(n)
        groups = stop_groups(list(by_name), self.order if order is None else order, self.stop_last)
        for group in groups:
            self._stop_group([n for name in group for n in by_name[name]], timeout)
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
                time.sleep(0.005)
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
