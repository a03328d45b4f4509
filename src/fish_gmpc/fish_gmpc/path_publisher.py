"""path_publisher: the target path as a latched nav_msgs/Path on fish/path.

By default the paper's cubic Bezier 90-degree right turn; with path_file a CSV of x,y waypoints
in metres. Either is densified to `spacing`, each pose's yaw is the tangent heading.
"""

from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from fish_core.path import PathError, bezier_path, load_waypoints_csv, polyline_path
from fish_ros.msg_conv import TANK_FRAME, make_path
from fish_ros.ros_node import ConfigError, declare, run

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class PathPublisher(Node):
    def __init__(self):
        super().__init__('path_publisher')
        path_file = declare(self, 'path_file', '', 'CSV of x,y waypoints (m); empty: the paper\'s Bezier turn',
                            read_only=True)
        spacing = declare(self, 'spacing', 0.001, 'distance between path points (m)', 1e-4, 0.05, read_only=True)
        frame_id = declare(self, 'frame_id', TANK_FRAME, 'frame of the path', read_only=True)
        try:
            if path_file:
                points = polyline_path(load_waypoints_csv(path_file), spacing)
            else:
                points = bezier_path(spacing=spacing)
        except PathError as e:
            raise ConfigError(str(e)) from e
        self.pub = self.create_publisher(Path, 'fish/path', LATCHED)
        self.pub.publish(make_path(points, self.get_clock().now().nanoseconds, frame_id))
        source = path_file or 'the paper\'s Bezier turn'
        self.get_logger().info(f'published {len(points)} path points from {source} (latched)')


def main(args=None):
    return run(PathPublisher, args)


if __name__ == '__main__':
    raise SystemExit(main())
