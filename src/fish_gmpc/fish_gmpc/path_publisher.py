"""path_publisher: the target path as a latched nav_msgs/Path on fish/path.

By default the paper's cubic Bezier 90-degree right turn; with path_file a CSV of x,y waypoints
in metres. Either is densified to `spacing`, each pose's yaw is the tangent heading.

What it publishes passes the rules the controllers apply to a path (fish_core.validation, the
parameters tank_margin, max_path_poses, max_path_spacing): a path file is checked before anything
is built from it (size, text, two numbers a row, finite, inside the tank, the size it would have
once densified), so a file in mm, a huge, binary or far-away one ends the node at once with one
`[fatal] path_file ...` line and status 2; so does a frame_id other than the controllers' world_frame.
"""

from nav_msgs.msg import Path
from rclpy.node import Node

from fish_core.path import PATH, PathError, path_from
from fish_core.validation import PATH_RULES
from fish_ros.diagnostics import OK, Updater
from fish_ros.msg_conv import make_path
from fish_ros.params import declare_schema
from fish_ros.ros_node import LATCHED, ConfigError, run

RULES = PATH_RULES.subset(['tank_margin', 'max_path_poses', 'max_path_spacing'])
PARAMETERS = PATH + RULES
WORLD_FRAME = PATH_RULES['world_frame'].default      # the frame_id the controllers take a path in


def check_frame_id(frame_id):
    """ConfigError unless `frame_id` is the controllers' world_frame: they refuse a path in any other frame."""
    if frame_id != WORLD_FRAME:
        raise ConfigError(f'frame_id {frame_id!r}: the controllers take a path only in their world_frame '
                          f'{WORLD_FRAME!r} (fish_core.validation.PATH_RULES) and would refuse every path')


class PathPublisher(Node):
    def __init__(self):
        super().__init__('path_publisher')
        p = declare_schema(self, PARAMETERS)
        check_frame_id(p['frame_id'])
        try:
            points = path_from(p, {n: p[n] for n in RULES.names()})
        except PathError as e:
            raise ConfigError(f'path_file {e}' if p['path_file'] else str(e)) from None
        except ValueError as e:        # validation.Refusal: a rule the controllers would refuse the path by
            source = f'path_file {p["path_file"]!r}' if p['path_file'] else 'the Bezier path'
            raise ConfigError(f'{source} refused: {e}') from None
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
