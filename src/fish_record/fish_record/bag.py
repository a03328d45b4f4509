"""rosbag2 bags through the pure-Python `rosbags` library: the writer recorder_node uses and the
reader behind player_node, bag_to_dataset and report_run. No rclpy here.

Bags are written as ROS 2 Jazzy writes them: rosbag2 metadata version 9, mcap storage by default
(sqlite3 by option), CDR serialisation, each topic's message definition and type hash from the
Jazzy type store, and each topic's offered QoS profiles, so `ros2 bag info/play` on a ROS machine,
the mcap tools and rosbags itself all read them.
"""

import functools
import os
from dataclasses import dataclass

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

BAG_VERSION = 9  # the rosbag2 metadata version Jazzy writes
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}


class BagError(RuntimeError):
    """A bag that cannot be written or read; the message says which and why."""


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _time(ns):
    ns = max(0, int(ns))
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def make_qos(history, depth, reliability, durability, deadline_ns=0, lifespan_ns=0, liveliness=0,
             liveliness_lease_ns=0, avoid_ros_namespace_conventions=False):
    """rosbags Qos from the rmw enum values (0 system default, 1 keep last / reliable / transient local ...)
    and durations in ns (an infinite one, 2**63 - 1 ns, is stored as rosbag2 stores it)."""
    def enum(cls, value):
        try:
            return cls(int(value))
        except ValueError:
            return cls(cls.UNKNOWN)

    return Qos(enum(QosHistory, history), int(depth), enum(QosReliability, reliability),
               enum(QosDurability, durability), _time(deadline_ns), _time(lifespan_ns),
               enum(QosLiveliness, liveliness), _time(liveliness_lease_ns), bool(avoid_ros_namespace_conventions))


class BagWriter:
    """Write raw CDR messages to a new bag directory. Not thread-safe: call from one thread."""

    def __init__(self, path, storage='mcap'):
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}; use one of {sorted(STORAGES)}')
        if os.path.exists(path):
            raise BagError(f'{path} exists already; a bag is never overwritten')
        self.path = path
        self.storage = storage
        self.counts = {}
        self._connections = {}
        self._writer = Writer(path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        try:
            self._writer.open()
        except Exception as e:
            raise BagError(f'cannot create bag {path}: {e}') from e

    def add_topic(self, topic, msgtype, qos_profiles=()):
        """Register a topic ('nav_msgs/msg/Odometry' style type) before writing to it."""
        if topic in self._connections:
            return
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=jazzy_typestore(), offered_qos_profiles=list(qos_profiles))
        except KeyError as e:
            raise BagError(f'{topic}: type {msgtype} is not in the Jazzy type store') from e
        self.counts[topic] = 0

    def write(self, topic, timestamp_ns, data):
        self._writer.write(self._connections[topic], int(timestamp_ns), bytes(data))
        self.counts[topic] += 1

    def close(self):
        """Finish the bag (mcap summary, metadata.yaml); safe to call twice."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    qos: list


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int   # when the recorder received it
    data: bytes         # CDR


class BagReader:
    """Read a rosbag2 bag (mcap or sqlite3, any version rosbags supports); a context manager."""

    def __init__(self, path):
        path = os.fspath(path)
        if not os.path.exists(path):
            raise BagError(f'{path}: no such bag')
        if not os.path.isfile(os.path.join(path, 'metadata.yaml')):
            raise BagError(f'{path}: no metadata.yaml: not a rosbag2 bag, or a recording that was never '
                           'closed (recorder killed); a bag closed on SIGINT/SIGTERM has one')
        self.path = path
        self._reader = Reader(path)
        try:
            self._reader.open()
        except Exception as e:
            raise BagError(f'{path}: cannot open the bag ({e}); it may be truncated') from e
        self.typestore = jazzy_typestore()
        self._register_unknown_types()

    def _register_unknown_types(self):
        extra = {}
        for c in self._reader.connections:
            if c.msgtype not in self.typestore.fielddefs and c.msgdef and c.msgdef.data:
                try:
                    extra.update(get_types_from_msg(c.msgdef.data, c.msgtype))
                except Exception:
                    pass  # the messages stay readable as raw bytes
        if extra:
            self.typestore = get_typestore(Stores.ROS2_JAZZY)
            self.typestore.register(extra)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def topics(self):
        """{topic: TopicInfo} from the bag's metadata."""
        out = {}
        for c in self._reader.connections:
            info = out.setdefault(c.topic, TopicInfo(c.topic, c.msgtype, 0, list(c.ext.offered_qos_profiles)))
            info.count += c.msgcount
        return out

    def messages(self, topics=None):
        """BagMessage per message in timestamp order, optionally only the given topics."""
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if topics is not None:
            missing = set(topics) - {c.topic for c in conns}
            if missing:
                raise BagError(f'{self.path}: no topic {sorted(missing)} in the bag '
                               f'(it has {sorted(self.topics())})')
        try:
            for c, t, raw in self._reader.messages(connections=conns):
                yield BagMessage(c.topic, c.msgtype, t, raw)
        except Exception as e:
            if isinstance(e, BagError):
                raise
            raise BagError(f'{self.path}: reading failed ({e}); the bag may be truncated') from e

    def decode(self, message):
        """The message as a rosbags object (attributes like the ROS message's)."""
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except Exception as e:
            raise BagError(f'{self.path}: cannot decode a {message.msgtype} on {message.topic}: {e}') from e

    def decoded(self, topics=None):
        """(BagMessage, decoded message) pairs in timestamp order."""
        for m in self.messages(topics):
            yield m, self.decode(m)

