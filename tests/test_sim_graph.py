"""Topic-level tests of the simulation graph: every node its own process, own ROS domain,
discovery on loopback only, bounded in time."""

import json
import math
import os
import subprocess
import sys
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_SIM = os.path.join(ROOT, 'ros2_ws', 'run_sim.py')
pytestmark = pytest.mark.integration

# gmpc_node's default fast mode (the faithful N = 1000 runs are `make results`), look-ahead 20 mm,
# within one step's reach of this robot (docs/results.md).
FAST_GMPC = ['--set', 'gmpc_node.mode=fast', '--set', 'gmpc_node.lookahead=0.02']


def run_sim(tmp_path, colcon_install, domain_id, *extra, timeout=300):
    out = tmp_path / 'run'
    cmd = [sys.executable, RUN_SIM, '--install', colcon_install, '--domain-id', str(domain_id),
           '--out', str(out), '--stall-timeout', '30', '--timeout', str(timeout - 30), '--quiet', *extra]
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    return r, out


def test_sim_graph_reaches_the_path_end_from_above(tmp_path, colcon_install, domain_id):
    r, out = run_sim(tmp_path, colcon_install, domain_id, '--start', 'above', '--model', 'fdm', *FAST_GMPC)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['reached_end'] and summary['end_reason'] == 'reached_end'
    assert summary['rmse_mm'] <= 15.0
    assert summary['steps'] == len(summary['solve_ms']) > 10
    assert summary['sim_s'] > 0.4 * summary['steps']  # each step lasts b + d >= 0.4 s of sim time
    assert (out / 'trajectory.png').stat().st_size > 10_000
    rows = (out / 'trajectory.csv').read_text().strip().splitlines()
    assert len(rows) == summary['steps'] + 2  # header, start, one row per step
    for name in ('fdm_sim_node', 'gmpc_node', 'path_publisher'):
        assert 'Traceback' not in (out / 'logs' / f'{name}.log').read_text()


def test_real_time_factor_paces_the_plant(tmp_path, colcon_install, domain_id):
    """On the plant, paced at 2x real time: sim time runs at most twice as fast as the wall clock."""
    t0 = time.monotonic()
    r, out = run_sim(tmp_path, colcon_install, domain_id, '--model', 'plant', '--max-steps', '3',
                     '--real-time-factor', '2.0', '--set', 'gmpc_node.iterations=10')
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['end_reason'] == 'step_budget' and summary['steps'] == 3
    assert summary['sim_s'] > 1.2            # three steps of >= 0.4 s
    assert wall > summary['sim_s'] / 2.0


def test_run_sim_rejects_bad_arguments(tmp_path, colcon_install, domain_id):
    r, _ = run_sim(tmp_path, colcon_install, domain_id, '--start', '0.1,nan,0', timeout=60)
    assert r.returncode == 2 and '--start' in r.stderr
    r, _ = run_sim(tmp_path, colcon_install, domain_id, '--path', str(tmp_path / 'missing.csv'), timeout=60)
    assert r.returncode != 0 and 'no such file' in r.stderr


