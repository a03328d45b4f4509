"""LinkCore on a real port: pyserial I/O, two threads, reconnection. No ROS here.

    link = SerialLink('/dev/ttyUSB0', LinkCore(...), on_outcome=print).start()
    seq = link.command(500, 300)          # ms; the Outcome arrives through on_outcome
    link.close()                          # sends a stop, waits for its ACK (bounded), closes the port

Threads: the reader owns the port (opens it, reads it, closes it when a read fails, reopens it
every reconnect_period_s); the scheduler runs LinkCore's timers and writes what it asks for.
Both meet under one Condition. Callbacks run outside the lock: on_outcome, on_late_ack and on_notice
(what the robot sent that ends no request, link.Notice) on the scheduler thread, on_port on the reader
thread.
The port is any pyserial URL: a device path, a pty path, loop://, socket://HOST:PORT, ...
"""

import sys
import threading
import time
import traceback

import serial

from .link import BRIDGE, LinkRefused
from .protocol import Receiver


class SerialLink:
    def __init__(self, url, core, baudrate=BRIDGE['baudrate'].default,
                 reconnect_period_s=BRIDGE['reconnect_period'].default, on_outcome=None, on_late_ack=None,
                 on_port=None, clock=time.monotonic, read_timeout_s=0.05, write_timeout_s=0.1, on_notice=None):
        self.url = url
        self.core = core
        self.baudrate = int(baudrate)
        self.reconnect_period_s = float(reconnect_period_s)
        self.on_outcome = on_outcome
        self.on_late_ack = on_late_ack
        self.on_notice = on_notice
        self.on_port = on_port
        self.clock = clock
        self.read_timeout_s = read_timeout_s
        self.write_timeout_s = write_timeout_s
        self.dry_run = core.dry_run
        self.cond = threading.Condition()
        self.port = None
        self.connected = None              # None until the first open attempt
        self.last_port_error = ''
        self.connects = 0
        self.disconnects = 0
        self.receiver = Receiver()
        self.outcomes = {}                 # seq -> Outcome, the last few hundred
        self.running = False
        self.accepting = False
        self.closed = threading.Event()
        self.threads = []

    # --- lifecycle ------------------------------------------------------------------------------
    def start(self):
        self.running = self.accepting = True
        targets = [self._schedule] if self.dry_run else [self._schedule, self._read]
        for fn in targets:
            t = threading.Thread(target=fn, name=f'bridge-{fn.__name__.strip("_")}', daemon=True)
            t.start()
            self.threads.append(t)
        return self

    def close(self, stop=True, timeout=None):
        """Send a shutdown stop (unless stop=False) and wait for its outcome, then close the port.

        Returns the stop's Outcome (None when no stop was sent or it did not resolve in time).
        """
        outcome = None
        self.accepting = False
        if stop and self.running:
            seq = self.stop('shutdown')
            core = self.core
            budget = (1 + core.max_retries) * core.ack_timeout_s + 0.2 if timeout is None else timeout
            outcome = self.wait(seq, budget)
            # superseded commands still waiting for their ACK get their outcome too (within one ack_timeout)
            self.wait_for(lambda: not core.superseded, core.ack_timeout_s + 0.2)
        self.running = False
        self.closed.set()
        with self.cond:
            self.cond.notify_all()
        for t in self.threads:
            t.join(timeout=2.0)
        self.threads = []
        with self.cond:
            port, self.port = self.port, None
        if port is not None:
            try:
                port.close()
            except Exception:  # closing a port that already failed
                pass
        return outcome

    # --- requests (any thread) --------------------------------------------------------------
    def command(self, left_ms, right_ms):
        """Submit a command (integer ms); returns its seq. LinkRefused when e-stopped or closed."""
        with self.cond:
            if not (self.running and self.accepting):
                raise LinkRefused('link is closed or closing')
            seq = self.core.submit_command(left_ms, right_ms, self.clock())
            self.cond.notify_all()
            return seq

    def stop(self, reason='request'):
        with self.cond:
            seq = self.core.submit_stop(self.clock(), reason)
            self.cond.notify_all()
            return seq

    def estop(self):
        return self.stop('e-stop')

    def release_estop(self):
        with self.cond:
            return self.core.release_estop()

    def wait(self, seq, timeout):
        """The Outcome of seq once it has one (None if not within timeout s)."""
        end = time.monotonic() + timeout
        with self.cond:
            while seq not in self.outcomes:
                left = end - time.monotonic()
                if left <= 0:
                    return None
                self.cond.wait(left)
            return self.outcomes[seq]

    def wait_for(self, predicate, timeout):
        """Block until predicate() holds or timeout s pass; returns its last value. predicate runs under
        the link's lock, again on every change: a request, an ACK, an outcome, the port going up or down."""
        with self.cond:
            return self.cond.wait_for(predicate, timeout)

    def stats(self):
        with self.cond:
            s = dict(self.core.counts)
            s.update(connected=bool(self.connected), connects=self.connects, disconnects=self.disconnects,
                     rx_errors=self.receiver.error_count(), estop_latched=self.core.estop_latched,
                     in_flight=self.core.inflight.seq if self.core.inflight else None)
            s.update({f'rx_{k}_errors': v for k, v in self.receiver.errors.items()})
            return s

    # --- scheduler thread ------------------------------------------------------------------
    def _schedule(self):
        while True:
            with self.cond:
                while self.running:
                    now = self.clock()
                    self.core.poll(now)
                    if self.core.has_output():
                        break
                    deadline = self.core.next_deadline()
                    self.cond.wait(1.0 if deadline is None else max(0.0, deadline - now))
                closing = not self.running
                # closing: nothing more is written, but what has ended is still reported (an outcome the reader
                # thread resolved just before close() must not be lost)
                tx = [] if closing else self.core.take_transmissions()
                outcomes = self.core.take_outcomes()
                late = self.core.take_late_acks()
                notices = self.core.take_notices()
                port = self.port
            for seq, frame in tx:
                if not self._write(port, frame):
                    with self.cond:
                        self.core.note_not_written(seq)
            if outcomes:
                with self.cond:
                    for o in outcomes:
                        self.outcomes[o.seq] = o
                    while len(self.outcomes) > 512:
                        self.outcomes.pop(next(iter(self.outcomes)))
                    self.cond.notify_all()
            for o in outcomes:
                self._callback(self.on_outcome, o)
            for la in late:
                self._callback(self.on_late_ack, la)
            for n in notices:
                self._callback(self.on_notice, n)
            if closing:
                return

    def _write(self, port, frame):
        if port is None:
            return False
        try:
            port.write(frame)
            return True
        except (serial.SerialException, OSError, AttributeError, TypeError):
            # SerialTimeoutException: the peer is not reading; others: the port is failing (the
            # reader notices on its next read and reconnects); either way this attempt is lost
            return False

    def _callback(self, fn, arg):
        if fn is None:
            return
        try:
            fn(arg)
        except Exception:  # a failing callback must not stop the link, nor go unseen (a report is lost): a bug
            print(f'[fish_bridge] callback {getattr(fn, "__name__", fn)!r} failed on {arg!r}:', file=sys.stderr,
                  flush=True)
            traceback.print_exc()

    # --- reader thread -----------------------------------------------------------------------
    def _read(self):
        while self.running:
            port = self.port
            if port is None:
                if not self._open():
                    self.closed.wait(self.reconnect_period_s)
                continue
            try:
                waiting = port.in_waiting
                data = port.read(waiting if waiting > 0 else 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as e:
                self._drop(port, f'port failed: {e}')
                continue
            if not data:
                continue
            now = self.clock()
            messages = self.receiver.feed(data)
            errors = {}                       # kind -> (first detail, count): one notice a kind a read
            for kind, detail in self.receiver.take_errors():
                first, n = errors.get(kind, (detail, 0))
                errors[kind] = (first, n + 1)
            if messages or errors:
                with self.cond:
                    for kind, (detail, n) in errors.items():
                        self.core.on_rx_error(kind, detail, now, n)
                    for m in messages:
                        self.core.on_message(m, now)
                    self.cond.notify_all()

    def _open(self):
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=self.read_timeout_s,
                                         write_timeout=self.write_timeout_s, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as e:
            self._set_connected(False, f'cannot open {self.url}: {e}')
            return False
        with self.cond:
            if not self.running:
                port.close()
                return False
            self.port = port
            self.receiver.reset()
        self._set_connected(True, f'connected to {self.url}')
        return True

    def _drop(self, port, reason):
        with self.cond:
            if self.port is port:
                self.port = None
        try:
            port.close()
        except Exception:  # it failed already
            pass
        self._set_connected(False, reason)

    def _set_connected(self, up, text):
        with self.cond:
            changed = self.connected != up
            self.connected = up
            if not up:
                self.last_port_error = text
            if changed and up:
                self.connects += 1
            elif changed and self.connects > 0:
                self.disconnects += 1
            self.cond.notify_all()
        if changed:
            self._callback(self.on_port, (up, text))
