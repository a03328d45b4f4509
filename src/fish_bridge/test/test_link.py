"""LinkCore, the send / ack / retry / watchdog state machine, on a fake clock (no I/O, no ROS)."""

import pytest

from fish_bridge import protocol
from fish_bridge.link import ACKED, BRIDGE, DRY_RUN, FAILED, CommandError, LinkCore, LinkRefused, prepare_command
from fish_bridge.protocol import Ack, AckStatus, Command, Stop


def sent(core):
    """Decoded frames the core asked to write."""
    return [protocol.decode_frame(frame[1:-1]) for _, frame in core.take_transmissions()]


def test_command_acked_on_first_attempt():
    core = LinkCore(ack_timeout_s=0.05, max_retries=3, watchdog_s=2.0)
    seq = core.submit_command(500, 300, now=10.0)
    assert sent(core) == [Command(seq, 500, 300)]
    core.on_message(Ack(seq, AckStatus.OK), now=10.004)
    (out,) = core.take_outcomes()
    assert (out.result, out.attempts, out.left_ms, out.right_ms) == (ACKED, 1, 500, 300)
    assert out.rtt_s == pytest.approx(0.004)
    assert core.inflight is None and core.next_deadline() == pytest.approx(12.8)   # the watchdog: step end + 2 s


def test_retries_with_the_same_seq_then_reports_failed():
    core = LinkCore(ack_timeout_s=0.05, max_retries=2, watchdog_s=2.0)
    seq = core.submit_command(400, 400, now=0.0)
    frames = sent(core)
    for t in (0.049, 0.050, 0.099, 0.100, 0.149):
        core.poll(t)
        frames += sent(core)
        assert core.take_outcomes() == []
    assert frames == [Command(seq, 400, 400)] * 3             # 1 + max_retries, same seq each time
    core.poll(0.1501)
    (out,) = core.take_outcomes()
    assert out.result == FAILED and out.attempts == 3 and 'no ack after 3 attempts' in out.detail
    assert sent(core) == []


def test_ack_for_a_retry_and_duplicate_status_count_as_acked():
    core = LinkCore(ack_timeout_s=0.05, max_retries=3)
    seq = core.submit_command(300, 600, now=0.0)
    core.poll(0.05)                                             # first ACK lost: retry
    core.on_message(Ack(seq, AckStatus.DUPLICATE), now=0.06)  # the robot had executed the first one
    (out,) = core.take_outcomes()
    assert out.result == ACKED and out.attempts == 2 and 'duplicate' in out.detail
    core.on_message(Ack(seq, AckStatus.OK), now=0.07)         # the first attempt's delayed ACK: stale
    assert core.take_outcomes() == [] and core.counts['stale_acks'] == 1


def test_robot_refusal_is_failed_without_retry():
    core = LinkCore(ack_timeout_s=0.05, max_retries=3)
    seq = core.submit_command(2000, 100, now=0.0)
    sent(core)
    core.on_message(Ack(seq, AckStatus.OUT_OF_RANGE), now=0.01)
    (out,) = core.take_outcomes()
    assert out.result == FAILED and 'out_of_range' in out.detail and out.robot_status == AckStatus.OUT_OF_RANGE
    core.poll(1.0)
    assert sent(core) == []


# (the robot's answer to the superseded command's last attempt, when (s after it), its outcome, words of its detail)
SUPERSEDED = [
    ('ACK OK in time', Ack, AckStatus.OK, 0.03, ACKED, 'ok (superseded by seq {b} while its ACK was on its way'),
    ('DUPLICATE in time', Ack, AckStatus.DUPLICATE, 0.049, ACKED, 'duplicate: executed on an earlier attempt'),
    ('refused', Ack, AckStatus.OUT_OF_RANGE, 0.03, FAILED, 'superseded by seq {b}; robot refused it: out_of_range'),
    ('an unknown status', Ack, 99, 0.03, FAILED, 'answered it with unknown status 99'),
    ('an answer that cannot be read', 'unreadable', None, 0.03, FAILED, 'the answer to it cannot be read'),
    ('no answer within ack_timeout', None, None, 0.05, FAILED,
     'superseded by seq {b}; no ack within ack_timeout of its last attempt (1 sent)'),
]


