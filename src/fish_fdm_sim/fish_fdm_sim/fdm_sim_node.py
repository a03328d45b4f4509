"""fdm_sim_node: stands in for tracker plus robot. A coil command in, one Odometry at the step's end.

The node owns simulated time: it publishes /clock, so the rest of the graph runs with
use_sim_time:=true and a run goes as fast as the controller allows (real_time_factor 0) or paced
against the wall clock (real_time_factor > 0, e.g. 1.0 to watch it live). Sim time only advances
while a step runs (lockstep): time the controller spends solving costs no sim time here.

Like bridge_node, it publishes each command it applies on fish/coil_sent, stamped with the sim time
the step started, so a recorded bag says what the robot ran and when. A pose on /initialpose
(geometry_msgs/PoseWithCovarianceStamped, RViz's "2D Pose Estimate") puts the robot there at rest
between steps: the hand that picks the robot up and puts it back during data collection.
"""

import collections
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from fish_core import assets, fdm
from fish_ros.msg_conv import (
    BODY_FRAME,
    TANK_FRAME,
    MessageError,
    coil_command_to_on_times,
    diagnostic_status,
    make_odometry,
    ns_to_stamp,
    quaternion_to_yaw,
)
from fish_ros.ros_node import ConfigError, declare, run

from .simulator import FdmRobot, PlantRobot, validate_start

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class FdmSimNode(Node):
    def __init__(self):
        super().__init__('fdm_sim_node')
        model = declare(self, 'model', 'fdm', "robot to simulate: 'fdm' (the learned FDM, the paper's "
                        "simulation) or 'plant' (the reference plant)", read_only=True)
        fdm_file = declare(self, 'fdm_file', '', 'FDM model file for model=fdm; empty: the shipped one',
                           read_only=True)
        seed = declare(self, 'seed', 0, 'seed of the plant noise', 0, 2**31 - 1, read_only=True)
        pose = declare(self, 'initial_pose', [0.10, 0.45, 0.0], 'start pose x, y (m), yaw (rad) in the tank frame',
                       read_only=True)
        twist = declare(self, 'initial_twist', [0.0, 0.0, 0.0], 'start body twist v_x, v_y (m/s), omega (rad/s)',
                        read_only=True)
        self.rtf = declare(self, 'real_time_factor', 0.0, 'sim seconds per wall second; 0 = no pacing', 0.0, 100.0,
                           read_only=True)
        clock_rate = declare(self, 'clock_rate', 50.0, 'wall rate (Hz) of /clock ticks inside a paced step',
                             1.0, 1000.0, read_only=True)
        self.min_on = declare(self, 'on_time_min', 0.0, 'shortest on-time accepted (s)', 0.0, 2.0, read_only=True)
        self.max_on = declare(self, 'on_time_max', 1.5, 'longest on-time accepted (s)', 0.0, 2.0, read_only=True)
        idle = declare(self, 'idle_publish_period', 1.0, 'while no step runs, re-publish the last odometry '
                       '(same stamp) this often (wall s), so a late or restarted controller gets a state',
                       0.05, 60.0, read_only=True)
        self.min_subscribers = declare(self, 'min_subscribers', 1, 'publish the first state only once this many '
                                       'subscribers listen on fish/odom (so none misses the start)', 0, 100,
                                       read_only=True)
        self.min_sent_subscribers = declare(self, 'min_sent_subscribers', 0, 'and this many on fish/coil_sent '
                                            '(a recorder)', 0, 100, read_only=True)
        if model == 'fdm':
            try:
                self.robot = FdmRobot(fdm.load(fdm_file or assets.shipped(assets.FDM)))
            except fdm.ModelError as e:
                raise ConfigError(str(e)) from e
        elif model == 'plant':
            self.robot = PlantRobot(seed=seed)
        else:
            raise ConfigError(f"model must be 'fdm' or 'plant', got {model!r}")
        try:
            validate_start(pose, twist)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self.sim_ns = 0
        self.steps = 0
        self.pose, self.twist = self.robot.reset(pose, twist)
        self.true_pose, self.true_twist = self.pose, self.twist
        self.queue = collections.deque()
        self.pending = None          # (end_ns, step) of the step being paced
        self.last_error = ''

        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'fish/ground_truth', RELIABLE)
        self.clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.sent_pub = self.create_publisher(DiagnosticArray, 'fish/coil_sent', RELIABLE)
        self.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE)
        self.create_subscription(PoseWithCovarianceStamped, '/initialpose', self.on_place, RELIABLE)
        self.tick_period = 1.0 / clock_rate
        self.idle_period = idle
        self.last_publish = 0.0
        self.started = False
        self.create_timer(0.05, self.on_idle)
        self.tick_timer = None
        self.publish_clock()
        self.get_logger().info(f'simulating the {self.robot.kind} from pose {list(pose)}, '
                               f'real_time_factor {self.rtf}; waiting for {self.min_subscribers} '
                               'subscriber(s) on fish/odom')

    # --- commands ---------------------------------------------------------------------------
    def on_command(self, msg):
        try:
            left, right = coil_command_to_on_times(msg)
            for side, t in (('left', left), ('right', right)):
                if not self.min_on <= t <= self.max_on:
                    raise MessageError(f'{side} on-time {t} s outside [{self.min_on}, {self.max_on}] s')
        except MessageError as e:
            self.last_error = f'rejected command: {e}'
            self.get_logger().error(self.last_error)
            self.publish_diagnostics(DiagnosticStatus.ERROR)
            return
        if not self.started:
            self.get_logger().warning('command before the start state was published; ignored')
            return
        self.queue.append((left, right))
        if self.pending is not None:
            self.get_logger().warning(f'command arrived during a running step; queued ({len(self.queue)})')
        else:
            self.start_next()

    def start_next(self):
        while self.queue and self.pending is None:
            left, right = self.queue.popleft()
            step = self.robot.step(left, right)
            end_ns = self.sim_ns + int(round(step.duration_s * 1e9))
            self.publish_sent(left, right, step.duration_s)
            if self.rtf <= 0.0:
                self.finish(end_ns, step)
            else:
                self.pending = (end_ns, step)
                self.tick_timer = self.create_timer(self.tick_period, self.on_tick)

    def on_tick(self):
        end_ns, step = self.pending
        self.sim_ns = min(end_ns, self.sim_ns + int(self.tick_period * self.rtf * 1e9))
        if self.sim_ns < end_ns:
            self.publish_clock()
            return
        self.destroy_timer(self.tick_timer)
        self.tick_timer = None
        self.pending = None
        self.finish(end_ns, step)
        self.start_next()

    def finish(self, end_ns, step):
        self.sim_ns = end_ns
        self.steps += 1
        self.pose, self.twist = step.pose, step.twist
        self.true_pose, self.true_twist = step.true_pose, step.true_twist
        self.publish_clock()
        self.publish_state()
        self.publish_diagnostics(DiagnosticStatus.OK, duration_s=step.duration_s)

    def on_place(self, msg):
        p = msg.pose.pose
        pose = (p.position.x, p.position.y, quaternion_to_yaw(p.orientation))
        try:
            validate_start(pose, (0.0, 0.0, 0.0))
        except ValueError as e:
            self.get_logger().error(f'/initialpose rejected: {e}')
            return
        if self.pending is not None or self.queue:
            self.get_logger().error('/initialpose rejected: a step is running')
            return
        self.pose, self.twist = self.robot.reset(pose, (0.0, 0.0, 0.0))
        self.true_pose, self.true_twist = tuple(pose), (0.0, 0.0, 0.0)
        self.get_logger().info(f'robot placed at {[round(v, 3) for v in pose]}, at rest')
        if self.started:
            self.publish_state()

    # --- output -----------------------------------------------------------------------------
    def publish_sent(self, left, right, duration_s):
        """fish/coil_sent, the keys bridge_node uses: the command as the robot ran it."""
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(self.sim_ns)
        arr.status = [diagnostic_status('fdm_sim_node: command', self.robot.kind, DiagnosticStatus.OK, 'acked', {
            'seq': self.steps + 1, 'kind': 'command', 'result': 'acked', 'left_on_time_s': f'{left:.6f}',
            'right_on_time_s': f'{right:.6f}', 'sent_ns': self.sim_ns, 'duration_s': f'{duration_s:.6f}'})]
        self.sent_pub.publish(arr)

    def on_idle(self):
        if not self.started:
            if (self.odom_pub.get_subscription_count() < self.min_subscribers
                    or self.sent_pub.get_subscription_count() < self.min_sent_subscribers):
                return
            self.started = True
            self.get_logger().info('start state published')
        elif self.pending is not None or self.queue or time.monotonic() - self.last_publish < self.idle_period:
            return
        self.publish_clock()
        self.publish_state()

    def publish_clock(self):
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.sim_ns)))

    def publish_state(self):
        self.last_publish = time.monotonic()
        self.odom_pub.publish(make_odometry(self.sim_ns, self.pose, self.twist, self.robot.pose_std,
                                            self.robot.twist_std, TANK_FRAME, BODY_FRAME))
        self.truth_pub.publish(make_odometry(self.sim_ns, self.true_pose, self.true_twist,
                                             frame_id=TANK_FRAME, child_frame_id=BODY_FRAME))

    def publish_diagnostics(self, level, duration_s=None):
        values = {'model': self.robot.kind, 'steps': self.steps, 'sim_time_s': f'{self.sim_ns * 1e-9:.3f}'}
        if duration_s is not None:
            values['last_step_s'] = f'{duration_s:.3f}'
        message = self.last_error if level != DiagnosticStatus.OK else 'stepping'
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(self.sim_ns)
        arr.status = [diagnostic_status('fdm_sim_node: simulation', self.robot.kind, level, message, values)]
        self.diag_pub.publish(arr)


def main(args=None):
    return run(FdmSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
