"""The live view's scene, ROS-free: what to draw for the tank, the robot, the reference, the plan and the path.

Each item is a Shape (one visualization_msgs/Marker once live_view converts it): a namespace and id that
stay the same from one update to the next (so RViz and Foxglove replace it in place), a kind, a pose
(x, y, z, yaw) or a list of points, a scale and an RGBA colour, all in metres in the tank frame.

    shapes = scene(VIEW.defaults(), odom=(stamp_ns, (x, y, yaw)), path=(stamp_ns, points), ...)
"""

from collections import deque
from dataclasses import dataclass

from fish_core.frames import TANK_FRAME
from fish_core.schema import Param, Schema
from fish_core.tank import TANK_SIZE_M

VIEW = Schema('live_view', [
    Param('rate', 10.0, 'most MarkerArrays per second on fish/markers (one when something changed)', unit='Hz (wall)',
          lo=0.1, hi=100.0, read_only=True),
    Param('robot_length', 0.05, 'drawn length of the robot body (display only)', unit='m', lo=0.001, hi=0.6),
    Param('robot_width', 0.025, 'drawn width of the robot body (display only)', unit='m', lo=0.001, hi=0.6),
    Param('trail_length', 2000, 'odometry positions kept in the trail of where the robot went (0: no trail)',
          lo=0, hi=100000, read_only=True),
    Param('line_width', 0.003, 'width of the drawn lines (tank, path, plan, trail)', unit='m', lo=0.0001, hi=0.05),
])

FRAME = TANK_FRAME
COLORS = {                         # RGBA, 0..1
    'tank': (0.6, 0.6, 0.6, 1.0),
    'path': (1.0, 1.0, 1.0, 0.8),
    'trail': (1.0, 0.55, 0.0, 0.7),
    'robot': (1.0, 0.55, 0.0, 1.0),
    'heading': (1.0, 0.85, 0.2, 1.0),
    'reference': (0.1, 0.9, 0.2, 1.0),
    'plan': (0.2, 0.6, 1.0, 1.0),
}
Z = {'tank': 0.0, 'path': 0.001, 'trail': 0.002, 'plan': 0.003, 'reference': 0.004, 'robot': 0.005, 'heading': 0.012}
REFERENCE_DIAMETER_M = 0.012
BODY_HEIGHT_M = 0.01


@dataclass(frozen=True)
class Shape:
    ns: str
    id: int
    kind: str                      # 'line_strip', 'cube', 'arrow', 'sphere'
    stamp_ns: int
    pose: tuple = (0.0, 0.0, 0.0, 0.0)   # x, y, z, yaw
    points: tuple = ()             # ((x, y, z), ...) of a line strip, in the tank frame
    scale: tuple = (1.0, 1.0, 1.0)
    color: tuple = (1.0, 1.0, 1.0, 1.0)
    frame_id: str = FRAME


def tank_outline(stamp_ns, line_width, size_m=TANK_SIZE_M):
    """The tank's inner walls: a closed square from the origin corner."""
    z = Z['tank']
    corners = ((0.0, 0.0, z), (size_m, 0.0, z), (size_m, size_m, z), (0.0, size_m, z), (0.0, 0.0, z))
    return Shape('tank', 0, 'line_strip', stamp_ns, points=corners, scale=(line_width, 0.0, 0.0),
                 color=COLORS['tank'])


def robot_body(stamp_ns, pose, length_m, width_m):
    """The body as a box at the odometry's pose, its long side along the heading."""
    x, y, yaw = pose
    return Shape('robot', 0, 'cube', stamp_ns, pose=(x, y, Z['robot'], yaw),
                 scale=(length_m, width_m, BODY_HEIGHT_M), color=COLORS['robot'])


def heading_arrow(stamp_ns, pose, length_m):
    """An arrow from the body centre along the heading, one body length long."""
    x, y, yaw = pose
    shaft = max(length_m * 0.15, 0.002)
    return Shape('heading', 0, 'arrow', stamp_ns, pose=(x, y, Z['heading'], yaw),
                 scale=(length_m, shaft, 2.0 * shaft), color=COLORS['heading'])


def reference_point(stamp_ns, xy):
    return Shape('reference', 0, 'sphere', stamp_ns, pose=(float(xy[0]), float(xy[1]), Z['reference'], 0.0),
                 scale=(REFERENCE_DIAMETER_M,) * 3, color=COLORS['reference'])


def polyline(ns, stamp_ns, points, line_width):
    """A line strip through the (x, y, ...) points (only x and y are used), or None for fewer than two."""
    if len(points) < 2:
        return None
    z = Z[ns]
    return Shape(ns, 0, 'line_strip', stamp_ns, points=tuple((float(p[0]), float(p[1]), z) for p in points),
                 scale=(line_width, 0.0, 0.0), color=COLORS[ns])


def scene(view, odom=None, path=None, reference=None, plan=None, trail=()):
    """Every shape there is something to draw for. Each input is (stamp_ns, data) or None: odom's data
    a pose (x, y, yaw), path's and plan's a list of (x, y, ...) points, reference's an (x, y, ...) point;
    trail a list of (x, y) positions. The tank comes first and always."""
    latest = odom[0] if odom else 0
    shapes = [tank_outline(latest, view['line_width'])]
    if path:
        shapes.append(polyline('path', path[0], path[1], view['line_width']))
    if len(trail) >= 2:
        shapes.append(polyline('trail', latest, trail, view['line_width']))
    if plan:
        shapes.append(polyline('plan', plan[0], plan[1], view['line_width']))
    if reference:
        shapes.append(reference_point(reference[0], reference[1]))
    if odom:
        shapes.append(robot_body(odom[0], odom[1], view['robot_length'], view['robot_width']))
        shapes.append(heading_arrow(odom[0], odom[1], view['robot_length']))
    return [s for s in shapes if s is not None]


class LiveScene:
    """The latest of each input and the robot's trail; take() gives the shapes once after each change."""

    def __init__(self, view):
        self.view = dict(view)
        self.odom = self.path = self.reference = self.plan = None
        self.trail = deque(maxlen=max(self.view['trail_length'], 1))
        self.changed = True

    def on_odom(self, stamp_ns, pose):
        self.odom = (stamp_ns, tuple(float(v) for v in pose))
        if self.view['trail_length']:
            self.trail.append(self.odom[1][:2])
        self.changed = True

    def on_path(self, stamp_ns, points):
        self.path = (stamp_ns, [tuple(p) for p in points]) if len(points) else None
        self.changed = True

    def on_reference(self, stamp_ns, xy):
        self.reference = (stamp_ns, tuple(xy))
        self.changed = True

    def on_plan(self, stamp_ns, points):
        self.plan = (stamp_ns, [tuple(p) for p in points]) if len(points) else None
        self.changed = True

    def configure(self, values):
        """Run-time changes of the drawn sizes (checked values by name)."""
        self.view.update(values)
        self.changed = True

    def take(self):
        """The scene if anything changed since the last take(), else None."""
        if not self.changed:
            return None
        self.changed = False
        return scene(self.view, self.odom, self.path, self.reference, self.plan, list(self.trail))
