"""recorder_node: record topics into a rosbag2 bag, as `ros2 bag record` does.

Subscriptions are raw (the CDR bytes go to the bag as they came, nothing is deserialised). Topics
are found by discovery every `discovery_period`: the listed ones, or every topic when `topics` is
unset. Each topic is subscribed with a QoS compatible with what its publishers offer (reliable
when they all are, transient local when they all are, so a latched fish/path is caught late), and
the offered profiles are written into the bag's metadata. Messages are stamped with the node's
clock at receipt (sim time with use_sim_time). On SIGINT/SIGTERM the bag is closed properly: every
message received is in it, and metadata.yaml is written.

An output that exists already (a bag is never overwritten), a folder that cannot be made or written, an
unknown storage, or an entry of `topics` that is not a topic name (empty too): one [fatal] line, exit 2.
A message the storage refuses (disk full): an ERROR log, the status goes ERROR with the count of messages
lost, the node keeps recording what it can and exits with status 1; so does a bag that cannot be closed.

    ros2 run fish_record recorder_node --ros-args -p output:=out/run1/bag -p topics:="[fish/odom, fish/coil_cmd]"

Parameters: fish_record.bag_params.RECORDER (docs/interfaces.md).
"""

import os
import re
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from fish_ros.diagnostics import Updater, level_of
from fish_ros.params import declare_schema
from fish_ros.ros_node import ConfigError, run

from .bag import BagError, BagWriter
from .bag_params import RECORDER
from .topics import matching_qos, message_class, offered_qos

PARAMETERS = RECORDER


class RecorderNode(Node):
    def __init__(self):
        super().__init__('recorder_node')
        p = declare_schema(self, PARAMETERS)
        output, storage, self.exclude, self.depth = p['output'], p['storage'], set(p['exclude']), p['queue_depth']
        self.wanted = {self.topic(i, t) for i, t in enumerate(p['topics'])} or None    # None: every topic
        self.path = output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        parent = os.path.dirname(os.path.abspath(self.path))
        try:
            os.makedirs(parent, exist_ok=True)
        except OSError as e:
            raise ConfigError(f'output {self.path}: cannot make its folder {parent} ({e.strerror})') from e
        if not os.access(parent, os.W_OK | os.X_OK):
            raise ConfigError(f'output {self.path}: cannot write in {parent} (permission denied)')
        try:
            self.writer = BagWriter(self.path, storage)
        except BagError as e:
            raise ConfigError(f'output {e}') from e
        self.lost, self.exit_status = 0, 0
        self.lock = threading.Lock()
        self.subscriptions_by_topic = {}
        # discovery runs on the wall clock: with use_sim_time, ROS time stands still until /clock arrives
        self.create_timer(p['discovery_period'], self.discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.updater = Updater(self, 'bag', self.path, self.bag_status)
        self.discover()
        self.get_logger().info(f'recording {"all topics" if self.wanted is None else sorted(self.wanted)} '
                               f'into {self.path} ({storage})')

    def topic(self, index, name):
        """The resolved name of topics[index], or ConfigError: an empty or invalid name would leave the set of
        topics to record other than asked (an empty one dropped, and a list of only '' recorded every topic)."""
        try:
            return self.resolve_topic_name(name)
        except Exception as e:               # noqa: BLE001 -- rclpy's RCLError (or a type error): say which
            reason = re.sub(r',? at /\S+:\d+', '', str(e).splitlines()[0]).replace('failed to resolve name: ', '')
            raise ConfigError(f'topics[{index}] = {name!r}: not a topic name ({reason}); list names such as '
                              'fish/odom or /fish/odom, or none to record every topic') from None

    def discover(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic:
                continue
            if self.wanted is None and topic in self.exclude:
                continue
            if self.wanted is not None and topic not in self.wanted:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            msgtype = types[0]
            offered = [offered_qos(i) for i in infos]
            try:
                cls = message_class(msgtype)
                with self.lock:
                    self.writer.add_topic(topic, msgtype, offered)
            except (BagError, ImportError, AttributeError, ValueError) as e:
                self.get_logger().error(f'{topic}: cannot record {msgtype}: {e}')
                self.subscriptions_by_topic[topic] = None
                continue
            self.subscriptions_by_topic[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self.on_message(t, data),
                matching_qos(offered, self.depth), raw=True)
            self.get_logger().info(f'subscribed to {topic} [{msgtype}]')

    def bag_status(self):
        with self.lock:
            messages = sum(self.writer.counts.values()) if self.writer is not None else 0
        failed = sorted(t for t, s in self.subscriptions_by_topic.items() if s is None)
        level, message = level_of(failed=f'{self.lost} messages could not be written' if self.lost else '',
                                  degraded=f'cannot record {", ".join(failed)}' if failed else '', ok='recording')
        return level, message, {'topics': len(self.subscriptions_by_topic) - len(failed), 'messages': messages,
                                'unrecordable': len(failed)}

    def on_message(self, topic, data):
        stamp = self.get_clock().now().nanoseconds
        with self.lock:
            if self.writer is None:
                return
            try:
                self.writer.write(topic, stamp, data)
            except BagError as e:
                self.lost += 1
                self.exit_status = 1
                if self.lost == 1 or self.lost % 1000 == 0:
                    self.get_logger().error(f'{e} ({self.lost} lost so far)')

    def drain(self):
        """Take what arrived but was not yet handed to on_message (the executor has stopped): on
        SIGINT/SIGTERM every message received before it is kept."""
        for topic, sub in list(self.subscriptions_by_topic.items()):
            if sub is None:
                continue
            while True:
                with sub.handle:
                    taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                self.on_message(topic, taken[0])

    def close(self):
        self.drain()
        with self.lock:
            writer, self.writer = self.writer, None
        if writer is None:
            return
        try:
            writer.close()
        except BagError as e:
            self.get_logger().error(str(e))
            self.exit_status = 1
            return
        total = sum(writer.counts.values())
        counts = ', '.join(f'{t} {n}' for t, n in sorted(writer.counts.items()))
        self.get_logger().info(f'closed {self.path}: {total} messages ({counts})'
                               + (f'; {self.lost} could not be written' if self.lost else ''))


def main(args=None):
    return run(RecorderNode, args)


if __name__ == '__main__':
    main()
