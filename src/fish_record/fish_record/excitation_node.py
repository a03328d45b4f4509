"""excitation_node: random on-times for data collection (Sec. 4.1), in place of a controller.

Each step draws b and d uniformly from [on_time_min, on_time_max] (seeded) and publishes them on
fish/coil_cmd under the same planning rule as the controllers (the next step is planned from the
first odometry at or after the end of the previous one), so it drives fdm_sim_node and bridge_node
alike. When the robot comes within wall_margin of a wall, or after max_episode_steps steps of one
chained episode, it stops commanding and asks for the robot to be put back away from the walls:
it publishes a random pose on /initialpose (fdm_sim_node places the robot there; in the lab a
person does, the pose is only a suggestion) and resumes once the odometry shows the robot moved
(placement_move), away from the walls and at rest. After `steps` commands (0: no limit) it stops.

    ros2 run fish_record excitation_node --ros-args -p steps:=300 -p seed:=0
"""

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped

from fish_core.tank import near_wall, random_pose_away_from_walls
from fish_ros.controller_node import RELIABLE, ControllerNode
from fish_ros.msg_conv import TANK_FRAME, ns_to_stamp, yaw_to_quaternion
from fish_ros.ros_node import ConfigError, declare, run


class ExcitationNode(ControllerNode):
    follows_path = False
    # the bag cut (bag_to_dataset) drops a step whose start state is older than 0.1 s at the command
    default_max_state_age = 0.1

    def __init__(self):
        super().__init__('excitation_node')
        self.lo = declare(self, 'on_time_min', 0.2, 'shortest on-time drawn (s)', 0.0, 2.0, read_only=True)
        self.hi = declare(self, 'on_time_max', 0.9, 'longest on-time drawn (s)', 0.0, 2.0, read_only=True)
        seed = declare(self, 'seed', 0, 'seed of the on-times and of the suggested placements', 0, 2**31 - 1,
                       read_only=True)
        self.max_steps = declare(self, 'steps', 0, 'stop after this many commands; 0: no limit', 0, 10**7,
                                 read_only=True)
        self.margin = declare(self, 'wall_margin', 0.08, 'hold and ask for a placement closer than this to a '
                              'wall (m)', 0.0, 0.3, read_only=True)
        self.tank = declare(self, 'tank_size', 0.6, 'inner side of the square tank (m)', 0.1, 10.0, read_only=True)
        self.episode_steps = declare(self, 'max_episode_steps', 0, 'ask for a placement after this many steps '
                                     'of one episode; 0: only at the walls', 0, 10**6, read_only=True)
        self.move = declare(self, 'placement_move', 0.03, 'resume only once the robot is this far from where '
                            'the hold began (m): it was put back', 0.0, 1.0, read_only=True)
        self.rest_speed = declare(self, 'rest_speed', 0.02, 'and moves slower than this (m/s)', 0.0, 1.0,
                                  read_only=True)
        self.retry = declare(self, 'placement_retry', 5.0, 'repeat the placement request this often while '
                             'holding (wall s)', 0.1, 600.0, read_only=True)
        if not 0.0 < self.lo <= self.hi:
            raise ConfigError(f'need 0 < on_time_min <= on_time_max, got {self.lo}, {self.hi}')
        self.rng = np.random.default_rng(seed)
        self.in_episode = 0
        self.episodes = 0
        self.holding_at = None       # position where the current hold began
        self.last_request = -float('inf')
        self.place_pub = self.create_publisher(PoseWithCovarianceStamped, '/initialpose', RELIABLE)
        self.start_listening()
        self.get_logger().info(f'excitation: on-times uniform in [{self.lo}, {self.hi}] s, seed {seed}, '
                               f'{self.max_steps or "unlimited"} steps')

    def compute(self, stamp_ns, state_si, path_si, path_mm):
        xy = np.asarray(state_si[:2])
        if self.holding_at is not None:
            placed = (np.hypot(*(xy - self.holding_at)) >= self.move and not near_wall(xy, self.margin, self.tank)
                      and np.hypot(*state_si[3:5]) <= self.rest_speed)
            if not placed:
                self.hold(stamp_ns, 'waiting for the robot to be put back')
                return None
            self.get_logger().info('robot put back: resuming')
            self.holding_at = None
        elif near_wall(xy, self.margin, self.tank):
            self.holding_at, self.last_request = xy, -float('inf')
            self.hold(stamp_ns, 'near a wall')
            return None
        elif self.episode_steps and self.in_episode >= self.episode_steps:
            self.holding_at, self.last_request = xy, -float('inf')
            self.hold(stamp_ns, f'{self.in_episode} steps in this episode')
            return None
        if self.in_episode == 0:
            self.episodes += 1
        self.in_episode += 1
        left, right = (float(v) for v in self.rng.uniform(self.lo, self.hi, size=2))
        if self.max_steps and self.steps + 1 >= self.max_steps:
            self.done = True
            self.get_logger().info(f'excitation done: {self.max_steps} steps')
        return left, right, None, {'episode': self.episodes, 'episode_step': self.in_episode}

    def hold(self, stamp_ns, why):
        now = time.monotonic()
        self.in_episode = 0
        if now - self.last_request < self.retry:
            return
        self.last_request = now
        pose = random_pose_away_from_walls(self.rng, self.margin, self.tank)
        msg = PoseWithCovarianceStamped()
        msg.header.stamp = ns_to_stamp(stamp_ns)
        msg.header.frame_id = TANK_FRAME
        msg.pose.pose.position.x, msg.pose.pose.position.y = pose[0], pose[1]
        msg.pose.pose.orientation = yaw_to_quaternion(pose[2])
        self.place_pub.publish(msg)
        text = (f'holding ({why}): put the robot back away from the walls, e.g. at x {pose[0]:.3f} m, '
                f'y {pose[1]:.3f} m, yaw {pose[2]:.2f} rad (sent on /initialpose)')
        self.get_logger().warning(text)
        self.publish_diagnostics(DiagnosticStatus.WARN, text, {'steps': self.steps, 'episodes': self.episodes})


def main(args=None):
    return run(ExcitationNode, args)


if __name__ == '__main__':
    main()
