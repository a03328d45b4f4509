"""Topic-level tests of fish_viz: live_view draws the published odometry and path on fish/markers, and a
Foxglove WebSocket client connected to foxglove_relay receives fish/odom (and fish/markers) as published,
decoded from the advertised ros2msg schema alone. Both run under a namespace; both stop cleanly."""

import math
import re
import socket
import time

import pytest

from ros_probe import RosProbe, exit_of_lone_node, stamp_ns

pytestmark = pytest.mark.integration

NS = '/robot2'
TIMEOUT = 60.0
POSE = (0.21, 0.37, 0.6)


class VizProbe(RosProbe):
    """Publishes odometry and a latched path into the namespace; records fish/markers."""

    def __init__(self, env):
        super().__init__(env, 'viz_probe')
        from nav_msgs.msg import Odometry, Path
        from visualization_msgs.msg import MarkerArray
        self.odom_pub = self.node.create_publisher(Odometry, f'{NS}/fish/odom', self.reliable)
        self.path_pub = self.node.create_publisher(Path, f'{NS}/fish/path', self.latched)
        self.markers = []
        self.markers_sub = self.node.create_subscription(MarkerArray, f'{NS}/fish/markers', self.markers.append,
                                                         self.latched)
        self.published = {}            # stamp ns -> pose

    def publish_odometry(self, pose=POSE):
        from fish_ros.msg_conv import make_odometry
        stamp = self.node.get_clock().now().nanoseconds
        self.odom_pub.publish(make_odometry(stamp, pose, (0.01, 0.0, 0.02)))
        self.published[stamp] = pose
        return stamp

    def publish_path(self, points):
        from fish_ros.msg_conv import make_path
        self.path_pub.publish(make_path(points, self.node.get_clock().now().nanoseconds))


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def marker(array, ns):
    found = [m for m in array.markers if m.ns == ns]
    return found[0] if found else None


def robot_at(array, pose):
    m = marker(array, 'robot')
    return m is not None and m.header.frame_id == 'tank' and \
        (m.pose.position.x, m.pose.position.y, yaw_of(m.pose.orientation)) == pytest.approx(pose, abs=1e-9)


