"""fish_core.validation, rule by rule: every rule refuses just past its threshold and accepts just inside it,
and a refusal names the field and the value."""

import math

import numpy as np
import pytest

from fish_core.path import PATH, bezier_path, polyline_path
from fish_core.tank import TANK_SIZE_M
from fish_core.validation import (
    INPUT_RULES,
    ODOMETRY_RULES,
    PATH_RULES,
    MessageError,
    Refusal,
    check_odometry,
    check_path,
)

RULES = INPUT_RULES.defaults()
EPS = 1e-6


def yaw_q(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def tilt_q(tilt):
    """A quaternion tilted `tilt` rad about the x axis (norm 1)."""
    return (math.sin(tilt / 2), 0.0, 0.0, math.cos(tilt / 2))


GOOD = dict(frame_id='tank', child_frame_id='fish', position=(0.3, 0.3), quaternion=yaw_q(0.4),
            twist=(0.02, -0.01, 0.3))
Q_TOL, MARGIN = RULES['quaternion_tolerance'], RULES['tank_margin']
V_MAX, W_MAX, TILT = RULES['max_speed'], RULES['max_turn_rate'], RULES['max_tilt']


def odometry(**changes):
    return {**GOOD, **changes}


# (case, changes to a good odometry, the refused field or None when accepted)
ODOMETRY_CASES = [
    ('good', {}, None),
    ('nan x', dict(position=(math.nan, 0.3)), 'pose.position'),
    ('inf y', dict(position=(0.3, math.inf)), 'pose.position'),
    ('nan quaternion', dict(quaternion=(0.0, 0.0, math.nan, 1.0)), 'pose.orientation'),
    ('nan twist', dict(twist=(0.0, math.nan, 0.0)), 'twist'),
    ('-inf omega', dict(twist=(0.0, 0.0, -math.inf)), 'twist'),
    ('frame empty', dict(frame_id=''), 'header.frame_id'),
    ('frame map', dict(frame_id='map'), 'header.frame_id'),
    ('frame case', dict(frame_id='Tank'), 'header.frame_id'),
    ('child frame other', dict(child_frame_id='base_link'), 'child_frame_id'),
    ('child frame empty', dict(child_frame_id=''), 'child_frame_id'),
    ('zero quaternion', dict(quaternion=(0.0, 0.0, 0.0, 0.0)), 'pose.orientation'),
    ('norm just below tolerance', dict(quaternion=tuple(v * (1 - Q_TOL + EPS) for v in yaw_q(1.0))), None),
    ('norm just past tolerance low', dict(quaternion=tuple(v * (1 - Q_TOL - 1e-4) for v in yaw_q(1.0))),
     'pose.orientation'),
    ('norm just inside tolerance high', dict(quaternion=tuple(v * (1 + Q_TOL - EPS) for v in yaw_q(1.0))), None),
    ('norm past tolerance high', dict(quaternion=tuple(v * (1 + Q_TOL + 1e-4) for v in yaw_q(1.0))),
     'pose.orientation'),
    ('norm 2', dict(quaternion=(0.0, 0.0, 0.0, 2.0)), 'pose.orientation'),
    ('tilt inside', dict(quaternion=tilt_q(TILT - 1e-3)), None),
    ('tilt past', dict(quaternion=tilt_q(TILT + 1e-3)), 'pose.orientation'),
    ('upside down', dict(quaternion=(1.0, 0.0, 0.0, 0.0)), 'pose.orientation'),
    ('x at -margin', dict(position=(-MARGIN + EPS, 0.3)), None),
    ('x past -margin', dict(position=(-MARGIN - 1e-4, 0.3)), 'pose.position'),
    ('y at tank + margin', dict(position=(0.3, TANK_SIZE_M + MARGIN - EPS)), None),
    ('y past tank + margin', dict(position=(0.3, TANK_SIZE_M + MARGIN + 1e-4)), 'pose.position'),
    ('x 3.2 m', dict(position=(3.2, 0.3)), 'pose.position'),
    ('in mm', dict(position=(300.0, 450.0)), 'pose.position'),
    ('speed inside', dict(twist=(V_MAX * 0.6 - EPS, V_MAX * 0.8 - EPS, 0.0)), None),
    ('speed past (diagonal)', dict(twist=(V_MAX * 0.6 + 1e-4, V_MAX * 0.8 + 1e-4, 0.0)), 'twist.linear'),
    ('sway speed past', dict(twist=(0.0, -V_MAX - 1e-4, 0.0)), 'twist.linear'),
    ('turn rate inside', dict(twist=(0.0, 0.0, -W_MAX + EPS)), None),
    ('turn rate past', dict(twist=(0.0, 0.0, W_MAX + 1e-4)), 'twist.angular.z'),
    ('turn rate past negative', dict(twist=(0.0, 0.0, -W_MAX - 1e-4)), 'twist.angular.z'),
]


@pytest.mark.parametrize('case, changes, field', ODOMETRY_CASES, ids=[c[0] for c in ODOMETRY_CASES])
def test_odometry_rules(case, changes, field):
    msg = odometry(**changes)
    if field is None:
        pose, twist = check_odometry(RULES, **msg)
        assert pose[:2] == pytest.approx(msg['position'])
        assert twist == pytest.approx(msg['twist'])
        return
    with pytest.raises(Refusal) as refused:
        check_odometry(RULES, **msg)
    assert refused.value.field == field
    assert isinstance(refused.value, MessageError) and isinstance(refused.value, ValueError)
    assert str(refused.value).startswith(f'{field} = ')


def test_a_refusal_names_the_value_and_the_threshold():
    with pytest.raises(Refusal, match=r'twist.angular.z = 12: above max_turn_rate 10 rad/s'):
        check_odometry(RULES, **odometry(twist=(0.0, 0.0, 12.0)))
    with pytest.raises(Refusal, match=r"header.frame_id = 'map': expected 'tank'"):
        check_odometry(RULES, **odometry(frame_id='map'))
    with pytest.raises(Refusal, match='look like millimetres'):
        check_odometry(RULES, **odometry(position=(300.0, 450.0)))
    with pytest.raises(Refusal) as far:
        check_odometry(RULES, **odometry(position=(3.2, 0.3)))
    assert 'millimetres' not in str(far.value)     # 3.2 is too small for mm: no misleading hint


def test_yaw_is_read_from_a_unit_quaternion():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        pose, _ = check_odometry(RULES, **odometry(quaternion=yaw_q(yaw)))
        assert pose[2] == pytest.approx(yaw)


def test_the_rules_are_parameters():
    """Thresholds come from the rule values given, not from constants."""
    strict = {**RULES, 'max_speed': 0.01, 'world_frame': 'map', 'body_frame': 'base_link'}
    with pytest.raises(Refusal, match='max_speed 0.01'):
        check_odometry(strict, **odometry(frame_id='map', child_frame_id='base_link'))
    check_odometry(strict, **odometry(frame_id='map', child_frame_id='base_link', twist=(0.005, 0.0, 0.0)))
    assert set(ODOMETRY_RULES.names()) | set(PATH_RULES.names()) == set(INPUT_RULES.names())
    assert ODOMETRY_RULES['tank_margin'] is PATH_RULES['tank_margin']   # one default for both


PAPER = bezier_path()              # 1 mm spacing, inside the tank
SPACING_MAX, POSES_MAX = RULES['max_path_spacing'], RULES['max_path_poses']


def line(n, spacing, start=(0.1, 0.3)):
    x = start[0] + spacing * np.arange(n)
    return np.column_stack([x, np.full(n, start[1]), np.zeros(n)])


def with_point(points, i, xy):
    out = np.array(points, dtype=float)
    out[i, :2] = xy
    return out


# (case, points, frame_id, refused field prefix or None when accepted)
PATH_CASES = [
    ('paper turn', PAPER, 'tank', None),
    ('two poses', line(2, 0.01), 'tank', None),
    ('one pose', line(1, 0.01), 'tank', 'poses'),
    ('no poses', np.zeros((0, 3)), 'tank', 'poses'),
    ('max poses', line(POSES_MAX, 1e-4), 'tank', None),
    ('one pose too many', line(POSES_MAX + 1, 1e-4), 'tank', 'poses'),
    ('other frame', PAPER, 'map', 'header.frame_id'),
    ('empty frame', PAPER, '', 'header.frame_id'),
    ('nan x', with_point(PAPER, 5, (math.nan, 0.4)), 'tank', 'poses[5]'),
    ('inf heading', np.column_stack([PAPER[:, :2], np.where(np.arange(len(PAPER)) == 7, np.inf, PAPER[:, 2])]),
     'tank', 'poses[7]'),
    ('in millimetres', PAPER * [1000.0, 1000.0, 1.0], 'tank', 'poses[0].position'),
    ('a point past the margin', with_point(PAPER, 3, (0.05, -MARGIN - 1e-4)), 'tank', 'poses[3].position'),
    ('a point inside the margin', np.vstack([[0.06, -MARGIN + EPS, 0.0], line(3, 0.01, (0.06, 0.0))]), 'tank',
     None),
    ('spacing just under max', line(3, SPACING_MAX - EPS), 'tank', None),
    ('spacing exactly max', line(3, SPACING_MAX), 'tank', None),
    ('spacing past max', np.vstack([line(2, SPACING_MAX + 1e-4), [[0.1 + SPACING_MAX + 0.01, 0.3, 0.0]]]), 'tank',
     'poses[1].position'),
    ('two gaps past max: the first is named, not the largest',
     np.array([[0.1, 0.3, 0.0], [0.1 + SPACING_MAX + 0.01, 0.3, 0.0], [0.1 + 2 * SPACING_MAX + 0.05, 0.3, 0.0]]),
     'tank', 'poses[1].position'),
    ('all on one spot', np.tile([[0.3, 0.3, 0.0]], (10, 1)), 'tank', 'poses'),
    ('2-column points', PAPER[:, :2], 'tank', None),
    ('1-column points', PAPER[:, :1], 'tank', 'poses'),
]


@pytest.mark.parametrize('case, points, frame_id, field', PATH_CASES, ids=[c[0] for c in PATH_CASES])
def test_path_rules(case, points, frame_id, field):
    if field is None:
        assert len(check_path(RULES, points, frame_id)) == len(points)
        return
    with pytest.raises(Refusal) as refused:
        check_path(RULES, points, frame_id)
    assert refused.value.field == field


def test_path_refusals_say_what_to_do():
    with pytest.raises(Refusal, match='millimetres: topics are in metres'):
        check_path(RULES, PAPER * [1000.0, 1000.0, 1.0])
    with pytest.raises(Refusal, match='densify'):
        check_path(RULES, line(3, 1.5 * SPACING_MAX))
    with pytest.raises(Refusal, match='more than max_path_poses 5000'):
        check_path(RULES, line(5001, 1e-4))


def test_every_path_path_publisher_can_make_passes():
    """Densified at path_publisher's largest spacing, a gap can stretch to 1.5x it: still inside the rule."""
    widest = PATH['spacing'].hi
    for points in (bezier_path(spacing=widest), polyline_path([(0.1, 0.3), (0.174, 0.3)], widest),
                   polyline_path([(0.1, 0.1), (0.5, 0.1), (0.5, 0.5)], widest)):
        check_path(RULES, points)


@pytest.mark.parametrize('state, field', [
    ((0.3, 0.3, 0.0, 0.01, 0.0, 0.1), None),
    ((0.3, -MARGIN + EPS, 0.0, 0.0, 0.0, 0.0), None),
    ((0.3, -MARGIN - 1e-4, 0.0, 0.0, 0.0, 0.0), 'predicted state position'),
    ((400.0, 0.3, 0.0, 0.4, 0.0, 0.0), 'predicted state position'),
    ((0.3, 0.3, 0.0, V_MAX + 1e-4, 0.0, 0.0), 'predicted state twist'),
    ((0.3, 0.3, 0.0, 0.0, 0.0, -W_MAX - 1e-4), 'predicted state twist'),
    ((0.3, math.nan, 0.0, 0.0, 0.0, 0.0), 'predicted state'),
])
def test_a_predicted_state_is_held_to_the_same_bounds(state, field):
    from fish_core.validation import check_state
    if field is None:
        check_state(RULES, 'predicted state', state)
        return
    with pytest.raises(Refusal) as refused:
        check_state(RULES, 'predicted state', state)
    assert refused.value.field == field


@pytest.mark.parametrize('values, ok', [({}, True), ({'world_frame': 'tank', 'body_frame': 'fish'}, True),
                                        ({'world_frame': ''}, False), ({'body_frame': '  '}, False)])
def test_rule_values_no_message_could_pass_are_refused(values, ok):
    from fish_core.validation import check_rule_values
    if ok:
        check_rule_values(values)
    else:
        with pytest.raises(ValueError, match='is empty'):
            check_rule_values(values)


@pytest.mark.parametrize('quaternion, ok', [(tilt_q(TILT - 1e-3), True), (tilt_q(TILT + 1e-3), False),
                                            ((1.0, 0.0, 0.0, 0.0), False), (yaw_q(2.0), True)])
def test_path_pose_orientations_are_checked_like_odometry(quaternion, ok):
    from fish_core.validation import check_orientation
    if ok:
        check_orientation(PATH_RULES.defaults(), 'poses[0].pose.orientation', quaternion)
    else:
        with pytest.raises(Refusal, match='tilted'):
            check_orientation(PATH_RULES.defaults(), 'poses[0].pose.orientation', quaternion)
