"""Topic-level tests of recording and replay: a recorded sim run read back by rosbags and by an
independent mcap reader, the recorder's clean close on SIGINT/SIGTERM, player -> subscriber, and
the collection chain (excitation -> bag -> data set -> FDM). Own ROS domain each, loopback only."""

import csv
import glob
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from fish_bringup.graphs import load_params
from fish_bringup.paths import params_file as shipped_params
from ros_probe import RosProbe, stamp_ns

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
pytestmark = pytest.mark.integration


def run_script(name, colcon_install, domain_id, *args, timeout=240):
    cmd = [sys.executable, os.path.join(ROOT, 'ros2_ws', name), '--install', colcon_install,
           '--domain-id', str(domain_id), '--quiet', *args]
    from fish_bringup.runner import ros_env
    env = ros_env(colcon_install)    # the script imports the packages of the install under test
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)


def test_a_recorded_sim_run_reads_back(tmp_path, colcon_install, domain_id):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from fish_record.bag import BagReader
    from fish_record.report import run_report

    out = tmp_path / 'run'
    r = run_script('run_sim.py', colcon_install, domain_id, '--controller', 'ilc', '--start', 'on',
                   '--out', str(out), '--stall-timeout', '30')
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    steps = summary['steps']
    assert summary['reached_end'] and steps > 20
    bag_dir = out / 'bag'
    with BagReader(bag_dir) as bag:
        topics = bag.topics()
        types = {t: i.msgtype for t, i in topics.items()}
        decoded = [(m, d) for m, d in bag.decoded()]
    assert types['/fish/odom'] == 'nav_msgs/msg/Odometry' and types['/fish/path'] == 'nav_msgs/msg/Path'
    assert types['/fish/coil_cmd'] == 'std_msgs/msg/Float64MultiArray'
    assert types['/fish/reference'] == 'geometry_msgs/msg/PoseStamped'
    counts = {t: i.count for t, i in topics.items()}
    # what was published: one command, reference and coil_sent per step, one path, the start state
    # and one state per step (fdm_sim_node may re-publish a state while idle: same stamp)
    assert counts['/fish/coil_cmd'] == counts['/fish/reference'] == counts['/fish/coil_sent'] == steps
    assert counts['/fish/path'] == 1
    odom_stamps = [d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for m, d in decoded
                   if m.topic == '/fish/odom']
    assert len(set(odom_stamps)) == steps + 1 and odom_stamps == sorted(odom_stamps)
    assert summary['bag']['messages'] == counts
    assert len(decoded) == sum(counts.values())
    bag_times = [m.timestamp_ns for m, _ in decoded]
    assert bag_times == sorted(bag_times)
    assert bag_times[-1] - bag_times[0] >= 0.4e9 * steps   # sim time: each step is b + d >= 0.4 s

    # an independent reader: the mcap library with its ROS 2 decoder
    (mcap_file,) = glob.glob(str(bag_dir / '*.mcap'))
    seen = {}
    with open(mcap_file, 'rb') as f:
        for _, channel, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == '/fish/coil_cmd':
                assert len(msg.data) == 2 and 0.2 <= min(msg.data) <= max(msg.data) <= 0.9
    assert seen == counts

    # the report from the bag alone measures what the run's monitor measured (fish_core.episode.measure):
    # the same steps, the same position after each, so the same RMSE and max error
    report, _, trajectory, _ = run_report(str(bag_dir))
    assert report['steps'] == steps and report['reached_end']
    assert report['rmse_mm'] == pytest.approx(summary['rmse_mm'], abs=1e-6)
    assert report['max_error_mm'] == pytest.approx(summary['max_error_mm'], abs=1e-6)
    assert len(trajectory) == steps + 1
    with open(out / 'trajectory.csv', newline='') as f:
        rows = list(csv.DictReader(f))
    assert [(float(r['x_m']), float(r['y_m'])) for r in rows] == [tuple(p[:2]) for p in trajectory]
    from fish_record.report import main as report_main
    assert report_main([str(bag_dir), '--out', str(tmp_path / 'report')]) == 0
    assert json.loads((tmp_path / 'report' / 'report.json').read_text())['rmse_mm'] == report['rmse_mm']
    assert (tmp_path / 'report' / 'trajectory.png').stat().st_size > 10_000


