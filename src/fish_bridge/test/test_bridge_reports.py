"""What bridge_node counts and says (fish_bridge.reports), without ROS: the command checks and their texts,
each outcome's fish/coil_sent report and failure, late ACKs, port changes and the link status."""

import pytest

from fish_bridge.link import ACKED, DRY_RUN, FAILED, CommandError, LateAck, Notice, Outcome, check_bridge
from fish_bridge.reports import (
    COMMAND,
    LINK,
    LINK_COUNTS,
    BridgeReports,
    LogThrottle,
    Say,
    estop_reply,
    link_status,
    outcome_report,
    port_say,
    release_reply,
    ros_stamps,
    sent_values,
    shutdown_report,
    startup_text,
)


def reports(**values):
    return BridgeReports(check_bridge({'port': '/dev/ttyUSB1', **values}))


def outcome(**kw):
    base = dict(seq=7, kind='command', left_ms=300, right_ms=400, reason='', result=ACKED, detail='ok',
                robot_status=0, attempts=1, submitted_at=10.0, first_sent_at=10.001, sent_at=10.001,
                acked_at=10.011)
    return Outcome(**{**base, **kw})


def test_reports_of_outcomes():
    o = outcome(attempts=2, sent_at=10.051, acked_at=10.061)
    values = sent_values(o, ros_stamps(20.0, 1_000_000_000_000))
    assert values['left_on_time_s'] == '0.300' and values['rtt_ms'] == '10.000' and values['robot_status'] == 'ok'
    assert values['sent_ns'] == 1_000_000_000_000 - int(round(9.949 * 1e9)) and values['acked_ns'] != ''
    assert outcome_report(o)[0] == 'debug'
    failed = outcome(result=FAILED, detail='no ack after 4 attempts', acked_at=None, robot_status=None)
    assert outcome_report(failed) == ('error', 'command seq 7 [300, 400] ms failed: no ack after 4 attempts', True)
    superseded = outcome(kind='stop', reason='watchdog', result=FAILED, detail='superseded by seq 8')
    assert outcome_report(superseded)[2] is False
    assert estop_reply(3, None)[0] is False and estop_reply(3, outcome(seq=3, kind='stop'))[0] is True


def test_link_status_levels():
    up = {'connected': True, 'estop_latched': False}
    assert link_status(up, False, '') == ('OK', 'connected')
    assert link_status({**up, 'estop_latched': True}, False, '')[0] == 'WARN'
    assert link_status({**up, 'connected': False}, False, 'EIO') == ('ERROR', 'disconnected: EIO')
    assert link_status({**up, 'connected': False}, True, '')[0] == 'OK'


def test_a_command_in_range_goes_out_in_ms_with_nothing_to_say():
    r = reports()
    data = r.received([0.3, 0.4])
    assert r.prepare(data, 0.3, 0.4) == (300, 400, [])
    assert r.counts == {'received': 1, 'rejected': 0, 'clamped': 0}


def test_a_clamped_command_warns_and_no_legal_step_is_too_long_for_the_watchdog():
    r = reports(clamp_to_range=True, on_time_max=0.9, watchdog_period=1.0, watchdog_lead=0.01)
    data = r.received([0.5, 1.2])
    left_ms, right_ms, (clamped,) = r.prepare(data, 0.5, 1.2)      # a 1.4 s step: the watchdog waits for its end
    assert (left_ms, right_ms) == (500, 900)
    text = 'command [0.5, 1.2] clamped (right 1.2 s clamped to 0.9 s)'
    assert clamped == Say('warning', text, (COMMAND, 'WARN', text, {'clamped': 1}))
    assert r.prepare(r.received([0.9, 0.9]), 0.9, 0.9) == (900, 900, [])
    assert r.counts['clamped'] == 1


def test_a_rejected_command_is_an_error_with_its_count():
    r = reports(on_time_max=0.9)
    data = r.received([0.5, 1.2])
    with pytest.raises(CommandError) as e:
        r.prepare(data, 0.5, 1.2)
    first = r.rejected(data, f'{e.value}; not forwarded')
    text = 'rejected command [0.5, 1.2]: right on-time 1.2 s outside [0.0, 0.9] s; not forwarded'
    assert first == Say('error', text, (COMMAND, 'ERROR', text, {'rejected': 1}))
    assert r.rejected(data, 'e-stop is latched').status[3] == {'rejected': 2}


def test_a_flood_of_rejected_commands_keeps_every_status_but_logs_one_line_per_kind_and_period():
    r = reports()
    says = [r.rejected([float('nan'), 0.5], f'on-times must be finite, got [nan, {v}]', 10.0 + 0.01 * v)
            for v in range(100)]
    assert [s.log for s in says] == ['error'] + [None] * 99
    assert all(s.status[1] == 'ERROR' for s in says) and says[-1].status[3] == {'rejected': 100}
    other = r.rejected([0.5, 2.0], 'right on-time 2.0 s outside [0.0, 1.5] s', 10.5)
    assert other.log == 'error'                                 # another kind of reason: its own line
    later = r.rejected([float('nan'), 0.5], 'on-times must be finite, got [nan, 0.5]', 15.0)
    assert later.log == 'error' and '[and 99 more like it' in later.text


