"""Topic level: fdm_sim_node keeps the robot in the tank, refuses bad commands and placements, never publishes a
non-finite state and recovers with the next good input (every node that loads a model file refusing a broken one
with `[fatal] ...` and exit 2: tests/test_startup_errors.py). The rules themselves:
src/fish_fdm_sim/test/test_walls.py, test_sim_refusals.py and src/fish_core/test/test_model_files.py."""

import math

import pytest
import torch
import yaml

from fish_core import fdm
from fish_fdm_sim.walls import inner_range
from ros_probe import RosProbe, level, stamp_ns

pytestmark = pytest.mark.integration
LO, HI = inner_range()


class SimProbe(RosProbe):
    """Drives a lone fdm_sim_node: commands and placements in; odometry, fish/coil_sent, statuses recorded."""

    def __init__(self, env):
        super().__init__(env)
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        self.cmd_pub = self.node.create_publisher(Float64MultiArray, 'fish/coil_cmd', self.reliable)
        self.place_pub = self.node.create_publisher(PoseWithCovarianceStamped, 'initialpose', self.reliable)
        self.odom, self.sent, self.statuses = [], [], []
        self.odom_sub = self.node.create_subscription(Odometry, 'fish/odom', self.on_odom, self.reliable)
        self.sent_sub = self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, self.reliable)
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, self.reliable)

    def wait_for_sim(self, node, *publishers):
        """The start state received (the node sends it once it counts this probe's fish/odom reader), this
        probe's other readers matched before the first command, and its `publishers` matched."""
        self.wait_matched([*publishers, self.odom_sub, self.sent_sub, self.diag_sub], seconds=60,
                          also=lambda: self.odom, why=f'fdm_sim_node did not come up (its log: {node.log_path})')

    def on_odom(self, msg):
        p, t = msg.pose.pose, msg.twist.twist
        self.odom.append((stamp_ns(msg.header), p.position.x, p.position.y, t.linear.x, t.linear.y, t.angular.z))

    def on_sent(self, msg):
        self.sent += [(s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status]

    def on_diag(self, msg):
        self.statuses += [(level(s), s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status
                          if s.name.startswith('fdm_sim_node')]

    def errors(self, since=0):
        return [m for lv, m, _ in self.statuses[since:] if lv == 2]

    def command(self, *values):
        from std_msgs.msg import Float64MultiArray
        self.cmd_pub.publish(Float64MultiArray(data=[float(v) for v in values]))

    def step(self, left, right):
        """One command, and the odometry it gives (None: none came within 10 s)."""
        n = len(self.odom)
        self.command(left, right)
        return self.odom[n] if self.spin(10, lambda: len(self.odom) > n) else None

    def place(self, x, y, quaternion=(0.0, 0.0, 0.0, 1.0), frame='tank'):
        from geometry_msgs.msg import PoseWithCovarianceStamped
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = frame
        msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
        q = msg.pose.pose.orientation
        q.x, q.y, q.z, q.w = quaternion
        self.place_pub.publish(msg)


@pytest.fixture
def lone_sim(tmp_path, ros_env, request):
    """fdm_sim_node alone with the parameters the test gives (indirect parametrisation) and a SimProbe; the
    start state received."""
    from fish_bringup import runner
    values = {'min_subscribers': 1, 'idle_publish_period': 60.0, **request.param}
    params = tmp_path / 'p.yaml'
    params.write_text(yaml.safe_dump({'fdm_sim_node': {'ros__parameters': values}}))
    probe = SimProbe(ros_env)
    with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params)) as graph:
        node = graph.start('fish_fdm_sim', 'fdm_sim_node')
        probe.wait_for_sim(node, probe.cmd_pub, probe.place_pub)
        yield probe, node
        assert node.alive(), node.log_tail()
    probe.close()


@pytest.mark.parametrize('lone_sim', [{'model': 'fdm', 'initial_pose': [0.45, 0.3, 0.0]}], indirect=True, ids=['fdm'])
def test_full_power_commands_keep_the_fdm_robot_in_the_tank_and_report_the_wall(lone_sim):
    """The campaign: 2000 full-power commands took the FDM robot to x = 3.2 m. 120 here reach the wall."""
    probe, _ = lone_sim
    xs = []
    for _ in range(120):
        odom = probe.step(1.5, 1.5)
        assert odom is not None
        xs.append(odom[1])
        assert LO <= odom[1] <= HI + 1e-9 and LO <= odom[2] <= HI + 1e-9, odom
        assert all(math.isfinite(v) for v in odom[1:])
    assert max(xs) == pytest.approx(HI, abs=1e-6)            # it got to the wall and stopped there
    assert probe.spin(10, lambda: any(lv == 1 and m.startswith('wall contact') and v.get('wall_contact') == 'True'
                                      for lv, m, v in probe.statuses))
    assert probe.spin(10, lambda: any('wall_contacts' in v and int(v['wall_contacts']) > 0
                                      for _, _, v in probe.statuses))
    assert not probe.errors()


