"""SerialLink (LinkCore on pyserial) against the robot emulator on a pty: no ROS, real port I/O."""

import threading
import time

import pytest

from fish_bridge.emulator import Faults, RobotEmulator
from fish_bridge.link import ACKED, DRY_RUN, FAILED, LinkCore, LinkRefused
from fish_bridge.serial_link import SerialLink


class Recorder:
    def __init__(self):
        self.outcomes, self.late, self.port_events = [], [], []
        self.lock = threading.Lock()

    def outcome(self, o):
        with self.lock:
            self.outcomes.append(o)

    def late_ack(self, la):
        with self.lock:
            self.late.append(la)

    def port(self, event):
        with self.lock:
            self.port_events.append(event)


def make_link(url, rec, **core_kw):
    core = LinkCore(**{'ack_timeout_s': 0.05, 'max_retries': 3, 'watchdog_s': 30.0, **core_kw})
    return SerialLink(url, core, reconnect_period_s=0.05, on_outcome=rec.outcome, on_late_ack=rec.late_ack,
                      on_port=rec.port)


def wait_until(cond, timeout=5.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return False


def send_and_wait(link, left_ms, right_ms, timeout=2.0):
    seq = link.command(left_ms, right_ms)
    out = link.wait(seq, timeout)
    assert out is not None, f'seq {seq} got no outcome'
    return out


def test_commands_are_acked_in_order(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec).start()
        assert wait_until(lambda: link.connected)
        sent = [(200 + 10 * i, 900 - 10 * i) for i in range(20)]
        outs = [send_and_wait(link, b, d) for b, d in sent]
        link.close()
    assert all(o.result == ACKED and o.attempts == 1 for o in outs)
    assert [(b, d) for _, _, b, d in emu.executed()] == sent
    assert [s for _, s, _, _ in emu.executed()] == [o.seq for o in outs]
    assert all(0.0 < o.rtt_s < 0.05 for o in outs)
    assert rec.port_events[0][0] is True
    assert [s for _, s in emu.stops()] and rec.outcomes[-1].kind == 'stop'   # close() stopped the robot


def test_fault_matrix_every_command_resolves_exactly_once(tmp_path):
    """10 % drops and 5 % corruption both ways, delayed ACKs, one unplug/replug: nothing is lost."""
    rec = Recorder()
    faults = Faults(drop=0.10, corrupt=0.05, delay=0.10, delay_min_s=0.02, delay_max_s=0.10, seed=11)
    n = 150
    with RobotEmulator(str(tmp_path / 'robot'), faults) as emu:
        link = make_link(emu.url, rec).start()
        assert wait_until(lambda: link.connected)
        seqs = {}
        for i in range(n):
            if i == n // 2:
                emu.unplug()
            if i == n // 2 + 3:
                emu.replug()
            b, d = 200 + i, 900 - i
            seq = link.command(b, d)
            seqs[seq] = (b, d)
            assert link.wait(seq, 2.0) is not None
        link.close(stop=False)
    commands = [o for o in rec.outcomes if o.kind == 'command']
    assert sorted(o.seq for o in commands) == sorted(seqs)              # one outcome per command
    assert len(commands) == n
    executed = emu.executed()
    executed_seqs = [s for _, s, _, _ in executed]
    assert len(executed_seqs) == len(set(executed_seqs))                 # nothing ran twice
    assert all(seqs[s] == (b, d) for _, s, b, d in executed)             # nothing ran that was not sent
    acked = {o.seq for o in commands if o.result == ACKED}
    assert acked <= set(executed_seqs)                                   # every ACK means it ran
    failed = [o for o in commands if o.result == FAILED]
    assert failed, 'the unplug should have failed some commands'
    assert any('not written' in o.detail for o in failed)
    assert any(o.attempts > 1 and o.result == ACKED for o in commands)   # retries rescued some
    assert emu.count('corrupted') > 0 and emu.count('ack_dropped') > 0 and emu.count('duplicate') > 0
    assert [up for up, _ in rec.port_events] == [True, False, True]
    assert link.stats()['rx_errors'] > 0                                 # corrupted ACKs were rejected


def test_unplug_is_reported_and_the_link_reconnects(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec).start()
        assert wait_until(lambda: link.connected)
        assert send_and_wait(link, 300, 300).result == ACKED
        emu.unplug()
        assert wait_until(lambda: link.connected is False)
        out = send_and_wait(link, 400, 400)
        assert out.result == FAILED and 'no ack after 4 attempts' in out.detail and 'port down' in out.detail
        assert 'No such file' in link.last_port_error                   # reopening fails while unplugged
        emu.replug()
        assert wait_until(lambda: link.connected)
        assert send_and_wait(link, 500, 500).result == ACKED
        link.close(stop=False)
    assert [(b, d) for _, _, b, d in emu.executed()] == [(300, 300), (500, 500)]
    assert link.stats()['disconnects'] == 1 and link.stats()['connects'] == 2


def test_watchdog_stop_reaches_the_robot_one_period_after_the_last_command(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec, watchdog_s=0.3).start()
        assert wait_until(lambda: link.connected)
        t0 = time.monotonic()
        send_and_wait(link, 500, 500)
        assert wait_until(lambda: emu.stops(), timeout=2.0)
        (t_stop, _), = emu.stops()
        time.sleep(0.5)                                      # acknowledged: not repeated
        assert len(emu.stops()) == 1
        link.close(stop=False)
    assert 0.3 <= t_stop - t0 < 0.3 + 0.1
    assert rec.outcomes[-1].kind == 'stop' and rec.outcomes[-1].reason == 'watchdog'


def test_estop_latches_until_released(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec).start()
        assert wait_until(lambda: link.connected)
        assert link.wait(link.estop(), 1.0).result == ACKED
        with pytest.raises(LinkRefused):
            link.command(500, 500)
        link.release_estop()
        assert send_and_wait(link, 500, 500).result == ACKED
        stop = link.close()
    assert stop.result == ACKED and stop.reason == 'shutdown'
    assert len(emu.stops()) == 2 and len(emu.executed()) == 1


def test_loop_url_hears_only_its_own_frames():
    rec = Recorder()
    link = make_link('loop://', rec).start()
    assert wait_until(lambda: link.connected)
    out = send_and_wait(link, 500, 500)
    link.close(stop=False)
    assert out.result == FAILED and out.attempts == 4
    assert link.stats()['unexpected_frames'] >= 4               # each attempt echoed back, none an ACK


def test_socket_url_on_loopback():
    rec = Recorder()
    with RobotEmulator(tcp_port=0) as emu:
        link = make_link(emu.url, rec).start()
        assert wait_until(lambda: link.connected)
        assert send_and_wait(link, 250, 750).result == ACKED
        link.close()
    assert [(b, d) for _, _, b, d in emu.executed()] == [(250, 750)]


def test_dry_run_reports_without_a_port():
    rec = Recorder()
    core = LinkCore(dry_run=True)
    link = SerialLink('/dev/does-not-exist', core, on_outcome=rec.outcome).start()
    out = send_and_wait(link, 500, 500)
    link.close()
    assert out.result == DRY_RUN and link.connected is None
    assert [o.result for o in rec.outcomes] == [DRY_RUN, DRY_RUN]      # the command and the shutdown stop