def relay_url(node):
    """The ws:// URL foxglove_relay logged at start (it was given port 0: a free one)."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and node.alive():
        found = re.search(r'on (ws://\S+:\d+) ', node.log_tail(50))
        if found:
            return found.group(1)
        time.sleep(0.05)
    raise AssertionError(f'foxglove_relay logged no URL:\n{node.log_tail(50)}')


def receive(client, probe, topic, test):
    """The first message on `topic` (a subscription of `client`) for which test(topic, log_time, payload) holds,
    publishing odometry and spinning the probe meanwhile."""
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        probe.publish_odometry()
        probe.spin(0.05)
        try:
            got = client.next_message(0.2)
        except TimeoutError:
            continue
        if got[0] == topic and test(*got):
            return got
    raise AssertionError(f'no {topic} message from the relay within {TIMEOUT} s')


@pytest.fixture
def viz(ros_env, tmp_path):
    from fish_bringup.runner import Graph
    probe = VizProbe(ros_env)
    graph = Graph(ros_env, str(tmp_path / 'logs'))
    with graph:
        view = graph.start('fish_viz', 'live_view', ros_args=['-r', f'__ns:={NS}'])
        relay = graph.start('fish_viz', 'foxglove_relay', ros_args=['-r', f'__ns:={NS}', '-p', 'port:=0',
                                                                    '-p', 'discovery_period:=0.1'])
        yield probe, graph, view, relay
    probe.close()


def test_live_view_draws_the_published_odometry_and_path(viz):
    probe, graph, view, relay = viz
    path = [(0.1 + 0.01 * k, 0.45 - 0.005 * k, -0.46) for k in range(20)]
    probe.publish_path(path)
    # the odometry reader may be the relay's first: the loop below sends until the markers show it
    probe.wait_matched([probe.odom_pub, probe.markers_sub], seconds=TIMEOUT,
                       why=f'live_view did not come up (its log: {view.log_path})')
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and not any(robot_at(a, POSE) for a in probe.markers):
        probe.publish_odometry()
        probe.spin(0.2, lambda: any(robot_at(a, POSE) for a in probe.markers))
    arrays = [a for a in probe.markers if robot_at(a, POSE)]
    assert arrays, f'no MarkerArray with the robot at {POSE}:\n{view.log_tail()}'
    latest = arrays[-1]
    assert stamp_ns(marker(latest, 'robot').header) in probe.published
    heading = marker(latest, 'heading')
    assert (heading.pose.position.x, heading.pose.position.y) == pytest.approx(POSE[:2])
    tank = marker(latest, 'tank')
    assert {(p.x, p.y) for p in tank.points} == {(0.0, 0.0), (0.6, 0.0), (0.6, 0.6), (0.0, 0.6)}
    # the latched path: drawn once live_view has it (it may have come before or after the first odometry)
    assert probe.spin(TIMEOUT, lambda: probe.markers and marker(probe.markers[-1], 'path') is not None)
    drawn = [v for p in marker(probe.markers[-1], 'path').points for v in (p.x, p.y)]
    assert drawn == pytest.approx([v for p in path for v in p[:2]])
    codes = graph.stop()
    assert codes['live_view'] == 0 and 'Traceback' not in view.log_tail(200), view.log_tail(200)


def test_live_view_refuses_impossible_odometry_and_draws_the_next_good_one(viz):
    from diagnostic_msgs.msg import DiagnosticArray

    from ros_probe import level
    probe, graph, view, relay = viz
    errors = []
    errors_sub = probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: errors.extend(
        s for s in m.status if s.name == f'{NS[1:]}/live_view: scene' and level(s) == 2), probe.reliable)
    probe.wait_matched([probe.odom_pub, probe.markers_sub, errors_sub], seconds=TIMEOUT,
                       why=f'live_view did not come up (its log: {view.log_path})')
    in_mm = (210.0, 370.0, 0.6)
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and not errors:
        probe.publish_odometry(in_mm)
        probe.spin(0.2, lambda: bool(errors))
    assert errors, f'no ERROR status for odometry in millimetres:\n{view.log_tail()}'
    assert int({kv.key: kv.value for kv in errors[0].values}['rejected']) >= 1
    assert 'rejected fish/odom: pose.position = (210, 370)' in view.log_tail(), view.log_tail()
    assert not any(marker(a, 'robot') is not None and marker(a, 'robot').pose.position.x > 1.0
                   for a in probe.markers), 'the refused pose was drawn'
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline and not any(robot_at(a, POSE) for a in probe.markers):
        probe.publish_odometry()
        probe.spin(0.2, lambda: any(robot_at(a, POSE) for a in probe.markers))
    assert any(robot_at(a, POSE) for a in probe.markers), view.log_tail()


def test_a_websocket_client_of_the_relay_receives_the_odometry_as_published(viz):
    from fish_ros.msg_conv import quaternion_to_yaw
    from fish_viz.ws_client import FoxgloveClient, decoder
    probe, graph, view, relay = viz
    url = relay_url(relay)
    assert url.startswith('ws://127.0.0.1:')            # localhost unless told otherwise
    with FoxgloveClient(url) as client:
        # the relay advertises fish/odom once it discovered the probe's publisher
        deadline = time.monotonic() + TIMEOUT
        while f'{NS}/fish/odom' not in client.channels and time.monotonic() < deadline:
            probe.publish_odometry()
            try:
                client.wait_for_channel(f'{NS}/fish/odom', 0.5)
            except TimeoutError:
                pass
        channel = client.wait_for_channel(f'{NS}/fish/odom', 1.0)
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == \
            ('cdr', 'ros2msg', 'nav_msgs/msg/Odometry')
        client.subscribe(f'{NS}/fish/odom')
        decode = decoder(channel)
        _, _, payload = receive(client, probe, f'{NS}/fish/odom', lambda *_: True)
        msg = decode(payload)
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert stamp in probe.published, 'the relay sent an odometry nobody published'
        p, t = msg.pose.pose, msg.twist.twist
        assert (p.position.x, p.position.y, quaternion_to_yaw(p.orientation)) == pytest.approx(probe.published[stamp])
        assert (msg.header.frame_id, msg.child_frame_id) == ('tank', 'fish')
        assert (t.linear.x, t.angular.z) == pytest.approx((0.01, 0.02))
        # live_view's markers reach the client too: what the layout's 3D panel shows
        markers = client.wait_for_channel(f'{NS}/fish/markers', TIMEOUT)
        client.subscribe(f'{NS}/fish/markers')
        decode_markers = decoder(markers)

        def shows_robot(topic, log_time, payload):
            robot = [m for m in decode_markers(payload).markers if m.ns == 'robot']
            return bool(robot) and (robot[0].pose.position.x, robot[0].pose.position.y) == pytest.approx(POSE[:2])
        receive(client, probe, f'{NS}/fish/markers', shows_robot)
    codes = graph.stop()
    assert codes['foxglove_relay'] == 0, relay.log_tail(50)
    log = relay.log_tail(200)
    assert 'Traceback' not in log and f'relaying {NS}/fish/odom [nav_msgs/msg/Odometry]' in log, log


@pytest.mark.parametrize('executable, args, words', [
    ('foxglove_relay', ['-p', 'port:=70000'], 'port'),
    ('live_view', ['-p', 'rate:=0.0'], 'rate'),
    ('live_view', ['-p', 'robot_length:=long'], 'robot_length'),
])
def test_a_bad_start_parameter_ends_the_node_with_fatal(ros_env, tmp_path, executable, args, words):
    status, log = exit_of_lone_node(ros_env, tmp_path, 'fish_viz', executable, args, TIMEOUT)
    assert status == 2, log
    assert '[fatal]' in log and words in log and 'Traceback' not in log


def test_a_port_in_use_ends_the_relay_with_fatal(ros_env, tmp_path):
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        status, log = exit_of_lone_node(ros_env, tmp_path, 'fish_viz', 'foxglove_relay',
                                        ['-p', f'port:={taken.getsockname()[1]}'], TIMEOUT)
    assert status == 2, log
    assert '[fatal]' in log and 'cannot serve' in log and 'Traceback' not in log