def start_node(ros_env, tmp_path, package, executable, params):
    from fish_bringup import runner
    params_file = tmp_path / f'{executable}.yaml'
    params_file.write_text(yaml.safe_dump({executable: {'ros__parameters': params}}))
    return runner.NodeProcess(package, executable, ros_env, str(params_file), log_dir=str(tmp_path))


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_the_recorder_keeps_every_message_when_stopped(tmp_path, ros_env, sig):
    from std_msgs.msg import String

    from fish_record.bag import BagReader

    probe = RosProbe(ros_env)
    try:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        # deep enough that reliable delivery never overwrites a sample the recorder has not taken yet
        pub = probe.node.create_publisher(String, 'chatter', QoSProfile(depth=1000,
                                                                        reliability=ReliabilityPolicy.RELIABLE))
        rec = start_node(ros_env, tmp_path, 'fish_record', 'recorder_node',
                         {'output': str(tmp_path / 'bag'), 'topics': ['/chatter']})
        probe.wait_matched([pub], seconds=30, why=f'recorder_node did not subscribe (its log: {rec.log_path})')
        for k in range(300):
            pub.publish(String(data=f'message {k}'))
            probe.spin(0.002)
        # delivered (in the recorder's queue, maybe not yet written): the recorder keeps all of them
        from rclpy.duration import Duration
        assert pub.wait_for_all_acked(Duration(seconds=30))
        rec.signal(sig)
        rec.proc.wait(timeout=10)
        assert rec.proc.returncode == 0, rec.log_tail()
    finally:
        probe.close()
    with BagReader(tmp_path / 'bag') as bag:
        assert bag.topics()['/chatter'].count == 300
        texts = [d.data for _, d in bag.decoded()]
    assert texts == [f'message {k}' for k in range(300)]


def test_a_killed_recorder_leaves_a_bag_that_says_so(tmp_path, ros_env):
    from fish_record.bag import BagError, BagReader
    rec = start_node(ros_env, tmp_path, 'fish_record', 'recorder_node', {'output': str(tmp_path / 'bag')})
    deadline = time.monotonic() + 30
    while not (tmp_path / 'bag').exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    rec.signal(signal.SIGKILL)
    rec.proc.wait(timeout=10)
    with pytest.raises(BagError, match='never closed'):
        BagReader(tmp_path / 'bag')


def write_demo_bag(path):
    """A 2 s bag: a latched path, odometry at 50 Hz, a command every 0.5 s."""
    from fish_record.bag import BagWriter
    from synthetic_bags import LATCHED, RELIABLE, command_cdr, empty_path_cdr, odom_cdr
    w = BagWriter(str(path))
    w.add_topic('/fish/path', 'nav_msgs/msg/Path', [LATCHED])
    w.add_topic('/fish/odom', 'nav_msgs/msg/Odometry', [RELIABLE])
    w.add_topic('/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray', [RELIABLE])
    t0 = 10**9
    w.write('/fish/path', t0, empty_path_cdr(0))
    for k in range(100):
        t = t0 + k * 20_000_000
        w.write('/fish/odom', t, odom_cdr(t, (0.1 + 0.001 * k, 0.3, 0.0, 0.0, 0.0, 0.0)))
        if k % 25 == 0:
            w.write('/fish/coil_cmd', t + 1000, command_cdr(0.2 + 0.01 * k, 0.3))
    w.close()


def test_player_to_subscriber_round_trip(tmp_path, ros_env):
    write_demo_bag(tmp_path / 'bag')
    from nav_msgs.msg import Odometry, Path
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    probe = RosProbe(ros_env)
    odom, commands, clock = [], [], []
    try:
        probe.node.create_subscription(Odometry, 'fish/odom', lambda m: odom.append((time.monotonic(), m)),
                                       probe.reliable)
        probe.node.create_subscription(Float64MultiArray, 'fish/coil_cmd', lambda m: commands.append(list(m.data)),
                                       probe.reliable)
        probe.node.create_subscription(Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec),
                                       probe.reliable)
        probe.node.create_subscription(Path, 'fish/path', lambda m: None, probe.reliable)
        player = start_node(ros_env, tmp_path, 'fish_record', 'player_node',
                            {'bag': str(tmp_path / 'bag'), 'rate': 2.0, 'clock': True, 'min_subscribers': 1,
                             'start_delay': 1.0})
        assert probe.spin(60, lambda: len(odom) == 100 and len(commands) == 4), player.log_tail()
        player.proc.wait(timeout=20)          # leaves by itself once the bag is played
        assert player.proc.returncode == 0, player.log_tail()
    finally:
        probe.close()
    xs = [m.pose.pose.position.x for _, m in odom]
    assert xs == pytest.approx([0.1 + 0.001 * k for k in range(100)])     # all, in order
    assert commands == [[pytest.approx(0.2 + 0.01 * k), 0.3] for k in (0, 25, 50, 75)]
    span = odom[-1][0] - odom[0][0]
    assert span > 0.99 * 0.8, span                           # 1.98 s of bag at rate 2: 0.99 s, never faster
    assert clock and clock == sorted(clock) and 10**9 <= clock[-1] <= 10**9 + 2 * 10**9