# (case, the command's data, words of the ERROR)
BAD_COMMANDS = [
    ('NaN', [math.nan, 0.5], 'NaN or infinite'),
    ('inf', [0.5, math.inf], 'NaN or infinite'),
    ('one value', [0.5], 'needs 2 values'),
    ('three values', [0.5, 0.5, 0.5], 'needs 2 values'),
    ('negative', [-0.1, 0.5], 'left on-time -0.1 s outside'),
    ('above the firmware limit', [0.5, 2.0], 'right on-time 2.0 s outside'),
]
# (case, placement (x, y, quaternion, frame), words of the ERROR)
BAD_PLACEMENTS = [
    ('another frame', (0.2, 0.2, (0.0, 0.0, 0.0, 1.0), 'map'), "expected 'tank'"),
    ('zero quaternion', (0.2, 0.2, (0.0, 0.0, 0.0, 0.0), 'tank'), 'quaternion norm 0'),
    ('NaN x', (math.nan, 0.2, (0.0, 0.0, 0.0, 1.0), 'tank'), 'not finite'),
    ('outside the tank', (0.7, 0.2, (0.0, 0.0, 0.0, 1.0), 'tank'), 'outside the 0.6 m tank'),
    ('inside the body radius', (0.3, 0.59, (0.0, 0.0, 0.0, 1.0), 'tank'), 'y = 0.59 m is outside'),
]


@pytest.mark.parametrize('lone_sim', [{'model': 'plant'}], indirect=True, ids=['plant'])
def test_bad_commands_and_placements_are_refused_and_the_next_good_one_taken(lone_sim):
    probe, _ = lone_sim
    for case, data, words in BAD_COMMANDS:
        n, k = len(probe.odom), len(probe.statuses)
        probe.command(*data)
        assert probe.spin(10, lambda: any('rejected command' in e and words in e for e in probe.errors(k))), \
            (case, probe.errors(k))
        assert len(probe.odom) == n, case                      # no step from it
    assert probe.step(0.4, 0.4) is not None                  # the next good command steps
    for case, (x, y, q, frame), words in BAD_PLACEMENTS:
        n, k = len(probe.odom), len(probe.statuses)
        probe.place(x, y, q, frame)
        assert probe.spin(10, lambda: any('rejected initialpose' in e and words in e for e in probe.errors(k))), \
            (case, probe.errors(k))
        assert len(probe.odom) == n, case
    n = len(probe.odom)
    probe.place(0.2, 0.25, (0.0, 0.0, math.sin(0.5), math.cos(0.5)))
    assert probe.spin(10, lambda: len(probe.odom) > n)
    assert probe.odom[n][1:3] == pytest.approx((0.2, 0.25), abs=0.005)     # the plant's tracker noise
    assert probe.spin(10, lambda: any('rejected' in v and int(v['rejected']) == len(BAD_COMMANDS) + len(BAD_PLACEMENTS)
                                      for _, _, v in probe.statuses))


def blowup_fdm_file(path, threshold_ms=830.0):
    """A loadable FDM (finite weights) that stands still for a left on-time up to threshold_ms and overflows to
    NaN beyond it (src/fish_fdm_sim/test/test_sim_refusals.py has the same model)."""
    m = fdm.FDM()
    with torch.no_grad():
        for p in m.net.parameters():
            p.zero_()
        m.net[0].weight[0, 6] = 1e20
        m.net[0].bias[0] = -1e20 * float(fdm.normalize_action(threshold_ms))
        m.net[2].weight[0, 0] = m.net[2].weight[1, 0] = 1e20
        m.net[4].weight[0, 0], m.net[4].weight[0, 1] = 1.0, -1.0
    m.save(str(path), {})
    return str(path)


@pytest.fixture
def blowup_file(tmp_path):
    return blowup_fdm_file(tmp_path / 'blowup.pt')


