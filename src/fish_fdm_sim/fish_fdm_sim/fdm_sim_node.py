"""fdm_sim_node: stands in for tracker plus robot. A coil command in, one Odometry at the step's end.

The node owns simulated time: it publishes /clock, so the rest of the graph runs with
use_sim_time:=true and a run goes as fast as the controller allows (real_time_factor 0) or paced
against the wall clock (real_time_factor > 0, e.g. 1.0 to watch it live). Sim time only advances
while a step runs (lockstep): time the controller spends solving costs no sim time here.

Like bridge_node, it publishes each command it applies on fish/coil_sent, stamped with the sim time
the step started, so a recorded bag says what the robot ran and when. A pose on initialpose
(relative, so /fish2/initialpose under -r __ns:=/fish2; geometry_msgs/PoseWithCovarianceStamped,
RViz's "2D Pose Estimate" with its topic set to match) puts the robot there at rest
between steps: the hand that picks the robot up and puts it back during data collection.

Both robots stay in the tank (fish_fdm_sim.walls): a step that touches a wall is a WARN status with
wall_contact true (and counted in wall_contacts). A step whose state is not finite publishes no
odometry: one ERROR log and status naming the non-finite values, fish/coil_sent reports the command
failed, the robot keeps its last good state and the node takes the next command. A rejected command
or placement (refused by fish_ros.msg_conv or simulator.check_placement: NaN, out of range, another
frame, a zero quaternion, outside the walls, too many queued) is an ERROR log (at most one a second
per kind) and status, and changes nothing.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from fish_core.frames import BODY_FRAME, TANK_FRAME
from fish_core.limits import check_on_times
from fish_ros.diagnostics import Since, Updater, level_of
from fish_ros.msg_conv import MessageError, coil_command_to_on_times, make_odometry, ns_to_stamp
from fish_ros.params import declare_schema
from fish_ros.ros_node import RELIABLE, ConfigError, diagnostic_array, run

from .simulator import (
    SIM,
    Lockstep,
    check_placement,
    coil_failed_values,
    coil_sent_values,
    make_robot,
    startup_text,
)

PARAMETERS = SIM


class FdmSimNode(Node):
    def __init__(self):
        super().__init__('fdm_sim_node')
        self.p = p = declare_schema(self, PARAMETERS)
        try:
            self.robot = make_robot(p)
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self.sim = Lockstep(self.robot, p['initial_pose'], p['initial_twist'], p['real_time_factor'],
                            1.0 / p['clock_rate'])
        self.odom_pub = self.create_publisher(Odometry, 'fish/odom', RELIABLE)
        self.truth_pub = self.create_publisher(Odometry, 'fish/ground_truth', RELIABLE)
        self.clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(depth=1))
        self.rejected, self.since = 0, Since()
        self.status = Updater(self, 'simulation', self.robot.kind, self.periodic_status,
                              stamp_ns=lambda: self.sim.sim_ns)
        self.sent_pub = self.create_publisher(DiagnosticArray, 'fish/coil_sent', RELIABLE)
        self.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE)
        self.create_subscription(PoseWithCovarianceStamped, 'initialpose', self.on_place, RELIABLE)
        self.last_publish = 0.0
        self.started = False
        self.create_timer(0.05, self.on_idle)
        self.tick_timer = None
        self.publish_clock()
        self.get_logger().info(startup_text(p, self.robot.kind))

    # --- commands ---------------------------------------------------------------------------
    def on_command(self, msg):
        try:
            left, right = coil_command_to_on_times(msg)
            check_on_times(left, right, self.p['on_time_min'], self.p['on_time_max'])
        except (MessageError, ValueError) as e:
            self.reject(f'rejected command: {e}')
            return
        if not self.started:
            self.get_logger().warning('command before the start state was published; ignored',
                                      throttle_duration_sec=1.0)
            return
        try:
            waits = self.sim.submit(left, right)
        except ValueError as e:
            self.reject(f'rejected command: {e}')
            return
        if waits:
            self.get_logger().warning(f'command arrived during a running step; queued ({len(self.sim.queue)})',
                                      throttle_duration_sec=1.0)
        else:
            self.advance()

    def reject(self, text):
        """A refused input: counted, an ERROR log (at most one a second from each caller) and status."""
        self.get_logger().error(text, throttle_duration_sec=1.0)
        self.rejected += 1
        self.publish_diagnostics(text)

    def advance(self, tick=False):
        for kind, sim_ns, what in self.sim.advance(tick):
            if kind == 'sent':
                self.sent_pub.publish(diagnostic_array(sim_ns, 'fdm_sim_node: command', self.robot.kind, 'OK',
                                                       'acked', coil_sent_values(sim_ns, *what)))
            elif kind == 'failed':
                left, right, detail, seq = what
                self.get_logger().error(detail, throttle_duration_sec=1.0)
                self.sent_pub.publish(diagnostic_array(sim_ns, 'fdm_sim_node: command', self.robot.kind, 'ERROR',
                                                       f'failed: {detail}', coil_failed_values(*what)))
                self.publish_diagnostics(detail)
            elif kind == 'clock':
                self.publish_clock()
            else:
                self.publish_clock()
                self.publish_state()
                self.publish_diagnostics(last_step_s=what.duration_s)
        if self.sim.pending is not None and self.tick_timer is None:
            self.tick_timer = self.create_timer(self.sim.tick_period_s, lambda: self.advance(tick=True))
        elif self.sim.pending is None and self.tick_timer is not None:
            self.destroy_timer(self.tick_timer)
            self.tick_timer = None

    def on_place(self, msg):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        try:
            pose = check_placement(msg.header.frame_id, (p.x, p.y), (q.x, q.y, q.z, q.w))
            self.sim.place(pose)
        except ValueError as e:
            self.reject(f'rejected initialpose: {e}; the robot stays where it is')
            return
        self.get_logger().info(f'robot placed at {[round(v, 3) for v in pose]}, at rest')
        if self.started:
            self.publish_state()

    # --- output -----------------------------------------------------------------------------
    def on_idle(self):
        if not self.started:
            if (self.odom_pub.get_subscription_count() < self.p['min_subscribers']
                    or self.sent_pub.get_subscription_count() < self.p['min_sent_subscribers']):
                return
            self.started = True
            self.get_logger().info('start state published')
        elif self.sim.busy or time.monotonic() - self.last_publish < self.p['idle_publish_period']:
            return
        self.publish_clock()
        self.publish_state()

    def publish_clock(self):
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.sim.sim_ns)))

    def publish_state(self):
        s = self.sim
        self.last_publish = time.monotonic()
        self.odom_pub.publish(make_odometry(s.sim_ns, s.pose, s.twist, self.robot.pose_std, self.robot.twist_std,
                                            TANK_FRAME, BODY_FRAME))
        self.truth_pub.publish(make_odometry(s.sim_ns, s.true_pose, s.true_twist, frame_id=TANK_FRAME,
                                             child_frame_id=BODY_FRAME))

    def publish_diagnostics(self, error='', last_step_s=None):
        self.status.publish(*self.sim.status(error, last_step_s))

    def periodic_status(self):
        s = self.sim
        failed = self.since('non_finite', s.non_finite)
        contacts = self.since('wall_contacts', s.wall_contacts)
        level, message = level_of(
            failed=f'{failed} step(s) gave a non-finite state (none published)' if failed else '',
            rejected=self.since('rejected', self.rejected),
            degraded=f'wall contact in {contacts} step(s)' if contacts else '',
            ok='stepping' if s.busy else 'idle')
        return level, message, {**s.status()[2], 'rejected': self.rejected, 'wall_contacts': s.wall_contacts,
                                'non_finite': s.non_finite}


def main(args=None):
    return run(FdmSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
