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

from fish_bringup import runner
from fish_bringup.graphs import CONTROLLERS
from ros_probe import RosProbe, level, stamp_ns, the_summary_agrees

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_REAL = os.path.join(ROOT, 'ros2_ws', 'run_real.py')
pytestmark = pytest.mark.integration


@pytest.fixture(scope='session')
def emulated_calibration(tmp_path_factory, colcon_install):
    """The emulated camera calibrated once per session, as a lab would (lens, then corner markers)."""
    runner.use_env_here(runner.ros_env(colcon_install))
    from fish_emulation.lens import emulated_calibration as calibrate
    path, info = calibrate(str(tmp_path_factory.mktemp('calibration')), seed=0)
    assert info['views_used'] >= 10 and info['rms_px'] < 0.5
    return path


def orphans(marker):
    """Processes whose command line mentions `marker` (a test's own folder)."""
    out = subprocess.run(['ps', '-eo', 'pid,args'], capture_output=True, text=True, check=True).stdout
    return [line for line in out.splitlines()[1:] if marker in line and 'ps -eo' not in line]


def test_the_readme_lab_command_reaches_the_path_end(tmp_path, colcon_install, domain_id):
    """README's `run_real.py --emulate --controller gmpc --start on --set gmpc_node.lookahead=0.02`,
    its own camera calibration included; fails when the graph stalls."""
    out = tmp_path / 'run'
    cmd = [sys.executable, RUN_REAL, '--emulate', '--controller', 'gmpc', '--start', 'on',
           '--set', 'gmpc_node.lookahead=0.02', '--out', str(out), '--install', colcon_install,
           '--domain-id', str(domain_id), '--timeout', '400', '--quiet']
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=500,
                       env=runner.ros_env(colcon_install))
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['graph'] == 'emulated' and summary['reached_end'], summary['end_reason']
    # on the plant simulation this start gives ~1 mm; the tracker's delay and noise may double it
    assert summary['rmse_mm'] < 3.0
    # one step count (issue 22: the monitor had missed a report, or ended a step before the controller's last)
    assert the_summary_agrees(summary) > 20
    # every node stopped on SIGINT with exit 0 (the times are bench/lab_soak.py's), nothing left behind
    assert set(summary['exit_codes'].values()) == {0}, summary['exit_codes']
    assert orphans(str(tmp_path)) == []
    for log in (out / 'logs').iterdir():
        text = log.read_text()
        assert 'Traceback' not in text, log.name
        assert '[ERROR]' not in text, (log.name, text[-2000:])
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


# run_real.py with an episode monitor that hears fish/coil_sent LATE_S after the rest of the graph: the order a
# loaded machine can give the two sides of one match. Whatever comes first, no report may be lost.
LATE_REPORTS = """
import sys, time
from fish_bringup import monitor, real
from fish_ros.matching import matched

class LateReports(monitor.EpisodeMonitor):
    def __init__(self, node, *args, **kwargs):
        super().__init__(node, *args, **kwargs)
        sent = next(s for s in self.topics if s.topic_name.endswith('fish/coil_sent'))
        self.topics.remove(sent)
        node.destroy_subscription(sent)
        self.late, self.ready_at = None, None

    def hears_controller(self):
        if self.late is None and self.path is not None and matched(self.topics):
            self.ready_at = self.ready_at or time.monotonic()
            if time.monotonic() - self.ready_at > {late_s}:
                self.late = self.node.create_subscription(monitor.DiagnosticArray, 'fish/coil_sent', self.on_sent,
                                                          monitor.RELIABLE)
                self.topics.append(self.late)
        return self.late is not None and super().hears_controller()

monitor.EpisodeMonitor = LateReports
sys.exit(real.main(sys.argv[1:]))
"""


def test_no_report_is_lost_when_the_monitor_hears_the_bridge_late(tmp_path, colcon_install, domain_id,
                                                                  emulated_calibration):
    """Issue 22's first race, made certain: the monitor's fish/coil_sent subscription comes 3 s after its
    others. Before, the controller commanded once the monitor's fish/coil_cmd one matched, and the reports of
    those 3 s were lost (summary.json: fewer steps than solve times and commands); now it holds for the
    monitor's gate, opened once every subscription of the monitor is matched."""
    out = tmp_path / 'run'
    cmd = [sys.executable, '-c', LATE_REPORTS.format(late_s=3.0), '--emulate', '--controller', 'ilc',
           '--start', 'on', '--max-steps', '6', '--calibration', emulated_calibration, '--out', str(out),
           '--install', colcon_install, '--domain-id', str(domain_id), '--timeout', '300', '--quiet']
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=400, env=runner.ros_env(colcon_install))
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['end_reason'] == 'step_budget', summary['end_reason']
    assert the_summary_agrees(summary) == 6


