"""Topic level, for every controller node: each kind of bad odometry or path in, no command out, an ERROR
status naming the field; then a good message in and a command out (the node recovered by itself).

The rules themselves, on both sides of each threshold, are src/fish_core/test/test_validation.py's; here
every node shows that it applies them. One node per controller, the cases in a row against it.
"""

import math

import pytest

from fish_core.path import bezier_path
from fish_ros.msg_conv import make_odometry, make_path
from ros_probe import the_command_came_from

pytestmark = pytest.mark.integration


def odometry(stamp, **change):
    msg = make_odometry(stamp, (0.1, 0.45, 0.0), (0.0, 0.0, 0.0))
    for path, value in change.items():
        obj = msg
        *parents, leaf = path.split('__')
        for p in parents:
            obj = getattr(obj, p)
        setattr(obj, leaf, value)
    return msg


# (case, changes to a good odometry (attribute path with __), the field the refusal names)
BAD_ODOMETRY = [
    ('zero quaternion', dict(pose__pose__orientation__w=0.0), 'pose.orientation'),
    ('quaternion norm 2', dict(pose__pose__orientation__w=2.0), 'pose.orientation'),
    ('tilted upside down', dict(pose__pose__orientation__x=1.0, pose__pose__orientation__w=0.0),
     'pose.orientation'),
    ('NaN position', dict(pose__pose__position__y=math.nan), 'pose.position'),
    ('outside the tank', dict(pose__pose__position__x=3.2), 'pose.position'),
    ('in millimetres', dict(pose__pose__position__x=100.0, pose__pose__position__y=450.0), 'millimetres'),
    ('another frame', dict(header__frame_id='map'), 'header.frame_id'),
    ('another child frame', dict(child_frame_id='base_link'), 'child_frame_id'),
    ('absurd speed', dict(twist__twist__linear__x=5.0), 'twist.linear'),
    ('absurd turn rate', dict(twist__twist__angular__z=-50.0), 'twist.angular.z'),
    ('infinite turn rate', dict(twist__twist__angular__z=math.inf), 'twist'),
]
PAPER = bezier_path()
BAD_PATHS = [
    ('in millimetres', make_path(PAPER * [1000.0, 1000.0, 1.0]), 'millimetres'),
    ('another frame', make_path(PAPER, frame_id='map'), 'header.frame_id'),
    ('outside the tank', make_path(PAPER + [0.3, 0.0, 0.0]), 'outside the 0.6 m tank'),
    ('too many poses', make_path(bezier_path(spacing=1e-4)), 'max_path_poses'),
    ('too sparse', make_path(PAPER[::200]), 'max_path_spacing'),
    ('one pose', make_path(PAPER[:1]), 'at least 2 poses'),
]


def zero_orientation(msg, i):
    q = msg.poses[i].pose.orientation
    q.x = q.y = q.z = q.w = 0.0
    return msg


def upside_down(msg):
    for ps in msg.poses:
        q = ps.pose.orientation
        q.x, q.y, q.z, q.w = 1.0, 0.0, 0.0, 0.0
    return msg


def pose_frame(msg, i, frame):
    from std_msgs.msg import Header
    msg.poses[i].header = Header(stamp=msg.header.stamp, frame_id=frame)    # make_path shares one header
    return msg


BAD_PATHS += [('a pose without orientation', zero_orientation(make_path(PAPER), 3), 'poses[3].pose.orientation'),
              ('upside down', upside_down(make_path(PAPER)), 'tilted'),
              ('a pose in another frame', pose_frame(make_path(PAPER), 9, 'map'), 'poses[9].header.frame_id')]

CONTROLLERS = [
    pytest.param(None, marks=pytest.mark.controller('fish_gmpc', 'gmpc_node', {'iterations': 5}), id='gmpc'),
    pytest.param(None, marks=pytest.mark.controller('fish_ilc', 'ilc_node', {}), id='ilc'),
]


def refused(probe, since, topic, fragment):
    """An ERROR status after the first `since` ones, refusing `topic` and naming `fragment`."""
    return probe.spin(20, lambda: any(f'rejected {topic}' in e and fragment in e for e in probe.errors[since:]))


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_bad_paths_are_refused_and_the_previous_one_kept(lone_controller, controller):
    probe, graph = lone_controller
    for case, msg, fragment in BAD_PATHS:                 # no path yet: nothing to plan on
        n = len(probe.errors)
        probe.path_pub.publish(msg)
        assert refused(probe, n, 'path', fragment), (case, probe.errors[n:])
    probe.publish_odometry()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: int(s[2].get('odometry', 0)) >= 1))
    assert not probe.commands, 'a command without a valid path'
    probe.publish_path()                                  # a good one: planned on
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    n = len(probe.errors)
    probe.path_pub.publish(BAD_PATHS[0][1])               # a bad one after it: the good path stays
    assert refused(probe, n, 'path', 'keeping the previous path')
    the_command_came_from(probe, probe.publish_odometry())
    assert not graph.dead()


EXCITATION = pytest.param(None, marks=pytest.mark.controller('fish_record', 'excitation_node', {}), id='excitation')


@pytest.mark.parametrize('controller', CONTROLLERS + [EXCITATION])
def test_bad_odometry_gives_no_command_and_the_next_good_one_does(lone_controller, controller):
    probe, graph = lone_controller
    if probe.path_pub.get_subscription_count():          # excitation_node takes none: active from the start
        probe.publish_path()
        assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    clock = probe.node.get_clock()
    for case, change, fragment in BAD_ODOMETRY:
        n = len(probe.errors)
        probe.odom_pub.publish(odometry(clock.now().nanoseconds, **change))
        assert refused(probe, n, 'odometry', fragment), (case, probe.errors[n:])
        assert not probe.commands, f'{case}: a command from refused odometry'
    the_command_came_from(probe, probe.publish_odometry())
    counts = [int(s[2]['rejected']) for s in probe.statuses if 'rejected' in s[2]]
    assert probe.spin(10, lambda: any(int(s[2].get('rejected', 0)) >= len(BAD_ODOMETRY) for s in probe.statuses)), \
        counts
    assert not graph.dead()


@pytest.mark.controller('fish_ilc', 'ilc_node', {'max_state_age': 0.0})
def test_a_state_predicted_out_of_the_tank_gives_no_command(lone_controller):
    """max_state_age 0 (no bound): odometry 1000 s old at 0.4 m/s is predicted ~400 m away: refused."""
    probe, graph = lone_controller
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry(age=1000.0, twist=(0.4, 0.0, 0.0))
    assert refused(probe, 0, 'odometry', 'predicted state position'), probe.errors
    assert not probe.commands
    the_command_came_from(probe, probe.publish_odometry())


def test_an_empty_frame_rule_ends_a_controller_with_fatal(ros_env, tmp_path):
    from ros_probe import exit_of_lone_node
    status, log = exit_of_lone_node(ros_env, tmp_path, 'fish_ilc', 'ilc_node', ['-p', "world_frame:=''"])
    assert status == 2 and '[fatal] world_frame is empty' in log and 'Traceback' not in log, log
