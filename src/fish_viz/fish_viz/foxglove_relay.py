"""foxglove_relay: serve the graph's topics live to the Foxglove app over a local WebSocket (foxglove-sdk).

For machines without foxglove_bridge. Every topic of `topics` is relayed once a publisher of it is
discovered: a raw subscription (the CDR bytes as sent, nothing re-encoded) with a QoS its publishers
are compatible with (reliable / transient local only when all of them are: a latched fish/path is
caught late, and its last message goes to each Foxglove client when it subscribes), and a channel
with message encoding cdr and the ros2msg schema the mcap recordings carry (fish_viz.relay). Binds
to 127.0.0.1 unless `host` says otherwise.

    ros2 run fish_viz foxglove_relay       # then Foxglove: Open connection -> Foxglove WebSocket, ws://localhost:8765

Parameters: fish_viz.relay.RELAY (docs/interfaces.md).
"""

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy

from fish_record.topics import matching_qos, message_class, offered_qos
from fish_ros.diagnostics import Updater, level_of
from fish_ros.params import declare_schema
from fish_ros.ros_node import ConfigError, run

from .relay import RELAY, Relay, RelayError

PARAMETERS = RELAY


class FoxgloveRelay(Node):
    def __init__(self):
        super().__init__('foxglove_relay')
        p = declare_schema(self, PARAMETERS)
        self.wanted = sorted({self.resolve_topic_name(t) for t in p['topics'] if t})
        self.depth = p['queue_depth']
        try:
            self.relay = Relay(p['host'], p['port'], name=self.get_fully_qualified_name())
        except RelayError as e:
            raise ConfigError(str(e)) from e
        self.subscriptions_by_topic = {}
        self.updater = Updater(self, 'relay', self.relay.url, self.relay_status)
        # discovery on the wall clock: with use_sim_time, ROS time stands still until /clock arrives
        self.create_timer(p['discovery_period'], self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'serving {len(self.wanted)} topics on {self.relay.url} '
                               f'(Foxglove: open a Foxglove WebSocket connection to it): {", ".join(self.wanted)}')
        self.discover()

    def discover(self):
        types_of = dict(self.get_topic_names_and_types())
        for topic in self.wanted:
            if topic in self.subscriptions_by_topic or topic not in types_of:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = types_of[topic][0]
            qos = matching_qos([offered_qos(i) for i in infos], self.depth)
            try:
                cls = message_class(msgtype)
                self.relay.add(topic, msgtype, latched=qos.durability == DurabilityPolicy.TRANSIENT_LOCAL)
            except (RelayError, ImportError, AttributeError, ValueError) as e:
                self.get_logger().error(f'{topic}: cannot relay {msgtype}: {e}')
                self.subscriptions_by_topic[topic] = None
                continue
            self.subscriptions_by_topic[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self.relay.log(t, data, self.get_clock().now().nanoseconds),
                qos, raw=True)
            self.get_logger().info(f'relaying {topic} [{msgtype}]')

    def relay_status(self):
        failed = sorted(t for t, s in self.subscriptions_by_topic.items() if s is None)
        level, message = level_of(degraded=f'cannot relay {", ".join(failed)}' if failed else '', ok='serving')
        counts = dict(self.relay.counts) if self.relay is not None else {}
        return level, message, {'relayed': len(self.subscriptions_by_topic) - len(failed), 'unrelayable': len(failed),
                                'messages': sum(counts.values())}

    def close(self):
        relay, self.relay = self.relay, None
        if relay is None:
            return
        relay.stop()
        counts = ', '.join(f'{t} {n}' for t, n in sorted(relay.counts.items())) or 'no topics'
        self.get_logger().info(f'stopped serving {relay.url}: {counts}')


def main(args=None):
    return run(FoxgloveRelay, args)


if __name__ == '__main__':
    raise SystemExit(main())
