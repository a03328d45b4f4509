"""tracker_node: overhead-camera frames in, the robot's Odometry out, one message per tracked frame.

Frames come from a sensor_msgs/Image topic (`image_raw`; remap it), a camera, a video file or a
folder of images (`source`; fish_tracker.sources). Each goes through fish_tracker.tracking.Tracker
(no ROS there); a frame with an accepted measurement gives one nav_msgs/Odometry on fish/odom,
stamped with its capture time. While the robot is not seen nothing is published and /diagnostics
says why (fish_tracker.track_status). Files and folders are read on a thread; at their end the
node exits with status 0 (exit_at_end). A bad source, calibration or parameter stops the node at
start with `[fatal] ...` and status 2. Parameters: PARAMETERS (docs/interfaces.md).
"""

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from fish_ros.msg_conv import BODY_FRAME, TANK_FRAME, make_odometry, stamp_to_ns
from fish_ros.params import declare_schema
from fish_ros.ros_node import ConfigError, diagnostic_array, run

from . import calibration as calib
from .image_conv import ImageError, image_to_array, single_threaded_opencv
from .image_qos import image_qos
from .sources import SOURCE, SourceError, open_source, stamped_frames
from .track_status import STATUS, TrackStatus
from .tracking import TRACKER, FrameSizeError, Tracker, tracker_config

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
PARAMETERS = SOURCE + TRACKER + STATUS


class TrackerNode(Node):
    def __init__(self):
        super().__init__('tracker_node')
        self.p = p = declare_schema(self, PARAMETERS)
        if not p['calibration_file']:
            raise ConfigError('calibration_file is required: write one with calibrate_camera (docs/tracker.md)')
        try:
            self.calibration = cal = calib.load(p['calibration_file'])
            self.tracker = Tracker(cal, tracker_config(p))
        except (calib.CalibrationError, ValueError) as e:
            raise ConfigError(str(e)) from e
        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.exit_status = 0
        self.stop = threading.Event()
        self.source = self.thread = None
        if p['source'] == 'topic':
            name = f'topic {self.resolve_topic_name("image_raw")} ({p["image_reliability"]})'
            events = SubscriptionEventCallbacks(incompatible_qos=self.on_incompatible_qos,
                                                message_lost=self.on_images_lost)
            self.create_subscription(Image, 'image_raw', self.on_image, image_qos(p['image_reliability']),
                                     event_callbacks=events)
        else:
            try:
                self.source = open_source(p['source'], fps=p['fps'], width=cal.image_width, height=cal.image_height)
            except SourceError as e:
                raise ConfigError(str(e)) from e
            name = self.source.description
            self.thread = threading.Thread(target=self.read_source, name='frames', daemon=True)
        self.status = TrackStatus(name)
        if self.thread is not None:
            self.thread.start()
        self.create_timer(p['diagnostics_period'], self.publish_diagnostics)
        self.create_timer(0.1, self.on_watch)
        self.get_logger().info(f'tracking marker {p["marker_id"]} ({p["dictionary"]}, {p["marker_size"] * 1000:g} mm) '
                               f'from {name}; calibration {p["calibration_file"]} ({cal.method}, plane '
                               f'{cal.plane_height_m:g} m)')

    # --- input ------------------------------------------------------------------------------
    def on_image(self, msg):
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns == 0:
            stamp_ns = self.get_clock().now().nanoseconds
            if not self.status.count('unstamped'):
                self.get_logger().warning('image without a stamp: using the arrival time (capture time unknown)')
        try:
            image = image_to_array(msg)
        except ImageError as e:
            self.count_problem('bad_image', f'image dropped: {e}')
            return
        self.process_frame(image, stamp_ns)

    def on_incompatible_qos(self, status):
        self.count_problem('incompatible_qos', 'an image_raw publisher has QoS incompatible with this subscription '
                           f'({self.status.source_name}): its images do not arrive; for a best-effort publisher '
                           'set image_reliability to best_effort')

    def on_images_lost(self, status):
        self.status.count('images_lost', int(status.total_count_change))
        self.get_logger().warning(f'{status.total_count_change} image(s) lost in transport (total '
                                  f'{status.total_count})', throttle_duration_sec=5.0)

    def read_source(self):
        p, src = self.p, self.source
        try:
            while not self.stop.is_set() and self.odom_pub.get_subscription_count() < p['min_subscribers']:
                self.stop.wait(0.05)
            for image, stamp_ns in stamped_frames(src, self.stop, lambda: self.get_clock().now().nanoseconds,
                                                  p['playback_rate'], p['stamp_origin'], p['camera_latency']):
                self.process_frame(image, stamp_ns)
        except SourceError as e:
            self.count_problem('source_failed', str(e))
            self.exit_status = 1
        finally:
            if src.warning:
                self.get_logger().warning(src.warning)
                self.status.note(src.warning)
            if not self.stop.is_set():
                self.get_logger().info(self.status.end_text())
            self.status.finished = True

    def process_frame(self, image, stamp_ns):
        t0 = time.perf_counter()
        try:
            r = self.tracker.process(image, stamp_ns)
        except FrameSizeError as e:
            self.count_problem('wrong_size', str(e))
            return
        except ValueError as e:
            self.status.count('out_of_order')
            self.get_logger().warning(f'frame dropped: {e}', throttle_duration_sec=5.0)
            return
        if r.publish:
            self.odom_pub.publish(make_odometry(r.stamp_ns, r.pose, r.twist, r.pose_std, r.twist_std,
                                                TANK_FRAME, BODY_FRAME))
        changed = self.status.record(r, (time.perf_counter() - t0) * 1e3, time.monotonic())
        if r.event in ('acquired', 'reacquired', 'restarted', 'lost'):
            self.get_logger().info(f'{r.event} at stamp {r.stamp_ns * 1e-9:.3f} s'
                                   + (f': {r.pose[0]:.3f}, {r.pose[1]:.3f} m' if r.publish else ''))
        if changed:
            self.publish_diagnostics()

    def count_problem(self, key, message):
        if self.status.report_problem(key, message):
            self.get_logger().error(message)
        self.publish_diagnostics()

    # --- output -----------------------------------------------------------------------------
    def publish_diagnostics(self):
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().nanoseconds, 'tracker_node: tracker',
                                               self.status.source_name, *self.status.summary()))

    def on_watch(self):
        if self.status.finished and (self.p['exit_at_end'] or self.exit_status):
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
    return run(TrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
