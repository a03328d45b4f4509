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


# (port, words of the refusal): the URL forms pyserial reads only when it opens the port (socket:// without a
# port, or with one out of range, failed there with odd messages and was retried for ever)
PORTS_REFUSED = [
    ('socket://', 'socket:// needs HOST:PORT with a port number from 1 to 65535'),
    ('socket://localhost', 'needs HOST:PORT'),
    ('socket://:7777', 'needs HOST:PORT'),
    ('socket://localhost:abc', 'needs HOST:PORT'),
    ('socket://localhost:0', 'port number from 1 to 65535'),
    ('socket://localhost:65536', 'port number from 1 to 65535'),
    ('socket://localhost:99999', 'port number from 1 to 65535'),
    ('socket://localhost:-1', 'port number from 1 to 65535'),
    ('socket://localhost:7777/dev', "takes HOST:PORT and options only, not '/dev'"),
    ('socket://localhost:7777?speed=9600', "socket:// has no option 'speed' (it takes logging)"),
    ('socket://localhost:7777?logging=loud', "option logging='loud': needs debug|info|warning|error"),
    ('rfc2217://localhost', 'rfc2217:// needs HOST:PORT'),
    ('rfc2217://localhost:2217?timeout=0', "option timeout='0': needs a number > 0"),
    ('rfc2217://localhost:2217?timeout=nan', 'needs a number > 0'),
    ('loop://x', "loop:// takes options only, not 'x'"),
    ('loop://?speed=1', "loop:// has no option 'speed'"),
    ('spy://', 'spy:// needs the device it stands for'),
    ('spy:///dev/ttyUSB0?colour', "spy:// has no option 'colour'"),
    ('alt://', 'alt:// needs the device it stands for'),
    ('alt:///dev/ttyUSB0?class=', "option class='': needs a value"),
    ('hwgrep://', 'hwgrep:// needs a regular expression'),
    ('hwgrep://(', "'(' is not one"),
    ('hwgrep://USB&n=1', "option 'n=1': takes n=N (N >= 2) and skip_busy"),
    ('hwgrep://USB&first', "option 'first'"),
    ('cp2110://', 'cp2110:// needs the device it stands for'),
    ('bogus://x', "is not a pyserial URL: invalid URL, protocol 'bogus' not known"),
    ('{tmp}', 'is a directory, not a serial device'),
    ('{tmp}/file.txt', 'is a regular file, not a serial device'),
]
# each one's other side: what is not there yet, or needs the network, is tried when the port is opened
PORTS_TAKEN = ['socket://localhost:1', 'socket://localhost:65535', 'SOCKET://127.0.0.1:7777', 'socket://[::1]:7777',
               'socket://localhost:7777?logging=debug', 'rfc2217://localhost:2217?timeout=2.5&poll_modem',
               'loop://', 'loop://?logging=info', 'spy:///dev/ttyUSB0?raw', 'alt:///dev/ttyUSB0?class=PosixPollSerial',
               'hwgrep://USB', 'hwgrep://USB&n=2&skip_busy', '/dev/serial/by-id/not-plugged-in-yet', '/dev/null',
               '{tmp}/link-made-later']


@pytest.mark.parametrize('port, words', PORTS_REFUSED, ids=[p for p, _ in PORTS_REFUSED])
def test_a_port_whose_form_cannot_work_is_refused_at_start(tmp_path, port, words):
    (tmp_path / 'file.txt').write_text('not a serial device\n')
    port = port.replace('{tmp}', str(tmp_path))
    with pytest.raises(ValueError) as e:
        check_bridge({'port': port})
    assert str(e.value).startswith(f'port {port!r}') and words in str(e.value), str(e.value)


@pytest.mark.parametrize('port', PORTS_TAKEN)
def test_a_port_of_a_working_form_is_taken(tmp_path, port):
    port = port.replace('{tmp}', str(tmp_path))
    assert check_bridge({'port': port})['port'] == port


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
