"""The relay's core (fish_viz.relay) through a WebSocket client: channels with the recordings' ros2msg schemas,
CDR bytes passed through unchanged and decodable from the advertised schema alone."""

import pytest
from mcap.reader import make_reader

from fish_record.bag import BagWriter
from fish_viz.relay import RELAY, Relay, RelayError, ros2msg_schema
from fish_viz.ws_client import FoxgloveClient, decoder
from synthetic_bags import RELIABLE, command_cdr, odom_cdr

TIMEOUT = 30.0


@pytest.fixture
def relay():
    r = Relay('127.0.0.1', 0)
    yield r
    r.stop()


def recorded_schemas(tmp_path, types):
    """(name, encoding, data) of each schema of an mcap bag recorded by fish_record's writer."""
    w = BagWriter(str(tmp_path / 'bag'), 'mcap')
    for k, msgtype in enumerate(types):
        w.add_topic(f'/t{k}', msgtype, [RELIABLE])
    w.close()
    (path,) = (tmp_path / 'bag').glob('*.mcap')
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    return {s.name: (s.name, s.encoding, s.data) for s in summary.schemas.values()}


def test_the_schemas_are_the_ones_the_recordings_carry(tmp_path):
    types = ['nav_msgs/msg/Odometry', 'nav_msgs/msg/Path', 'diagnostic_msgs/msg/DiagnosticArray',
             'visualization_msgs/msg/MarkerArray', 'std_msgs/msg/Float64MultiArray']
    recorded = recorded_schemas(tmp_path, types)
    for msgtype in types:
        assert ros2msg_schema(msgtype) == recorded[msgtype]


def test_an_unknown_type_or_a_taken_port_is_a_relay_error(relay):
    with pytest.raises(RelayError, match='foo_msgs/msg/Bar'):
        relay.add('/x', 'foo_msgs/msg/Bar')
    with pytest.raises(RelayError, match='cannot serve'):
        Relay('127.0.0.1', relay.port)


def test_a_client_receives_the_cdr_as_logged_and_decodes_it_from_the_advertised_schema(relay):
    relay.add('/fish/odom', 'nav_msgs/msg/Odometry')
    relay.add('/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray')
    client = FoxgloveClient(relay.url)
    try:
        channel = client.wait_for_channel('/fish/odom', TIMEOUT)
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == \
            ('cdr', 'ros2msg', 'nav_msgs/msg/Odometry')
        client.subscribe('/fish/odom', TIMEOUT)
        data = odom_cdr(1_500_000_123, (0.12, 0.34, 0.5, 0.0, 0.0, 0.0))
        # the subscription reaches the server some time after it was sent: log until a message comes back
        got = None
        for k in range(200):
            relay.log('/fish/coil_cmd', command_cdr(0.1, 0.2), 10 + k)     # not subscribed: never delivered
            relay.log('/fish/odom', data, 1000 + k)
            try:
                got = client.next_message(0.25)
                break
            except TimeoutError:
                continue
        assert got is not None, 'no message reached the client'
        topic, log_time, payload = got
        assert topic == '/fish/odom' and log_time >= 1000 and payload == data
        msg = decoder(channel)(payload)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
        assert (msg.header.frame_id, msg.child_frame_id) == ('tank', 'fish')
        assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == pytest.approx((0.12, 0.34))
    finally:
        client.close()


def test_the_relay_binds_to_localhost_by_default():
    assert RELAY.defaults()['host'] == '127.0.0.1'
    assert '/diagnostics' in RELAY.defaults()['topics'] and 'fish/markers' in RELAY.defaults()['topics']


def test_a_client_that_subscribes_late_gets_the_last_message_of_a_latched_topic(relay):
    from synthetic_bags import empty_path_cdr
    relay.add('/fish/path', 'nav_msgs/msg/Path', latched=True)
    first, last = empty_path_cdr(1), empty_path_cdr(2)
    relay.log('/fish/path', first, 1)
    relay.log('/fish/path', last, 2)          # before any client is there
    with FoxgloveClient(relay.url) as client:
        client.subscribe('/fish/path', TIMEOUT)
        topic, log_time, payload = client.next_message(TIMEOUT)
    assert (topic, log_time, payload) == ('/fish/path', 2, last)