def test_a_step_that_gives_a_non_finite_state_publishes_nothing_and_the_node_goes_on(tmp_path, ros_env, blowup_file):
    from fish_bringup import runner
    params = tmp_path / 'p.yaml'
    params.write_text(yaml.safe_dump({'fdm_sim_node': {'ros__parameters': {
        'model': 'fdm', 'fdm_file': blowup_file, 'min_subscribers': 1, 'idle_publish_period': 60.0}}}))
    probe = SimProbe(ros_env)
    try:
        with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params)) as graph:
            node = graph.start('fish_fdm_sim', 'fdm_sim_node')
            probe.wait_for_sim(node, probe.cmd_pub)
            first = probe.odom[0]
            assert probe.step(0.5, 0.5) is not None               # below the model's threshold: a step
            stamp = probe.odom[-1][0]
            n, k, s = len(probe.odom), len(probe.statuses), len(probe.sent)
            probe.command(1.5, 1.5)                                # past it: NaN
            assert probe.spin(10, lambda: any('non-finite x, y' in e for e in probe.errors(k))), probe.statuses[k:]
            assert probe.spin(10, lambda: any(v.get('result') == 'failed' for _, v in probe.sent[s:]))
            failed = [v for _, v in probe.sent[s:] if v.get('result') == 'failed'][0]
            assert failed['sent_ns'] == '' and 'non-finite' in failed['detail']
            assert len(probe.odom) == n                            # nothing published for it
            odom = probe.step(0.5, 0.5)                            # the node is up and steps again
            assert odom is not None and odom[0] > stamp and all(math.isfinite(v) for v in odom[1:])
            assert odom[1:3] == pytest.approx(first[1:3])          # the model stands still: the last good state
            assert probe.spin(10, lambda: any(v.get('non_finite') == '1' for _, _, v in probe.statuses[k:]))
            assert node.alive() and 'Traceback' not in node.log_tail(200)
    finally:
        probe.close()


@pytest.mark.parametrize('mode', ['fast', 'faithful'])
def test_gmpc_node_with_a_model_that_overflows_sends_no_command_and_says_why(tmp_path, ros_env, mode):
    """The campaign's FDM with huge weights (finite: it loads): every solve overflows, which gave 'solved, cost
    nan' or a ValueError from int(round(nan)) on every later step. Now: no command, an ERROR log and status
    naming what was not finite, and the node stays up and answers the next odometry the same way."""
    from fish_bringup import runner
    from ros_probe import ControllerProbe
    torch.manual_seed(0)
    m = fdm.FDM()
    with torch.no_grad():
        for p in m.net.parameters():
            p.copy_(torch.sign(torch.randn_like(p)) * 1e20)
    f = str(tmp_path / 'huge.pt')
    m.save(f, {})
    params = tmp_path / 'p.yaml'
    params.write_text(yaml.safe_dump({'gmpc_node': {'ros__parameters': {
        'fdm_file': f, 'mode': mode, 'iterations': 5}}}))
    probe = ControllerProbe(ros_env)
    from diagnostic_msgs.msg import DiagnosticArray
    errors = []                 # gmpc_node's own ERROR statuses (another test's graph may share the domain)
    errors_sub = probe.node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: errors.extend(
        s.message for s in m.status if s.name == 'gmpc_node: controller' and level(s) == 2), probe.reliable)
    try:
        with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params)) as graph:
            node = graph.start('fish_gmpc', 'gmpc_node')
            # the first start of a fresh install compiles the fast kernels: minutes on a loaded machine; the
            # reader of its ERROR statuses matched too, before the first state goes out
            probe.wait_matched([probe.odom_pub, probe.path_pub, errors_sub], seconds=600,
                               why=f'gmpc_node did not come up (its log: {node.log_path})')
            probe.publish_path()
            # the path taken before the first state goes out (a state before it is ignored, and the stale watch's
            # ERROR statuses would come meanwhile)
            assert probe.spin(30, lambda: probe.status_since(0, lambda s: s[1] == 'running')), node.log_tail()
            for _ in range(3):
                n = len(errors)

                def refused():
                    return any('non-finite solve' in e for e in errors[n:])

                def sent_and_refused():
                    probe.publish_odometry()
                    return probe.spin(5, refused)
                # sent again if it has not been answered in 5 s: a message DDS lost while the node's side of the
                # match was still forming (seen once in CI: 'none yet' for 25 s) is not what is tested here
                assert any(sent_and_refused() for _ in range(6)), (errors, node.log_tail())
                # one per state, not a flood: counted from the refusal (while a state sent again after a lost one
                # was waited for, the stale watch sent its ERROR status once a second)
                first = next(i for i in range(n, len(errors)) if 'non-finite solve' in errors[i])
                assert probe.spin(1.5, lambda: len(errors) > first + 3) is False, (errors[first:], node.log_tail(40))
            log = node.log_tail(200)
            assert node.alive() and 'Traceback' not in log and 'ValueError' not in log
            assert 'control step failed: NonFiniteStep' in log and 'solved' not in log, log
    finally:
        probe.close()
