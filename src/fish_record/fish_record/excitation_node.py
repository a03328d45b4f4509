"""excitation_node: random on-times for data collection (Sec. 4.1), in place of a controller.

The ExcitationPolicy (fish_record.excitation) draws b and d uniformly from [on_time_min,
on_time_max] (seeded); the controller shell publishes them on fish/coil_cmd under the same planning
rule as the controllers (the next step is planned from the first odometry at or after the end of
the previous one), so it drives fdm_sim_node and bridge_node alike. When the policy holds (near a
wall, or after max_episode_steps steps of one episode) this node publishes its suggested placement
on initialpose (fdm_sim_node places the robot there; in the lab a person does, the pose is only a
suggestion). After `steps` commands (0: no limit) it stops. Parameters: the shell's
(fish_record.excitation.SHELL_PARAMETERS) and the policy's (fish_record.excitation.EXCITATION).

    ros2 run fish_record excitation_node --ros-args -p steps:=300 -p seed:=0
"""

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped

from fish_ros.controller_node import ControllerNode
from fish_ros.msg_conv import TANK_FRAME, ns_to_stamp, yaw_to_quaternion
from fish_ros.ros_node import RELIABLE, ConfigError, run

from .excitation import EXCITATION, SHELL_PARAMETERS, ExcitationPolicy

PARAMETERS = SHELL_PARAMETERS + EXCITATION


class ExcitationNode(ControllerNode):
    follows_path = False

    def __init__(self):
        super().__init__('excitation_node', PARAMETERS)
        try:
            policy = ExcitationPolicy(EXCITATION.part(self.params))
        except ValueError as e:
            raise ConfigError(str(e)) from e
        self.place_pub = self.create_publisher(PoseWithCovarianceStamped, 'initialpose', RELIABLE)
        self.start(policy)
        v = policy.values
        self.get_logger().info(f'excitation: on-times uniform in [{v["on_time_min"]}, {v["on_time_max"]}] s, '
                               f'seed {v["seed"]}, {v["steps"] or "unlimited"} steps')

    def on_step(self, stamp_ns, step):
        if step.diagnostics['episode_step'] == 1 and step.diagnostics['episode'] > 1:
            self.get_logger().info('robot put back: resuming')
        if self.controller.done:
            self.get_logger().info(f'excitation done: {self.steps} steps')

    def on_no_command(self, stamp_ns):
        request = self.controller.take_placement()
        if request is None:
            return
        pose, why = request
        msg = PoseWithCovarianceStamped()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = TANK_FRAME
        msg.pose.pose.position.x, msg.pose.pose.position.y = pose[0], pose[1]
        msg.pose.pose.orientation = yaw_to_quaternion(pose[2])
        self.place_pub.publish(msg)
        text = (f'holding ({why}): put the robot back away from the walls, e.g. at x {pose[0]:.3f} m, '
                f'y {pose[1]:.3f} m, yaw {pose[2]:.2f} rad (sent on initialpose)')
        self.get_logger().warning(text)
        self.publish_diagnostics(DiagnosticStatus.WARN, text, {'steps': self.steps,
                                                               'episodes': self.controller.episodes})


def main(args=None):
    return run(ExcitationNode, args)


if __name__ == '__main__':
    main()
