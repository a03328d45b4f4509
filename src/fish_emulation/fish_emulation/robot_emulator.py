"""robot_emulator: the robot's firmware on a pty, optionally swimming the reference plant.

Stands in for radio + robot: bridge_node opens `link_path` as its port (a symlink to a pty the
emulator holds), the emulator ACKs per the protocol, injects the configured faults, and with
`plant: true` runs each accepted command on fish_fdm_sim's reference plant in wall-clock time,
publishing the measured state on fish/odom at each step's end (and the true one on
fish/ground_truth), like fdm_sim_node does in simulation. So

    gmpc_node -> fish/coil_cmd -> bridge_node -> pty -> robot_emulator (plant) -> fish/odom -> gmpc_node

is a closed loop through the real serial code. The services ~/unplug and ~/replug pull and put
back the "dongle". The ROS-free parts are emulator.RobotEmulator, Firmware and PlantDriver.

Threads: the emulator's I/O thread ACKs each frame on receipt; its firmware thread then hands the
accepted commands and stops to the PlantDriver (each with its receipt time); the node's 5 ms poll
timer reports the steps that ended and keeps the plant coasting up to the present between them.
"""

import math
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from fish_bridge import protocol
from fish_fdm_sim.plant import Plant, PlantParams
from fish_ros.msg_conv import BODY_FRAME, TANK_FRAME, diagnostic_status, make_odometry, ns_to_stamp
from fish_ros.ros_node import ConfigError, declare, run

from .emulator import Faults, Firmware, PlantDriver, RobotEmulator

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
POLL_PERIOD_S = 0.002      # a step's end and a camera sample go out at most this late


