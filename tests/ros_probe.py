"""An in-test rclpy node with a context of its own, for the topic-level tests."""

import os
import sys
import time


def level(status):
    """DiagnosticStatus.level as an int (0 OK, 1 WARN, 2 ERROR); rclpy gives a byte."""
    return status.level if isinstance(status.level, int) else ord(status.level)


def stamp_ns(header):
    return header.stamp.sec * 10**9 + header.stamp.nanosec


class RosProbe:
    """Joins the test's ROS domain (from the node processes' env) with its own rclpy context."""

    def __init__(self, env, name='probe'):
        os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.reliable = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
        self.latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                  durability=DurabilityPolicy.TRANSIENT_LOCAL)

    def spin(self, seconds, until=None):
        """Spin for up to `seconds`; True as soon as until() holds (False if it never did)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
            if until is not None and until():
                return True
        return False

    def wait_matched(self, endpoints, seconds=60, least=1, also=None, why=''):
        """Spin until every one of this probe's publishers and subscriptions in `endpoints` (or a dict
        {endpoint: least}) is matched with its peers (fish_ros.matching) and also() holds, if given;
        fails naming the unmatched topics after `seconds`."""
        from fish_ros.matching import matched, unmatched
        ok = self.spin(seconds, lambda: matched(endpoints, least) and (also is None or also()))
        assert ok, f'{why or "not matched"}: waiting on {unmatched(endpoints, least) or "the condition"}'

    def open_gate(self, msg_type, topic, after=None, node=None, callback=None, seconds=60, why=''):
        """The subscriber a held node counts before its first output (as the start scripts' gate,
        fish_bringup.session.open_gate): made on `topic` once the endpoints `after` (default: every
        subscription of `node`, this probe's by default) are matched. Announced after them, so a node that
        counts it has taken theirs before it, in order (fish_ros.matching). Returns the subscription."""
        node = node or self.node
        self.wait_matched(list(node.subscriptions) if after is None else after, seconds,
                          why=why or f'not matched before the gate on {topic}')
        return node.create_subscription(msg_type, topic, callback or (lambda _msg: None), self.reliable)

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


class ControllerProbe(RosProbe):
    """Speaks to a lone controller node: publishes path and odometry, records its replies."""

    def __init__(self, env):
        super().__init__(env)
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from std_msgs.msg import Float64MultiArray
        self.path_pub = self.node.create_publisher(Path, 'fish/path', self.latched)
        self.odom_pub = self.node.create_publisher(Odometry, 'fish/odom', self.reliable)
        self.commands, self.errors, self.solves, self.statuses = [], [], [], []
        self.cmd_sub = self.node.create_subscription(Float64MultiArray, 'fish/coil_cmd',
                                                     lambda m: self.commands.append(list(m.data)), self.reliable)
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, self.reliable)

    def on_diag(self, msg):
        self.errors += [s.message for s in msg.status if level(s) == 2]
        self.statuses += [(level(s), s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status]
        self.solves += [(level(s), s.message, {kv.key: kv.value for kv in s.values}) for s in msg.status
                        if any(kv.key == 'solve_ms' for kv in s.values)]

    def wait_for_controller(self, follows_path=True):
        # matched, not merely discovered, before anything goes to the controller: its subscriptions with this
        # probe's publishers, and this probe's subscriptions with its publishers: fish/coil_cmd (the one the
        # controller counts before it commands) and /diagnostics (its status goes out once a second)
        self.wait_matched([self.odom_pub, *([self.path_pub] if follows_path else []), self.cmd_sub, self.diag_sub],
                          seconds=60, also=lambda: self.statuses, why='the controller did not come up')

    def status_since(self, index, test):
        """A (level, message, values) status after the first `index` ones for which test() holds."""
        return any(test(s) for s in self.statuses[index:])

    def publish_odometry(self, x=0.1, y=0.45, yaw=0.0, age=0.0, twist=(0.0, 0.0, 0.0)):
        """A state (at rest unless a body twist is given), stamped `age` seconds before now; its stamp."""
        from fish_ros.msg_conv import make_odometry
        stamp = self.node.get_clock().now().nanoseconds - int(round(age * 1e9))
        self.odom_pub.publish(make_odometry(stamp, (x, y, yaw), twist))
        return stamp

    def publish_path(self, points=None):
        from nav_msgs.msg import Path

        from fish_core.path import bezier_path
        from fish_ros.msg_conv import make_path
        self.path_pub.publish(Path() if points is not None and len(points) == 0
                              else make_path(bezier_path() if points is None else points))


def the_summary_agrees(summary):
    """summary.json's one step count (issue 22): its steps, its solve times and the bag's fish/coil_cmd; the
    count."""
    commands = summary['bag']['messages'].get('/fish/coil_cmd', 0)
    assert summary['steps'] == len(summary['solve_ms']) == commands, (summary['steps'], summary['solve_ms'], commands)
    return summary['steps']


def the_command_came_from(probe, stamp):
    """Exactly one command so far, planned from the odometry stamped `stamp`: nothing before it."""
    assert probe.spin(30, lambda: len(probe.commands) == 1 and probe.solves), 'no command for a good state'
    assert len(probe.commands) == 1 and int(probe.solves[0][2]['state_stamp_ns']) == stamp, probe.solves


def exit_of_lone_node(ros_env, tmp_path, package, executable, ros_args, timeout_s=60.0):
    """Start one node alone (e.g. with a bad parameter), wait until it exits; (exit status, its log tail).
    Fails when it is still running after timeout_s."""
    from fish_bringup.runner import Graph
    with Graph(ros_env, str(tmp_path / 'logs')) as graph:
        node = graph.start(package, executable, ros_args=ros_args)
        deadline = time.monotonic() + timeout_s
        while node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not node.alive(), f'{executable} kept running with a bad parameter'
    return node.proc.returncode, node.log_tail(50)


class NodeStarted(Exception):
    """The node was built and passed every start-up check: run() went on to spin it (not refused)."""


def entry_point(package, executable):
    """The main() the installed `executable` of `package` runs: its console_scripts line in setup.cfg."""
    import configparser
    import importlib
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'src', package, 'setup.cfg'))
    for line in cfg['options.entry_points']['console_scripts'].splitlines():
        name, _, target = line.partition('=')
        if name.strip() == executable:
            module, _, function = target.strip().partition(':')
            return getattr(importlib.import_module(module), function)
    raise LookupError(f'{package} has no executable {executable}')


def exit_of_node_in_process(monkeypatch, tmp_path, package, executable, ros_args):
    """The node's main() in this process, with the arguments its process would get ([executable, --ros-args,
    ...], as fish_bringup.runner.NodeProcess starts it): the exit status fish_ros.ros_node.run returns (2 for
    a refusal) instead of os._exit. A node that is not refused raises NodeStarted where run() would start
    spinning it. The caller sets ROS_DOMAIN_ID (the domain_id fixture); rclpy's logs go to tmp_path; the
    signal handlers and switch interval run() sets are put back."""
    import signal

    import rclpy.executors

    from fish_ros import ros_node

    def started(*_args, **_kwargs):
        raise NodeStarted(f'{executable} {" ".join(ros_args)}: not refused')

    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE') or 'LOCALHOST')
    monkeypatch.setattr(ros_node, '_leave', lambda status, exit_now: status)
    monkeypatch.setattr(rclpy.executors, 'SingleThreadedExecutor', started)
    monkeypatch.setattr(rclpy.executors, 'MultiThreadedExecutor', started)
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    interval = sys.getswitchinterval()
    try:
        return entry_point(package, executable)([executable, '--ros-args', *ros_args])
    finally:
        for s, h in handlers.items():
            signal.signal(s, h)
        sys.setswitchinterval(interval)
