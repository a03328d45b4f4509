"""The bridge's parameters (link.BRIDGE) and what bridge_node derives from them, without ROS."""

import pytest

from fish_bridge import protocol
from fish_bridge.link import BRIDGE, CommandError, check_bridge, link_core, prepare_command, stop_budget_s


@pytest.mark.parametrize('values, words', [
    ({'watchdog_lead': 0.5, 'watchdog_period': 0.5}, 'watchdog_lead 0.5 s must be shorter'),
    ({'on_time_min': 1.0, 'on_time_max': 0.5}, 'the on-time range is empty: on_time_min 1.0 s > on_time_max 0.5 s'),
    ({'port': ''}, 'port is empty'),
    ({'port': 'bogus://x'}, "port 'bogus://x' is not a pyserial URL: invalid URL, protocol 'bogus' not known"),
    ({'on_time_max': 1.6}, 'on_time_max must be in [0, 1.5] s'),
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
    for later in ('/dev/serial/by-id/not-plugged-in-yet', 'socket://127.0.0.1:1', 'loop://'):
        assert check_bridge({'port': later})['port'] == later    # a device that is not there yet is retried
    assert BRIDGE['port'].default == '/dev/ttyUSB0'


def test_commands_are_checked_rounded_and_clamped_only_when_asked():
    v = check_bridge({'on_time_max': 0.9})
    assert prepare_command(0.2004, 0.9, v) == (protocol.on_time_ms(0.2004), 900, '')
    with pytest.raises(CommandError, match='right on-time 1.2 s outside'):
        prepare_command(0.2, 1.2, v)
    left_ms, right_ms, note = prepare_command(0.2, 1.2, {**v, 'clamp_to_range': True})
    assert (left_ms, right_ms) == (200, 900) and 'right 1.2 s clamped to 0.9 s' in note
