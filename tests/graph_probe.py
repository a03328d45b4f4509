"""Start one node alone on a ROS domain of its own and read what it declares and creates: its
publishers, subscriptions (each with its QoS) and services, and its /diagnostics statuses."""

import os
import subprocess
import time

from ros_probe import RosProbe, level

# what every rclpy node has of its own: not part of the project's interface
ROS_OWN_TOPICS = {'/rosout', '/parameter_events'}
ROS_OWN_SERVICES = ('describe_parameters', 'get_parameter_types', 'get_parameters', 'get_type_description',
                    'list_parameters', 'set_parameters', 'set_parameters_atomically')
LEVELS = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}


def qos_text(q):
    return (q.reliability.name.lower(), q.durability.name.lower())


class GraphProbe(RosProbe):
    """Listens on /diagnostics and introspects one node by name."""

    def __init__(self, env):
        super().__init__(env, name='graph_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        self.statuses = []           # (name, hardware_id, level, message, {key: value}) in arrival order
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, self.reliable)

    def on_diag(self, msg):
        for s in msg.status:
            self.statuses.append((s.name, s.hardware_id, LEVELS[level(s)], s.message,
                                  {kv.key: kv.value for kv in s.values}))

    def of(self, name_prefix):
        return [s for s in self.statuses if s[0].startswith(name_prefix)]

    def interface(self, node_name, namespace='/'):
        """{'topics': {(topic, type, 'pub'|'sub'): (reliability, durability)}, 'services': {(name, type)}}."""
        n = self.node
        topics = {}
        for direction, listing, infos in (
                ('pub', n.get_publisher_names_and_types_by_node, n.get_publishers_info_by_topic),
                ('sub', n.get_subscriber_names_and_types_by_node, n.get_subscriptions_info_by_topic)):
            for topic, types in listing(node_name, namespace):
                if topic in ROS_OWN_TOPICS:
                    continue
                mine = [i for i in infos(topic) if i.node_name == node_name]
                for t in types:
                    topics[(topic, t, direction)] = sorted({qos_text(i.qos_profile) for i in mine})
        services = {(s, t[0]) for s, t in n.get_service_names_and_types_by_node(node_name, namespace)
                    if s.rsplit('/', 1)[-1] not in ROS_OWN_SERVICES}
        return {'topics': topics, 'services': services}

    def settled_interface(self, node_name, seconds=3.0):
        """The interface once it has not changed for `seconds` of spinning (discovery is gradual)."""
        last, since = None, time.monotonic()
        while True:
            self.spin(0.3)
            now = self.interface(node_name)
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= seconds:
                return now


def start_command(cmd, env, log_path):
    out = open(log_path, 'wb')
    try:
        return subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    finally:
        out.close()


def stop(proc, timeout=30):
    if proc.poll() is None:
        os.killpg(proc.pid, 2)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
    return proc.returncode
