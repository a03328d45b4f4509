"""tracker_node: overhead-camera frames in, the robot's Odometry out, one message per tracked frame.

Frames come from a sensor_msgs/Image topic (`image_raw`, the camera-driver convention; remap it),
a camera device, a video file or a folder of images (parameter `source`). Every frame goes
through fish_tracker.tracking.Tracker (detector, calibration, Kalman filter; no ROS there); a
frame with an accepted marker measurement gives one nav_msgs/Odometry on fish/odom stamped with
the frame's capture time: the Image header stamp, the grab time of a camera minus its latency, or
stamp_origin + the frame's time in a file. While the robot is not seen nothing is published and
/diagnostics says why; the track is re-acquired by itself.

Files and folders are read on a worker thread, paced at playback_rate; at their end the node
exits with status 0 (exit_at_end) after logging what it read. A source that cannot be opened, or
a missing or malformed calibration, stops the node at start with a one-line error and status 2.
"""

import collections
import statistics
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from fish_ros.msg_conv import BODY_FRAME, TANK_FRAME, diagnostic_status, make_odometry, ns_to_stamp, stamp_to_ns
from fish_ros.ros_node import ConfigError, declare, run

from . import calibration as calib
from .detector import DetectorConfig
from .image_conv import ImageError, image_to_array, single_threaded_opencv
from .image_qos import image_qos
from .pose_filter import FilterConfig
from .sources import SourceError, open_source
from .tracking import COASTING, LOST, TRACKING, Tracker, TrackerConfig

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class TrackerNode(Node):
    def __init__(self):
        super().__init__('tracker_node')
        source = declare(self, 'source', 'topic', "where frames come from: 'topic' (sensor_msgs/Image on image_raw), "
                         "'camera:N' or '/dev/videoN', a video file, or a folder of images", read_only=True)
        cal_file = declare(self, 'calibration_file', '', 'calibration YAML written by calibrate_camera (required)',
                           read_only=True)
        marker_id = declare(self, 'marker_id', 0, 'ArUco id of the marker on the robot', 0, 999, read_only=True)
        dictionary = declare(self, 'dictionary', 'DICT_4X4_50', 'ArUco dictionary of the robot marker',
                             read_only=True)
        marker_size = declare(self, 'marker_size', 0.020, "side of the robot marker's black square (m)",
                              0.002, 0.2, read_only=True)
        self.fps = declare(self, 'fps', 30.0, 'frame rate of a folder of images; requested from a camera; for a '
                           'video whose file has none (Hz)', 1.0, 240.0, read_only=True)
        self.playback_rate = declare(self, 'playback_rate', 1.0, 'files and folders: recording seconds per wall '
                                     'second; 0 = as fast as frames are processed', 0.0, 100.0, read_only=True)
        self.stamp_origin = declare(self, 'stamp_origin', -1.0, 'files and folders: a frame is stamped origin + its '
                                    'time in the recording (s); negative: origin = the node clock at the first frame',
                                    -1.0, 1.0e10, read_only=True)
        self.min_subscribers = declare(self, 'min_subscribers', 0, 'files and folders: start reading once this many '
                                       'subscribers listen on fish/odom', 0, 100, read_only=True)
        self.exit_at_end = declare(self, 'exit_at_end', True, 'files and folders: shut the node down at the end',
                                   read_only=True)
        self.latency_ns = int(declare(self, 'camera_latency', 0.0, 'cameras: exposure-to-grab delay subtracted from '
                                      'the grab time (s)', 0.0, 1.0, read_only=True) * 1e9)
        lost = declare(self, 'lost_timeout', 0.3, 'without a detection for this long (s) the track is lost and '
                       '/diagnostics warns', 0.05, 10.0, read_only=True)
        fc = FilterConfig(
            position_std_m=declare(self, 'position_noise', 5e-5, 'measurement noise of one frame\'s marker '
                                   'position (m)', 1e-6, 0.05, read_only=True),
            yaw_std_rad=declare(self, 'heading_noise', 0.003, 'measurement noise of one frame\'s heading (rad)',
                                1e-5, 0.5, read_only=True),
            accel_psd=declare(self, 'acceleration_noise', 1e-4, 'filter process noise: white acceleration of x and '
                              'y (m^2/s^3)', 1e-6, 100.0, read_only=True),
            yaw_accel_psd=declare(self, 'yaw_acceleration_noise', 0.2, 'filter process noise: white angular '
                                  'acceleration (rad^2/s^3)', 1e-6, 1000.0, read_only=True))
        dc = DetectorConfig(dictionary=dictionary, marker_id=marker_id,
                            min_correlation=declare(self, 'min_correlation', 0.8, 'ECC correlation a detection needs '
                                                    'with the marker pattern', 0.0, 1.0, read_only=True),
                            blur_px=declare(self, 'template_blur', 0.7, 'blur of the marker template (lens + pixel), '
                                            'image pixels', 0.0, 5.0, read_only=True))
        reliability = declare(self, 'image_reliability', 'reliable', "QoS of the image_raw subscription (KEEP_LAST "
                              "1: the newest frame): 'reliable' (no transport drops; the project's camera "
                              "publishers) or 'best_effort' (for a driver that publishes best effort; large images "
                              "may be dropped by the transport, counted on /diagnostics)", read_only=True)
        diag_period = declare(self, 'diagnostics_period', 1.0, 'period of /diagnostics (s); also sent on every '
                              'change of track status', 0.1, 60.0, read_only=True)
        if not cal_file:
            raise ConfigError('calibration_file is required: write one with calibrate_camera (docs/tracker.md)')
        try:
            self.calibration = calib.load(cal_file)
            self.tracker = Tracker(self.calibration, TrackerConfig(detector=dc, filter=fc, marker_size_m=marker_size,
                                                                   lost_after_s=lost))
        except (calib.CalibrationError, ValueError) as e:
            raise ConfigError(str(e)) from e

        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.lock = threading.Lock()
        self.counts = collections.Counter()
        self.proc_ms = collections.deque(maxlen=100)
        self.arrivals = collections.deque(maxlen=60)
        self.status = LOST
        self.last_seen_ns = None
        self.last_stamp_ns = None
        self.problem = ''            # an ERROR for /diagnostics (source failure, wrong image size)
        self.finished = False
        self.exit_status = 0
        self.stop = threading.Event()
        self.source = None
        self.thread = None
        if source == 'topic':
            try:
                qos = image_qos(reliability)
            except ValueError as e:
                raise ConfigError(f'image_reliability: {e}') from e
            self.source_name = f'topic {self.resolve_topic_name("image_raw")} ({reliability})'
            events = SubscriptionEventCallbacks(incompatible_qos=self.on_incompatible_qos,
                                                message_lost=self.on_images_lost)
            self.create_subscription(Image, 'image_raw', self.on_image, qos, event_callbacks=events)
        else:
            try:
                self.source = open_source(source, fps=self.fps, width=self.calibration.image_width,
                                          height=self.calibration.image_height)
            except SourceError as e:
                raise ConfigError(str(e)) from e
            self.source_name = self.source.description
            self.thread = threading.Thread(target=self.read_source, name='frames', daemon=True)
            self.thread.start()
        self.create_timer(diag_period, self.publish_diagnostics)
        self.create_timer(0.1, self.on_watch)
        self.get_logger().info(f'tracking marker {marker_id} ({dictionary}, {marker_size * 1000:g} mm) from '
                               f'{self.source_name}; calibration {cal_file} ({self.calibration.method}, plane '
                               f'{self.calibration.plane_height_m:g} m)')

    # --- input ------------------------------------------------------------------------------
    def on_image(self, msg):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns == 0:
            stamp_ns = self.get_clock().now().nanoseconds
            if not self.counts['unstamped']:
                self.get_logger().warning('image without a stamp: using the arrival time (capture time unknown)')
            self.counts['unstamped'] += 1
        try:
            image = image_to_array(msg)
        except ImageError as e:
            self.count_problem('bad_image', f'image dropped: {e}')
            return
        self.process_frame(image, stamp_ns)

    def on_incompatible_qos(self, status):
        self.count_problem('incompatible_qos', 'an image_raw publisher has QoS incompatible with this subscription '
                           f'({self.source_name}): its images do not arrive; for a best-effort publisher set '
                           'image_reliability to best_effort')

    def on_images_lost(self, status):
        with self.lock:
            self.counts['images_lost'] += int(status.total_count_change)
        self.get_logger().warning(f'{status.total_count_change} image(s) lost in transport (total '
                                  f'{status.total_count})', throttle_duration_sec=5.0)

    def read_source(self):
        src = self.source
        try:
            while not self.stop.is_set() and self.odom_pub.get_subscription_count() < self.min_subscribers:
                self.stop.wait(0.05)
            wall0, origin_ns = None, None
            while not self.stop.is_set():
                frame = src.read()
                if frame is None:
                    break
                if src.live:
                    stamp_ns = frame.capture_ns - self.latency_ns
                else:
                    if wall0 is None:
                        wall0 = time.monotonic()
                        origin_ns = (self.get_clock().now().nanoseconds if self.stamp_origin < 0
                                     else int(round(self.stamp_origin * 1e9)))
                    if self.playback_rate > 0:
                        delay = wall0 + frame.media_time_s / self.playback_rate - time.monotonic()
                        if delay > 0 and self.stop.wait(delay):
                            break
                    stamp_ns = origin_ns + int(round(frame.media_time_s * 1e9))
                self.process_frame(frame.image, stamp_ns)
        except SourceError as e:
            self.count_problem('source_failed', str(e))
            self.exit_status = 1
        finally:
            if src.warning:
                self.get_logger().warning(src.warning)
                self.problem = self.problem or src.warning
            if not self.stop.is_set():
                c = self.counts
                self.get_logger().info(f'end of {self.source_name}: {c["frames"]} frames, {c["published"]} '
                                       f'published, {c["lost"]} times lost')
            self.finished = True

    def process_frame(self, image, stamp_ns):
        cal = self.calibration
        if image.shape[1] != cal.image_width or image.shape[0] != cal.image_height:
            self.count_problem('wrong_size', f'frame is {image.shape[1]}x{image.shape[0]}, the calibration is for '
                               f'{cal.image_width}x{cal.image_height}: frame dropped')
            return
        t0 = time.perf_counter()
        try:
            r = self.tracker.process(image, stamp_ns)
        except ValueError as e:
            self.counts['out_of_order'] += 1
            self.get_logger().warning(f'frame dropped: {e}', throttle_duration_sec=5.0)
            return
        if r.publish:
            self.odom_pub.publish(make_odometry(r.stamp_ns, r.pose, r.twist, r.pose_std, r.twist_std,
                                                TANK_FRAME, BODY_FRAME))
        with self.lock:
            self.proc_ms.append((time.perf_counter() - t0) * 1e3)
            self.arrivals.append(time.monotonic())
            c = self.counts
            c['frames'] += 1
            c['published'] += r.publish
            if r.publish:
                c['found_in_' + r.search] += 1
                self.last_seen_ns = r.stamp_ns
            if r.rejected:
                c['rejected'] += 1
            if r.event:
                c[r.event] += 1
            self.last_stamp_ns = r.stamp_ns
            changed = r.status != self.status
            self.status = r.status
        if r.event in ('acquired', 'reacquired', 'restarted', 'lost'):
            self.get_logger().info(f'{r.event} at stamp {r.stamp_ns * 1e-9:.3f} s'
                                   + (f': {r.pose[0]:.3f}, {r.pose[1]:.3f} m' if r.publish else ''))
        if changed:
            self.publish_diagnostics()

    def count_problem(self, key, message):
        with self.lock:
            first = not self.counts[key]
            self.counts[key] += 1
            self.problem = message
        if first:
            self.get_logger().error(message)
        self.publish_diagnostics()

    # --- output -----------------------------------------------------------------------------
    def publish_diagnostics(self):
        with self.lock:
            c = dict(self.counts)
            status, problem, last_seen, last_stamp = self.status, self.problem, self.last_seen_ns, self.last_stamp_ns
            ms = statistics.median(self.proc_ms) if self.proc_ms else float('nan')
            arr = list(self.arrivals)
        rate = (len(arr) - 1) / (arr[-1] - arr[0]) if len(arr) > 1 and arr[-1] > arr[0] else 0.0
        if problem:
            level, message = DiagnosticStatus.ERROR, problem
        elif status == TRACKING:
            level, message = DiagnosticStatus.OK, 'tracking'
        elif status == COASTING:
            level, message = DiagnosticStatus.OK, 'tracking (marker not seen in the last frame)'
        elif last_seen is None:
            level, message = DiagnosticStatus.WARN, 'searching: robot not detected yet, no odometry published'
        else:
            gone = (last_stamp - last_seen) * 1e-9 if last_stamp is not None else float('nan')
            level, message = DiagnosticStatus.WARN, f'lost: robot not seen for {gone:.2f} s, no odometry published'
        if self.finished and not problem:
            message += '; end of stream'
        values = {'status': status, 'source': self.source_name, 'frames': c.get('frames', 0),
                  'published': c.get('published', 0), 'found_in_window': c.get('found_in_window', 0),
                  'found_in_frame': c.get('found_in_frame', 0), 'lost': c.get('lost', 0),
                  'reacquired': c.get('reacquired', 0), 'rejected': c.get('rejected', 0),
                  'dropped_out_of_order': c.get('out_of_order', 0), 'dropped_bad_image': c.get('bad_image', 0),
                  'dropped_wrong_size': c.get('wrong_size', 0), 'images_lost_in_transport': c.get('images_lost', 0),
                  'input_rate_hz': f'{rate:.1f}',
                  'processing_ms_median': f'{ms:.2f}', 'last_stamp_ns': last_stamp if last_stamp is not None else '',
                  'end_of_stream': self.finished}
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_stamp(self.get_clock().now().nanoseconds)
        msg.status = [diagnostic_status('tracker_node: tracker', self.source_name, level, message, values)]
        self.diag_pub.publish(msg)

    def on_watch(self):
        if self.finished and (self.exit_at_end or self.exit_status):
            self.publish_diagnostics()
            raise ExternalShutdownException()       # run() treats it as a clean shutdown

    def close(self):
        self.stop.set()
        if self.thread is not None:
            self.thread.join(timeout=5.0)
        if self.source is not None:
            self.source.close()


def main(args=None):
    single_threaded_opencv()
    nodes = []

    def factory():
        nodes.append(TrackerNode())
        return nodes[-1]

    status = run(factory, args)
    return status or (nodes[0].exit_status if nodes else 0)


if __name__ == '__main__':
    raise SystemExit(main())
