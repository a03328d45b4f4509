"""What the robot may send back, good or bad, through the bridge's Receiver and LinkCore on a fake clock (no I/O,
no ROS): every answer ends the waiting request in exactly one outcome with its reason, or is a Notice when it
ends none; and no answer of any kind makes the watchdog send more than one stop per period."""

import pytest

from fish_bridge import protocol
from fish_bridge.link import ACKED, FAILED, LinkCore
from fish_bridge.protocol import Ack, AckStatus, Command, Receiver, Stop, raw_frame

V = protocol.PROTOCOL_VERSION
ACK_TYPE = protocol.FrameType.ACK
OLD = 40          # a seq already acknowledged before the request under test
TIMED_OUT = 41    # a seq already reported failed (no ACK) before it


def ack(seq, status=AckStatus.OK):
    return protocol.encode(Ack(seq, status))


# what the robot answers to seq s -> what becomes of s (result, words of the detail; None: nothing yet, it waits),
# the notices (kinds), the counts that go up
ANSWERS = {
    'ok': (lambda s: ack(s), (ACKED, 'ok'), [], {}),
    'duplicate': (lambda s: ack(s, AckStatus.DUPLICATE), (ACKED, 'duplicate'), [], {}),
    'out_of_range': (lambda s: ack(s, AckStatus.OUT_OF_RANGE), (FAILED, 'robot refused it: out_of_range'), [], {}),
    'bad_version': (lambda s: ack(s, AckStatus.BAD_VERSION), (FAILED, 'robot refused it: bad_version'), [], {}),
    'unsupported': (lambda s: ack(s, AckStatus.UNSUPPORTED), (FAILED, 'robot refused it: unsupported'), [], {}),
    'status 5 (first unknown)': (lambda s: ack(s, 5), (FAILED, 'unknown status 5, which protocol version 1 does '
                                                               'not define'), [], {'bad_acks': 1}),
    'status 99': (lambda s: ack(s, 99), (FAILED, 'unknown status 99'), [], {'bad_acks': 1}),
    'status 255': (lambda s: ack(s, 255), (FAILED, 'unknown status 255'), [], {'bad_acks': 1}),
    'ack payload of 2 bytes': (lambda s: raw_frame(V, ACK_TYPE, s, b'\x00\x00'),
                               (FAILED, 'cannot be read (ACK payload of 2 bytes, expected 1)'), [], {'bad_acks': 1}),
    'ack payload of 0 bytes': (lambda s: raw_frame(V, ACK_TYPE, s, b''),
                               (FAILED, 'ACK payload of 0 bytes, expected 1'), [], {'bad_acks': 1}),
    'ack of protocol version 2': (lambda s: raw_frame(2, ACK_TYPE, s, b'\x00'),
                                  (FAILED, 'protocol version 2, expected 1'), [], {'bad_acks': 1}),
    'unknown frame type 0x81': (lambda s: raw_frame(V, 0x81, s, b'\x00'),
                                (FAILED, 'unknown frame type 0x81'), [], {'bad_acks': 1}),
    'ack for a seq never sent': (lambda s: ack(s + 100), (FAILED, 'seq {s100}, which was never sent while seq '
                                                                  '{s} waited'), [], {'unknown_acks': 1}),
    'bad crc': (lambda s: raw_frame(V, ACK_TYPE, s, b'\x00', crc=0x1234), None, ['unreadable'], {}),
    'truncated': (lambda s: ack(s)[:5] + b'\x00', None, ['unreadable'], {}),
    'garbage': (lambda s: bytes(range(1, 200)) + b'\x00', None, ['unreadable'], {}),
    'echo of the command': (lambda s: protocol.encode(Command(s, 300, 300)), None, ['unexpected_frame'],
                            {'unexpected_frames': 1}),
    'ack twice': (lambda s: ack(s) + ack(s), (ACKED, 'ok'), [], {'stale_acks': 1}),
    'ack of an earlier request first': (lambda s: ack(OLD) + ack(s), (ACKED, 'ok'), [], {'stale_acks': 1}),
    'late ack of a timed-out request first': (lambda s: ack(TIMED_OUT) + ack(s), (ACKED, 'ok'), [],
                                              {'late_acks': 1}),
    'garbage, then the ack': (lambda s: b'\x07\xff\x13' + ack(s), (ACKED, 'ok'), ['unreadable'], {}),
    'truncated, then the ack': (lambda s: ack(s)[:5] + ack(s), (ACKED, 'ok'), ['unreadable'], {}),
}


def rig():
    """A core that already acknowledged seq OLD and reported seq TIMED_OUT failed, with a command waiting."""
    core = LinkCore(ack_timeout_s=0.05, max_retries=2, watchdog_s=2.0, first_seq=OLD)
    core.submit_command(200, 200, 0.0)
    core.on_message(Ack(OLD, AckStatus.OK), 0.001)
    core.submit_command(200, 200, 0.01)
    for t in (0.061, 0.112, 0.163):
        core.poll(t)
    assert [o.detail for o in core.take_outcomes()] == ['ok', 'no ack after 3 attempts']
    core.take_transmissions()
    seq = core.submit_command(300, 300, 1.0)
    core.take_transmissions()
    return core, seq


def feed(core, receiver, data, now):
    messages = receiver.feed(data)
    for kind, detail in receiver.take_errors():
        core.on_rx_error(kind, detail, now)
    for m in messages:
        core.on_message(m, now)


