"""Topic-level tests of tracker_node: rendered video and Image topics in, fish/odom checked against the
synthetic camera's ground truth; lost track on /diagnostics; bad sources end cleanly."""

import math
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from ros_probe import RosProbe

pytestmark = pytest.mark.integration

FPS = 30.0


def exe(install, pkg, name):
    return os.path.join(install, pkg, 'lib', pkg, name)


@pytest.fixture(scope='module')
def rendered(colcon_install, tmp_path_factory):
    """A 3 s MJPEG video of the plant from render_camera, and calibrate_camera's calibration of it."""
    from fish_bringup import runner
    env = runner.ros_env(colcon_install)
    out = tmp_path_factory.mktemp('tracker_run')
    r = subprocess.run([exe(colcon_install, 'fish_emulation', 'render_camera'), '--out', str(out), '--seconds', '3',
                        '--seed', '8', '--codec', 'MJPG', '--start', '0.3,0.3,2.0'],
                       env=env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run([exe(colcon_install, 'fish_tracker', 'calibrate_camera'), '--image',
                        str(out / 'calibration_frame.png'), '--aruco', '--camera-info', str(out / 'camera_info.yaml'),
                        '--out', str(out / 'calibration.yaml')], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    assert 'markers_missing: []' in r.stdout
    return out


class Probe(RosProbe):
    """An in-test node: records fish/odom, fish/ground_truth and /diagnostics; can publish images."""

    def __init__(self, env):
        super().__init__(env, 'tracker_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.odom, self.truth, self.diags = [], [], []
        self.odom_sub = self.node.create_subscription(Odometry, 'fish/odom', self.odom.append, reliable)
        self.node.create_subscription(Odometry, 'fish/ground_truth', self.truth.append, reliable)
        self.diag_sub = self.node.create_subscription(
            DiagnosticArray, '/diagnostics', lambda m: self.diags.extend(s for s in m.status if 'tracker' in s.name),
            reliable)
        self.image_pub = self.node.create_publisher(Image, 'image_raw', QoSProfile(depth=10))


@pytest.fixture
def probe(ros_env):
    p = Probe(ros_env)
    yield p
    p.close()


def params_file(tmp_path, **params):
    lines = ['tracker_node:', '  ros__parameters:'] + [f'    {k}: {v!r}' if isinstance(v, str) else f'    {k}: {v}'
                                                       for k, v in params.items()]
    path = tmp_path / 'tracker.yaml'
    path.write_text('\n'.join(lines).replace("'", '"') + '\n')
    return str(path)


def odom_rows(msgs):
    from fish_ros.msg_conv import quaternion_to_yaw, stamp_to_ns
    return np.array([(stamp_to_ns(m.header.stamp), m.pose.pose.position.x, m.pose.pose.position.y,
                      quaternion_to_yaw(m.pose.pose.orientation), m.twist.twist.linear.x, m.twist.twist.linear.y,
                      m.twist.twist.angular.z) for m in msgs])


def diag_values(status):
    return {kv.key: kv.value for kv in status.values}


def wrap(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def test_tracker_node_follows_a_rendered_video(rendered, probe, ros_env, tmp_path):
    from nav_msgs.msg import Odometry

    from fish_bringup import runner
    from fish_emulation.synthetic import read_truth
    truth = read_truth(rendered / 'ground_truth.csv')
    # the video is read once tracker_node counts two fish/odom readers: this probe's, and a second one made only
    # once this probe's readers (its /diagnostics too, which the node does not count) are matched
    params = params_file(tmp_path, source=str(rendered / 'video.avi'),
                         calibration_file=str(rendered / 'calibration.yaml'), stamp_origin=0.0, min_subscribers=2,
                         playback_rate=2.0)
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        probe.open_gate(Odometry, 'fish/odom', after=[probe.odom_sub, probe.diag_sub],
                        why=f'tracker_node did not come up (its log: {node.log_path})')
        assert probe.spin(60, lambda: not node.alive()), 'tracker_node did not end with the video'
        probe.spin(10, lambda: probe.diags and diag_values(probe.diags[-1]).get('end_of_stream') == 'True'
                   and diag_values(probe.diags[-1]).get('published') == str(len(probe.odom)))
    log = node.log_tail(200)
    assert node.proc.returncode == 0, log
    assert 'Traceback' not in log and 'end of video' in log
    assert all(m.header.frame_id == 'tank' and m.child_frame_id == 'fish' for m in probe.odom)
    rows = odom_rows(probe.odom)
    k = np.round(rows[:, 0] * 1e-9 * FPS).astype(int)
    np.testing.assert_allclose(rows[:, 0] * 1e-9, truth['t_s'][k], atol=1e-6)     # stamps are capture times
    assert np.all(np.diff(rows[:, 0]) > 0)
    visible = truth['hand_cover_max'] < 0.02
    assert len(rows) >= 0.95 * visible.sum() and not np.any(truth['hand_cover'][k] > 0.98)
    pos = np.hypot(rows[:, 1] - truth['x_m'][k], rows[:, 2] - truth['y_m'][k])
    yaw = wrap(rows[:, 3] - truth['yaw_rad'][k])
    assert np.sqrt(np.mean(pos ** 2)) < 1e-3 and np.sqrt(np.mean(yaw ** 2)) < math.radians(1.0)
    # twist in the body frame: it matches the body-frame truth, and not the same vector read in the tank frame
    body = np.hypot(rows[:, 4] - truth['u_m_s'][k], rows[:, 5] - truth['v_m_s'][k])
    c, s = np.cos(truth['yaw_rad'][k]), np.sin(truth['yaw_rad'][k])
    world_x = c * truth['u_m_s'][k] - s * truth['v_m_s'][k]
    world_y = s * truth['u_m_s'][k] + c * truth['v_m_s'][k]
    as_world = np.hypot(rows[:, 4] - world_x, rows[:, 5] - world_y)
    assert np.sqrt(np.mean(body ** 2)) < 0.005 and np.sqrt(np.mean(body ** 2)) < 0.5 * np.sqrt(np.mean(as_world ** 2))
    cov = np.array([m.pose.covariance for m in probe.odom])[:, [0, 7, 35]]
    assert np.all(cov > 0) and np.all(np.sqrt(cov[:, :2]) < 0.001)
    values = diag_values(probe.diags[-1])
    assert values['published'] == str(len(rows)) and values['end_of_stream'] == 'True'


def test_tracker_node_on_an_image_topic_loses_and_reacquires(rendered, probe, ros_env, tmp_path):
    """Frames published as sensor_msgs/Image; the robot leaves the view for half a second and returns."""
    from fish_bringup import runner
    from fish_emulation.synthetic import EffectsConfig, SyntheticCamera, plant_trajectory
    from fish_tracker.image_conv import array_to_image
    params = params_file(tmp_path, source='topic', calibration_file=str(rendered / 'calibration.yaml'),
                         lost_timeout=0.3, diagnostics_period=0.5, image_reliability='reliable')
    cam = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=8)
    t, pose, twist = plant_trajectory(2.0, FPS, seed=8, start=(0.25, 0.35, -1.0))
    gone = (t >= 0.7) & (t < 1.2)                 # robot out of view: 15 frames
    frames = [cam.render(t[k], None if gone[k] else pose[k], twist[k])[0] for k in range(len(t))]
    base_ns = 1_700_000_000 * 10 ** 9
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        # the node's image reader, and this probe's readers of what it answers, matched before the first frame
        probe.wait_matched([probe.image_pub, probe.odom_sub, probe.diag_sub], seconds=30, also=lambda: probe.diags,
                           why=f'tracker_node did not come up (its log: {node.log_path})')
        wall0 = time.monotonic()
        for k, image in enumerate(frames):
            probe.spin(max(0.0, wall0 + t[k] - time.monotonic()))
            probe.image_pub.publish(array_to_image(image, base_ns + int(round(t[k] * 1e9)), 'camera'))
        probe.spin(2.0, lambda: probe.diags and probe.diags[-1].values and probe.odom
                   and any(kv.key == 'frames' and kv.value == str(len(frames)) for kv in probe.diags[-1].values))
        assert node.alive(), node.log_tail()
    assert 'Traceback' not in node.log_tail(200)
    rows = odom_rows(probe.odom)
    k = np.round((rows[:, 0] - base_ns) * 1e-9 * FPS).astype(int)
    np.testing.assert_allclose((rows[:, 0] - base_ns) * 1e-9, t[k], atol=1e-6)    # the Image stamps
    assert not np.any(gone[k])                                                     # nothing while gone
    seen = ~gone
    assert len(rows) >= 0.9 * seen.sum()
    assert np.max(np.hypot(rows[:, 1] - pose[k, 0], rows[:, 2] - pose[k, 1])) < 1e-3
    back = int(np.argmax(t >= 1.2))
    assert k[k >= back].min() - back <= 3                                          # re-acquired by itself
    levels = [(d.level, d.message) for d in probe.diags]
    assert any(lv == b'\x01' and 'lost' in msg for lv, msg in levels), levels       # WARN while lost
    assert levels[-1][0] == b'\x00'                                                # OK again


def test_render_camera_publishes_live_for_the_tracker(rendered, probe, ros_env, colcon_install, tmp_path):
    """render_camera --topic (the later lab emulation): Image and ground truth live, tracked on the way,
    with tracker_node's default image QoS."""
    from fish_bringup import runner
    params = params_file(tmp_path, source='topic', calibration_file=str(rendered / 'calibration.yaml'))
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        # this probe's readers of the tracker matched before the first frame: render_camera waits only for the
        # tracker's image reader and this probe's fish/ground_truth one
        probe.wait_matched([probe.odom_sub, probe.diag_sub], seconds=30, also=lambda: probe.diags,
                           why=f'tracker_node did not come up (its log: {node.log_path})')
        r = subprocess.run([exe(colcon_install, 'fish_emulation', 'render_camera'), '--topic', '--seconds', '2',
                            '--seed', '8', '--no-occlusions', '--wait-subscribers', '1',
                            '--wait-truth-subscribers', '1'], env=ros_env, capture_output=True, text=True, timeout=120)
        probe.spin(10.0, lambda: len(probe.truth) == 61 and probe.diags and any(
            kv.key == 'frames' and kv.value == '61' for kv in probe.diags[-1].values))
    assert r.returncode == 0, r.stderr[-2000:]
    odom, truth = odom_rows(probe.odom), odom_rows(probe.truth)
    assert len(truth) == 61 and len(odom) >= 0.9 * len(truth)        # 2 s at 30 Hz, none lost
    common, i, j = np.intersect1d(odom[:, 0], truth[:, 0], return_indices=True)
    assert len(common) == len(odom)                                  # every odometry stamp is a frame's
    err = np.hypot(odom[i, 1] - truth[j, 1], odom[i, 2] - truth[j, 2])
    assert np.sqrt(np.mean(err ** 2)) < 1e-3


@pytest.mark.parametrize('reliability', ['reliable', 'best_effort'])
def test_a_best_effort_camera_needs_a_best_effort_tracker(rendered, probe, ros_env, tmp_path, reliability):
    """Against tracker_node's reliable default a best-effort driver's images do not arrive, and
    /diagnostics says why (ERROR); with image_reliability best_effort they are tracked."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from fish_bringup import runner
    from fish_emulation.synthetic import EffectsConfig, SyntheticCamera
    from fish_tracker.image_conv import array_to_image
    params = {} if reliability == 'reliable' else {'image_reliability': 'best_effort'}
    params = params_file(tmp_path, source='topic', calibration_file=str(rendered / 'calibration.yaml'), **params)
    image, _ = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=8).render(0.5, (0.3, 0.3, 0.0))
    driver = probe.node.create_publisher(Image, 'image_raw',
                                         QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        assert probe.spin(60, lambda: probe.diags or not node.alive()), node.log_tail()
        deadline, k = time.monotonic() + 60.0, 0
        while time.monotonic() < deadline and node.alive() and not (
                any('incompatible' in d.message for d in probe.diags) if reliability == 'reliable' else probe.odom):
            driver.publish(array_to_image(image, (k + 1) * 10 ** 9 // 30, 'camera'))
            k += 1
            probe.spin(1 / 30)
    if reliability == 'reliable':
        errors = [d for d in probe.diags if d.level == b'\x02']
        assert errors and 'image_reliability to best_effort' in errors[-1].message and not probe.odom
    else:
        assert probe.odom and not any('incompatible' in d.message for d in probe.diags)


def test_render_camera_stops_cleanly_on_sigint(probe, ros_env, colcon_install):
    """Ctrl-C while render_camera --topic runs: status 0, no Traceback; frames stamped with capture times."""
    proc = subprocess.Popen([exe(colcon_install, 'fish_emulation', 'render_camera'), '--topic', '--seconds', '0',
                             '--seed', '3', '--no-occlusions'], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert probe.spin(60, lambda: len(probe.truth) >= 10 or proc.poll() is not None)
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0 and 'Traceback' not in out and 'published' in out, out[-2000:]
    stamps = np.array([m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec for m in probe.truth], np.int64)
    steps = np.diff(stamps) * 1e-9 * FPS
    assert np.all(steps > 0.5)
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)           # capture times on the 30 Hz grid


def test_camera_emulator_renders_the_truth_and_stops_cleanly_on_sigint(probe, ros_env, tmp_path):
    """camera_emulator renders each fish/ground_truth state as an image stamped with the state's time,
    with the QoS tracker_node subscribes with by default; SIGINT ends it with status 0."""
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image

    from fish_bringup import runner
    from fish_ros.msg_conv import make_odometry
    images = []
    image_sub = probe.node.create_subscription(Image, 'image_raw', images.append,
                                               QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    truth_pub = probe.node.create_publisher(Odometry, 'fish/ground_truth', probe.reliable)
    base_ns = 1_700_000_000 * 10 ** 9
    with runner.Graph(ros_env, str(tmp_path / 'logs')) as graph:
        node = graph.start('fish_emulation', 'camera_emulator')
        probe.wait_matched([truth_pub, image_sub], seconds=60,
                           why=f'camera_emulator did not come up (its log: {node.log_path})')
        sent, deadline = [], time.monotonic() + 60.0
        # sent until an image comes: the node's side of the fish/ground_truth match may form a moment later
        while not images and node.alive() and time.monotonic() < deadline:
            sent.append(base_ns + len(sent) * 10 ** 9 // 30)
            truth_pub.publish(make_odometry(sent[-1], (0.3, 0.3, 0.5), (0.0, 0.0, 0.0)))
            probe.spin(1 / 30, lambda: bool(images))
        assert images, node.log_tail()
        codes = graph.stop()
    log = node.log_tail(100)
    assert codes['camera_emulator'] == 0 and 'Traceback' not in log, log
    image = images[0]
    assert (image.width, image.height, image.encoding) == (640, 480, 'bgr8')
    assert image.header.stamp.sec * 10 ** 9 + image.header.stamp.nanosec in sent


@pytest.mark.parametrize('source, message', [
    ('{tmp}/missing.avi', 'no such file or folder'),
    ('{tmp}/corrupt.avi', 'cannot be read'),
    ('camera:99', 'cannot be opened'),
])
def test_bad_sources_end_the_node_cleanly(rendered, ros_env, tmp_path, source, message):
    from fish_bringup import runner
    (tmp_path / 'corrupt.avi').write_bytes(np.random.default_rng(0).bytes(20000))
    params = params_file(tmp_path, source=source.format(tmp=tmp_path),
                         calibration_file=str(rendered / 'calibration.yaml'))
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        deadline = time.monotonic() + 30
        while node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not node.alive()
    log = node.log_tail(50)
    assert node.proc.returncode == 2, log
    assert message in log and 'Traceback' not in log and log.count('\n') <= 3


def test_missing_calibration_ends_the_node_cleanly(rendered, ros_env, tmp_path):
    from fish_bringup import runner
    params = params_file(tmp_path, source=str(rendered / 'video.avi'), calibration_file=str(tmp_path / 'none.yaml'))
    with runner.Graph(ros_env, str(tmp_path / 'logs'), params) as graph:
        node = graph.start('fish_tracker', 'tracker_node')
        deadline = time.monotonic() + 30
        while node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
    assert node.proc.returncode == 2 and 'run calibrate_camera' in node.log_tail()
