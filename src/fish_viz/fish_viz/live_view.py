"""live_view: the run as visualization_msgs/MarkerArray on fish/markers, for RViz or Foxglove.

Draws the tank outline, the robot body and heading from fish/odom (and the trail of where it went),
the chosen reference (fish/reference), the predicted plan (fish/plan) and the target path (fish/path,
latched) in the tank frame; the geometry is fish_viz.markers. Publishes at most `rate` times a
second, once after each change, latched (a viewer that joins late gets the current scene).

    ros2 run fish_viz live_view            # next to any graph; RViz: MarkerArray on /fish/markers, frame tank

Parameters: fish_viz.markers.VIEW (docs/interfaces.md).
"""

from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from fish_core.validation import PATH_RULES
from fish_ros.diagnostics import Since, Updater, level_of
from fish_ros.msg_conv import (
    MessageError,
    ns_to_stamp,
    odometry_to_state,
    path_to_points,
    stamp_to_ns,
    yaw_to_quaternion,
)
from fish_ros.params import checked_changes, declare_schema
from fish_ros.ros_node import LATCHED, RELIABLE, run

from .markers import VIEW, LiveScene

PARAMETERS = VIEW
KINDS = {'line_strip': Marker.LINE_STRIP, 'cube': Marker.CUBE, 'arrow': Marker.ARROW, 'sphere': Marker.SPHERE}


def to_marker(shape):
    """A fish_viz.markers.Shape as a visualization_msgs/Marker (ADD, no lifetime)."""
    m = Marker()
    m.header.frame_id = shape.frame_id
    m.header.stamp = ns_to_stamp(shape.stamp_ns)
    m.ns, m.id, m.type, m.action = shape.ns, shape.id, KINDS[shape.kind], Marker.ADD
    x, y, z, yaw = shape.pose
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), float(y), float(z)
    m.pose.orientation = yaw_to_quaternion(float(yaw))
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in shape.scale)
    m.color = ColorRGBA(r=shape.color[0], g=shape.color[1], b=shape.color[2], a=shape.color[3])
    m.points = [Point(x=p[0], y=p[1], z=p[2]) for p in shape.points]
    return m


# fish/plan is the controller's prediction: drawn as it is, wherever it goes (its steps may be long)
PLAN_RULES = {**PATH_RULES.defaults(), 'tank_margin': PATH_RULES['tank_margin'].hi,
              'max_path_spacing': PATH_RULES['max_path_spacing'].hi}


class LiveView(Node):
    def __init__(self):
        super().__init__('live_view')
        p = declare_schema(self, PARAMETERS)
        self.scene = LiveScene(p)
        self.add_on_set_parameters_callback(checked_changes(self, PARAMETERS, self.scene.configure, p))
        self.pub, self.published = self.create_publisher(MarkerArray, 'fish/markers', LATCHED), 0
        self.rejected, self.since = 0, Since()
        self.updater = Updater(self, 'scene', self.resolve_topic_name('fish/markers'), lambda: (
            *level_of(rejected=self.since('rejected', self.rejected), ok='drawing'),
            {'published': self.published, 'subscribers': self.pub.get_subscription_count(), 'rejected': self.rejected}))
        self.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)
        self.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        self.create_subscription(PoseStamped, 'fish/reference', self.on_reference, RELIABLE)
        self.create_subscription(Path, 'fish/plan', self.on_plan, RELIABLE)
        # the wall clock: with use_sim_time, ROS time stands still between steps
        self.create_timer(1.0 / p['rate'], self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'drawing fish/odom, fish/path, fish/reference, fish/plan on '
                               f'{self.resolve_topic_name("fish/markers")} (frame tank, at most {p["rate"]:g} Hz)')

    def checked(self, topic, convert, msg, *rules):
        """convert(msg, *rules), or None after an ERROR log (throttled) and a count (the status turns ERROR)."""
        try:
            return convert(msg, *rules)
        except MessageError as e:
            self.rejected += 1
            self.get_logger().error(f'rejected {topic}: {e}; not drawn', throttle_duration_sec=1.0)
            return None

    def on_odom(self, msg):
        checked = self.checked('fish/odom', odometry_to_state, msg)
        if checked is not None:
            self.scene.on_odom(checked[0], checked[1][:3])

    def on_path(self, msg):
        points = self.checked('fish/path', path_to_points, msg)
        self.scene.on_path(stamp_to_ns(msg.header.stamp), [] if points is None else points)

    def on_reference(self, msg):
        self.scene.on_reference(stamp_to_ns(msg.header.stamp), (msg.pose.position.x, msg.pose.position.y))

    def on_plan(self, msg):
        points = self.checked('fish/plan', path_to_points, msg, PLAN_RULES) if msg.poses else None
        self.scene.on_plan(stamp_to_ns(msg.header.stamp), [] if points is None else points)

    def publish(self):
        shapes = self.scene.take()
        if shapes is not None:
            self.pub.publish(MarkerArray(markers=[to_marker(s) for s in shapes]))
            self.published += 1


def main(args=None):
    return run(LiveView, args)


if __name__ == '__main__':
    raise SystemExit(main())
