"""The live view's scene (fish_viz.markers): what is drawn where, in the tank frame, with stable ids."""

import math

import pytest

from fish_core.tank import TANK_SIZE_M
from fish_viz.markers import VIEW, LiveScene, heading_arrow, polyline, robot_body, scene, tank_outline

VIEWS = VIEW.defaults()


def by_ns(shapes):
    return {s.ns: s for s in shapes}


def test_the_tank_outline_is_the_closed_square_of_the_tank():
    s = tank_outline(0, 0.003)
    xy = [p[:2] for p in s.points]
    assert s.kind == 'line_strip' and s.frame_id == 'tank' and xy[0] == xy[-1]
    assert sorted(set(xy)) == [(0.0, 0.0), (0.0, TANK_SIZE_M), (TANK_SIZE_M, 0.0), (TANK_SIZE_M, TANK_SIZE_M)]
    assert s.scale[0] == 0.003


def test_the_robot_is_a_box_at_the_pose_long_along_the_heading():
    s = robot_body(7, (0.2, 0.4, 1.2), 0.05, 0.02)
    assert s.kind == 'cube' and s.stamp_ns == 7
    assert s.pose[:2] == (0.2, 0.4) and s.pose[3] == 1.2
    assert s.scale[:2] == (0.05, 0.02)
    a = heading_arrow(7, (0.2, 0.4, 1.2), 0.05)
    assert a.kind == 'arrow' and a.pose[:2] == (0.2, 0.4) and a.pose[3] == 1.2 and a.scale[0] == 0.05
    assert a.pose[2] > s.pose[2]           # drawn above the body


def test_a_polyline_needs_two_points_and_keeps_their_order():
    assert polyline('path', 0, [(0.1, 0.2, 0.0)], 0.003) is None
    s = polyline('plan', 3, [(0.1, 0.2, 0.5), (0.3, 0.4, 0.6), (0.5, 0.1, 0.7)], 0.003)
    assert [p[:2] for p in s.points] == [(0.1, 0.2), (0.3, 0.4), (0.5, 0.1)]
    assert len({p[2] for p in s.points}) == 1       # flat: yaw is not a height


def test_a_scene_draws_only_what_it_has_and_the_tank_always():
    assert [s.ns for s in scene(VIEWS)] == ['tank']
    shapes = scene(VIEWS, odom=(5, (0.1, 0.45, 0.0)), path=(1, [(0.0, 0.0), (0.5, 0.5)]),
                   reference=(5, (0.12, 0.45)), plan=(5, [(0.1, 0.45), (0.11, 0.45)]), trail=[(0.1, 0.4), (0.1, 0.45)])
    assert [s.ns for s in shapes] == ['tank', 'path', 'trail', 'plan', 'reference', 'robot', 'heading']
    assert len({(s.ns, s.id) for s in shapes}) == len(shapes)
    assert all(s.frame_id == 'tank' for s in shapes)
    assert by_ns(shapes)['reference'].pose[:2] == (0.12, 0.45)
    assert by_ns(shapes)['path'].stamp_ns == 1 and by_ns(shapes)['robot'].stamp_ns == 5


def test_the_live_scene_gives_shapes_once_per_change_and_keeps_a_bounded_trail():
    live = LiveScene(dict(VIEWS, trail_length=3))
    assert [s.ns for s in live.take()] == ['tank']
    assert live.take() is None
    for k in range(5):
        live.on_odom(k, (0.1 * k, 0.2, 0.0))
    shapes = by_ns(live.take())
    assert [p[0] for p in shapes['trail'].points] == pytest.approx([0.2, 0.3, 0.4])
    assert shapes['robot'].pose[0] == pytest.approx(0.4) and shapes['robot'].stamp_ns == 4
    assert live.take() is None
    live.on_path(9, [])                           # an empty path clears it
    assert 'path' not in by_ns(live.take())
    live.configure({'robot_length': 0.08})
    assert by_ns(live.take())['robot'].scale[0] == 0.08


def test_no_trail_when_its_length_is_zero():
    live = LiveScene(dict(VIEWS, trail_length=0))
    for k in range(3):
        live.on_odom(k, (0.1, 0.1 * k, math.pi / 2))
    assert 'trail' not in by_ns(live.take())


def test_the_view_schema_rejects_a_bad_size():
    with pytest.raises(ValueError, match='robot_length'):
        VIEW.check({'robot_length': 0.0})