def test_an_acked_outcome_is_stamped_when_sent_on_the_ros_clock_and_keeps_the_round_trip():
    r = reports()
    log, sent, failure = r.outcome(outcome(), 20.0, 1_000_000_000_000)
    assert log == Say('debug', 'command seq 7 [300, 400] ms acked after 1 attempt(s)') and failure is None
    stamp_ns, name, hardware_id, level, message, values = sent
    assert stamp_ns == 1_000_000_000_000 - int(round(9.999 * 1e9)) == int(values['sent_ns'])
    assert (name, hardware_id, level, message) == ('bridge_node: command', '/dev/ttyUSB1', 'OK', 'acked')
    assert r.last_rtt_ms == pytest.approx(10.0)
    assert r.link({'connected': True, 'estop_latched': False}, '')[3]['last_rtt_ms'] == '10.000'


def test_a_failed_outcome_is_an_error_on_both_topics_and_a_never_sent_one_is_stamped_when_submitted():
    r = reports()
    failed = outcome(result=FAILED, detail='no ack after 4 attempts', attempts=4, robot_status=None, acked_at=None,
                     first_sent_at=None, sent_at=None)
    log, sent, failure = r.outcome(failed, 20.0, 1_000_000_000_000)
    text = 'command seq 7 [300, 400] ms failed: no ack after 4 attempts'
    assert log == Say('error', text)
    assert failure == Say('error', text, (COMMAND, 'ERROR', text, {'seq': 7, 'attempts': 4}))
    assert sent[0] == 1_000_000_000_000 - 10 * 10**9 and sent[3:5] == ('ERROR', 'failed: no ack after 4 attempts')
    assert sent[5]['sent_ns'] == '' and r.last_rtt_ms is None
    stop = outcome(kind='stop', reason='watchdog', left_ms=None, right_ms=None, result=FAILED,
                   detail='superseded by seq 8', acked_at=None)
    log, sent, failure = r.outcome(stop, 20.0, 1_000_000_000_000)
    assert log.log == 'info' and failure is None and sent[1] == 'bridge_node: stop' and sent[3] == 'ERROR'
    log, sent, failure = reports(dry_run=True).outcome(outcome(result=DRY_RUN, detail='dry run: no port'), 20.0, 0)
    assert log.log == 'info' and sent[2:5] == ('dry_run', 'OK', 'dry_run')


def test_late_acks_are_logged_rate_limited_and_corrected_on_coil_sent():
    r = reports()
    failed = outcome(seq=5, result=FAILED, detail='superseded by seq 6; no ack within ack_timeout of its last '
                     'attempt (1 sent)', robot_status=None, acked_at=None)
    lines = []
    for k in range(300):                      # a flood: 300 late ACKs within 3 s, all of one kind
        o = outcome(**{**failed.__dict__, 'seq': 5 + k})
        la = LateAck(5 + k, 'command', 0, failed.detail, 12.0 + 0.01 * k, o)
        say, sent = r.late_ack(la, 20.0, 1_000_000_000_000)
        assert say.status[:2] == (COMMAND, 'WARN') and say.status[3] == {'seq': 5 + k}   # the status every time
        lines += [say.text] if say.log == 'warning' else []
        assert say.log in ('warning', None)
    assert len(lines) == 1 and 'seq 5 was reported failed (superseded by seq 6; no ack' in lines[0]
    assert 'but the robot acknowledged it late: it did run' in lines[0]
    la = LateAck(5, 'command', 0, failed.detail, 17.5, failed)     # LOG_EVERY_S later: one line with the count
    say, _ = r.late_ack(la, 20.0, 1_000_000_000_000)
    assert say.log == 'warning' and say.text.endswith('[and 299 more like it in the last 5.5 s]')
    # the correction: a second status for the seq, of its own kind, saying it ran
    stamp, name, hardware_id, level, message, values = sent
    assert (name, hardware_id, level) == ('bridge_node: late_ack', '/dev/ttyUSB1', 'WARN')
    assert message.startswith('acked_late: command seq 304 was reported failed')
    assert values['kind'] == 'late_ack' and values['of_kind'] == 'command' and values['result'] == 'acked_late'
    assert values['seq'] == 304 and values['left_on_time_s'] == '0.300' and values['robot_status'] == 'ok'
    assert values['acked_ns'] == 1_000_000_000_000 - int(round((20.0 - 14.99) * 1e9))
    assert stamp == values['sent_ns'] == 1_000_000_000_000 - int(round((20.0 - 10.001) * 1e9))
    assert r.late_ack(LateAck(5, 'command', 0, 'x', 12.0))[1] is None         # no outcome to correct: no entry
    from diagnostic_msgs.msg import DiagnosticArray

    from fish_ros.msg_conv import coil_sent_to_commands, diagnostic_status
    msg = DiagnosticArray(status=[diagnostic_status(name, hardware_id, 1, message, values)])
    assert coil_sent_to_commands(msg) == []           # a reader of kind 'command' sees one outcome per command