class Probe:
    """An in-test node speaking to a lone gmpc_node: publishes path and odometry, records replies."""

    def __init__(self, env):
        os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('probe', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.path_pub = self.node.create_publisher(Path, 'fish/path', latched)
        self.odom_pub = self.node.create_publisher(Odometry, 'fish/odom', reliable)
        self.commands, self.errors, self.solves = [], [], []
        self.node.create_subscription(Float64MultiArray, 'fish/coil_cmd', lambda m: self.commands.append(list(m.data)),
                                      reliable)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, reliable)

    def on_diag(self, msg):
        self.errors += [s.message for s in msg.status if s.level == s.ERROR]
        self.solves += [(ord(s.level), s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status
                        if any(kv.key == 'solve_ms' for kv in s.values)]

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
            if until is not None and until():
                return True
        return False

    def wait_for_gmpc(self):
        assert self.spin(30, lambda: self.node.count_subscribers('/fish/odom') > 0
                         and self.node.count_publishers('/diagnostics') > 0)
        self.spin(1.0)  # let the endpoints match

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


@pytest.fixture
def lone_gmpc(tmp_path, ros_env, request):
    """gmpc_node alone with the parameters of the test's `gmpc_params` mark, and a Probe."""
    import fish_launch
    mark = request.node.get_closest_marker('gmpc_params')
    values = mark.args[0] if mark else {'iterations': 5}
    params = tmp_path / 'p.yaml'
    params.write_text('gmpc_node:\n  ros__parameters:\n' + ''.join(f'    {k}: {v}\n' for k, v in values.items()))
    probe = Probe(ros_env)
    with fish_launch.Graph(ros_env, str(tmp_path / 'logs'), str(params)) as graph:
        graph.start('fish_gmpc', 'gmpc_node')
        probe.wait_for_gmpc()
        yield probe, graph
    probe.close()


def odometry(x=0.1, y=0.45, yaw=0.0):
    from fish_core.msg_conv import make_odometry
    return make_odometry(0, (x, y, yaw), (0.0, 0.0, 0.0))


def test_malformed_path_or_nan_state_gets_an_error_and_no_command(lone_gmpc):
    from nav_msgs.msg import Path

    from fish_core.msg_conv import make_path
    from fish_core.path import bezier_path
    probe, graph = lone_gmpc
    # an empty path
    probe.path_pub.publish(Path())
    assert probe.spin(10, lambda: any('rejected path' in e for e in probe.errors))
    probe.odom_pub.publish(odometry())
    probe.spin(2.0)
    # a path with NaN
    bad = bezier_path()
    bad[5, 1] = math.nan
    probe.path_pub.publish(make_path(bad))
    assert probe.spin(10, lambda: sum('rejected path' in e for e in probe.errors) >= 2)
    probe.odom_pub.publish(odometry())
    probe.spin(2.0)
    assert probe.commands == []
    # a valid path but a NaN state
    probe.path_pub.publish(make_path(bezier_path()))
    probe.spin(1.0)
    probe.odom_pub.publish(odometry(y=math.nan))
    assert probe.spin(10, lambda: any('rejected odometry' in e for e in probe.errors))
    probe.spin(2.0)
    assert probe.commands == []
    # and a valid state now gets a command: the checks above could have failed
    probe.odom_pub.publish(odometry())
    assert probe.spin(30, lambda: len(probe.commands) == 1)
    b, d = probe.commands[0]
    assert 0.2 <= b <= 0.9 and 0.2 <= d <= 0.9
    assert not graph.dead()


@pytest.mark.gmpc_params({'mode': 'fast'})
def test_diagnostics_report_each_solve(lone_gmpc):
    from fish_core.msg_conv import make_path
    from fish_core.path import bezier_path
    probe, _ = lone_gmpc
    probe.path_pub.publish(make_path(bezier_path()))
    probe.spin(1.0)
    probe.odom_pub.publish(odometry())
    assert probe.spin(30, lambda: probe.solves)
    level, message, values = probe.solves[0]
    assert values['mode'] == 'fast' and int(values['iterations']) > 0 and float(values['cost']) > 0
    assert float(values['solve_ms']) < 1000 * sum(float(v) for v in values['on_time_s'].split(','))
    assert level == 0 and message == 'solved'


@pytest.mark.gmpc_params({'mode': 'faithful', 'iterations': 300, 'on_time_min': 0.2, 'on_time_max': 0.25})
def test_a_solve_longer_than_its_step_is_reported(lone_gmpc):
    """Faithful with 300 iterations takes ~2 s here; the step it plans lasts at most 0.5 s."""
    from fish_core.msg_conv import make_path
    from fish_core.path import bezier_path
    probe, _ = lone_gmpc
    probe.path_pub.publish(make_path(bezier_path()))
    probe.spin(1.0)
    probe.odom_pub.publish(odometry())
    assert probe.spin(60, lambda: probe.solves)
    level, message, values = probe.solves[0]
    assert level == 1 and message == 'solve overran the step'  # WARN
    assert float(values['solve_ms']) > 500 and len(probe.commands) == 1
