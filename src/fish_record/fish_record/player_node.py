"""player_node: publish a rosbag2 bag back with its original timing, as `ros2 bag play` does.

Messages go out raw (the recorded CDR bytes), each topic with the QoS its publishers offered when
it was recorded (so a latched fish/path is latched again). `rate` scales time (2.0: twice as
fast), `loop` starts over at the end, `topics` plays only those, `clock` publishes /clock from
the bag's time (at `clock_rate` Hz and at every message; a recorded /clock is then not replayed)
so nodes with use_sim_time follow the bag.
Without `loop` the node logs a summary and exits when the bag has been played.

Before playing, the whole bag (the topics to play) is read once and each message deserialised where
its type is known: a bag that cannot be read whole (fish_record.bag.ReadLoss: unreadable chunks, a
truncated or missing file, messages that do not deserialize) is refused with one [fatal] line saying
how many messages of which topics are lost, exit 2, unless allow_partial:=true: then the readable
messages are played, a WARN says how many are skipped, and the status is WARN. Nothing to play (no
message on the chosen topics) is refused too. Status 1 when the bag reads worse while playing than it
did at the check (it changed on disk).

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

from fish_ros.diagnostics import Updater, level_of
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
        allow_partial = p['allow_partial']
        topics = p['topics'] or None        # None: all of the bag
        if not path:
            raise ConfigError('player_node needs the bag parameter (a rosbag2 directory)')
        try:
            # the check below (verify) decides whether a loss is refused; allow_partial here decides what
            # can be opened at all (a never-closed recording, a missing file of several)
            self.reader = BagReader(path, allow_partial=allow_partial)
            infos = self.reader.topics()
            if topics is not None:
                missing = sorted(set(topics) - set(infos))
                if missing:
                    raise BagError(f'{path}: no topic {missing} in the bag (it has {sorted(infos)})')
                infos = {t: infos[t] for t in topics}
        except BagError as e:
            raise ConfigError(f'bag {e}') from e
        if self.clock:
            infos.pop('/clock', None)   # the player drives /clock itself; a recorded one would fight it
        self.publishers_by_topic, unplayable = {}, []
        for t, info in sorted(infos.items()):
            try:
                self.publishers_by_topic[t] = self.create_publisher(message_class(info.msgtype), t,
                                                                    matching_qos(info.qos, 100))
            except (ImportError, AttributeError, ValueError) as e:
                if not allow_partial:
                    raise ConfigError(f'bag {path}: {t}: cannot publish {info.msgtype} ({e}); allow_partial:=true '
                                      'plays the other topics') from e
                unplayable.append(f'{t} ({info.count} messages of {info.msgtype}: {e})')
        self.topics = sorted(self.publishers_by_topic)
        if not any(infos[t].count for t in self.topics):
            raise ConfigError(f'bag {path}: nothing to play: no message on '
                              f'{", ".join(self.topics) or "any topic"}' + (' (given by topics)' if topics else ''))
        self.get_logger().info(f'checking {path}: {sum(infos[t].count for t in self.topics)} messages')
        try:
            loss = self.reader.verify(self.topics)
        except BagError as e:
            raise ConfigError(f'bag {e}') from e
        if not loss.complete and not allow_partial:
            raise ConfigError(f'bag {loss.describe()}; allow_partial:=true plays the readable part')
        if not loss.delivered:
            raise ConfigError(f'bag {loss.describe()}: nothing readable to play')
        self.skipped = sum(loss.lost().values()) + sum(infos[t].count for t in infos if t not in self.topics)
        self.check_lost = loss.lost()
        skipped = [loss.describe('skipped')] if not loss.complete or loss.notes else []
        if unplayable:
            skipped.append('not played: ' + ', '.join(unplayable))
        self.skipped_text = '; '.join(skipped)
        if self.skipped_text:
            self.get_logger().warning(f'{self.skipped_text}; playing the rest ({loss.delivered} messages)')
        self.exit_status = 0
        self.clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(depth=10)) if self.clock else None
        self.clock_period = 1.0 / clock_rate
        self.published = {t: 0 for t in self.topics}
        self.stop, self.state = threading.Event(), 'waiting for subscribers'
        self.updater = Updater(self, 'playback', path, self.status)
        self.thread = threading.Thread(target=self.play, name='play', daemon=True)
        self.thread.start()
        self.get_logger().info(f'playing {path}: {", ".join(f"{t} ({infos[t].count})" for t in self.topics)} '
                               f'at rate {self.rate}{", looping" if self.loop else ""}')

    def status(self):
        level, message = level_of(degraded=f'{self.state}; {self.skipped} unreadable messages skipped'
                                  if self.skipped else '', ok=self.state)
        return level, message, {'topics': len(self.topics), 'published': sum(self.published.values())}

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
                                   ', '.join(f'{t} {n}' for t, n in self.published.items()) +
                                   (f' (skipped {self.skipped} unreadable)' if self.skipped else ''))
        except BagError as e:
            self.get_logger().error(str(e))
            self.exit_status = 1
        finally:
            if not self.stop.is_set():
                # done: leave like `ros2 bag play` does (the signal wakes ros_node.run's main thread)
                os.kill(os.getpid(), signal.SIGINT)

    def play_once(self):
        wall0 = bag0 = None
        for m in self.reader.messages(self.topics, check=True):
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
        lost = self.reader.loss.lost()
        if any(n > self.check_lost.get(t, 0) for t, n in lost.items()):
            raise BagError(f'{self.reader.loss.describe()}, more than at the start: the bag changed while playing')

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5.0)
        self.reader.close()


def main(args=None):
    return run(PlayerNode, args)


if __name__ == '__main__':
    main()
