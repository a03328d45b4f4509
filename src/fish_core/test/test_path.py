import math

import numpy as np
import pytest

from fish_core.path import (
    NAMED_PATHS,
    PAPER_BEZIER_M,
    PathError,
    arc_length,
    bezier,
    bezier_path,
    cross_track_distance,
    get_ref,
    load_waypoints_csv,
    min_radius,
    named_path,
    offset_starts,
    polyline_path,
    progress,
    validate_path,
)


def straight(n=101):
    x = np.arange(n, dtype=float)  # 1 unit spacing along +x
    return np.column_stack([x, np.zeros(n), np.zeros(n)])


def test_get_ref_on_straight_line_hand_computed():
    path = straight()
    # robot at (10.2, 3): nearest by distance is index 10; point whose distance is closest to L=5:
    # sqrt((i-10.2)^2 + 9) ~ 5 -> i - 10.2 = 4 -> i = 14
    assert get_ref(path, np.array([10.2, 3.0, 0.0]), 5.0, 0.0) == (10, 14)


def test_get_ref_searches_forward_only():
    path = straight()
    # L smaller than the offset: closest distance to L is the nearest point itself, never behind it
    assert get_ref(path, np.array([50.0, 8.0, 0.0]), 2.0, 0.0) == (50, 50)


def test_get_ref_heading_weight_picks_matching_branch():
    # a hairpin: out along y=0 heading 0 (indices 0-19), back along y=2 heading pi (20-39, x=19..0)
    out = np.column_stack([np.arange(20.0), np.zeros(20), np.zeros(20)])
    back = np.column_stack([np.arange(19.0, -1, -1), np.full(20, 2.0), np.full(20, math.pi)])
    path = np.vstack([out, back])
    pose = np.array([5.0, 0.9, math.pi])  # nearer the outgoing leg, but heading back
    # position only: nearest (5, 0); forward, |dist - 3| is least at (8, 0): sqrt(9 + 0.81) = 3.13
    assert get_ref(path, pose, 3.0, 0.0) == (5, 8)
    # with w_h = 1: E = 0.81 + pi^2 on the outgoing leg, 1.21 on the return leg at (5, 2) (index 34);
    # forward from it, (2, 2) at sqrt(9 + 1.21) = 3.195 is closest to L = 3 (index 37)
    assert get_ref(path, pose, 3.0, 1.0) == (34, 37)


def test_bezier_endpoints_and_tangents():
    path = bezier_path(PAPER_BEZIER_M, spacing=0.001)
    np.testing.assert_allclose(path[0, :2], (0.05, 0.40), atol=1e-12)
    np.testing.assert_allclose(path[-1, :2], (0.50, 0.10), atol=1e-12)
    assert abs(path[0, 2] - 0.0) < 1e-9            # heading +x at the start
    assert abs(path[-1, 2] + math.pi / 2) < 1e-9   # heading -y at the end
    # tangent heading matches the direction of the neighbouring points
    d = np.diff(path[:, :2], axis=0)
    chord = np.arctan2(d[:, 1], d[:, 0])
    mid = 0.5 * (path[1:, 2] + path[:-1, 2])
    assert np.max(np.abs(chord - mid)) < 1e-4
    spacing = np.linalg.norm(d, axis=1)
    assert abs(spacing.mean() - 0.001) < 2e-5 and spacing.std() < 1e-5


def test_bezier_derivative_matches_finite_difference():
    t = np.linspace(0.1, 0.9, 9)
    h = 1e-6
    p_plus, _ = bezier(PAPER_BEZIER_M, t + h)
    p_minus, _ = bezier(PAPER_BEZIER_M, t - h)
    _, tangent = bezier(PAPER_BEZIER_M, t)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), tangent, rtol=1e-6)


def test_polyline_densify_and_headings():
    path = polyline_path([(0.0, 0.0), (0.1, 0.0), (0.1, 0.1)], spacing=0.01)
    assert len(path) == 21
    assert abs(path[0, 2]) < 1e-12 and abs(path[-1, 2] - math.pi / 2) < 1e-12


def test_cross_track_and_progress():
    path = straight(11)
    np.testing.assert_allclose(cross_track_distance(path, [(2.5, 3.0), (-4.0, 3.0)]), [3.0, 5.0])
    np.testing.assert_allclose(progress(path, [(2.5, 3.0)]), [2.5])


def test_bad_paths_are_rejected(tmp_path):
    with pytest.raises(PathError):
        validate_path(np.zeros((1, 3)))
    with pytest.raises(PathError):
        validate_path(np.array([[0, 0, 0], [1, np.nan, 0]]))
    with pytest.raises(PathError):
        polyline_path([(0, 0), (0, 0)])
    f = tmp_path / 'p.csv'
    f.write_text('x,y\n0.1,0.1\nnot,a number\n')
    with pytest.raises(PathError, match='row 3'):
        load_waypoints_csv(str(f))
    with pytest.raises(PathError, match='cannot read'):
        load_waypoints_csv(str(tmp_path / 'missing.csv'))
    f.write_text('# comment\nx,y\n0.1,0.1\n0.2,0.3\n')
    np.testing.assert_allclose(load_waypoints_csv(str(f)), [(0.1, 0.1), (0.2, 0.3)])


# name -> (tightest radius mm lo, hi, net heading change deg, heading range deg)
OWN_PATHS = {'paper': (190, 205, -90, (-90, 0)), 's_bend': (130, 145, 0, (0, 72)),
             'tight_turn': (80, 92, -90, (-90, 0))}


@pytest.mark.parametrize('name', sorted(OWN_PATHS))
def test_named_paths_differ_from_the_papers_turn_as_documented(name):
    lo, hi, change, (h_lo, h_hi) = OWN_PATHS[name]
    path = named_path(name)
    assert lo <= 1000 * min_radius(path) <= hi
    assert math.degrees(path[-1, 2] - path[0, 2]) == pytest.approx(change, abs=0.5)
    assert math.degrees(path[:, 2].min()) == pytest.approx(h_lo, abs=1.0)
    assert math.degrees(path[:, 2].max()) == pytest.approx(h_hi, abs=1.0)
    assert np.all((path[:, :2] >= 0.05 - 1e-9) & (path[:, :2] <= 0.55 + 1e-9))   # 50 mm clear of the walls
    assert set(NAMED_PATHS) == set(OWN_PATHS)


def test_a_circle_has_its_radius():
    t = np.linspace(0.0, math.pi, 2001)
    circle = np.column_stack([0.1 * np.cos(t), 0.1 * np.sin(t), t + math.pi / 2])
    assert min_radius(circle) == pytest.approx(0.1, rel=1e-3)


def test_offset_starts_on_the_papers_turn_are_the_papers_starts():
    starts = offset_starts(named_path('paper'))
    for name, y in (('left', 0.45), ('on', 0.40), ('right', 0.35)):     # the paper's above, on, below
        assert starts[name][:2] == pytest.approx((0.10, y), abs=2e-3)
    s_bend = named_path('s_bend')
    for name, start in offset_starts(s_bend).items():
        distance = cross_track_distance(s_bend, np.array([start[:2]]))[0]
        assert distance == pytest.approx(0.0 if name == 'on' else 0.05, abs=1e-3)
        assert progress(s_bend, np.array([start[:2]]))[0] == pytest.approx(0.05, abs=2e-3)
    assert arc_length(s_bend)[-1] > 0.6


def test_unknown_path_name_is_refused():
    with pytest.raises(PathError, match="unknown path 'zigzag'"):
        named_path('zigzag')
