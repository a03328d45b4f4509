"""SerialLink (LinkCore on pyserial) against the robot emulator on a pty: no ROS, real port I/O.

No wall-clock upper bounds: the ACK timeout is generous (0.5 s) wherever an ACK is expected and
the test is not about retries; waits are on the link's and the emulator's own notifications, with
generous time-outs. Speed figures (round trip, watchdog delay) are measured in bench/bridge.py.
"""

import threading

import pytest

from fish_bridge.link import ACKED, DRY_RUN, FAILED, LinkCore, LinkRefused
from fish_bridge.serial_link import SerialLink
from fish_emulation.emulator import Faults, RobotEmulator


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
    core = LinkCore(**{'ack_timeout_s': 0.5, 'max_retries': 3, 'watchdog_s': 30.0, **core_kw})
    return SerialLink(url, core, reconnect_period_s=0.05, on_outcome=rec.outcome, on_late_ack=rec.late_ack,
                      on_port=rec.port)


def connected(link, up=True, timeout=10.0):
    return link.wait_for(lambda: link.connected is up, timeout)


def send_and_wait(link, left_ms, right_ms, timeout=10.0):
    seq = link.command(left_ms, right_ms)
    out = link.wait(seq, timeout)
    assert out is not None, f'seq {seq} got no outcome'
    return out


def test_commands_are_acked_in_order(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec).start()
        assert connected(link)
        sent = [(200 + 10 * i, 900 - 10 * i) for i in range(20)]
        outs = [send_and_wait(link, b, d) for b, d in sent]
        link.close()
    assert all(o.result == ACKED and o.attempts == 1 for o in outs)
    assert [(b, d) for _, _, b, d in emu.executed()] == sent
    assert [s for _, s, _, _ in emu.executed()] == [o.seq for o in outs]
    # one clock (time.monotonic) on both sides: written, then received by the robot, then its ACK read
    received = [at for at, _, _, _ in emu.executed()]
    assert all(o.submitted_at <= o.first_sent_at <= at <= o.acked_at for o, at in zip(outs, received))
    assert all(o.rtt_s > 0.0 for o in outs)
    assert [o.sent_at for o in outs] == sorted(o.sent_at for o in outs)
    assert rec.port_events[0][0] is True
    assert [s for _, s in emu.stops()] and rec.outcomes[-1].kind == 'stop'   # close() stopped the robot


def test_fault_matrix_every_command_resolves_exactly_once(tmp_path):
    """10 % drops and 5 % corruption both ways, delayed ACKs, one unplug/replug: nothing is lost.

    The bridge's own 50 ms ACK timeout, so that retries (and late ACKs) happen; what is asserted holds
    however the timing turns out."""
    rec = Recorder()
    faults = Faults(drop=0.10, corrupt=0.05, delay=0.10, delay_min_s=0.02, delay_max_s=0.10, seed=11)
    n = 150
    with RobotEmulator(str(tmp_path / 'robot'), faults) as emu:
        link = make_link(emu.url, rec, ack_timeout_s=0.05).start()
        assert connected(link)
        seqs = {}
        for i in range(n):
            if i == n // 2:
                emu.unplug()
            if i == n // 2 + 3:
                emu.replug()
            b, d = 200 + i, 900 - i
            seq = link.command(b, d)
            seqs[seq] = (b, d)
            assert link.wait(seq, 10.0) is not None
        assert connected(link)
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
        assert connected(link)
        assert send_and_wait(link, 300, 300).result == ACKED
        emu.unplug()
        assert connected(link, False)
        assert link.wait_for(lambda: 'No such file' in link.last_port_error, 10)   # reopening fails
        out = send_and_wait(link, 400, 400)
        assert out.result == FAILED and 'no ack after 4 attempts' in out.detail and 'port down' in out.detail
        emu.replug()
        assert connected(link)
        assert send_and_wait(link, 500, 500).result == ACKED
        link.close(stop=False)
    assert [(b, d) for _, _, b, d in emu.executed()] == [(300, 300), (500, 500)]
    assert link.stats()['disconnects'] == 1 and link.stats()['connects'] == 2


