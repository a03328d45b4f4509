"""The bridge's parameters (link.BRIDGE) and what bridge_node derives from them (link, reports), without ROS."""

import pytest

from fish_bridge import protocol
from fish_bridge.link import (
    ACKED,
    BRIDGE,
    FAILED,
    CommandError,
    Outcome,
    check_bridge,
    link_core,
    prepare_command,
    stop_budget_s,
)
from fish_bridge.reports import estop_reply, link_status, outcome_report, ros_stamps, sent_values


@pytest.mark.parametrize('values, words', [
    ({'watchdog_lead': 0.5, 'watchdog_period': 0.5}, 'watchdog_lead 0.5 s must be shorter'),
    ({'on_time_min': 1.0, 'on_time_max': 0.5}, 'on_time_min 1.0 s > on_time_max 0.5 s'),
    ({'port': ''}, 'port is empty'),
    ({'max_retries': 21}, 'max_retries must be in [0, 20]'),
    ({'baudrate': 9600.5}, 'must be an integer'),
])
def test_bad_settings_are_refused_with_a_reason(values, words):
    with pytest.raises(ValueError) as e:
        check_bridge(values)
    assert words in str(e.value)


def test_the_link_core_fires_the_watchdog_lead_early():
    v = check_bridge({'watchdog_period': 1.0, 'watchdog_lead': 0.1, 'ack_timeout': 0.02, 'max_retries': 2})
    core = link_core(v)
    assert (core.ack_timeout_s, core.max_retries, core.watchdog_s) == (0.02, 2, pytest.approx(0.9))
    assert stop_budget_s(v) == pytest.approx(3 * 0.02 + 0.2)
    assert check_bridge({'port': '', 'dry_run': True})['dry_run'] is True     # no port needed in a dry run


def test_commands_are_checked_rounded_and_clamped_only_when_asked():
    v = check_bridge({'on_time_max': 0.9})
    assert prepare_command(0.2004, 0.9, v) == (protocol.on_time_ms(0.2004), 900, '')
    with pytest.raises(CommandError, match='right on-time 1.2 s outside'):
        prepare_command(0.2, 1.2, v)
    left_ms, right_ms, note = prepare_command(0.2, 1.2, {**v, 'clamp_to_range': True})
    assert (left_ms, right_ms) == (200, 900) and 'right 1.2 s clamped to 0.9 s' in note


def _outcome(**kw):
    base = dict(seq=7, kind='command', left_ms=300, right_ms=400, reason='', result=ACKED, detail='ok',
                robot_status=0, attempts=2, submitted_at=10.0, first_sent_at=10.001, sent_at=10.051,
                acked_at=10.061)
    return Outcome(**{**base, **kw})


def test_reports_of_outcomes():
    o = _outcome()
    values = sent_values(o, ros_stamps(20.0, 1_000_000_000_000))
    assert values['left_on_time_s'] == '0.300' and values['rtt_ms'] == '10.000' and values['robot_status'] == 'ok'
    assert values['sent_ns'] == 1_000_000_000_000 - int(round(9.949 * 1e9)) and values['acked_ns'] != ''
    assert outcome_report(o)[0] == 'debug'
    failed = _outcome(result=FAILED, detail='no ack after 4 attempts', acked_at=None, robot_status=None)
    assert outcome_report(failed) == ('error', 'command seq 7 [300, 400] ms failed: no ack after 4 attempts', True)
    superseded = _outcome(kind='stop', reason='watchdog', result=FAILED, detail='superseded by seq 8')
    assert outcome_report(superseded)[2] is False
    assert estop_reply(3, None)[0] is False and estop_reply(3, _outcome(seq=3, kind='stop'))[0] is True


def test_link_status_levels():
    up = {'connected': True, 'estop_latched': False}
    assert link_status(up, False, '') == ('OK', 'connected')
    assert link_status({**up, 'estop_latched': True}, False, '')[0] == 'WARN'
    assert link_status({**up, 'connected': False}, False, 'EIO') == ('ERROR', 'disconnected: EIO')
    assert link_status({**up, 'connected': False}, True, '')[0] == 'OK'
    assert BRIDGE['port'].default == '/dev/ttyUSB0'
