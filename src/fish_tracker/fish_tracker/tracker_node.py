"""tracker_node: overhead-camera frames in, the robot's Odometry out, one message per tracked frame.

Frames come from a sensor_msgs/Image topic (`image_raw`; remap it), a camera, a video file or a
folder of images (`source`; fish_tracker.sources). Each goes through fish_tracker.tracking.Tracker
(no ROS there); a frame with an accepted measurement gives one nav_msgs/Odometry on fish/odom,
stamped with its capture time. While the robot is not seen nothing is published and /diagnostics
says why (fish_tracker.track_status). Files and folders are read on a thread; at their end the
node exits with status 0 (exit_at_end). A bad source, calibration or parameter stops the node at
start with `[fatal] ...` and status 2. Parameters: PARAMETERS (docs/interfaces.md).
"""

import time

from nav_msgs.msg import Odometry
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Image

from fish_core.frames import BODY_FRAME, TANK_FRAME
from fish_ros.diagnostics import Updater
from fish_ros.msg_conv import make_odometry, stamp_to_ns
from fish_ros.params import declare_schema
from fish_ros.ros_node import RELIABLE, ConfigError, run

from .image_conv import ImageError, image_to_array, single_threaded_opencv
from .image_qos import image_qos
from .sources import SOURCE, FrameReader, SourceError, open_source
from .track_status import STATUS, TrackStatus, event_text, incompatible_qos_text, startup_text
from .tracking import TRACKER, FrameSizeError, tracker_from

PARAMETERS = SOURCE + TRACKER + STATUS


class TrackerNode(Node):
    def __init__(self):
        super().__init__('tracker_node')
        self.p = p = declare_schema(self, PARAMETERS)
        try:
            self.tracker = tracker_from(p)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        cal = self.tracker.calibration
        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.exit_status, self.reader = 0, None      # 1 when the frame source failed; the FrameReader of a source
        if p['source'] == 'topic':
            name = f'topic {self.resolve_topic_name("image_raw")} ({p["image_reliability"]})'
            events = SubscriptionEventCallbacks(incompatible_qos=self.on_incompatible_qos,
                                                message_lost=self.on_images_lost)
            self.create_subscription(Image, 'image_raw', self.on_image, image_qos(p['image_reliability']),
                                     event_callbacks=events)
        else:
            try:
                source = open_source(p['source'], fps=p['fps'], width=cal.image_width, height=cal.image_height)
            except SourceError as e:
                raise ConfigError(str(e)) from e
            name = source.description
            self.reader = FrameReader(source, lambda: self.get_clock().now().nanoseconds, self.process_frame,
                                      self.on_source_end, p['playback_rate'], p['stamp_origin'], p['camera_latency'],
                                      ready=lambda: self.odom_pub.get_subscription_count() >= p['min_subscribers'])
        self.status = TrackStatus(name)
        self.updater = Updater(self, 'tracker', name, self.status.summary, period_s=p['diagnostics_period'])
        if self.reader is not None:
            self.reader.start()
        self.create_timer(0.1, self.on_watch)
        self.get_logger().info(startup_text(p, cal, name))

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
        self.count_problem('incompatible_qos', incompatible_qos_text(self.status.source_name))

    def on_images_lost(self, status):
        self.status.count('images_lost', int(status.total_count_change))
        self.get_logger().warning(f'{status.total_count_change} image(s) lost in transport (total '
                                  f'{status.total_count})', throttle_duration_sec=5.0)

    def on_source_end(self, error, warning, stopped):           # on the frame thread (FrameReader)
        if error is not None:
            self.count_problem('source_failed', str(error))
            self.exit_status = 1
        warning, end = self.status.source_ended(warning, stopped)
        if warning:
            self.get_logger().warning(warning)
        if end:
            self.get_logger().info(end)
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
        if event_text(r):
            self.get_logger().info(event_text(r))
        if changed:
            self.publish_diagnostics()

    def count_problem(self, key, message):
        if self.status.report_problem(key, message):
            self.get_logger().error(message)
        self.publish_diagnostics()

    # --- output -----------------------------------------------------------------------------
    def publish_diagnostics(self):
        self.updater.update()

    def on_watch(self):
        if self.status.finished and (self.p['exit_at_end'] or self.exit_status):
            self.publish_diagnostics()
            raise ExternalShutdownException()       # run() treats it as a clean shutdown

    def close(self):
        if self.reader is not None:
            self.reader.close()


def main(args=None):
    single_threaded_opencv()
    return run(TrackerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