def test_watchdog_stop_reaches_the_robot_no_earlier_than_one_period_after_the_step_end(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec, watchdog_s=0.3).start()
        assert connected(link)
        cmd = send_and_wait(link, 500, 500)
        assert link.wait_for(lambda: any(o.kind == 'stop' for o in link.outcomes.values()), 10)
        with link.cond:
            (stop,) = [o for o in link.outcomes.values() if o.kind == 'stop']
            assert link.core.next_deadline() is None         # acknowledged: nothing left to send
        link.close(stop=False)
    (t_stop, seq), = emu.stops()                             # sent once
    assert cmd.result == ACKED and stop.result == ACKED and stop.reason == 'watchdog' and stop.seq == seq
    # the link's own times (and the emulator's, on the same clock): one period after the end of the command's
    # step (b + d after it was written), not before
    assert stop.submitted_at - cmd.sent_at >= 0.5 + 0.5 + 0.3
    assert stop.submitted_at <= stop.first_sent_at <= t_stop <= stop.acked_at


def test_estop_latches_until_released(tmp_path):
    rec = Recorder()
    with RobotEmulator(str(tmp_path / 'robot')) as emu:
        link = make_link(emu.url, rec).start()
        assert connected(link)
        assert link.wait(link.estop(), 10.0).result == ACKED
        with pytest.raises(LinkRefused):
            link.command(500, 500)
        link.release_estop()
        assert send_and_wait(link, 500, 500).result == ACKED
        stop = link.close()
    assert stop.result == ACKED and stop.reason == 'shutdown'
    assert len(emu.stops()) == 2 and len(emu.executed()) == 1


def test_loop_url_hears_only_its_own_frames():
    rec = Recorder()
    link = make_link('loop://', rec, ack_timeout_s=0.05).start()      # no ACK ever comes: fail quickly
    assert connected(link)
    out = send_and_wait(link, 500, 500)
    link.close(stop=False)
    assert out.result == FAILED and out.attempts == 4
    assert link.stats()['unexpected_frames'] >= 4               # each attempt echoed back, none an ACK


def test_socket_url_on_loopback():
    rec = Recorder()
    with RobotEmulator(tcp_port=0) as emu:
        link = make_link(emu.url, rec).start()
        assert connected(link)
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


def test_closing_waits_for_the_superseded_commands_answers(tmp_path):
    """Commands superseded while their ACK is on its way get their outcome even when the link closes at once:
    the shutdown waits for them (within one ack_timeout), so no request ends without one."""
    rec = Recorder()
    faults = Faults(delay=1.0, delay_min_s=0.05, delay_max_s=0.1, seed=4)     # every ACK 50-100 ms late
    with RobotEmulator(str(tmp_path / 'robot'), faults) as emu:
        link = make_link(emu.url, rec, ack_timeout_s=0.5).start()
        assert connected(link)
        seqs = [link.command(200, 200) for _ in range(5)]                  # each supersedes the one before
        assert emu.wait_for(lambda: len(emu.executed()) == 5, 10)
        stop = link.close(stop=True)
    assert stop is not None and stop.kind == 'stop' and stop.result == ACKED
    commands = [o for o in rec.outcomes if o.kind == 'command']
    assert sorted(o.seq for o in commands) == sorted(seqs)                     # one each, none lost at close
    by_seq = {o.seq: o for o in commands}
    assert all(by_seq[s].result == ACKED and 'superseded by seq' in by_seq[s].detail for s in seqs[:-1]), \
        [o.detail for o in commands]
    # the last one: acked, or cancelled by the shutdown stop when that came first (its ACK is then a late one)
    assert by_seq[seqs[-1]].result == ACKED or 'cancelled by shutdown stop' in by_seq[seqs[-1]].detail
