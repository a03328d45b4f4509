"""EpisodeMonitor's end rule, fed messages directly (no graph): the step budget and the path end are
seen even when one fish/coil_sent report never reached the monitor, and never while a command is
on its way."""

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float64MultiArray

from fish_bringup.monitor import EpisodeMonitor
from fish_core.frames import body_twist_to_world_state
from fish_ros.msg_conv import diagnostic_status, make_odometry, make_path

STEP_S = 0.5       # b + d of every command here (0.25 s each)


class FakeNode:
    def create_subscription(self, *args):
        return None

    def get_logger(self):
        raise AssertionError('no warning expected')


def sent(sent_ns):
    msg = DiagnosticArray()
    msg.status = [diagnostic_status('bridge_node: command', 'bridge', 0, 'acked', {
        'kind': 'command', 'result': 'acked', 'sent_ns': sent_ns, 'left_on_time_s': 0.25,
        'right_on_time_s': 0.25})]
    return msg


def odom(stamp_ns, x):
    return make_odometry(stamp_ns, (x, 0.3, 0.0), (0.0, 0.0, 0.0))


def monitor(max_steps=3):
    m = EpisodeMonitor(FakeNode(), goal_tolerance=0.025, max_steps=max_steps)
    path = np.array([[x, 0.3, 0.0] for x in np.linspace(0.0, 0.5, 501)])
    m.on_path(make_path(path))
    m.on_odom(odom(0, 0.01))
    return m


def run_steps(m, n, lose_report=None, x0=0.01, dx=0.01):
    """n steps, each: command, its report (unless lost), the odometry at the step end."""
    for k in range(n):
        t = int(k * STEP_S * 1e9) + 1000
        m.on_command(Float64MultiArray(data=[0.25, 0.25]))
        assert m.end_reason is None
        if k != lose_report:
            m.on_sent(sent(t))
        m.on_odom(odom(t + int(STEP_S * 1e9), x0 + (k + 1) * dx))


def test_the_step_budget_ends_the_episode():
    m = monitor(max_steps=3)
    run_steps(m, 2)
    assert m.end_reason is None
    run_steps_from = 2
    t = int(run_steps_from * STEP_S * 1e9) + 1000
    m.on_command(Float64MultiArray(data=[0.25, 0.25]))
    m.on_sent(sent(t))
    assert m.end_reason is None            # the third step is still running: no odometry at its end yet
    m.on_odom(odom(t + int(STEP_S * 1e9), 0.04))
    assert m.end_reason == 'step_budget' and m.result().steps == 3


def test_a_lost_first_report_does_not_hold_the_episode_open():
    """The first fish/coil_sent went out before this monitor's subscription matched: the budget still ends it."""
    m = monitor(max_steps=3)
    run_steps(m, 3, lose_report=0)
    assert m.end_reason == 'step_budget'
    assert len(m.commands()) == 2          # what the robot ran, as far as this monitor heard


def test_no_end_while_a_command_is_on_its_way():
    m = monitor(max_steps=1)
    m.on_command(Float64MultiArray(data=[0.25, 0.25]))
    m.on_odom(odom(10 ** 9, 0.02))          # odometry, but the command's report has not arrived
    assert m.end_reason is None and m.in_flight()
    m.on_sent(sent(1000))
    assert m.end_reason == 'step_budget'


def test_the_path_end_ends_the_episode():
    m = monitor(max_steps=100)
    run_steps(m, 2, x0=0.45, dx=0.02)       # the second step ends 10 mm from the path end
    assert m.end_reason == 'reached_end'


def test_world_state_round_trip_used_here():
    # make_odometry/odometry_to_state carry a world state; the monitor keeps it per stamp
    m = monitor()
    assert np.allclose(m.odom[0], body_twist_to_world_state((0.01, 0.3, 0.0), (0.0, 0.0, 0.0)))


class CountingNode(FakeNode):
    def __init__(self, counts):
        self.counts = counts

    def count_publishers(self, topic):
        return self.counts.get(topic, 0)


def test_a_second_graph_on_the_domain_is_named():
    from fish_bringup.monitor import other_graph
    assert other_graph(CountingNode({'fish/path': 1, 'fish/coil_cmd': 1})) is None
    text = other_graph(CountingNode({'fish/path': 2, 'fish/coil_cmd': 1}))
    assert 'another graph' in text and '2 publishers on fish/path' in text and '--domain-id' in text