@pytest.mark.parametrize('case, kind, status, after, result, words', SUPERSEDED, ids=[c[0] for c in SUPERSEDED])
def test_a_superseded_command_waits_for_its_last_attempts_answer(case, kind, status, after, result, words):
    core = LinkCore(ack_timeout_s=0.05, max_retries=3)
    a = core.submit_command(200, 200, now=0.0)
    b = core.submit_command(300, 300, now=0.01)              # the fresh one goes out at once
    assert core.take_outcomes() == [] and sent(core) == [Command(a, 200, 200), Command(b, 300, 300)]
    if kind is Ack:
        core.on_message(Ack(a, status), now=after)
    elif kind == 'unreadable':
        core.on_message(protocol.Unreadable(a, 'length', 'ACK payload of 0 bytes, expected 1'), now=after)
    core.poll(after)
    (out,) = core.take_outcomes()
    assert out.seq == a and out.result == result and words.format(b=b) in out.detail, out.detail
    assert core.superseded == {}
    core.poll(1.0)                                            # never sent again; the fresh one has its retries
    assert all(m.seq == b for m in sent(core))
    core.on_message(Ack(b, AckStatus.OK), now=1.01)
    assert [(o.seq, o.result) for o in core.take_outcomes()] == [(b, ACKED)]
    core.on_message(Ack(a, AckStatus.OK), now=1.02)           # a late ACK: only for one reported failed unanswered
    late = core.take_late_acks()
    if result == FAILED and out.robot_status is None:           # failed without an answer it could read
        (la,) = late
        assert la.seq == a and la.previous_detail == out.detail and la.outcome == out
        core.on_message(Ack(a, AckStatus.OK), now=1.03)         # reported once only
        assert core.take_late_acks() == []
    else:
        assert late == []


@pytest.mark.parametrize('answer_after, result', [(0.003, ACKED), (0.08, FAILED)])
def test_a_flood_of_commands_gives_each_exactly_one_outcome(answer_after, result):
    """1000 commands 1 ms apart, each answered by the robot `answer_after` s after it arrived: within the
    ACK timeout every one is acked (the robot took it); later, each is failed once and then reported late once."""
    core = LinkCore(ack_timeout_s=0.05, max_retries=3)
    events = []                                               # (time, seq): the robot's ACKs
    seqs, outcomes, late = [], [], []
    t = 0.0
    for k in range(1000):
        t = round(0.001 * k, 6)
        while events and events[0][0] <= t:
            at, seq = events.pop(0)
            core.poll(at)
            core.on_message(Ack(seq, AckStatus.OK), now=at)
        core.poll(t)
        seqs.append(core.submit_command(200, 200, now=t))
        events += [(round(t + answer_after, 6), m.seq) for m in sent(core)]
        events.sort()
        outcomes += core.take_outcomes()
    for at, seq in events:
        core.poll(at)
        core.on_message(Ack(seq, AckStatus.OK), now=at)
    core.poll(t + 1.0)
    outcomes += core.take_outcomes()
    late += core.take_late_acks()
    commands = [o for o in outcomes if o.kind == 'command']
    assert sorted(o.seq for o in commands) == sorted(seqs)   # every command: exactly one outcome
    assert {o.result for o in commands[:-1]} == {result}
    if result == ACKED:
        assert late == [] and core.counts['late_acks'] == 0
    else:
        assert sorted(la.seq for la in late) == sorted(seqs[:-1])  # each one's late ACK, once


