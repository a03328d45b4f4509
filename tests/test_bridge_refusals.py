"""bridge_node as a process against a robot emulator that answers badly (emulator.reply): each answer the bridge
cannot interpret ends its command in one failed fish/coil_sent entry with the reason and an ERROR status, logged
rate-limited; garbled, repeated and stale answers cost nothing but the bytes they are in; no answer makes the
watchdog send more than one stop per period; an unconfirmed shutdown stop is an ERROR and exit status 1.

The rig (the bridge fixture, Probe) is test_bridge_node's. No wall-clock upper bounds: every wait is for an
event with a generous time-out."""

import collections
import signal
import time

import pytest
from test_bridge_node import QUICK, bridge, executed  # noqa: F401  (bridge: the fixture)

from fish_bridge import protocol
from fish_bridge.protocol import Ack, AckStatus, raw_frame
from fish_bridge.reports import LOG_EVERY_S, kind_of

pytestmark = pytest.mark.integration

V, ACK = protocol.PROTOCOL_VERSION, protocol.FrameType.ACK


def status(code):
    return lambda ack: protocol.encode(Ack(ack.seq, code))


UNINTERPRETABLE = [   # what the robot answers in place of its ACK, the words of the command's failure
    ('status 99', status(99), 'the robot answered with unknown status 99, which protocol version 1 does not define'),
    ('status 5', status(5), 'unknown status 5'),
    ('an ACK of 2 bytes', lambda ack: raw_frame(V, ACK, ack.seq, b'\x00\x00'), 'ACK payload of 2 bytes, expected 1'),
    ('an ACK of 0 bytes', lambda ack: raw_frame(V, ACK, ack.seq, b''), 'ACK payload of 0 bytes, expected 1'),
    ('protocol version 2', lambda ack: raw_frame(2, ACK, ack.seq, b'\x00'), 'protocol version 2, expected 1'),
    ('frame type 0x81', lambda ack: raw_frame(V, 0x81, ack.seq, b'\x00'), 'unknown frame type 0x81'),
    ('another seq', lambda ack: protocol.encode(Ack(ack.seq + 1000, AckStatus.OK)), 'which was never sent while'),
]


def test_answers_the_bridge_cannot_interpret_fail_their_command_with_the_reason(bridge):  # noqa: F811
    probe, emu, node = bridge()
    for name, reply, words in UNINTERPRETABLE:
        emu.reply = reply
        out = probe.send(0.3, 0.3)
        assert out['result'] == 'failed' and out['level'] == 2, (name, out)
        assert words in out['detail'], (name, out['detail'])
        assert 'whether' in out['detail'] and 'is unknown' in out['detail']
    n = len(UNINTERPRETABLE)
    assert probe.spin(10, lambda: len([e for e in probe.errors() if 'failed' in e]) >= n), probe.errors()
    emu.reply = None                                          # the robot speaks the protocol again
    assert probe.send(0.4, 0.4)['result'] == 'acked'
    assert len(probe.sent) == n + 1                           # exactly one outcome per command, no stop
    assert probe.spin(10, lambda: int(probe.link_status()[-1][3]['bad_acks']) == n - 1
                      and int(probe.link_status()[-1][3]['unknown_acks']) == 1)
    log = node.log_tail(400)
    assert node.alive() and 'callback' not in log and 'Traceback' not in log
    # each kind logged once at least (two of one kind within LOG_EVERY_S: one line)
    assert all(w in log for w in ('unknown status 99', 'ACK payload of 2 bytes', 'protocol version 2',
                                  'unknown frame type 0x81', 'which was never sent')), log