class LabProbe(RosProbe):
    """Watches the lab graph: commands, what the bridge sent, the tracker's odometry."""

    def __init__(self, env):
        super().__init__(env, 'lab_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        self.Trigger = Trigger
        self.commands, self.sent, self.odom, self.errors = [], [], [], []
        self.node.create_subscription(Float64MultiArray, 'fish/coil_cmd',
                                      lambda m: self.commands.append((time.monotonic(), list(m.data))), self.reliable)
        self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, self.reliable)
        self.node.create_subscription(Odometry, 'fish/odom',
                                      lambda m: self.odom.append((time.monotonic(), stamp_ns(m.header))),
                                      self.reliable)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, self.reliable)
        self.occlude = self.node.create_client(Trigger, '/camera_emulator/occlude')

    def on_diagnostics(self, msg):
        self.errors += [s.message for s in msg.status if level(s) == 2]

    def on_sent(self, msg):
        for s in msg.status:
            self.sent.append((time.monotonic(), {kv.key: kv.value for kv in s.values}))

    def stops(self):
        return [(t, v) for t, v in self.sent if v.get('kind') == 'stop']


@pytest.fixture
def lab(tmp_path, ros_env, emulated_calibration):
    """start(controller, **sets) -> (probe, graph): the emulated lab graph as separate processes."""
    from fish_bringup import real as run_real

    started = []

    def start(controller='ilc', *sets):
        from fish_bringup.graphs import lab_graph
        args = run_real.build_parser().parse_args(
            ['--emulate', '--controller', controller, '--start', 'on', '--calibration', emulated_calibration,
             '--no-record', *[x for s in sets for x in ('--set', s)]])
        spec = lab_graph(controller, emulate=True, record=False)
        link = str(tmp_path / 'robot_link')
        params = run_real.merged_params(args, spec, emulated_calibration, link)
        # the controller holds, as under run_real.py, for the bridge, the monitor (here this probe's fish/coil_cmd
        # reader) and the gate (this probe's, below)
        assert params[CONTROLLERS[controller][1]]['ros__parameters']['min_command_subscribers'] == 3
        params_file = tmp_path / 'params.yaml'
        params_file.write_text(yaml.safe_dump(params))
        probe = LabProbe(ros_env)
        graph = runner.Graph.for_spec(spec, ros_env, str(tmp_path / 'logs'), str(params_file))
        started.append((probe, graph))
        assert graph.start_spec(spec, {'link': run_real.wait_for_file(link)}) is None
        from std_msgs.msg import Float64MultiArray
        probe.open_gate(Float64MultiArray, 'fish/coil_cmd', seconds=120, why=f'the lab graph (logs in {graph.log_dir})')
        return probe, graph

    yield start
    for probe, graph in started:
        graph.stop()          # the graph's stop order: the controller, then the bridge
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
    # stop goes out watchdog_period (2.0 s) - watchdog_lead (0.025 s) after the end of the step the dead
    # controller commanded last (b + d after it was written): that step runs to its end
    commands = [v for _, v in probe.sent if v.get('kind') == 'command']
    assert commands, 'no command outcome seen'
    last = commands[-1]
    step_s = float(last['left_on_time_s']) + float(last['right_on_time_s'])
    silence = (int(stop['submitted_ns']) - int(last['sent_ns'])) * 1e-9
    assert silence > step_s + 2.0 - 0.025 - 0.05, (silence, step_s)   # never early (a loaded machine: late)
    assert controller.proc.poll() == -signal.SIGKILL
    assert all(n.alive() for n in graph.nodes if n.name != 'ilc_node')


def test_tracker_losing_the_robot_the_controller_holds_and_recovers(lab):
    """Timed with the stamps and the bridge's clock, not with when the probe reads its queue."""
    probe, graph = lab('ilc', 'camera_emulator.occlusion_duration=6.0', 'ilc_node.stale_timeout=1.0')
    assert probe.spin(90, lambda: len(probe.commands) >= 4), 'the loop did not start'
    assert probe.occlude.wait_for_service(timeout_sec=30)
    called = time.time_ns()
    future = probe.occlude.call_async(probe.Trigger.Request())
    assert probe.spin(30, future.done) and future.result().success
    answered = time.time_ns()
    n_before = len(probe.commands)
    # the controller says it has no usable odometry, and then recovers by itself once the robot is back
    assert probe.spin(30, lambda: any('no usable odometry' in e for e in probe.errors)), probe.errors
    assert probe.spin(60, lambda: len(probe.commands) >= n_before + 4), 'the controller did not recover'
    s = 10**9
    # no pose of the hidden robot: the tracker's last pose is at most lost_timeout (0.3 s) after it vanished
    hidden = [t for _, t in probe.odom if answered + 0.5 * s < t < called + 6 * s]
    assert hidden == [], 'tracker_node published a pose while the robot was hidden'
    # the controller held: after the step it may have planned from the last pose (<= 0.5 s old, <= 1.8 s
    # long, + settle) no command went out until the robot was back
    sent = [int(v['submitted_ns']) for _, v in probe.sent if v.get('kind') == 'command']
    assert [t for t in sent if answered + 3.0 * s < t < called + 6 * s] == []
    assert all(n.alive() for n in graph.nodes)