def test_non_ack_frames_are_noticed_and_an_ack_for_a_seq_never_sent_fails_the_waiting_request():
    core = LinkCore()
    seq = core.submit_command(500, 500, now=0.0)
    core.on_message(Command(seq, 500, 500), now=0.001)          # our own frame echoed (loop://)
    assert core.take_outcomes() == [] and core.inflight.seq == seq
    (n,) = core.take_notices()
    assert n.kind == 'unexpected_frame' and 'only ever sends ACKs' in n.detail
    core.on_message(Ack(seq + 100, AckStatus.OK), now=0.002)    # the answer cannot be this request's
    (out,) = core.take_outcomes()
    assert out.result == FAILED and f'seq {seq + 100}, which was never sent' in out.detail
    assert core.counts['unexpected_frames'] == 1 and core.counts['unknown_acks'] == 1


def test_seq_wraps_at_16_bits():
    core = LinkCore(first_seq=0xFFFF)
    assert core.submit_command(1, 1, 0.0) == 0xFFFF
    assert core.submit_command(1, 1, 0.0) == 0


def test_watchdog_stops_exactly_one_period_after_the_step_end():
    core = LinkCore(ack_timeout_s=0.05, max_retries=3, watchdog_s=2.0)
    assert core.next_deadline() is None                         # nothing sent yet: nothing to stop
    seq = core.submit_command(900, 900, now=5.0)
    core.on_message(Ack(seq, AckStatus.OK), now=5.003)
    sent(core)
    core.poll(8.799)
    assert sent(core) == []
    assert core.next_deadline() == pytest.approx(8.8)         # 5.0 + 0.9 + 0.9 + 2.0
    core.poll(8.8)
    (stop,) = sent(core)
    assert isinstance(stop, Stop)
    core.on_message(Ack(stop.seq, AckStatus.OK), now=8.802)
    (_, out) = [o for o in core.take_outcomes()]
    assert out.kind == 'stop' and out.reason == 'watchdog' and out.result == ACKED
    core.poll(100.0)                                            # acknowledged: no further stops
    assert sent(core) == [] and core.next_deadline() is None


OK, REFUSED = AckStatus.OK, AckStatus.OUT_OF_RANGE
# (case, events, when the watchdog stop goes out) with watchdog_s 2.0, ack_timeout 0.05 s, 4 attempts and
# max_step_s 3.0 (2 x the firmware's 1.5 s): ('cmd', t, left_ms, right_ms), ('ack', t, status) for the request in
# flight, ('poll', t), ('stop', t) a requested stop. The watchdog counts from the end of the last step sent
# (b + d after its last attempt, or after the step running ahead of it), or from the last command if later.
WATCHDOG = [
    ('the longest legal step, 1.5 + 1.5 s (was cut at 2.0 s)', [('cmd', 0.0, 1500, 1500), ('ack', 0.004, OK)], 5.0),
    ('a short step', [('cmd', 0.0, 200, 200), ('ack', 0.004, OK)], 2.4),
    ('a step of no on-time', [('cmd', 0.0, 0, 0), ('ack', 0.004, OK)], 2.0),
    ('the next command after the step ended', [('cmd', 0.0, 500, 500), ('ack', 0.004, OK),
                                               ('cmd', 1.5, 200, 200), ('ack', 1.504, OK)], 3.9),
    ('a command queued behind the running step', [('cmd', 0.0, 1500, 1500), ('ack', 0.004, OK),
                                                  ('cmd', 1.0, 1500, 1500), ('ack', 1.004, OK)], 8.0),
    ('a retry: the step may run from the last attempt', [('cmd', 0.0, 500, 500), ('poll', 0.05),
                                                         ('ack', 0.06, AckStatus.DUPLICATE)], 3.05),
    ('no ACK at all: the robot may still run it', [('cmd', 0.0, 500, 500), ('poll', 0.0501), ('poll', 0.1002),
                                                   ('poll', 0.1503), ('poll', 0.2004)], 3.1503),
    ('refused by the robot: it adds no step', [('cmd', 0.0, 500, 500), ('ack', 0.004, OK),
                                               ('cmd', 0.5, 1500, 1500), ('ack', 0.504, REFUSED)], 3.0),
    ('refused, after the step ahead ended: from the command', [('cmd', 0.0, 500, 500), ('ack', 0.004, OK),
                                                               ('cmd', 1.5, 1500, 1500), ('ack', 1.504, REFUSED)],
     3.5),
    ('a backlog deeper than one step is not waited for',
     [e for k in range(20) for e in (('cmd', 0.001 * k, 200, 200), ('ack', 0.001 * k + 0.0005, OK))],
     0.019 + 3.0 + 0.4 + 2.0),
    ('a stop ends what is waited for', [('cmd', 0.0, 1500, 1500), ('ack', 0.004, OK), ('stop', 0.5),
                                        ('ack', 0.504, OK), ('cmd', 1.0, 200, 200), ('ack', 1.004, OK)], 3.4),
]


