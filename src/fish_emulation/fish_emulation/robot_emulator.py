"""robot_emulator: the robot's firmware on a pty, optionally swimming the reference plant.

Stands in for radio + robot: bridge_node opens `link_path` as its port (a symlink to a pty the
emulator holds), the emulator ACKs per the protocol, injects the configured faults, and with
`plant: true` runs each accepted command on fish_fdm_sim's reference plant in wall-clock time,
publishing the measured state on fish/odom at each step's end (and the true one on
fish/ground_truth), like fdm_sim_node does in simulation. So

    gmpc_node -> fish/coil_cmd -> bridge_node -> pty -> robot_emulator (plant) -> fish/odom -> gmpc_node

is a closed loop through the real serial code. The services ~/unplug and ~/replug pull and put
back the "dongle". The ROS-free parts are emulator.RobotEmulator, Firmware and PlantDriver, and
the parameters (emulator.EMULATOR, DRIVER).

Threads: the emulator's I/O thread ACKs each frame on receipt; its firmware thread then hands the
accepted commands and stops to the PlantDriver (each with its receipt time); the node's 5 ms poll
timer reports the steps that ended and keeps the plant coasting up to the present between them.
"""

import time

from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_srvs.srv import Trigger

from fish_bridge import protocol
from fish_ros.diagnostics import Updater
from fish_ros.msg_conv import BODY_FRAME, TANK_FRAME, make_odometry
from fish_ros.params import declare_schema
from fish_ros.ros_node import RELIABLE, ConfigError, run

from .emulator import DRIVER, EMULATOR, Firmware, RobotEmulator, check_link_path, faults, plant_driver

POLL_PERIOD_S = 0.002      # a step's end and a camera sample go out at most this late
PARAMETERS = EMULATOR + DRIVER


class RobotEmulatorNode(Node):
    def __init__(self):
        super().__init__('robot_emulator')
        self.p = p = declare_schema(self, PARAMETERS)
        try:
            fault_plan = faults(p)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        try:
            check_link_path(p['link_path'])     # before anything: a file at link_path is not replaced
            self.driver = plant_driver(p)
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.idle_period, self.min_subscribers, self.publish_odom = (p['idle_publish_period'], p['min_subscribers'],
                                                                     p['publish_odom'])
        firmware = Firmware(max_on_time_ms=protocol.on_time_ms(p['max_on_time']),
                            on_command=self.on_firmware_command, on_stop=self.on_firmware_stop)
        self.emulator = RobotEmulator(p['link_path'], fault_plan, firmware)
        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'fish/ground_truth', RELIABLE)
        self.create_service(Trigger, '~/unplug', self.on_unplug)
        self.create_service(Trigger, '~/replug', self.on_replug)
        self.state_stamp_ns = self.get_clock().now().nanoseconds
        self.started = False
        self.last_publish = 0.0
        if self.driver is not None:
            self.create_timer(POLL_PERIOD_S, self.on_poll)
        self.updater = Updater(self, 'firmware', self.emulator.link_path, self.firmware_status)
        try:
            self.emulator.start()
        except ValueError as e:                 # link_path was taken since the check
            raise ConfigError(str(e)) from None
        except OSError as e:
            raise ConfigError(f'link_path {p["link_path"]!r}: cannot make the link: {e.strerror}') from None
        self.get_logger().info(f'robot emulator on {p["link_path"]}; faults drop {p["drop_rate"]}, corrupt '
                               f'{p["corrupt_rate"]}, delay {p["delay_rate"]}; plant '
                               f'{"from " + str(list(p["initial_pose"])) if self.driver else "off"}')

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
        self.last_publish = time.monotonic()
        self.odom_pub.publish(make_odometry(self.state_stamp_ns, pose, twist, *self.driver.noise_std,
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
        try:
            self.emulator.replug()
        except (ValueError, OSError) as e:      # link_path was taken while unplugged: not replaced
            response.success, response.message = False, f'not replugged: {e}'
            self.get_logger().error(response.message)
            return response
        response.success, response.message = True, f'replugged: {self.emulator.link_path} is back'
        self.get_logger().info(response.message)
        return response

    def firmware_status(self):
        level, message, values = self.emulator.diagnostics()
        if self.driver is not None:
            values['steps'] = self.driver.steps
        return level, message, values

    def close(self):
        self.emulator.close()


def main(args=None):
    # the I/O thread answers while the firmware thread simulates a step (pure Python, holding the
    # GIL): ros_node.run hands the GIL over every 1 ms, so an ACK waits at most a few ms for it
    return run(RobotEmulatorNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