class RobotEmulatorNode(Node):
    def __init__(self):
        super().__init__('robot_emulator')
        link_path = declare(self, 'link_path', '/tmp/fish_robot', 'path of the pty symlink bridge_node opens as '
                            'its port (created here, removed on exit)', read_only=True)
        max_on_time = declare(self, 'max_on_time', 1.5, 'firmware limit: longer on-times are refused (s)',
                              0.0, 60.0, read_only=True)
        faults = {k: declare(self, k, 0.0, text, 0.0, hi, read_only=True) for k, text, hi in (
            ('drop_rate', 'probability that a frame is lost, each frame, each direction', 1.0),
            ('corrupt_rate', 'probability that a frame gets one bit flipped, each frame, each direction', 1.0),
            ('delay_rate', 'probability that an ACK is delayed', 1.0),
            ('delay_min', 'shortest ACK delay (s)', 60.0),
            ('delay_max', 'longest ACK delay (s)', 60.0))}
        fault_seed = declare(self, 'fault_seed', 0, 'seed of the fault injection', 0, 2**31 - 1, read_only=True)
        use_plant = declare(self, 'plant', True, 'run accepted commands on the reference plant and publish '
                            'its state', read_only=True)
        seed = declare(self, 'seed', 0, 'seed of the plant noise', 0, 2**31 - 1, read_only=True)
        pose = declare(self, 'initial_pose', [0.10, 0.45, 0.0], 'start pose x, y (m), yaw (rad) in the tank frame',
                       read_only=True)
        twist = declare(self, 'initial_twist', [0.0, 0.0, 0.0], 'start body twist v_x, v_y (m/s), omega (rad/s)',
                        read_only=True)
        self.idle_period = declare(self, 'idle_publish_period', 1.0, 'while no step runs, re-publish the last '
                                   'odometry this often (s): with its stamp after a step, with the current time '
                                   'before the first (the robot is at rest)', 0.05, 60.0, read_only=True)
        self.min_subscribers = declare(self, 'min_subscribers', 1, 'publish the first state only once this many '
                                       'subscribers listen on fish/odom', 0, 100, read_only=True)
        self.publish_odom = declare(self, 'publish_odom', True, 'publish the plant\'s measured state on fish/odom '
                                    'at each step\'s end; false when a camera and tracker_node measure it instead',
                                    read_only=True)
        truth_rate = declare(self, 'truth_rate', 0.0, 'publish the true state on fish/ground_truth at this rate '
                             '(Hz, on a fixed grid of capture times, e.g. 30 for the emulated camera); 0: at each '
                             'step\'s end only', 0.0, 1000.0, read_only=True)
        values = list(pose) + list(twist)
        if len(pose) != 3 or len(twist) != 3 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f'initial_pose and initial_twist need 3 finite values each, got {pose}, {twist}')
        if faults['delay_min'] > faults['delay_max']:
            raise ConfigError(f'delay_min {faults["delay_min"]} s > delay_max {faults["delay_max"]} s')

        self.driver = None
        if use_plant:
            self.driver = PlantDriver(Plant(PlantParams(), seed=seed), pose, twist,
                                      sample_period_s=1.0 / truth_rate if truth_rate > 0 else None)
        firmware = Firmware(max_on_time_ms=protocol.on_time_ms(max_on_time), on_command=self.on_firmware_command,
                            on_stop=self.on_firmware_stop)
        self.emulator = RobotEmulator(link_path, Faults(
            drop=faults['drop_rate'], corrupt=faults['corrupt_rate'], delay=faults['delay_rate'],
            delay_min_s=faults['delay_min'], delay_max_s=faults['delay_max'], seed=fault_seed), firmware)
        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'fish/ground_truth', RELIABLE)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.create_service(Trigger, '~/unplug', self.on_unplug)
        self.create_service(Trigger, '~/replug', self.on_replug)
        self.state_stamp_ns = self.get_clock().now().nanoseconds
        self.started = False
        self.last_publish = 0.0
        if self.driver is not None:
            self.create_timer(POLL_PERIOD_S, self.on_poll)
        self.create_timer(1.0, self.publish_diagnostics)
        self.emulator.start()
        self.get_logger().info(f'robot emulator on {link_path}; faults drop {faults["drop_rate"]}, corrupt '
                               f'{faults["corrupt_rate"]}, delay {faults["delay_rate"]}; plant '
                               f'{"from " + str(list(pose)) if use_plant else "off"}')

    # --- firmware hooks (the emulator's firmware thread, after the ACK) ----------------------
    def on_firmware_command(self, left_ms, right_ms, now):
        if self.driver is not None:
            self.driver.command(protocol.on_time_s(left_ms), protocol.on_time_s(right_ms), now)

    def on_firmware_stop(self, now):
        if self.driver is not None:
            self.driver.stop(now)

    # --- plant state out ------------------------------------------------------------------
    def on_poll(self):
        mono = time.monotonic()
        done = self.driver.poll(mono)
        if self.driver.sample_period_s:
            ros_now = self.get_clock().now().nanoseconds
            for t, pose, twist in self.driver.take_samples(mono):
                self.truth_pub.publish(make_odometry(ros_now - int(round((mono - t) * 1e9)), pose, twist,
                                                     frame_id=TANK_FRAME, child_frame_id=BODY_FRAME))
        if not self.publish_odom:
            return
        if done:
            ros_now = self.get_clock().now().nanoseconds
            for step in done:
                self.state_stamp_ns = ros_now - int(round((mono - step.end_at) * 1e9))
                self.publish_state(step.pose, step.twist, step.true_pose, step.true_twist)
            return
        if not self.started:
            if self.odom_pub.get_subscription_count() < self.min_subscribers:
                return
            self.started = True
            self.state_stamp_ns = self.get_clock().now().nanoseconds
            self.get_logger().info('start state published')
        elif self.driver.busy or mono - self.last_publish < self.idle_period:
            return
        d = self.driver
        if d.steps == 0:
            # before the first step the robot sits at rest at its start pose: that state holds now
            self.state_stamp_ns = self.get_clock().now().nanoseconds
        self.publish_state(d.pose, d.twist, d.true_pose, d.true_twist)

    def publish_state(self, pose, twist, true_pose, true_twist):
        p = self.driver.plant.params
        self.last_publish = time.monotonic()
        self.odom_pub.publish(make_odometry(self.state_stamp_ns, pose, twist,
                                            (p.position_noise_m, p.position_noise_m, p.yaw_noise_rad),
                                            (p.velocity_noise_m_s, p.velocity_noise_m_s, p.yaw_rate_noise_rad_s),
                                            TANK_FRAME, BODY_FRAME))
        if not self.driver.sample_period_s:
            self.truth_pub.publish(make_odometry(self.state_stamp_ns, true_pose, true_twist,
                                                 frame_id=TANK_FRAME, child_frame_id=BODY_FRAME))

    # --- the dongle -------------------------------------------------------------------------
    def on_unplug(self, request, response):
        self.emulator.unplug()
        response.success, response.message = True, f'unplugged: {self.emulator.link_path} removed'
        self.get_logger().warning(response.message)
        return response

    def on_replug(self, request, response):
        self.emulator.replug()
        response.success, response.message = True, f'replugged: {self.emulator.link_path} is back'
        self.get_logger().info(response.message)
        return response

    def publish_diagnostics(self):
        emu = self.emulator
        with emu.lock:
            counts = {(what if kind in ('ack', '?') else f'{kind}_{what}'): n for (what, kind), n in emu.counts.items()}
        values = {'link_path': emu.link_path, 'plugged': emu.plugged, **counts}
        if self.driver is not None:
            values['steps'] = self.driver.steps
        level = DiagnosticStatus.OK if emu.plugged and emu.error is None else DiagnosticStatus.WARN
        message = 'plugged' if emu.plugged else 'unplugged'
        if emu.error is not None:
            level, message = DiagnosticStatus.ERROR, f'emulator thread failed: {emu.error!r}'
        arr = DiagnosticArray()
        arr.header.stamp = ns_to_stamp(self.get_clock().now().nanoseconds)
        arr.status = [diagnostic_status('robot_emulator: firmware', emu.link_path, level, message, values)]
        self.diag_pub.publish(arr)

    def close(self):
        self.emulator.close()


def main(args=None):
    # the I/O thread answers while the firmware thread simulates a step (pure Python, holding the
    # GIL): ros_node.run hands the GIL over every 1 ms, so an ACK waits at most a few ms for it
    return run(RobotEmulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