@pytest.mark.parametrize('case, events, stop_at', WATCHDOG, ids=[c[0] for c in WATCHDOG])
def test_the_watchdog_waits_for_the_end_of_the_last_step_sent(case, events, stop_at):
    core = LinkCore(ack_timeout_s=0.05, max_retries=3, watchdog_s=2.0, max_step_s=3.0)
    for kind, t, *more in events:
        assert core.next_deadline() is None or core.next_deadline() >= t or kind == 'poll', case
        if kind == 'cmd':
            core.submit_command(*more, now=t)
        elif kind == 'ack':
            core.on_message(Ack(core.inflight.seq, more[0]), now=t)
        elif kind == 'stop':
            core.submit_stop(now=t)
        else:
            core.poll(t)
    sent(core)
    assert core.counts['watchdog_stops'] == 0 and core.inflight is None, case
    assert core.next_deadline() == pytest.approx(stop_at)
    core.poll(stop_at - 1e-6)
    assert sent(core) == [] and core.counts['watchdog_stops'] == 0
    core.poll(stop_at + 1e-9)
    (stop,) = sent(core)
    assert isinstance(stop, Stop) and core.inflight.reason == 'watchdog'


def test_watchdog_is_rearmed_by_each_command():
    core = LinkCore(watchdog_s=1.0)
    for k in range(5):
        seq = core.submit_command(300, 300, now=0.8 * k)
        core.on_message(Ack(seq, AckStatus.OK), now=0.8 * k + 0.001)
        core.poll(0.8 * k + 0.79)
    assert all(isinstance(m, Command) for m in sent(core))
    core.poll(0.8 * 4 + 0.6 + 0.999)
    assert all(isinstance(m, Command) for m in sent(core))
    core.poll(0.8 * 4 + 0.6 + 1.0)                              # one period after the last step's end
    assert isinstance(sent(core)[-1], Stop)


def test_failed_stop_is_tried_again_a_watchdog_period_later():
    core = LinkCore(ack_timeout_s=0.05, max_retries=1, watchdog_s=1.0)
    seq = core.submit_command(500, 500, now=0.0)
    core.on_message(Ack(seq, AckStatus.OK), now=0.001)
    sent(core)
    t = 2.0                                                     # the step's end (1.0 s) + 1.0 s
    core.poll(t)
    first = sent(core)[0]
    core.poll(t + 0.0501)                                       # retry
    core.poll(t + 0.1002)                                       # failed
    assert [o.result for o in core.take_outcomes()][-1] == FAILED
    assert core.next_deadline() == pytest.approx(t + 0.1002 + 1.0)
    core.poll(t + 1.1002)
    second = [m for m in sent(core) if isinstance(m, Stop)][-1]
    assert second.seq != first.seq
    core.on_message(Ack(second.seq, AckStatus.OK), now=t + 1.101)
    core.poll(50.0)
    assert not [m for m in sent(core) if isinstance(m, Stop) and m.seq not in (first.seq, second.seq)]