def test_port_changes_and_the_link_status():
    r = reports()
    assert port_say((True, 'port /dev/ttyUSB1 open')) == Say('info', 'port /dev/ttyUSB1 open')
    assert port_say((False, 'port lost: EIO')) == Say('error', 'port lost: EIO; retrying')
    r.received([0.1, 0.1])
    name, level, message, values = r.link({'connected': False, 'estop_latched': False, 'acked': 3}, 'EIO')
    assert (name, level, message) == (LINK, 'ERROR', 'disconnected: EIO')
    assert set(LINK_COUNTS) <= set(values) and values['acked'] == 3 and values['failed'] == 0
    assert (values['port'], values['received'], values['last_rtt_ms'], values['watchdog_period_s']) == \
        ('/dev/ttyUSB1', 1, '', 2.0)
    assert values['frame_time_ms'] == f'{r.frame_time_s * 1e3:.3f}' and r.frame_time_s > 0


def test_start_line_release_and_shutdown_texts():
    v = check_bridge({'port': 'loop://', 'clamp_to_range': True})
    assert startup_text(v) == ('bridge on loop:// at 115200 bit/s: ack timeout 0.05 s x 4 attempts, watchdog 2.0 s '
                               '(stop sent 0.025 s early), on-times [0.0, 1.5] s clamped')
    assert startup_text({**v, 'dry_run': True}).startswith('bridge on no port (dry run) at')
    assert release_reply(True) == (True, 'e-stop released: commands are forwarded again')
    assert release_reply(False) == (True, 'e-stop was not latched')
    stop = outcome(seq=9, kind='stop', reason='shutdown')
    assert shutdown_report(stop) == (True, Say('info', 'shutdown stop seq 9 acked'))
    assert shutdown_report(outcome(seq=9, kind='stop', result=DRY_RUN, detail='dry run: no port'))[0] is True


@pytest.mark.parametrize('out, words', [
    (None, 'shutdown stop not confirmed: no outcome in time; the robot may still be running'),
    (outcome(kind='stop', result=FAILED, detail='no ack after 4 attempts'), 'not confirmed: no ack after 4 attempts'),
    (outcome(kind='stop', result=FAILED, detail='robot refused it: bad_version'), 'not confirmed: robot refused'),
])
def test_an_unconfirmed_shutdown_stop_is_an_error(out, words):
    confirmed, say = shutdown_report(out)
    assert confirmed is False and say.log == 'error' and words in say.text


def test_an_unknown_robot_status_is_reported_by_number_never_raised():
    o = outcome(result=FAILED, robot_status=99, detail='x', acked_at=None)
    assert sent_values(o, ros_stamps(20.0, 0))['robot_status'] == 'unknown status 99'
    assert sent_values(outcome(robot_status=2), ros_stamps(20.0, 0))['robot_status'] == 'out_of_range'


def test_the_log_throttle_holds_lines_of_one_kind_and_counts_them():
    t = LogThrottle(5.0)
    assert t('a', 0.0, 'first') == 'first'
    assert t('a', 4.999, 'held') is None and t('a', 1.0, 'held') is None
    assert t('b', 1.0, 'other kind') == 'other kind'          # another kind is not held
    assert t('a', 5.0, 'again') == 'again [and 2 more like it in the last 5.0 s]'
    assert t('a', 10.0, 'quiet') == 'quiet'                   # nothing held since: no count


def test_failed_outcomes_of_one_kind_are_logged_throttled_but_each_keeps_its_status_and_entry():
    r = reports()
    outs = [r.outcome(outcome(seq=s, result=FAILED, robot_status=None, acked_at=None,
                              detail=f'the robot answered with unknown status {90 + s}'), 20.0 + 0.1 * s, 0)
            for s in range(5)]
    logs = [log for log, _, _ in outs]
    assert logs[0].log == 'error' and logs[1:] == [None] * 4
    assert all(sent[3] == 'ERROR' for _, sent, _ in outs) and all(f.status[1] == 'ERROR' for _, _, f in outs)
    log, _, _ = r.outcome(outcome(seq=9, result=FAILED, robot_status=None, acked_at=None,
                                  detail='the robot answered with unknown status 99'), 25.0, 0)
    assert log.log == 'error' and '[and 4 more like it' in log.text
    # an acked command is never held back
    assert r.outcome(outcome(seq=10), 25.1, 0)[0].log == 'debug'


@pytest.mark.parametrize('kind, level, has_status', [
    ('bad_ack', 'error', True), ('unknown_ack', 'error', True), ('unexpected_frame', 'warning', False),
    ('unreadable', 'warning', False)])
def test_notices_are_said_at_their_level_throttled(kind, level, has_status):
    r = reports()
    first = r.notice(Notice(kind, 4, f'{kind} seq 4', 1.0))
    assert first.log == level and first.text == f'{kind} seq 4'
    assert (first.status is not None) == has_status
    if has_status:
        assert first.status[:2] == (COMMAND, 'ERROR') and first.status[3] == {'seq': 4}
    assert r.notice(Notice(kind, 5, f'{kind} seq 5', 2.0)) is None
    assert '[and 1 more' in r.notice(Notice(kind, 6, f'{kind} seq 6', 6.0)).text