def test_errors_of_one_kind_are_logged_rate_limited_but_each_command_keeps_its_entry_and_status(bridge):  # noqa: F811
    probe, emu, node = bridge()
    emu.reply = status(99)
    t0 = time.monotonic()
    outs = [probe.send(0.3, 0.3) for _ in range(8)]
    elapsed = time.monotonic() - t0
    assert [o['result'] for o in outs] == ['failed'] * 8
    assert probe.spin(10, lambda: len([e for e in probe.errors() if 'unknown status 99' in e]) >= 8)
    lines = [ln for ln in node.log_tail(400).splitlines() if 'ERROR' in ln and 'unknown status 99' in ln]
    assert 1 <= len(lines) <= 2 + int(elapsed // LOG_EVERY_S), (elapsed, lines)


def test_no_stop_storm_when_the_robot_answers_every_frame_with_an_unknown_status(bridge):  # noqa: F811
    period, lead = 1.0, 0.025
    probe, emu, node = bridge(watchdog_period=period, watchdog_lead=lead)
    emu.reply = status(99)
    assert [probe.send(0.2, 0.2)['result'] for _ in range(3)] == ['failed'] * 3
    stops = lambda: [s for s in probe.sent if s['kind'] == 'stop']  # noqa: E731
    assert probe.spin(30, lambda: len(stops()) >= 3), probe.sent
    got = stops()[:3]
    assert all(s['stop_reason'] == 'watchdog' and s['result'] == 'failed' and 'unknown status 99' in s['detail']
               for s in got), got
    # one stop per period: each one watchdog period after the last one failed (20 ms allowed for the ROS stamps)
    submitted = [int(s['submitted_ns']) for s in got]
    assert all(b - a >= (period - lead - 0.02) * 1e9 for a, b in zip(submitted, submitted[1:])), submitted
    assert probe.spin(10, lambda: int(probe.link_status()[-1][3]['watchdog_stops']) >= 3)
    assert int(probe.link_status()[-1][3]['watchdog_stops']) <= len(stops()) + 1


GARBLED = [   # the robot's answer, what becomes of the command, the words of its detail
    ('noise, then the ACK', lambda ack: b'\x07\xff\x13\x01' + protocol.encode(ack), 'acked', 'ok'),
    ('a truncated ACK, then the ACK', lambda ack: protocol.encode(ack)[:5] + protocol.encode(ack), 'acked', 'ok'),
    ('the ACK twice', lambda ack: protocol.encode(ack) * 2, 'acked', 'ok'),
    ("the previous command's ACK, then the ACK",
     lambda ack: protocol.encode(Ack(ack.seq - 1, AckStatus.OK)) + protocol.encode(ack), 'acked', 'ok'),
    ('only noise', lambda ack: b'\x01\x02\x03\x00', 'failed', 'unreadable frame(s) came meanwhile'),
    ('a chunk of 100 bytes', lambda ack: b'\x01' * 100 + b'\x00', 'failed', 'unreadable frame(s) came meanwhile'),
    ('nothing', lambda ack: b'', 'failed', 'no ack after 4 attempts'),
]


def test_garbled_repeated_and_stale_answers_cost_only_the_bytes_they_are_in(bridge):  # noqa: F811
    probe, emu, node = bridge(**QUICK)
    assert probe.send(0.2, 0.2)['result'] == 'acked'          # a previous command for the stale ACK
    for name, reply, result, words in GARBLED:
        emu.reply = reply
        out = probe.send(0.3, 0.3)
        assert out['result'] == result and words in out['detail'], (name, out)
    emu.reply = None
    assert probe.send(0.4, 0.4)['result'] == 'acked'
    assert len(probe.sent) == len(GARBLED) + 2
    values = lambda: probe.link_status()[-1][3]  # noqa: E731
    assert probe.spin(10, lambda: int(values()['stale_acks']) >= 2 and int(values()['rx_errors']) >= 4), values()
    assert int(values()['bad_acks']) == 0 and int(values()['unknown_acks']) == 0
    log = node.log_tail(400)
    assert 'unreadable bytes from the robot' in log and 'Traceback' not in log and node.alive()


@pytest.mark.parametrize('how', ['the robot stops answering', 'the port vanishes'])
def test_an_unconfirmed_shutdown_stop_is_an_error_and_a_non_zero_exit(bridge, how):  # noqa: F811
    probe, emu, node = bridge(**QUICK)
    assert probe.send(0.5, 0.5)['result'] == 'acked'
    if how == 'the port vanishes':
        emu.unplug()
        assert probe.spin(10, lambda: probe.link_status()[-1][0] == 2)
    else:
        emu.reply = lambda ack: b''
    node.signal(signal.SIGINT)
    node.proc.wait(timeout=30)
    assert node.proc.returncode == 1, node.log_tail(20)
    tail = node.log_tail(10)
    assert '[ERROR]' in tail and 'shutdown stop not confirmed: no ack after 4 attempts' in tail, tail
    if how == 'the port vanishes':
        assert 'port down' in tail
    assert executed(emu) == [(500, 500)]


def test_a_flood_of_invalid_commands_is_refused_each_with_a_status_and_logged_rate_limited(bridge):  # noqa: F811
    probe, emu, node = bridge()
    refused = lambda: len([e for e in probe.errors() if 'NaN or infinite' in e])  # noqa: E731
    t0 = time.monotonic()
    for burst in range(10):             # bursts well inside the topics' depth (10): DDS keeps every message
        for _ in range(5):
            probe.publish([float('nan'), 0.5])
        assert probe.spin(20, lambda: refused() >= 5 * (burst + 1)), refused()
    elapsed = time.monotonic() - t0
    assert probe.send(0.5, 0.5)['result'] == 'acked' and executed(emu) == [(500, 500)]
    lines = [ln for ln in node.log_tail(400).splitlines() if 'ERROR' in ln and 'rejected command' in ln]
    assert 1 <= len(lines) <= 2 + int(elapsed // LOG_EVERY_S), (elapsed, lines)


def test_a_flood_of_valid_commands_gives_each_received_one_its_true_outcome_and_a_quiet_log(bridge):  # noqa: F811
    """2000 valid commands at ~1 kHz (the campaign: 648 log lines, one WARN per late ACK, 646 'failed' for
    commands that ran). Every command the bridge received ends in exactly one status of kind command; every one
    the robot ran says so (acked, or failed and then corrected by a late_ack status); none that did not run
    says acked; the log stays a few lines. What DDS dropped before the bridge took it never reached the
    bridge's count (its `received`): depth 10, the newest kept."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    probe, emu, node = bridge(**QUICK, watchdog_period=30.0)
    statuses = []
    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)   # the test's reader keeps every one
    deep_sub = probe.node.create_subscription(DiagnosticArray, 'fish/coil_sent', lambda m: statuses.extend(
        {kv.key: kv.value for kv in s.values} for s in m.status), deep)
    # this reader's own match (not the fixture's sent_sub, matched long ago): settled() compares the bridge's
    # count of commands with the statuses it gathered, so it must not miss the first one
    probe.wait_matched([deep_sub], seconds=10, why='the deep fish/coil_sent reader did not match bridge_node')
    log_before = len(node.log_tail(10_000).splitlines())
    t0 = time.monotonic()
    for _ in range(2000):
        probe.publish([0.2, 0.2])
        time.sleep(0.0005)
    def commands():
        return [s for s in statuses if s['kind'] == 'command']

    def corrected():
        return {int(s['seq']) for s in statuses if s['kind'] == 'late_ack'}

    def ran():
        return {seq for _, seq, _, _ in emu.executed()}

    def settled():
        # two link statuses in a row count the same commands and late ACKs, and every one is on fish/coil_sent
        st = probe.link_status()
        if len(st) < 2 or any(st[-1][3][k] != st[-2][3][k] for k in ('received', 'late_acks')):
            return False
        values = st[-1][3]
        acked = {int(s['seq']) for s in commands() if s['result'] == 'acked'}
        return (int(values['received']) == len(commands()) and int(values['late_acks']) == len(corrected())
                and ran() == acked | corrected())
    assert probe.spin(60, settled), (len(commands()), probe.link_status()[-1][3], len(ran()))
    elapsed = time.monotonic() - t0
    out = commands()
    seqs = [int(s['seq']) for s in out]
    assert len(seqs) == len(set(seqs)) and 0 < len(seqs) <= 2000             # one outcome each
    assert all(s['result'] == 'acked_late' and s['of_kind'] == 'command' for s in statuses if s['kind'] == 'late_ack')
    acked = {int(s['seq']) for s in out if s['result'] == 'acked'}
    assert not acked & corrected() and corrected() <= set(seqs)              # what ran says so once; nothing else
    print('flood outcomes', len(out), collections_of(out), 'late', len(corrected()))
    log = node.log_tail(10_000).splitlines()[log_before:]
    warn_error = [ln for ln in log if '[WARN]' in ln or '[ERROR]' in ln]
    # each kind of line (its words without the numbers: the bridge's throttle key) at most once per LOG_EVERY_S, and
    # few kinds: superseded, late ACK, each also with '(n not written: port down)' when the pty would not take a
    # write in time
    per_kind = collections.Counter(kind_of(ln.split(']: ', 1)[-1]) for ln in warn_error)
    assert max(per_kind.values(), default=0) <= 1 + int(elapsed // LOG_EVERY_S), (elapsed, per_kind)
    assert len(per_kind) <= 6, per_kind
    assert node.alive() and 'Traceback' not in '\n'.join(log)


def collections_of(out):
    counts = {}
    for s in out:
        key = (s['result'], s['detail'].split(' (')[0].split(';')[0])
        counts[key] = counts.get(key, 0) + 1
    return counts