def test_a_late_subscriber_gets_the_latched_path_from_the_player(tmp_path, ros_env):
    """fish/path was recorded from a transient-local publisher: it is replayed latched, so a
    subscriber that joins after it went out still gets it (here while the player waits 30 s of bag
    time for the next message)."""
    from nav_msgs.msg import Path

    from fish_record.bag import BagWriter
    from synthetic_bags import LATCHED, RELIABLE, command_cdr, empty_path_cdr
    w = BagWriter(str(tmp_path / 'bag'))
    w.add_topic('/fish/path', 'nav_msgs/msg/Path', [LATCHED])
    w.add_topic('/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray', [RELIABLE])
    w.write('/fish/path', 10**9, empty_path_cdr(10**9))
    w.write('/fish/coil_cmd', 31 * 10**9, command_cdr(0.3, 0.3))
    w.close()
    from std_msgs.msg import Float64MultiArray
    probe = RosProbe(ros_env)
    paths, seen_live = [], []
    try:
        # a volatile subscriber on each topic, so the player starts (min_subscribers 1) and this test
        # sees when the path has gone out; the late subscriber joins only after that
        probe.node.create_subscription(Path, 'fish/path', seen_live.append, probe.reliable)
        probe.node.create_subscription(Float64MultiArray, 'fish/coil_cmd', lambda m: None, probe.reliable)
        player = start_node(ros_env, tmp_path, 'fish_record', 'player_node',
                            {'bag': str(tmp_path / 'bag'), 'start_delay': 0.0, 'min_subscribers': 1})
        assert probe.spin(30, lambda: len(seen_live) == 1), player.log_tail()
        probe.node.create_subscription(Path, 'fish/path', paths.append, probe.latched)
        assert probe.spin(20, lambda: len(paths) == 1), player.log_tail()
        assert player.alive()
        player.signal(signal.SIGINT)
        player.proc.wait(timeout=10)
        assert player.proc.returncode == 0, player.log_tail()
    finally:
        probe.close()
    assert paths[0].header.frame_id == 'tank'


def test_player_loops_over_the_chosen_topics_only(tmp_path, ros_env):
    write_demo_bag(tmp_path / 'bag')
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray

    probe = RosProbe(ros_env)
    odom, commands = [], []
    try:
        probe.node.create_subscription(Odometry, 'fish/odom', odom.append, probe.reliable)
        probe.node.create_subscription(Float64MultiArray, 'fish/coil_cmd', lambda m: commands.append(m.data[0]),
                                       probe.reliable)
        player = start_node(ros_env, tmp_path, 'fish_record', 'player_node',
                            {'bag': str(tmp_path / 'bag'), 'rate': 10.0, 'loop': True, 'min_subscribers': 1,
                             'start_delay': 1.0, 'topics': ['/fish/coil_cmd']})
        assert probe.spin(60, lambda: len(commands) >= 10), player.log_tail()   # 4 per pass: 3 passes
        assert player.alive()
        player.signal(signal.SIGINT)
        player.proc.wait(timeout=10)
        assert player.proc.returncode == 0, player.log_tail()
    finally:
        probe.close()
    assert odom == []
    assert commands[:8] == pytest.approx([0.2, 0.45, 0.7, 0.95] * 2)


def test_a_missing_bag_stops_the_player_with_a_clear_error(tmp_path, ros_env):
    player = start_node(ros_env, tmp_path, 'fish_record', 'player_node', {'bag': str(tmp_path / 'nothing')})
    player.proc.wait(timeout=30)
    assert player.proc.returncode == 2 and 'no such bag' in player.log_tail()


def test_collection_chain_on_the_plant_sim(tmp_path, colcon_install, domain_id):
    from fish_core import dataset
    out = tmp_path / 'collect'
    r = run_script('run_collect.py', colcon_install, domain_id, '--steps', '40', '--epochs', '5',
                   '--out', str(out))
    assert r.returncode == 0, r.stderr[-3000:]
    data, meta = dataset.load(str(out / 'transitions.npz'))
    report = json.loads((out / 'transitions.report.json').read_text())
    assert report['commands'] == 40 and len(data['state']) == report['tuples'] == 40 - report['dropped']
    assert report['tuples'] >= 35
    assert meta['command_topics'] == ['/fish/coil_sent']
    assert (data['action'] >= 200).all() and (data['action'] <= 900).all()
    # chained steps: within an episode, each tuple starts where the previous one ended
    for k in range(1, len(data['state'])):
        if data['episode'][k] == data['episode'][k - 1]:
            assert data['world_state'][k] == pytest.approx(data['next_world_state'][k - 1])
    evaluation = json.loads((out / 'evaluation.json').read_text())
    assert evaluation['bag']['tuples_trained_on'] == len(data['state']) - round(0.2 * len(data['state']))


