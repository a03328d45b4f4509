"""path_publisher: the target path as a latched nav_msgs/Path on fish/path.

By default the paper's cubic Bezier 90-degree right turn; with path_file a CSV of x,y waypoints
in metres. Either is densified to `spacing`, each pose's yaw is the tangent heading.
"""

from nav_msgs.msg import Path
from rclpy.node import Node

from fish_core.path import PATH, PathError, path_from
from fish_ros.diagnostics import OK, Updater
from fish_ros.msg_conv import make_path
from fish_ros.params import declare_schema
from fish_ros.ros_node import LATCHED, ConfigError, run

PARAMETERS = PATH


class PathPublisher(Node):
    def __init__(self):
        super().__init__('path_publisher')
        p = declare_schema(self, PARAMETERS)
        try:
            points = path_from(p)
        except PathError as e:
            raise ConfigError(str(e)) from e
        self.pub = self.create_publisher(Path, 'fish/path', LATCHED)
        self.pub.publish(make_path(points, self.get_clock().now().nanoseconds, p['frame_id']))
        source = p['path_file'] or 'the paper\'s Bezier turn'
        values = {'points': len(points), 'source': source, 'frame_id': p['frame_id']}
        self.status = Updater(self, 'path', source, lambda: (OK, 'published (latched)', {
            **values, 'subscribers': self.pub.get_subscription_count()}))
        self.get_logger().info(f'published {len(points)} path points from {source} (latched)')


def main(args=None):
    return run(PathPublisher, args)


if __name__ == '__main__':
    raise SystemExit(main())
