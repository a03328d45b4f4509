"""player_node: publish a rosbag2 bag back with its original timing, as `ros2 bag play` does.

Messages go out raw (the recorded CDR bytes), each topic with the QoS its publishers offered when
it was recorded (so a latched fish/path is latched again). `rate` scales time (2.0: twice as
fast), `loop` starts over at the end, `topics` plays only those, `clock` publishes /clock from
the bag's time (at `clock_rate` Hz and at every message; a recorded /clock is then not replayed)
so nodes with use_sim_time follow the bag.
Without `loop` the node logs a summary and exits when the bag has been played.

    ros2 run fish_record player_node --ros-args -p bag:=out/sim/bag -p rate:=2.0 -p clock:=true

Parameters: fish_record.bag_params.PLAYER (docs/interfaces.md).
"""

import os
import signal
import threading
import time

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from fish_ros.diagnostics import OK, Updater
from fish_ros.msg_conv import ns_to_stamp
from fish_ros.params import declare_schema
from fish_ros.ros_node import ConfigError, run

from .bag import BagError, BagReader
from .bag_params import PLAYER
from .topics import matching_qos, message_class

PARAMETERS = PLAYER


class PlayerNode(Node):
    def __init__(self):
        super().__init__('player_node')
        p = declare_schema(self, PARAMETERS)
        path, self.rate, self.loop, self.clock = p['bag'], p['rate'], p['loop'], p['clock']
        self.min_subscribers, self.start_delay, clock_rate = p['min_subscribers'], p['start_delay'], p['clock_rate']
        topics = p['topics'] or None        # None: all of the bag
        if not path:
            raise ConfigError('player_node needs the bag parameter (a rosbag2 directory)')
        try:
            self.reader = BagReader(path)
            infos = self.reader.topics()
            if topics is not None:
                missing = sorted(set(topics) - set(infos))
                if missing:
                    raise BagError(f'{path}: no topic {missing} in the bag (it has {sorted(infos)})')
                infos = {t: infos[t] for t in topics}
        except BagError as e:
            raise ConfigError(str(e)) from e
        if self.clock:
            infos.pop('/clock', None)   # the player drives /clock itself; a recorded one would fight it
        self.topics = sorted(infos)
        self.publishers_by_topic = {}
        for t, info in infos.items():
            try:
                self.publishers_by_topic[t] = self.create_publisher(message_class(info.msgtype), t,
                                                                    matching_qos(info.qos, 100))
            except (ImportError, AttributeError, ValueError) as e:
                raise ConfigError(f'{t}: cannot publish {info.msgtype}: {e}') from e
        self.clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(depth=10)) if self.clock else None
        self.clock_period = 1.0 / clock_rate
        self.published = {t: 0 for t in self.topics}
        self.stop, self.state = threading.Event(), 'waiting for subscribers'
        self.updater = Updater(self, 'playback', path, lambda: (OK, self.state, {
            'topics': len(self.topics), 'published': sum(self.published.values())}))
        self.thread = threading.Thread(target=self.play, name='play', daemon=True)
        self.thread.start()
        self.get_logger().info(f'playing {path}: {", ".join(f"{t} ({infos[t].count})" for t in self.topics)} '
                               f'at rate {self.rate}{", looping" if self.loop else ""}')

    def play(self):
        try:
            while not all(p.get_subscription_count() >= self.min_subscribers
                          for p in self.publishers_by_topic.values()):
                if self.stop.wait(0.05):
                    return
            if self.stop.wait(self.start_delay):
                return
            self.state = 'playing'
            while not self.stop.is_set():
                self.play_once()
                if not self.loop:
                    break
            total, self.state = sum(self.published.values()), 'played'
            self.get_logger().info(f'played {total} messages: ' +
                                   ', '.join(f'{t} {n}' for t, n in self.published.items()))
        except BagError as e:
            self.get_logger().error(str(e))
        finally:
            if not self.stop.is_set():
                # done: leave like `ros2 bag play` does (the signal wakes ros_node.run's main thread)
                os.kill(os.getpid(), signal.SIGINT)

    def play_once(self):
        wall0 = bag0 = None
        for m in self.reader.messages(self.topics):
            if bag0 is None:
                wall0, bag0 = time.monotonic(), m.timestamp_ns
            due = wall0 + (m.timestamp_ns - bag0) * 1e-9 / self.rate
            while True:
                left = due - time.monotonic()
                if self.clock_pub is not None:
                    now_bag = bag0 + int((time.monotonic() - wall0) * self.rate * 1e9)
                    self.clock_pub.publish(Clock(clock=ns_to_stamp(min(now_bag, m.timestamp_ns))))
                if left <= 0:
                    break
                if self.stop.wait(min(left, self.clock_period) if self.clock_pub else left):
                    return
            self.publishers_by_topic[m.topic].publish(m.data)
            self.published[m.topic] += 1

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5.0)
        self.reader.close()


def main(args=None):
    return run(PlayerNode, args)


if __name__ == '__main__':
    main()