class SessionProbe(RosProbe):
    """Watches a collection session: the bridge's acked commands and the odometry after them."""

    def __init__(self, env):
        super().__init__(env, 'session_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        self.step_ends, self.odom_stamps = [], []
        self.sent_sub = self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, self.reliable)
        self.node.create_subscription(Odometry, 'fish/odom', lambda m: self.odom_stamps.append(stamp_ns(m.header)),
                                      self.reliable)

    def on_sent(self, msg):
        for st in msg.status:
            v = {kv.key: kv.value for kv in st.values}
            if v.get('kind') == 'command' and v.get('result') == 'acked':
                on_s = float(v['left_on_time_s']) + float(v['right_on_time_s'])
                self.step_ends.append(int(v['sent_ns']) + int(round(on_s * 1e9)))

    def session_ended(self, steps):
        """`steps` commands acked and odometry stamped after the last one's end received."""
        return len(self.step_ends) >= steps and bool(self.odom_stamps) and max(self.odom_stamps) >= max(self.step_ends)


def test_excitation_drives_the_bridge_and_the_recorded_session_gives_tuples(tmp_path, ros_env):
    """The lab's collection path: excitation_node -> bridge_node -> pty -> robot_emulator (plant),
    recorded, then cut with what the bridge says it sent (fish/coil_sent)."""
    from fish_bringup import runner
    from fish_record.bag_dataset import extract
    steps = 6
    link = str(tmp_path / 'robot')
    params = load_params(shipped_params('bridge'))
    # its start state goes out once the excitation, the recorder and this test's probe listen on fish/odom
    params['robot_emulator']['ros__parameters'].update(link_path=link, initial_pose=[0.3, 0.3, 0.0],
                                                       min_subscribers=3)
    params['bridge_node']['ros__parameters'].update(port=link, reconnect_period=0.1)
    params['excitation_node'] = {'ros__parameters': {'steps': steps, 'seed': 1, 'min_command_subscribers': 2}}
    params['recorder_node'] = {'ros__parameters': {
        'output': str(tmp_path / 'bag'), 'topics': ['/fish/odom', '/fish/coil_cmd', '/fish/coil_sent']}}
    params_file = tmp_path / 'collect.yaml'
    params_file.write_text(yaml.safe_dump(params))
    probe = SessionProbe(ros_env)
    try:
        with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params_file)) as graph:
            # the robot comes last, so nothing moves before every listener is ready: the excitation holds its
            # commands until its own publisher counts the bridge and the recorder (min_command_subscribers), the
            # robot its start state until it counts the excitation, the recorder and this probe on fish/odom. The
            # bridge counts nobody on fish/coil_sent: the recorder subscribes to it once it has seen the bridge's
            # publisher (its log says so; the bridge's side of that match is not visible from here), and this
            # probe's reader is matched with the bridge's publisher before the robot starts
            excitation = graph.start('fish_record', 'excitation_node')
            recorder = graph.start('fish_record', 'recorder_node')
            bridge = graph.start('fish_bridge', 'bridge_node')
            assert probe.spin(60, lambda: all(f'subscribed to /fish/{t}' in recorder.log_tail()
                                              for t in ('coil_cmd', 'coil_sent'))), recorder.log_tail()
            probe.wait_matched([probe.sent_sub], seconds=60,
                               why=f'bridge_node did not come up (its log: {bridge.log_path})')
            graph.start('fish_emulation', 'robot_emulator')
            # done once every command was acked and the odometry after the last step's end came in
            assert probe.spin(120, lambda: probe.session_ended(steps) or bool(graph.dead())), \
                [n.log_tail() for n in graph.nodes]
            assert 'excitation done' in excitation.log_tail() and not graph.dead()
            codes = graph.stop(order=[('excitation_node',), ('bridge_node',)])
    finally:
        probe.close()
    assert set(codes.values()) == {0}, codes
    # the chain is what this test checks, not its speed: on a loaded machine a command can leave the
    # bridge some hundred ms after the state it was planned from (338 ms seen), which the cut's 0.1 s
    # data-quality bounds would drop (each drop rule has its unit test in test_bag_dataset.py)
    from fish_core.transitions import CutSettings
    arrays, meta, summary = extract([str(tmp_path / 'bag')], CutSettings(max_start_age=10.0, max_end_lag=10.0))
    assert meta['command_topics'] == ['/fish/coil_sent']
    assert summary['commands'] == steps and summary['tuples'] == steps, summary['bags'][0]['dropped_steps']
    assert (arrays['action'] >= 200).all() and (arrays['action'] <= 900).all()
    # each step lasted b + d (plus the radio and firmware delay, a few ms to the first odometry after)
    lasted = arrays['duration_ms'] - arrays['action'].sum(axis=1)
    assert (lasted > -5).all() and (lasted < 100).all(), lasted
