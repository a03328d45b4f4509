"""camera_emulator: the synthetic overhead camera looking at an emulated robot, live on image_raw.

Renders one frame (fish_emulation.synthetic.SyntheticCamera: perspective, lens distortion, motion
blur, noise, lighting) for every true state the emulated robot publishes on fish/ground_truth
(robot_emulator with truth_rate: 30, i.e. a 30 Hz camera), stamped with that state's time, the
capture time. tracker_node then measures the robot from the images exactly as in the lab.

Rendering takes ~5 ms a frame on one core; it runs on a thread of its own and, when it falls
behind, renders the newest state and counts the states it skipped (a throttled warning, `skipped`
on /diagnostics, WARN while it skips). image_raw is reliable by default, as tracker_node
subscribes (fish_tracker.image_qos). The ~/occlude service hides
the robot from the camera for occlusion_duration seconds (as if something opaque were over it),
for testing what the graph does when the tracker loses the robot.
"""

import threading
import time

from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import Image
from std_srvs.srv import Trigger

from fish_core.frames import world_state_to_body_twist
from fish_ros.diagnostics import Since, Updater, level_of
from fish_ros.msg_conv import MessageError, odometry_to_state
from fish_ros.params import declare_schema
from fish_ros.ros_node import RELIABLE, run
from fish_tracker.image_conv import array_to_image, single_threaded_opencv
from fish_tracker.image_qos import PUBLISHER_DEPTH, image_qos

from .synthetic import CAMERA, SceneConfig, SyntheticCamera, camera_effects

PARAMETERS = CAMERA


class CameraEmulatorNode(Node):
    def __init__(self):
        super().__init__('camera_emulator')
        self.p = p = declare_schema(self, PARAMETERS)
        self.camera = SyntheticCamera(SceneConfig(), camera_effects(p), seed=p['seed'])
        self.frame_id, self.occlusion_duration = p['frame_id'], p['occlusion_duration']
        self.lock = threading.Condition()
        self.latest = None          # (stamp ns, pose, twist) waiting to be rendered
        self.origin_ns = None       # capture time of the first frame: t = 0 of the camera's lighting/events
        self.hidden_until_ns = 0
        self.counts = {'frames': 0, 'skipped': 0, 'hidden': 0, 'rejected': 0}
        self.since = Since()        # skipped states since the last status
        self.render_ms = 0.0
        self.running = True
        self.image_pub = self.create_publisher(Image, 'image_raw', image_qos(p['image_reliability'], PUBLISHER_DEPTH))
        self.create_subscription(Odometry, 'fish/ground_truth', self.on_truth, RELIABLE)
        self.create_service(Trigger, '~/occlude', self.on_occlude)
        self.updater = Updater(self, 'camera', 'synthetic', self.camera_status)
        self.thread = threading.Thread(target=self.render_loop, name='render', daemon=True)
        self.thread.start()
        effects = 'clean' if p['clean'] else f'occlusions {p["occlusion_rate"]}/s'
        self.get_logger().info(f'emulated camera {self.camera.scene.width}x{self.camera.scene.height}, seed '
                               f'{p["seed"]}, {effects}; rendering fish/ground_truth')

    def on_truth(self, msg):
        try:
            stamp_ns, state = odometry_to_state(msg)      # fish_core.validation's default rules
        except MessageError as e:
            with self.lock:
                self.counts['rejected'] += 1
            self.get_logger().error(f'rejected fish/ground_truth: {e}; not rendered', throttle_duration_sec=1.0)
            return
        pose, twist = world_state_to_body_twist(state)
        with self.lock:
            skipped = self.latest is not None
            if skipped:
                self.counts['skipped'] += 1
            self.latest = (stamp_ns, pose, twist)
            self.lock.notify()
        if skipped:
            self.get_logger().warning(f'rendering falls behind fish/ground_truth: {self.counts["skipped"]} state(s) '
                                      'skipped so far (the newest is rendered)', throttle_duration_sec=5.0)

    def render_loop(self):
        while True:
            with self.lock:
                while self.running and self.latest is None:
                    self.lock.wait(0.2)
                if not self.running:
                    return
                stamp_ns, pose, twist = self.latest
                self.latest = None
                hidden = stamp_ns < self.hidden_until_ns
            if self.origin_ns is None:
                self.origin_ns = stamp_ns
            t0 = time.perf_counter()
            image, _ = self.camera.render((stamp_ns - self.origin_ns) * 1e-9, None if hidden else pose, twist)
            self.render_ms = (time.perf_counter() - t0) * 1e3
            self.counts['frames'] += 1
            self.counts['hidden'] += int(hidden)
            self.image_pub.publish(array_to_image(image, stamp_ns, self.frame_id))

    def on_occlude(self, request, response):
        now = self.get_clock().now().nanoseconds
        self.hidden_until_ns = now + int(self.occlusion_duration * 1e9)
        response.success = True
        response.message = f'robot hidden from the camera for {self.occlusion_duration} s'
        self.get_logger().info(response.message)
        return response

    def camera_status(self):
        with self.lock:
            counts = dict(self.counts)
        values = {**counts, 'render_ms': f'{self.render_ms:.1f}',
                  'robot_hidden': self.hidden_until_ns > self.get_clock().now().nanoseconds}
        return (*level_of(rejected=self.since('rejected', counts['rejected']),
                          overrun=self.since('skipped', counts['skipped']), ok='rendering'), values)

    def close(self):
        with self.lock:
            self.running = False
            self.lock.notify()
        self.thread.join(timeout=2.0)


def main(args=None):
    single_threaded_opencv()
    return run(CameraEmulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
