"""Periodic /diagnostics statuses, the same in every node (what diagnostic_updater gives C++ nodes).

    self.status = Updater(self, 'simulation', hardware_id, self.status_now)   # '<node>: simulation', 1 Hz
    self.status.publish(level, message, values)      # an event's status (a step, a rejected input) in between

`status_now()` returns (level, message, values): the per-step values as key/values (rendered with str).
The timer runs on the steady clock, so a node on `use_sim_time` reports while /clock stands still
(an idle simulation); the header stamp is the node's clock. The name `<node>: <component>` (under a namespace
`fish1/<node>: <component>`, status_name) and the hardware_id stay the same for the node's life.

The levels mean the same in every node (`level_of`, first rule that applies):
- ERROR: it cannot do its job now: the link is down, its source failed, an input was rejected since
  the last periodic status, or no usable input came for longer than its time-out (stale input);
- WARN: it works, degraded: an overrun since the last periodic status (work skipped, dropped or late
  because it fell behind), or another degraded state it names (a latched stop, a lost track);
- OK: otherwise, idle included.
"""

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType

from .ros_node import RELIABLE, diagnostic_array

OK, WARN, ERROR = 'OK', 'WARN', 'ERROR'
PERIOD_S = 1.0


def level_of(link_down='', failed='', rejected=0, stale='', overrun=0, degraded='', ok='running'):
    """(level, message) by the rules above. Texts name a condition that holds (empty: it does not);
    rejected and overrun are counts since the last periodic status (Since)."""
    if link_down:
        return ERROR, f'link down: {link_down}'
    if failed:
        return ERROR, f'source failed: {failed}'
    if rejected:
        return ERROR, f'{rejected} input(s) rejected since the last status'
    if stale:
        return ERROR, f'stale input: {stale}'
    if overrun:
        return WARN, f'overrun: {overrun} skipped since the last status'
    if degraded:
        return WARN, degraded
    return OK, ok


class Since:
    """How much a running count grew since it was last asked (the 'since the last status' of the rules)."""

    def __init__(self):
        self.seen = {}

    def __call__(self, key, total):
        grown = total - self.seen.get(key, 0)
        self.seen[key] = total
        return grown


def status_name(node, component):
    """'<node>: <component>', the node's namespace in front outside the root ('fish1/gmpc_node: controller'),
    so two robots' statuses on the one global /diagnostics stay apart."""
    namespace = node.get_namespace().strip('/')
    return f'{namespace + "/" if namespace else ""}{node.get_name()}: {component}'


def in_namespace(status_name_text, namespace):
    """Whether a status named by status_name() comes from a node in `namespace` ('/' or '' for the root)."""
    node = status_name_text.rsplit(': ', 1)[0]
    return node.rpartition('/')[0] == namespace.strip('/')


class Updater:
    """One status of a node on /diagnostics: every `period_s` (steady clock) from status_now(), and on
    demand (publish, update). `publisher`: a /diagnostics publisher the node has already (else one made)."""

    def __init__(self, node, component, hardware_id, status_now, period_s=PERIOD_S, stamp_ns=None, publisher=None,
                 callback_group=None):
        self.name, self.hardware_id = status_name(node, component), str(hardware_id)
        self.status_now = status_now
        self.stamp_ns = stamp_ns or (lambda: node.get_clock().now().nanoseconds)
        self.pub = publisher or node.create_publisher(DiagnosticArray, '/diagnostics', RELIABLE)
        self.timer = node.create_timer(period_s, self.update, callback_group,
                                       clock=Clock(clock_type=ClockType.STEADY_TIME))

    def update(self):
        """Publish the status now (the timer calls it)."""
        self.publish(*self.status_now())

    def publish(self, level, message, values, stamp_ns=None):
        self.pub.publish(self.array(level, message, values, stamp_ns))

    def array(self, level, message, values, stamp_ns=None):
        return diagnostic_array(self.stamp_ns() if stamp_ns is None else stamp_ns, self.name, self.hardware_id,
                                level, message, values)
