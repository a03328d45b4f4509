"""EpisodeMonitor's end rule, fed messages directly (no graph), in the orders the graph can deliver them:
the path end is the controller's word and the episode ends once every command it sent has its report
and its step; the step budget ends it by itself, even when one fish/coil_sent report never reached the
monitor; never while a command is on its way."""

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

    def get_namespace(self):
        return '/'

    def get_logger(self):
        raise AssertionError('no warning expected')


def sent(sent_ns):
    msg = DiagnosticArray()
    msg.status = [diagnostic_status('bridge_node: command', 'bridge', 0, 'acked', {
        'kind': 'command', 'result': 'acked', 'sent_ns': sent_ns, 'left_on_time_s': 0.25,
        'right_on_time_s': 0.25})]
    return msg


def controller_status(values, message='solved'):
    msg = DiagnosticArray()
    msg.status = [diagnostic_status('gmpc_node: controller', 'gmpc_node', 0, message, values)]
    return msg


def solved(step, solve_ms=3.0):
    return controller_status({'step': step, 'solve_ms': solve_ms})


def stopped(steps, why='path_end'):
    return controller_status({'steps': steps, 'stopped': why}, 'path end reached')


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


def test_the_path_end_ends_the_episode_when_the_controller_says_so():
    m = monitor(max_steps=100)
    run_steps(m, 2, x0=0.45, dx=0.02)       # the second step ends 10 mm from the path end
    assert m.end_reason is None             # this monitor's reading alone does not end it
    m.on_diagnostics(stopped(2))
    assert m.end_reason == 'reached_end' and m.result().steps == 2


def test_a_command_planned_one_frame_before_the_measured_step_end_is_a_step_of_the_episode():
    """Issue 22's race, in its order: the controller's step end (its publish time) is a moment before the
    monitor's (the bridge's send time). The controller planned step 3 from the camera frame before the one
    that ends step 2 here, 10 mm from the path end, and its command arrives after that frame (a slow solve).
    The episode goes on to step 3, so its steps, solve times and commands agree."""
    m = monitor(max_steps=100)
    step_ns, delay_ns, frame_ns = int(STEP_S * 1e9), 8 * 10**6, 33 * 10**6
    for k, x in enumerate((0.45, 0.47)):
        m.on_command(Float64MultiArray(data=[0.25, 0.25]))
        m.on_diagnostics(solved(k + 1))
        sent_ns = k * (step_ns + frame_ns) + delay_ns      # the bridge sends delay_ns after the controller
        m.on_sent(sent(sent_ns))
        if k == 1:   # the controller's step end, not this monitor's: it plans step 3 from this frame
            m.on_odom(odom(sent_ns - delay_ns + step_ns, 0.474))
        m.on_odom(odom(sent_ns - delay_ns + step_ns + frame_ns, x + 0.01))   # the monitor's end of step k + 1
    assert m.result().steps == 2 and m.result().reached_end
    assert m.end_reason is None             # main ended here: 2 steps, and then a third solve time and command
    m.on_command(Float64MultiArray(data=[0.25, 0.25]))
    m.on_diagnostics(solved(3))
    m.on_diagnostics(stopped(3))            # its stop, on /diagnostics, can overtake the command's report
    assert m.end_reason is None
    third_ns = 2 * (step_ns + frame_ns) + delay_ns
    m.on_sent(sent(third_ns))
    assert m.end_reason is None             # the third step is still running
    m.on_odom(odom(third_ns + step_ns, 0.495))
    assert m.end_reason == 'reached_end'
    assert m.result().steps == m.requested == len(m.solve_ms) == 3


def test_a_stop_of_the_controller_outside_the_goal_is_named():
    m = monitor(max_steps=100)
    run_steps(m, 1)                         # 40 mm along a 500 mm path
    m.on_diagnostics(stopped(1))
    assert m.end_reason == 'path end by the controller, not reached by this measure'
    m = monitor(max_steps=100)
    run_steps(m, 2)
    m.on_diagnostics(stopped(2, 'step_budget'))
    assert m.end_reason == 'step_budget'


def test_a_new_path_after_the_stop_takes_it_back():
    m = monitor(max_steps=100)
    m.on_diagnostics(stopped(2))
    m.on_diagnostics(controller_status({'steps': 2, 'stopped': ''}, 'running'))
    run_steps(m, 2, x0=0.45, dx=0.02)
    assert m.stopped is None and m.end_reason is None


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