@pytest.mark.parametrize('name', list(ANSWERS))
def test_each_answer_to_a_waiting_command_ends_in_one_outcome_with_its_reason(name):
    answer, expect, notices, counts = ANSWERS[name]
    core, seq = rig()
    before = dict(core.counts)
    feed(core, Receiver(), answer(seq), 1.005)
    outs = core.take_outcomes()
    assert sorted(n.kind for n in core.take_notices()) == sorted(notices)
    for k, n in counts.items():
        assert core.counts[k] - before.get(k, 0) == n, k
    if expect is None:                  # nothing it can read: the command still waits, then fails naming them
        assert outs == [] and core.inflight.seq == seq
        for t in (1.051, 1.102, 1.153):
            core.poll(t)
        (out,) = core.take_outcomes()
        assert out.result == FAILED and 'no ack after 3 attempts' in out.detail
        if 'unreadable' in notices:
            assert 'unreadable frame(s) came meanwhile' in out.detail
        return
    (out,) = outs
    result, words = expect
    assert out.seq == seq and out.result == result, out
    assert words.format(s=seq, s100=seq + 100) in out.detail
    assert core.inflight is None
    if result == FAILED and out.robot_status is None:   # not refused by a known status: the robot may be running
        assert core.robot_may_run
    core.poll(10.0)
    assert [o.seq for o in core.take_outcomes() if o.kind == 'command'] == []      # exactly one outcome


# what the robot answers when nothing waits for it -> the notice, the count that goes up
NOTHING_WAITS = {
    'status 99 for an acked seq': (lambda: ack(OLD, 99), 'bad_ack', 'bad_acks'),
    'payload of 2 bytes for an acked seq': (lambda: raw_frame(V, ACK_TYPE, OLD, b'\x00\x00'), 'bad_ack', 'bad_acks'),
    'ack for a seq never sent': (lambda: ack(7), 'unknown_ack', 'unknown_acks'),
    'a stop frame': (lambda: protocol.encode(Stop(7)), 'unexpected_frame', 'unexpected_frames'),
    'bad crc': (lambda: raw_frame(V, ACK_TYPE, OLD, b'\x00', crc=0), 'unreadable', None),
    'a chunk too long': (lambda: b'\x01' * 100 + b'\x00', 'unreadable', None),
    'a repeated ack of an acked seq': (lambda: ack(OLD), None, 'stale_acks'),
}


@pytest.mark.parametrize('name', list(NOTHING_WAITS))
def test_an_answer_when_nothing_waits_is_a_notice_and_never_a_second_outcome(name):
    answer, notice, count = NOTHING_WAITS[name]
    core, seq = rig()
    core.on_message(Ack(seq, AckStatus.OK), 1.001)
    core.take_outcomes()
    before = dict(core.counts)
    feed(core, Receiver(), answer(), 1.01)
    assert core.take_outcomes() == []
    assert [n.kind for n in core.take_notices()] == ([notice] if notice else [])
    if count:
        assert core.counts[count] - before.get(count, 0) == 1


def test_an_unknown_status_ack_is_decoded_as_it_came():
    assert protocol.decode_frame(ack(3, 99)[1:-1]) == Ack(3, 99)
    assert protocol.status_name(99) == 'unknown status 99' and protocol.status_name(1) == 'duplicate'
    with pytest.raises(protocol.LengthError) as e:
        protocol.decode_frame(raw_frame(V, ACK_TYPE, 3, b'\x00\x01')[1:-1])
    assert e.value.seq == 3 and e.value.kind == 'length'
    assert Receiver().feed(raw_frame(V, ACK_TYPE, 3, b'')) == [protocol.Unreadable(3, 'length', 'ACK payload of '
                                                                                   '0 bytes, expected 1')]


# the robot answers every stop like this; the watchdog must still send at most one stop per period
STOP_ANSWERS = {
    'status 99': lambda s: ack(s, 99),
    'refused': lambda s: ack(s, AckStatus.BAD_VERSION),
    'unreadable with a seq': lambda s: raw_frame(V, ACK_TYPE, s, b''),
    'ack for another seq': lambda s: ack(s + 1000),
    'nothing': lambda s: b'',
    'garbage': lambda s: b'\x05\x05\x05\x00',
}


@pytest.mark.parametrize('name', list(STOP_ANSWERS))
def test_no_stop_storm_whatever_the_robot_answers_a_stop(name):
    answer = STOP_ANSWERS[name]
    period = 1.0
    core = LinkCore(ack_timeout_s=0.05, max_retries=1, watchdog_s=period)
    receiver = Receiver()
    seq = core.submit_command(500, 500, 0.0)
    core.take_transmissions()
    core.on_message(Ack(seq, AckStatus.OK), 0.002)
    stops, t = [], 0.0
    while t < 6.5:                       # the step's end (1 s), then 5.5 periods on a 1 ms tick
        t = round(t + 0.001, 6)
        core.poll(t)
        for _, frame in core.take_transmissions():
            msg = protocol.decode_frame(frame[1:-1])
            if isinstance(msg, Stop):
                if not stops or stops[-1][1] != msg.seq:
                    stops.append((t, msg.seq))
                feed(core, receiver, answer(msg.seq), t + 0.0005)
    starts = [at for at, _ in stops]
    assert 4 <= len(starts) <= 6, starts
    assert all(b - a >= period - 1e-9 for a, b in zip(starts, starts[1:])), starts
    assert core.counts['watchdog_stops'] == len(starts)
