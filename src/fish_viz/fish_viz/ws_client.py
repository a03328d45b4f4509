"""A small Foxglove WebSocket client (the `websockets` package): what the Foxglove app does, in a terminal.

Connects to a relay (or any Foxglove WebSocket server), lists the advertised channels, subscribes to
topics and decodes their CDR messages with the advertised ros2msg schema alone (a type store built
from the schema text, nothing installed), so it also checks that the schemas are complete.

    python -m fish_viz.ws_client ws://localhost:8765                       # the channels
    python -m fish_viz.ws_client ws://localhost:8765 /fish/odom -n 3       # three decoded messages
"""

import argparse
import json
import struct
import sys
import time

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from websockets.sync.client import connect

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA = 0x01            # binary opcode: subscription id (u32), log time (u64 ns), payload


def decoder(channel):
    """A function CDR bytes -> message object for an advertised ros2msg channel, from its schema text alone."""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(channel['schema'], channel['schemaName']))
    return lambda data: store.deserialize_cdr(bytes(data), channel['schemaName'])


class FoxgloveClient:
    """One connection: channels by topic (from `advertise`), subscribe(), next_message()."""

    def __init__(self, url, open_timeout=10.0):
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=open_timeout, max_size=None).__enter__()
        self.server_info = None
        self.channels = {}             # topic -> the advertised channel (id, topic, encoding, schemaName, ...)
        self.subscriptions = {}        # subscription id -> topic
        self.pending = []              # binary messages that arrived while waiting for something else

    def _receive(self, timeout):
        frame = self.ws.recv(timeout=timeout)
        if isinstance(frame, bytes):
            self.pending.append(frame)
            return
        msg = json.loads(frame)
        if msg.get('op') == 'serverInfo':
            self.server_info = msg
        elif msg.get('op') == 'advertise':
            self.channels.update({c['topic']: c for c in msg['channels']})
        elif msg.get('op') == 'unadvertise':
            gone = set(msg['channelIds'])
            self.channels = {t: c for t, c in self.channels.items() if c['id'] not in gone}

    def wait_for_channel(self, topic, timeout):
        """The advertised channel of `topic`; TimeoutError if it was not advertised within `timeout` s."""
        deadline = time.monotonic() + timeout
        while topic not in self.channels:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f'{topic} was not advertised within {timeout} s (have {sorted(self.channels)})')
            self._receive(left)
        return self.channels[topic]

    def subscribe(self, topic, timeout=10.0):
        channel = self.wait_for_channel(topic, timeout)
        sub_id = len(self.subscriptions) + 1
        self.subscriptions[sub_id] = topic
        self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [{'id': sub_id, 'channelId': channel['id']}]}))
        return sub_id

    def next_message(self, timeout):
        """(topic, log_time_ns, payload bytes) of the next message on a subscription; TimeoutError if none came."""
        deadline = time.monotonic() + timeout
        while True:
            while self.pending:
                frame = self.pending.pop(0)
                if frame[0] == MESSAGE_DATA:
                    sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                    if sub_id in self.subscriptions:
                        return self.subscriptions[sub_id], log_time, frame[13:]
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f'no message within {timeout} s')
            self._receive(left)

    def close(self):
        self.ws.__exit__(None, None, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def main(argv=None):
    ap = argparse.ArgumentParser(prog='ws_client', description=__doc__.split('\n\n')[0])
    ap.add_argument('url', help='ws://HOST:PORT of the relay')
    ap.add_argument('topics', nargs='*', help='topics to subscribe to and print (none: list the channels)')
    ap.add_argument('-n', type=int, default=1, help='messages to print per topic')
    ap.add_argument('--timeout', type=float, default=10.0, help='seconds to wait for a channel or a message')
    a = ap.parse_args(argv)
    try:
        client = FoxgloveClient(a.url, a.timeout)
    except OSError as e:
        print(f'[fatal] cannot connect to {a.url}: {e}', file=sys.stderr)
        return 2
    try:
        if not a.topics:
            try:
                client._receive(a.timeout)      # serverInfo, then the advertised channels
                client._receive(a.timeout)
            except TimeoutError:
                pass
            for topic, c in sorted(client.channels.items()):
                print(f'{topic}\t{c["schemaName"]}\t{c["encoding"]}/{c["schemaEncoding"]}')
            return 0
        decoders = {t: decoder(client.wait_for_channel(t, a.timeout)) for t in a.topics}
        for t in a.topics:
            client.subscribe(t, a.timeout)
        left = {t: a.n for t in a.topics}
        while any(left.values()):
            topic, log_time, payload = client.next_message(a.timeout)
            if left[topic]:
                left[topic] -= 1
                print(f'{topic} @ {log_time}: {decoders[topic](payload)}')
        return 0
    except TimeoutError as e:
        print(f'[fatal] {e}', file=sys.stderr)
        return 1
    finally:
        client.close()


if __name__ == '__main__':
    raise SystemExit(main())
