"""The Foxglove relay's core, ROS-free: a foxglove-sdk WebSocket server and one channel per relayed topic.

Each channel carries the topic's messages as the graph sends them (message encoding `cdr`, the bytes
of a raw subscription, nothing re-encoded) with the schema the project's mcap recordings carry:
encoding `ros2msg`, name the ROS type (`nav_msgs/msg/Odometry`), data the message definition the
Jazzy type store writes (fish_record.bag: rosbags' Writer takes it from the same place).

    relay = Relay('127.0.0.1', 8765)
    relay.add('/fish/odom', 'nav_msgs/msg/Odometry')
    relay.log('/fish/odom', cdr_bytes, log_time_ns)
    relay.stop()

The Foxglove app connects to ws://HOST:PORT (subprotocol foxglove.sdk.v1) and subscribes to channels.
"""

import foxglove

from fish_core.schema import Param, Schema
from fish_record.bag import jazzy_typestore

RELAY = Schema('foxglove_relay', [
    Param('host', '127.0.0.1', 'address the WebSocket server binds to (127.0.0.1: this machine only; 0.0.0.0: '
          'every interface, anyone on the network can watch)', read_only=True),
    Param('port', 8765, 'WebSocket port (0: any free port, logged at start)', lo=0, hi=65535, read_only=True),
    Param('topics', ['fish/odom', 'fish/ground_truth', 'fish/path', 'fish/reference', 'fish/plan', 'fish/coil_cmd',
                     'fish/coil_sent', 'fish/markers', '/diagnostics'],
          'topics to relay (relative names resolve in the node namespace); each is relayed once a publisher of it '
          'is discovered', any_length=True, read_only=True),
    Param('discovery_period', 0.5, 'how often to look for publishers of the topics not relayed yet', unit='wall s',
          lo=0.01, hi=10.0, read_only=True),
    Param('queue_depth', 10, 'depth of each subscription', lo=1, hi=10000, read_only=True),
])
MESSAGE_ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'


class RelayError(ValueError):
    """A topic that cannot be relayed (a type the Jazzy type store does not know), or a server that cannot start."""


def ros2msg_schema(msgtype, typestore=None):
    """(name, encoding, data) of the schema a recording of `msgtype` carries: the type name, ros2msg, and
    the message definition text (with every nested type) as bytes."""
    store = typestore or jazzy_typestore()
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except Exception as e:        # rosbags raises its own errors (TypesysError, KeyError) for an unknown type
        raise RelayError(f'no message definition for {msgtype}: {e}') from None
    return msgtype, SCHEMA_ENCODING, text.encode()


class _Latching(foxglove.ServerListener):
    """Sends a latched topic's last message again when a client subscribes to it (as a transient local
    subscription would get it); the clients already subscribed get it once more."""

    def __init__(self, relay):
        self.relay = relay

    def on_subscribe(self, client, channel):
        kept = self.relay.kept.get(channel.topic)
        if kept is not None:
            self.relay.channels[channel.topic].log(kept[0], log_time=kept[1])


class Relay:
    """A WebSocket server on (host, port) in a foxglove Context of its own; one channel per topic."""

    def __init__(self, host, port, name='fish'):
        self.context = foxglove.Context()
        self.typestore = jazzy_typestore()
        self.kept = {}                # latched topic -> (its last message, log time)
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                                server_listener=_Latching(self))
        except Exception as e:    # the SDK raises a RuntimeError of its own for a port in use or a bad host
            raise RelayError(f'cannot serve on {host}:{port}: {e}') from None
        self.port = self.server.port
        self.url = f'ws://{host}:{self.port}'
        self.channels = {}
        self.counts = {}

    def add(self, topic, msgtype, latched=False):
        """Advertise `topic` with the recordings' schema of `msgtype`; RelayError if there is none. The last
        message of a latched topic goes to every client that subscribes later too."""
        name, encoding, data = ros2msg_schema(msgtype, self.typestore)
        schema = foxglove.Schema(name=name, encoding=encoding, data=data)
        self.channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                                context=self.context)
        self.counts[topic] = 0
        if latched:
            self.kept[topic] = None

    def log(self, topic, data, log_time_ns):
        """Send one CDR message (as a raw subscription gives it) to the clients subscribed to `topic`."""
        channel = self.channels.get(topic)
        if channel is not None:
            data, log_time = bytes(data), int(log_time_ns)
            if topic in self.kept:
                self.kept[topic] = (data, log_time)
            channel.log(data, log_time=log_time)
            self.counts[topic] += 1

    def stop(self):
        for channel in self.channels.values():
            channel.close()
        self.server.stop()