def test_late_ack_of_a_failed_stop_means_the_robot_stopped():
    core = LinkCore(ack_timeout_s=0.05, max_retries=0, watchdog_s=1.0)
    seq = core.submit_command(500, 500, now=0.0)
    core.on_message(Ack(seq, AckStatus.OK), now=0.001)
    core.poll(2.0)
    stop = [m for m in sent(core) if isinstance(m, Stop)][0]
    core.poll(2.0501)                                           # no ack: failed
    core.on_message(Ack(stop.seq, AckStatus.OK), now=2.06)     # ...but it got there
    assert len(core.take_late_acks()) == 1
    assert core.next_deadline() is None                         # no need to stop again


def test_stop_supersedes_a_command_and_estop_latches():
    core = LinkCore(ack_timeout_s=0.05, max_retries=3)
    cmd = core.submit_command(500, 500, now=0.0)
    stop = core.submit_stop(now=0.01, reason='e-stop')
    (out,) = core.take_outcomes()
    assert out.seq == cmd and out.result == FAILED and 'e-stop' in out.detail
    with pytest.raises(LinkRefused, match='e-stop'):
        core.submit_command(500, 500, now=0.02)
    assert core.submit_stop(now=0.03, reason='watchdog') == stop  # the stop in flight is kept
    core.on_message(Ack(stop, AckStatus.OK), now=0.04)
    assert core.take_outcomes()[0].reason == 'e-stop'
    assert core.release_estop() is True
    assert core.submit_command(500, 500, now=0.05) != stop


def test_command_supersedes_a_watchdog_stop_but_no_other_stop():
    core = LinkCore(ack_timeout_s=5.0, max_retries=3, watchdog_s=1.0)
    core.submit_command(500, 500, now=0.0)
    core.poll(2.0)                                              # no ACK (and a long timeout): the watchdog stop
    outs = core.take_outcomes()                                 # one period after the step's end cancels it
    assert outs[0].result == FAILED and 'watchdog' in outs[0].detail
    core.submit_command(600, 600, now=2.01)
    out = core.take_outcomes()[0]
    assert out.kind == 'stop' and out.result == FAILED and 'superseded' in out.detail
    stop = core.submit_stop(now=2.02, reason='shutdown')
    with pytest.raises(LinkRefused, match='shutdown stop'):
        core.submit_command(700, 700, now=2.03)
    core.on_message(Ack(stop, AckStatus.OK), now=2.04)
    assert core.take_outcomes()[-1].result == ACKED
    core.submit_command(700, 700, now=2.05)                    # the stop is through: commands flow again


def test_dry_run_reports_every_request_and_sends_nothing():
    core = LinkCore(dry_run=True)
    core.submit_command(500, 500, now=0.0)
    core.submit_stop(now=0.1, reason='shutdown')
    assert sent(core) == []
    assert [(o.kind, o.result) for o in core.take_outcomes()] == [('command', DRY_RUN), ('stop', DRY_RUN)]
    core.poll(100.0)
    assert core.next_deadline() is None


def test_not_written_attempts_are_named_in_the_failure():
    core = LinkCore(ack_timeout_s=0.05, max_retries=1)
    seq = core.submit_command(500, 500, now=0.0)
    core.note_not_written(seq)
    core.poll(0.05)
    core.note_not_written(seq)
    core.poll(0.1001)
    (out,) = core.take_outcomes()
    assert 'no ack after 2 attempts (2 not written: port down)' == out.detail


def test_a_command_is_checked_against_the_bridge_range_as_a_command_error():
    """fish_core.limits.check_on_times is the check (test_limits); the bridge's refusal is a CommandError."""
    values = BRIDGE.check({'on_time_max': 1.0})
    assert prepare_command(0.5, 0.3, values) == (500, 300, '')
    with pytest.raises(CommandError, match='left on-time 1.2 s outside'):
        prepare_command(1.2, 0.3, values)
    with pytest.raises(CommandError, match='finite'):
        prepare_command(float('nan'), 0.3, values)
    left_ms, right_ms, note = prepare_command(1.2, 0.3, BRIDGE.check({'on_time_max': 1.0, 'clamp_to_range': True}))
    assert (left_ms, right_ms) == (1000, 300) and note == 'left 1.2 s clamped to 1.0 s'
