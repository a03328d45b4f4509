"""Topic-level tests of the lab graph (tracker_node -> controller -> bridge_node) against the emulated
robot (robot_emulator on a pty + camera_emulator on image_raw). Real time: each test is bounded,
on its own ROS domain, discovery on loopback only."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml
from ros_probe import RosProbe, stamp_ns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_REAL = os.path.join(ROOT, 'ros2_ws', 'run_real.py')
pytestmark = pytest.mark.integration


@pytest.fixture(scope='session')
def emulated_calibration(tmp_path_factory, colcon_install):
    """The emulated camera calibrated once per session, as a lab would (lens, then corner markers)."""
    import fish_launch
    fish_launch.use_env_here(fish_launch.ros_env(colcon_install))
    from fish_tracker.lens import emulated_calibration as calibrate
    path, info = calibrate(str(tmp_path_factory.mktemp('calibration')), seed=0)
    assert info['views_used'] >= 10 and info['rms_px'] < 0.5
    return path


def orphans(marker):
    """Processes whose command line mentions `marker` (a test's own folder)."""
    out = subprocess.run(['ps', '-eo', 'pid,args'], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines()[1:] if marker in line and 'ps -eo' not in line]


def test_emulated_lab_graph_with_gmpc_reaches_the_path_end(tmp_path, colcon_install, domain_id,
                                                          emulated_calibration):
    out = tmp_path / 'run'
    cmd = [sys.executable, RUN_REAL, '--emulate', '--controller', 'gmpc', '--start', 'on', '--out', str(out),
           '--install', colcon_install, '--domain-id', str(domain_id), '--calibration', emulated_calibration,
           '--set', 'gmpc_node.lookahead=0.02', '--timeout', '200', '--quiet']
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=260,
                       env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'))
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['graph'] == 'emulated' and summary['reached_end']
    # on the plant simulation this start gives ~1 mm; the tracker's delay and noise may double it
    assert summary['rmse_mm'] < 3.0
    assert summary['steps'] == len(summary['solve_ms']) > 20
    # every node stopped on SIGINT, cleanly and within 2 s, and nothing is left behind
    assert set(summary['exit_codes'].values()) == {0}, summary['exit_codes']
    assert max(summary['stop_seconds'].values()) < 2.0, summary['stop_seconds']
    assert orphans(str(tmp_path)) == []
    for log in (out / 'logs').iterdir():
        assert 'Traceback' not in log.read_text(), log.name
    # the run was recorded: every command, and what the bridge sent, and the bag alone gives the result
    from fish_record.report import run_report
    counts = summary['bag']['messages']
    assert counts['/fish/coil_cmd'] == summary['steps'] and counts['/fish/path'] == 1
    assert counts['/fish/coil_sent'] >= summary['steps'] and counts['/fish/odom'] > 10 * summary['steps']
    report, *_ = run_report(str(out / 'bag'), settle_time=0.04)
    assert report['command_topic'] == '/fish/coil_sent' and report['steps'] == summary['steps']
    assert report['reached_end']
    assert report['rmse_mm'] == pytest.approx(summary['rmse_mm'], abs=0.3)
    print('bag report', report['rmse_mm'], 'monitor', summary['rmse_mm'])


class LabProbe(RosProbe):
    """Watches the lab graph: commands, what the bridge sent, the tracker's odometry."""

    def __init__(self, env):
        super().__init__(env, 'lab_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        self.Trigger = Trigger
        self.commands, self.sent, self.odom = [], [], []
        self.node.create_subscription(Float64MultiArray, 'fish/coil_cmd',
                                      lambda m: self.commands.append((time.monotonic(), list(m.data))), self.reliable)
        self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, self.reliable)
        self.node.create_subscription(Odometry, 'fish/odom',
                                      lambda m: self.odom.append((time.monotonic(), stamp_ns(m.header))),
                                      self.reliable)
        self.occlude = self.node.create_client(Trigger, '/camera_emulator/occlude')

    def on_sent(self, msg):
        for s in msg.status:
            self.sent.append((time.monotonic(), {kv.key: kv.value for kv in s.values}))

    def stops(self):
        return [(t, v) for t, v in self.sent if v.get('kind') == 'stop']


@pytest.fixture
def lab(tmp_path, ros_env, emulated_calibration):
    """start(controller, **sets) -> (probe, graph): the emulated lab graph as separate processes."""
    sys.path.insert(0, os.path.join(ROOT, 'ros2_ws'))
    import run_real

    import fish_launch
    started = []

    def start(controller='ilc', *sets):
        args = run_real.build_parser().parse_args(
            ['--emulate', '--controller', controller, '--start', 'on', '--calibration', emulated_calibration,
             *[x for s in sets for x in ('--set', s)]])
        params = run_real.merged_params(args, emulated_calibration, str(tmp_path / 'robot_link'))
        package, executable = fish_launch.CONTROLLERS[controller]
        params[executable]['ros__parameters']['min_command_subscribers'] = 2   # the bridge and the probe
        params_file = tmp_path / 'params.yaml'
        params_file.write_text(yaml.safe_dump(params))
        probe = LabProbe(ros_env)
        graph = fish_launch.Graph(ros_env, str(tmp_path / 'logs'), str(params_file))
        started.append((probe, graph))
        for pkg, exe in (('fish_bridge', 'robot_emulator'), ('fish_tracker', 'camera_emulator'),
                         ('fish_tracker', 'tracker_node'), ('fish_bridge', 'bridge_node'),
                         ('fish_gmpc', 'path_publisher'), (package, executable)):
            graph.start(pkg, exe)
        return probe, graph

    yield start
    for probe, graph in started:
        graph.stop(order=[('gmpc_node', 'ilc_node'), ('bridge_node',)])
        probe.close()


def test_controller_killed_mid_run_the_bridge_watchdog_stops_the_robot(lab):
    probe, graph = lab('ilc')
    assert probe.spin(90, lambda: len(probe.commands) >= 4), 'the loop did not start'
    controller = next(n for n in graph.nodes if n.name == 'ilc_node')
    controller.signal(signal.SIGKILL)
    killed = time.monotonic()
    assert probe.spin(10, lambda: probe.stops()), 'no stop reached the robot'
    t_stop, stop = probe.stops()[0]
    assert stop['stop_reason'] == 'watchdog' and stop['result'] == 'acked'
    assert t_stop > killed
    # timed with the bridge's own clock (the probe may read its queue late on a loaded machine): the
    # stop goes out watchdog_period (2.0 s) - watchdog_lead (0.025 s) after the last command came in
    commands = [v for _, v in probe.sent if v.get('kind') == 'command']
    assert commands, 'no command outcome seen'
    silence = (int(stop['submitted_ns']) - int(commands[-1]['submitted_ns'])) * 1e-9
    assert 1.9 < silence < 2.0 + 0.3, silence
    assert controller.proc.poll() == -signal.SIGKILL
    assert all(n.alive() for n in graph.nodes if n.name != 'ilc_node')


def test_tracker_losing_the_robot_the_controller_holds_and_recovers(lab):
    probe, graph = lab('ilc', 'camera_emulator.occlusion_duration=2.5')
    assert probe.spin(90, lambda: len(probe.commands) >= 4), 'the loop did not start'
    assert probe.occlude.wait_for_service(timeout_sec=10)
    future = probe.occlude.call_async(probe.Trigger.Request())
    assert probe.spin(5, future.done) and future.result().success
    hidden_at = time.monotonic()
    n_before = len(probe.commands)
    probe.spin(2.5)                                  # the robot is out of sight
    gap_odom = [t for t, _ in probe.odom if hidden_at + 0.8 < t < hidden_at + 2.4]
    assert gap_odom == [], 'tracker_node published a pose while the robot was hidden'
    # the controller held: at most the step already planned when the robot vanished was commanded
    assert len(probe.commands) <= n_before + 1
    # and it recovers by itself once the robot is back in view
    assert probe.spin(20, lambda: len(probe.commands) >= n_before + 4), 'the controller did not recover'
    assert all(n.alive() for n in graph.nodes)
