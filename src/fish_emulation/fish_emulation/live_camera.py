"""The ROS shell of `render_camera --topic`: the synthetic camera along a plant trajectory, live.

A thread renders and publishes; fish_ros.ros_node.run() spins the node and stops it on SIGINT or
SIGTERM (exit status 0), or when the run's --seconds are over. Paced on the node's clock (the wall
clock): frame k is captured at origin + k / (fps x rate), and each time the thread is free it
renders the newest frame whose capture time has come (camera_run.frame_due), so its stamps never
fall behind the clock; capture times it had no time for are skipped, counted (`skipped` on
/diagnostics, WARN while it skips) and warned about (throttled). fish/ground_truth carries the
plant's true state at every capture time, skipped frames included.
"""

import collections
import statistics
import threading
import time

from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import Image

from fish_ros.diagnostics import Since, Updater, level_of
from fish_ros.msg_conv import make_odometry
from fish_ros.ros_node import RELIABLE
from fish_tracker.image_conv import array_to_image
from fish_tracker.image_qos import PUBLISHER_DEPTH, image_qos

from .camera_run import frame_due
from .synthetic import plant_samples, truth_row

WAIT_SUBSCRIBERS_S = 30.0


class LiveCameraNode(Node):
    def __init__(self, args, camera):
        super().__init__('render_camera')
        self.args, self.camera = args, camera
        self.image_pub = self.create_publisher(Image, 'image_raw', image_qos('reliable', PUBLISHER_DEPTH))
        self.truth_pub = self.create_publisher(Odometry, 'fish/ground_truth', RELIABLE)
        self.lock = threading.Lock()
        self.counts = {'frames': 0, 'skipped': 0}
        self.since = Since()         # frames skipped since the last status
        self.render_ms = collections.deque(maxlen=100)
        self.lag_ms = 0.0            # publish time - capture time of the last frame
        self.rows = []               # ground_truth.csv rows of the published frames
        self.stop = threading.Event()
        self.finished = False
        self.thread = threading.Thread(target=self.loop, name='render', daemon=True)
        self.thread.start()
        self.updater = Updater(self, 'camera', 'synthetic', self.camera_status)
        self.create_timer(0.1, self.on_watch)

    def wait_for_subscribers(self):
        a = self.args
        deadline = time.monotonic() + WAIT_SUBSCRIBERS_S
        while not self.stop.is_set() and (self.image_pub.get_subscription_count() < a.wait_subscribers
                                          or self.truth_pub.get_subscription_count() < a.wait_truth_subscribers):
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f'after {WAIT_SUBSCRIBERS_S:g} s, {self.image_pub.get_subscription_count()} subscriber(s) on '
                    f'image_raw and {self.truth_pub.get_subscription_count()} on fish/ground_truth; starting anyway')
                return
            self.stop.wait(0.05)

    def loop(self):
        try:
            self.wait_for_subscribers()
            self.run_camera()
        finally:
            self.finished = True

    def run_camera(self):
        a = self.args
        last_index = None if not a.seconds else int(a.seconds * a.fps + 1e-9)   # the run's last frame
        samples = plant_samples(a.fps, a.seed, a.start)
        clock = self.get_clock()
        origin_ns = clock.now().nanoseconds
        done, k = -1, -1          # the last frame published; the last sample drawn from the plant
        sample = None
        while not self.stop.is_set() and (last_index is None or done < last_index):
            if a.rate > 0:
                index, skipped, wait = frame_due((clock.now().nanoseconds - origin_ns) * 1e-9 * a.rate, a.fps, done)
            else:                      # unpaced: every frame, as fast as they render
                index, skipped, wait = done + 1, 0, 0.0
            if last_index is not None and index > last_index:
                index, skipped = last_index, last_index - done - 1
            if wait > 0:
                self.stop.wait(wait / a.rate)
                continue
            while k < index:
                sample = next(samples)
                k += 1
                if k < index:          # skipped: its truth still goes out
                    self.truth_pub.publish(make_odometry(origin_ns + int(round(sample[0] * 1e9)), *sample[1:]))
            t, pose, twist = sample
            t0 = time.perf_counter()
            image, info = self.camera.render(t, pose, twist)
            render_ms = (time.perf_counter() - t0) * 1e3
            stamp = origin_ns + int(round(t * 1e9))
            self.image_pub.publish(array_to_image(image, stamp, 'camera'))
            self.truth_pub.publish(make_odometry(stamp, pose, twist))
            with self.lock:
                self.rows.append(truth_row(index, t, pose, twist, info))
                self.counts['frames'] += 1
                self.counts['skipped'] += skipped
                self.render_ms.append(render_ms)
                self.lag_ms = (clock.now().nanoseconds - stamp) * 1e-6
            if skipped:
                self.get_logger().warning(
                    f'rendering falls behind the clock: skipped {skipped} frame(s) before the one captured at '
                    f'{t:.3f} s ({self.counts["skipped"]} in all)', throttle_duration_sec=5.0)
            done = index

    def camera_status(self):
        with self.lock:
            counts = dict(self.counts)
            ms = statistics.median(self.render_ms) if self.render_ms else float('nan')
            lag = self.lag_ms
        level, message = level_of(overrun=self.since('skipped', counts['skipped']), ok='rendering')
        if self.finished:
            message += '; end of the run'
        values = {**counts, 'render_ms_median': f'{ms:.1f}', 'lag_ms': f'{lag:.1f}', 'fps': f'{self.args.fps:g}'}
        return level, message, values

    def on_watch(self):
        if self.finished:
            self.updater.update()
            raise ExternalShutdownException()       # run() treats it as a clean shutdown

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5.0)
