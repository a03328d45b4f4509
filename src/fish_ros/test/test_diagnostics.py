"""fish_ros.diagnostics: the level rules, the 'since the last status' counts and the Updater's status
(name, hardware_id, level, values, stamp, its steady-clock timer), with times passed in: no waiting."""

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.clock import ClockType

from fish_ros.diagnostics import ERROR, OK, PERIOD_S, WARN, Since, Updater, level_of


def test_the_rules_go_from_the_worst_condition_down():
    assert level_of() == (OK, 'running')
    assert level_of(ok='idle') == (OK, 'idle')
    assert level_of(degraded='e-stop latched') == (WARN, 'e-stop latched')
    assert level_of(overrun=3, degraded='lost')[0] == WARN and '3' in level_of(overrun=3)[1]
    assert level_of(stale='no odometry for 2.0 s', overrun=3) == (ERROR, 'stale input: no odometry for 2.0 s')
    assert level_of(rejected=1, stale='x')[0] == ERROR and 'rejected' in level_of(rejected=1, stale='x')[1]
    assert level_of(failed='camera gone', rejected=2) == (ERROR, 'source failed: camera gone')
    assert level_of(link_down='no /dev/ttyUSB0', failed='x') == (ERROR, 'link down: no /dev/ttyUSB0')


def test_since_counts_what_grew_since_it_was_last_asked():
    since = Since()
    assert since('skipped', 0) == 0
    assert since('skipped', 4) == 4
    assert since('skipped', 4) == 0            # back to OK at the next status when nothing more happened
    assert since('rejected', 2) == 2 and since('skipped', 5) == 1


class FakeNode:
    """The rclpy Node calls Updater makes, recorded."""

    def __init__(self, name):
        self.name, self.timers, self.published = name, [], []
        self.pub = type('Pub', (), {'publish': lambda _, msg: self.published.append(msg)})()

    def get_name(self):
        return self.name

    def get_namespace(self):
        return '/'

    def create_publisher(self, msg_type, topic, qos):
        self.publisher_args = (msg_type.__name__, topic, qos.reliability.name, qos.depth)
        return self.pub

    def create_timer(self, period, callback, callback_group=None, clock=None):
        self.timers.append((period, callback, clock))


def test_the_updater_publishes_the_status_with_a_stable_name_on_a_steady_timer():
    node = FakeNode('fdm_sim_node')
    now = iter([1_000_000_000, 2_000_000_000])
    counts = {'steps': 0}
    Updater(node, 'simulation', 'fdm', lambda: (OK, 'idle', dict(counts)), stamp_ns=lambda: next(now))
    assert node.publisher_args == ('DiagnosticArray', '/diagnostics', 'RELIABLE', 10)
    (period, tick, clock), = node.timers
    assert period == PERIOD_S and clock.clock_type == ClockType.STEADY_TIME
    tick()
    counts['steps'] = 3
    tick()
    first, second = (m.status[0] for m in node.published)
    assert (first.name, first.hardware_id) == (second.name, second.hardware_id) == ('fdm_sim_node: simulation', 'fdm')
    assert first.level == DiagnosticStatus.OK and first.message == 'idle'
    assert [(kv.key, kv.value) for kv in second.values] == [('steps', '3')]
    assert [m.header.stamp.sec for m in node.published] == [1, 2]


def test_an_event_status_goes_out_under_the_same_name_with_its_own_level_and_stamp():
    node = FakeNode('bridge_node')
    up = Updater(node, 'link', 'dry_run', lambda: (OK, 'dry run', {}), period_s=2.5, stamp_ns=lambda: 0)
    assert node.timers[0][0] == 2.5
    up.publish(ERROR, 'rejected command: NaN', {'rejected': 1}, stamp_ns=7_000_000_000)
    up.publish(WARN, 'clamped', {})
    (a,), (b,) = (m.status for m in node.published)
    assert (a.name, a.level, a.message, node.published[0].header.stamp.sec) == \
        ('bridge_node: link', DiagnosticStatus.ERROR, 'rejected command: NaN', 7)
    assert b.level == DiagnosticStatus.WARN and node.published[1].header.stamp.sec == 0


class NamedNode:
    def __init__(self, namespace, name):
        self.namespace, self.name = namespace, name

    def get_namespace(self):
        return self.namespace

    def get_name(self):
        return self.name


def test_status_names_keep_two_robots_apart():
    from fish_ros.diagnostics import in_namespace, status_name
    root, fish1 = status_name(NamedNode('/', 'gmpc_node'), 'controller'), status_name(
        NamedNode('/fish1', 'gmpc_node'), 'controller')
    assert root == 'gmpc_node: controller' and fish1 == 'fish1/gmpc_node: controller'
    assert status_name(NamedNode('/lab/fish_3', 'bridge_node'), 'link') == 'lab/fish_3/bridge_node: link'
    assert in_namespace(root, '/') and not in_namespace(fish1, '/')
    assert in_namespace(fish1, '/fish1') and not in_namespace(root, '/fish1') and not in_namespace(fish1, '/fish2')
