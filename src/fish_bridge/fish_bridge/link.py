"""The bridge's link logic: validation, send / ack / retry, stop and watchdog. No ROS, no I/O.

LinkCore is a state machine driven by the caller with explicit times (seconds on a monotonic
clock), so it is tested with a fake clock; serial_link.SerialLink runs it against a real port.
The rules, in docs/protocol.md:

- One request is in flight at a time. It is (re)transmitted with the same seq until the robot
  ACKs it or 1 + max_retries attempts each went ack_timeout without an ACK; then it is reported
  failed. Every request ends in exactly one Outcome: nothing is dropped without one.
- A newer command supersedes one still in flight: a late command is worth less than the fresh one, so
  the fresh one goes out at once and the old one is not sent again. The old one still waits, out of
  flight, for the ACK of its last attempt (until ack_timeout after it): acked if it comes (the robot
  runs it), failed 'superseded by seq N' if not. A stop supersedes a command; a command supersedes a watchdog
  stop (the controller is back) but no other stop: while an e-stop, shutdown or requested stop is
  in flight, and while an e-stop is latched (until release()), commands are refused (LinkRefused).
- The watchdog sends a stop watchdog_s after the end of the last step the robot was sent, or after the
  last command if that is later, while the robot may be running (a command was sent since the last stop
  the robot acknowledged): a legal step is never cut short, however long, and a controller that went
  silent gets its robot stopped watchdog_s after the step it last commanded. A command's step ends b + d
  after its last attempt was written, or after the step running ahead of it (the robot queues a command
  that comes during a step), which is at most max_step_s long: a deeper backlog (commands sent faster
  than the robot runs them) is not waited for. A command the robot refused adds no step; any stop ends
  what the watchdog waits for. A stop that fails, for whatever reason (no ACK, refused, an answer that
  cannot be read), is tried again one watchdog period later, until one is acknowledged: at most one
  watchdog stop per period.
- An answer the bridge cannot interpret (an ACK status this protocol does not define, a frame with a
  valid CRC but another version, type or payload length, an ACK for a seq never sent while a request
  waits) fails the request in flight with the reason: whether the robot ran it is unknown. What the
  robot sends that ends no request (such an answer when nothing waits, a frame that is not an ACK,
  unreadable bytes) comes out as a Notice, and the unreadable chunks during a request's attempts are
  named in its failure.
"""

import collections
import math
import os
import re
from dataclasses import dataclass, replace
from urllib.parse import parse_qs, urlsplit

import serial

from fish_core.limits import FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MIN_S, check_on_time_range, check_on_times
from fish_core.schema import Param, Schema

from . import protocol
from .protocol import Ack, AckStatus, Command, Stop, Unreadable, status_name

ACKED = 'acked'
FAILED = 'failed'
DRY_RUN = 'dry_run'
STOP_REASONS = ('watchdog', 'e-stop', 'shutdown', 'request')


BRIDGE = Schema('bridge', [
    Param('port', '/dev/ttyUSB0', 'the radio dongle as a pyserial URL: a device or pty path, loop://, '
          'socket://HOST:PORT, ...; opened exclusively, reopened when lost', unit='pyserial URL', read_only=True),
    Param('baudrate', 115200, 'UART speed (ptys and sockets ignore it); sets the frame time reported in diagnostics',
          unit='bit/s', lo=1200, hi=4_000_000, read_only=True),
    Param('dry_run', False, 'open no port: validate, log and report each command as dry_run on fish/coil_sent',
          read_only=True),
    Param('ack_timeout', 0.05, 'wait this long for the ACK of an attempt', unit='s', lo=0.001, hi=5.0,
          read_only=True),
    Param('max_retries', 3, 'attempts after the first, same seq, before a command is reported failed', lo=0, hi=20,
          read_only=True),
    Param('watchdog_period', 2.0, 'while the robot may be running, it gets STOP this long after the end of the '
          'step it was last sent (b + d after the command, or after the step running ahead of it), or after the '
          'last command if that is later: how long a controller may stay silent once its step is over. A legal '
          'step is never cut short', unit='s', lo=0.05, hi=60.0, read_only=True),
    Param('watchdog_lead', 0.025, 'send the watchdog stop this much before watchdog_period runs out, so that it '
          'reaches the robot within watchdog_period despite DDS delivery and thread wake-up delays', unit='s',
          lo=0.0, hi=1.0, read_only=True),
    Param('reconnect_period', 0.5, 'try to reopen a lost port this often', unit='s', lo=0.01, hi=60.0,
          read_only=True),
    Param('on_time_min', FIRMWARE_ON_TIME_MIN_S, 'shortest on-time forwarded; commands outside the range are '
          'rejected (ERROR diagnostic, never sent)', unit='s', lo=FIRMWARE_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S,
          read_only=True),
    Param('on_time_max', FIRMWARE_ON_TIME_MAX_S, f'longest on-time forwarded; the firmware refuses more than '
          f'{FIRMWARE_ON_TIME_MAX_S} s', unit='s', lo=FIRMWARE_ON_TIME_MIN_S, hi=FIRMWARE_ON_TIME_MAX_S,
          read_only=True),
    Param('clamp_to_range', False, 'clamp out-of-range on-times into [on_time_min, on_time_max] (with a warning) '
          'instead of rejecting them; NaN, infinite and wrong-length commands are always rejected', read_only=True),
    Param('diagnostics_period', 1.0, 'publish the link status (bridge_node: link) on /diagnostics this often',
          unit='s', lo=0.1, hi=60.0, read_only=True),
])


def check_bridge(values):
    """Checked BRIDGE values, with the rules between them; ValueError says what is wrong."""
    v = BRIDGE.check(values)
    if v['watchdog_lead'] >= v['watchdog_period']:
        raise ValueError(f'watchdog_lead {v["watchdog_lead"]} s must be shorter than watchdog_period '
                         f'{v["watchdog_period"]} s')
    check_on_time_range(v['on_time_min'], v['on_time_max'], controller=False)
    if not v['dry_run'] and not v['port'].strip():
        raise ValueError('port is empty: give the dongle (e.g. /dev/ttyUSB0) or set dry_run: true')
    if not v['dry_run']:
        check_port(v['port'])
    return v


LOG_LEVELS = ('debug', 'info', 'warning', 'error')
URL_OPTIONS = {    # scheme -> {option: its values (None: a flag, any value; 'number': > 0; 'text': not empty)}
    'socket': {'logging': LOG_LEVELS},
    'rfc2217': {'logging': LOG_LEVELS, 'ign_set_control': None, 'poll_modem': None, 'timeout': 'number'},
    'loop': {'logging': LOG_LEVELS},
    'spy': {'file': 'text', 'color': None, 'raw': None, 'all': None},
    'alt': {'class': 'text'},
}
URL_EXAMPLES = {'socket': 'socket://localhost:7777', 'rfc2217': 'rfc2217://localhost:7777', 'loop': 'loop://',
                'spy': 'spy:///dev/ttyUSB0', 'alt': 'alt:///dev/ttyUSB0?class=PosixPollSerial',
                'hwgrep': 'hwgrep://USB&n=2', 'cp2110': 'cp2110:///dev/hidraw0'}


def check_port(port):
    """The form of bridge_node's port, all that can be told without opening it (pyserial 3.5 reads a URL only
    when it opens it, and then some forms fail with odd messages, retried for ever); ValueError says what is
    wrong. socket:// and rfc2217:// need HOST:PORT with a port number 1-65535 and nothing after it; every scheme
    takes only its own options (URL_OPTIONS) with valid values; spy://, alt:// and cp2110:// need the device
    they stand for, hwgrep:// a regular expression. A device path that is not there yet passes (the reader
    retries it: a dongle plugged in later); one that is a folder or a regular file does not."""
    if '://' not in port:
        for test, what in ((os.path.isdir, 'a directory'), (os.path.isfile, 'a regular file')):
            if test(port):
                raise ValueError(f'port {port!r} is {what}, not a serial device (e.g. /dev/ttyUSB0 or a pty)')
        return
    scheme, rest = port.split('://', 1)
    scheme = scheme.lower()
    bad = f'port {port!r}: {scheme}://' + ' {}' + f', e.g. {URL_EXAMPLES.get(scheme, "")}'
    parts = urlsplit(port)
    if scheme in ('socket', 'rfc2217'):
        try:
            number = parts.port
        except ValueError:                        # not a number, or outside 0-65535
            number = -1
        if not parts.hostname or number is None or not 1 <= number <= 65535:
            raise ValueError(bad.format('needs HOST:PORT with a port number from 1 to 65535'))
        if parts.path not in ('', '/') or parts.fragment:
            raise ValueError(bad.format(f'takes HOST:PORT and options only, not {parts.path + parts.fragment!r}'))
    elif scheme == 'loop' and (parts.netloc or parts.path not in ('', '/') or parts.fragment):
        raise ValueError(bad.format(f'takes options only, not {parts.netloc + parts.path + parts.fragment!r}'))
    elif scheme in ('spy', 'alt', 'cp2110') and not (parts.netloc + parts.path):
        raise ValueError(bad.format('needs the device it stands for'))
    elif scheme == 'hwgrep':
        regexp, *options = rest.split('&')
        try:
            re.compile(regexp)
        except re.error as e:
            raise ValueError(bad.format(f'needs a regular expression, {regexp!r} is not one ({e})')) from None
        if not regexp:
            raise ValueError(bad.format('needs a regular expression of the port to find'))
        for opt in options:
            name, _, value = opt.partition('=')
            if name not in ('n', 'skip_busy') or (name == 'n' and not (value.isdigit() and int(value) >= 2)):
                raise ValueError(bad.format(f'option {opt!r}: takes n=N (N >= 2) and skip_busy'))
    if scheme in URL_OPTIONS:
        allowed = URL_OPTIONS[scheme]
        for name, values in parse_qs(parts.query, keep_blank_values=True).items():
            if name not in allowed:
                raise ValueError(bad.format(f'has no option {name!r} (it takes {", ".join(allowed)})'))
            ok = allowed[name]
            v = values[-1]
            if isinstance(ok, tuple) and v not in ok or ok == 'text' and not v or ok == 'number' and not _positive(v):
                want = '|'.join(ok) if isinstance(ok, tuple) else 'a number > 0' if ok == 'number' else 'a value'
                raise ValueError(bad.format(f'option {name}={v!r}: needs {want}'))
    try:                                          # the scheme: pyserial has a handler for it
        serial.serial_for_url(port, do_not_open=True)
    except ValueError as e:
        raise ValueError(f'port {port!r} is not a pyserial URL: {e}') from None
    except serial.SerialException:                # e.g. hwgrep:// finds no such port yet: the reader retries
        pass


def _positive(text):
    try:
        return math.isfinite(float(text)) and float(text) > 0
    except ValueError:
        return False


def link_core(values):
    """The LinkCore of checked BRIDGE values (the watchdog fires watchdog_lead early)."""
    return LinkCore(ack_timeout_s=values['ack_timeout'], max_retries=values['max_retries'],
                    watchdog_s=values['watchdog_period'] - values['watchdog_lead'], dry_run=values['dry_run'],
                    max_step_s=2 * values['on_time_max'])


def stop_budget_s(values):
    """How long a stop may take to end in an outcome: every attempt's ACK timeout, and a margin."""
    return (1 + values['max_retries']) * values['ack_timeout'] + 0.2



def undefined_status(status):
    """How a reason names an ACK status this protocol version does not define."""
    return (f'{status_name(status)}, which protocol version {protocol.PROTOCOL_VERSION} does not define: whether it '
            'ran is unknown')


class CommandError(ValueError):
    """A command that must not be forwarded (NaN, wrong length, out of range)."""


class LinkRefused(RuntimeError):
    """The link does not take commands now (e-stop latched, link closed)."""


def prepare_command(left_s, right_s, values):
    """A command in s -> (left_ms, right_ms, note) as the protocol sends it, checked against the BRIDGE
    values' range (clamped with a note when clamp_to_range); CommandError or ValueError when it must not go."""
    try:
        left_s, right_s, note = check_on_times(left_s, right_s, values['on_time_min'], values['on_time_max'],
                                               values['clamp_to_range'])
    except ValueError as e:
        raise CommandError(str(e)) from None
    return protocol.on_time_ms(left_s), protocol.on_time_ms(right_s), note


@dataclass
class Request:
    seq: int
    kind: str                  # 'command' | 'stop'
    left_ms: int | None
    right_ms: int | None
    reason: str                # why a stop was sent (STOP_REASONS); '' for commands
    submitted_at: float
    frame: bytes
    attempts: int = 0
    not_written: int = 0       # attempts the port could not take (disconnected)
    unreadable: int = 0        # unreadable chunks received while it waited (garbled ACKs, noise)
    first_sent_at: float | None = None
    last_sent_at: float | None = None
    deadline: float | None = None
    order: int = 0             # submission order (seq wraps at 65536, this does not)
    ahead_end: float | None = None   # a command: the step end the watchdog waited for before it
    superseded_by: int | None = None  # a command replaced in flight by this seq (then it only waits for an ACK)


@dataclass(frozen=True)
class Outcome:
    """How one request ended. result: 'acked', 'failed' or 'dry_run'; detail says why."""

    seq: int
    kind: str
    left_ms: int | None
    right_ms: int | None
    reason: str
    result: str
    detail: str
    robot_status: int | None
    attempts: int
    submitted_at: float
    first_sent_at: float | None
    sent_at: float | None      # the last attempt before the outcome (the one an ACK most likely answers)
    acked_at: float | None

    @property
    def rtt_s(self):
        """Write of the last attempt to its ACK; None unless acked."""
        if self.acked_at is None or self.sent_at is None:
            return None
        return self.acked_at - self.sent_at


@dataclass(frozen=True)
class Notice:
    """Something the robot sent that ends no request. kind: 'bad_ack' (an answer that cannot be interpreted,
    for a request that already has its outcome or none), 'unknown_ack' (an ACK for a seq never sent, nothing
    waiting), 'unexpected_frame' (not an ACK: the robot never sends one; loop:// echoes ours), 'unreadable'
    (bad CRC, broken COBS, too short or too long: no seq)."""

    kind: str
    seq: int | None
    detail: str
    at: float


@dataclass(frozen=True)
class LateAck:
    """An ACK for a request already reported failed: the robot did get it (after all). outcome: the Outcome it
    was reported with (its on-times and times, for the correction on fish/coil_sent)."""

    seq: int
    kind: str
    status: int
    previous_detail: str
    at: float
    outcome: Outcome | None = None


class LinkCore:
    def __init__(self, ack_timeout_s=BRIDGE['ack_timeout'].default, max_retries=BRIDGE['max_retries'].default,
                 watchdog_s=BRIDGE['watchdog_period'].default, dry_run=False, first_seq=0,
                 max_step_s=2 * FIRMWARE_ON_TIME_MAX_S):
        if ack_timeout_s <= 0 or max_retries < 0 or watchdog_s <= 0:
            raise ValueError('ack_timeout_s and watchdog_s must be > 0 and max_retries >= 0')
        self.ack_timeout_s = float(ack_timeout_s)
        self.max_retries = int(max_retries)
        self.watchdog_s = float(watchdog_s)
        self.dry_run = dry_run
        self.next_seq = first_seq & 0xFFFF
        self.inflight = None
        self.superseded = {}                # seq -> Request: replaced in flight, waiting for its last attempt's ACK
        self.estop_latched = False
        self.robot_may_run = False          # a command went out since the last acknowledged stop
        self.watchdog_from = None           # time the watchdog period runs from, at the earliest
        self.max_step_s = float(max_step_s)  # the longest step that can run ahead of a command (b + d at most)
        self.step_end = None                # when the last step the robot may run ends (None: none, or a stop)
        self.recent = collections.OrderedDict()   # seq -> (Outcome, order) of the last resolved requests
        self.order = 0
        self.last_command_order = -1
        self._tx = []
        self._outcomes = []
        self._late = []
        self._notices = []
        self.counts = collections.Counter()

    # --- requests -----------------------------------------------------------------------------
    def submit_command(self, left_ms, right_ms, now):
        """Queue a command for transmission now; returns its seq. LinkRefused while e-stopped."""
        if self.estop_latched:
            self.counts['refused'] += 1
            raise LinkRefused('e-stop is latched: command refused (call the e-stop release service)')
        cur = self.inflight
        if cur is not None and cur.kind == 'stop' and cur.reason != 'watchdog':
            self.counts['refused'] += 1
            raise LinkRefused(f'a {cur.reason} stop (seq {cur.seq}) is on its way: command refused')
        msg = Command(self._take_seq(), int(left_ms), int(right_ms))
        frame = protocol.encode(msg)                      # validates the ms range
        req = Request(msg.seq, 'command', msg.left_ms, msg.right_ms, '', now, frame)
        self.counts['commands'] += 1
        self.watchdog_from = now
        if cur is not None and cur.kind == 'command':
            cur.superseded_by = msg.seq                   # no more attempts; its last one may still be answered
            self.superseded[cur.seq] = cur
            self.inflight = None
        elif cur is not None:
            self._resolve(cur, FAILED, f'superseded by seq {msg.seq}', None, now)
        self._start(req, now)
        return msg.seq

    def submit_stop(self, now, reason='request'):
        """Send a stop now (it supersedes a command in flight); returns its seq."""
        if reason not in STOP_REASONS:
            raise ValueError(f'unknown stop reason {reason!r}')
        if reason == 'e-stop':
            self.estop_latched = True
        cur = self.inflight
        if cur is not None and cur.kind == 'stop':
            if reason == 'e-stop' and cur.reason != 'e-stop':
                cur.reason = 'e-stop'
            return cur.seq                                # already on its way: keep retrying that one
        msg = Stop(self._take_seq())
        req = Request(msg.seq, 'stop', None, None, reason, now, protocol.encode(msg))
        self.counts['stops'] += 1
        self.step_end = None                              # the bridge stands behind no step before a stop
        if cur is not None:
            self._resolve(cur, FAILED, f'cancelled by {reason} stop seq {msg.seq}', None, now)
        self._start(req, now)
        return msg.seq

    def release_estop(self):
        was = self.estop_latched
        self.estop_latched = False
        return was

    # --- events -------------------------------------------------------------------------------
    def on_message(self, msg, now):
        """A decoded frame from the robot (an Ack, or a protocol.Unreadable: valid CRC, cannot be read)."""
        waiting = self.superseded.get(getattr(msg, 'seq', None)) if isinstance(msg, (Ack, Unreadable)) else None
        if waiting is not None:
            self._answer_superseded(waiting, msg, now)
            return
        cur = self.inflight
        mine = cur is not None and getattr(msg, 'seq', None) == cur.seq
        if isinstance(msg, Unreadable):
            self.counts['bad_acks'] += 1
            what = f'the answer to seq {msg.seq} cannot be read ({msg.detail})'
            if mine:
                self._resolve(cur, FAILED, f'{what}: whether the robot ran it is unknown', None, now)
            else:
                self._notice('bad_ack', msg.seq, what, now)
            return
        if not isinstance(msg, Ack):
            self.counts['unexpected_frames'] += 1      # e.g. our own frames echoed back by loop://
            self._notice('unexpected_frame', msg.seq, f'the robot sent a {type(msg).__name__.upper()} frame '
                         f'(seq {msg.seq}); it only ever sends ACKs', now)
            return
        known = msg.status in AckStatus._value2member_map_
        if mine:
            if not known:
                self.counts['bad_acks'] += 1
                self._resolve(cur, FAILED, f'the robot answered with {undefined_status(msg.status)}', None, now)
            elif msg.status in (AckStatus.OK, AckStatus.DUPLICATE):
                detail = 'ok' if msg.status == AckStatus.OK else 'duplicate: executed on an earlier attempt'
                if cur.kind == 'stop':
                    self.robot_may_run = False
                self._resolve(cur, ACKED, detail, msg.status, now)
            else:
                if cur.kind == 'command':
                    self.step_end = cur.ahead_end          # the robot runs nothing of it
                self._resolve(cur, FAILED, f'robot refused it: {status_name(msg.status)}', msg.status, now)
            return
        old, order = self.recent.get(msg.seq, (None, None))
        if old is None:
            self.counts['unknown_acks'] += 1
            what = f'an ACK ({status_name(msg.status)}) for seq {msg.seq}, which was never sent'
            if cur is not None:
                self._resolve(cur, FAILED, f'the robot answered with {what} while seq {cur.seq} waited: whether it '
                              'ran is unknown', None, now)
            else:
                self._notice('unknown_ack', msg.seq, f'the robot sent {what}', now)
        elif not known:
            self.counts['bad_acks'] += 1
            self._notice('bad_ack', msg.seq, f'the robot answered {old.kind} seq {msg.seq} (already {old.result}) '
                         f'with {status_name(msg.status)}, which protocol version {protocol.PROTOCOL_VERSION} does '
                         'not define', now)
        elif old.result == FAILED and old.robot_status is None and msg.status in (AckStatus.OK, AckStatus.DUPLICATE):
            self.counts['late_acks'] += 1
            self._late.append(LateAck(msg.seq, old.kind, msg.status, old.detail, now, old))
            self.recent[msg.seq] = (replace(old, robot_status=msg.status), order)  # report once
            if old.kind == 'stop' and order > self.last_command_order:
                self.robot_may_run = False                 # it stopped, and nothing was sent after the stop
        else:
            self.counts['stale_acks'] += 1                 # an ACK for a retry of something already acked

    def _answer_superseded(self, req, msg, now):
        """The answer to a superseded command's last attempt: its outcome."""
        why = f'superseded by seq {req.superseded_by}'
        if isinstance(msg, Unreadable):
            self.counts['bad_acks'] += 1
            self._resolve(req, FAILED, f'{why}; the answer to it cannot be read ({msg.detail}): whether the robot '
                          'ran it is unknown', None, now)
        elif msg.status not in AckStatus._value2member_map_:
            self.counts['bad_acks'] += 1
            self._resolve(req, FAILED, f'{why}; the robot answered it with {undefined_status(msg.status)}', None, now)
        elif msg.status in (AckStatus.OK, AckStatus.DUPLICATE):
            detail = 'ok' if msg.status == AckStatus.OK else 'duplicate: executed on an earlier attempt'
            self._resolve(req, ACKED, f'{detail} ({why} while its ACK was on its way: the robot took it)',
                          msg.status, now)
        else:
            self._resolve(req, FAILED, f'{why}; robot refused it: {status_name(msg.status)}', msg.status, now)

    def on_rx_error(self, kind, detail, now, count=1):
        """The I/O layer received `count` chunks it could not read and whose seq is unknown (bad CRC, broken COBS,
        too short, too long), of one kind, the first saying `detail`."""
        if self.inflight is not None:
            self.inflight.unreadable += count
        self._notice('unreadable', None, f'unreadable bytes from the robot: {count} chunk(s), {kind} ({detail})', now)

    def note_not_written(self, seq):
        """The I/O layer could not write the last transmission of seq (port down)."""
        req = self.inflight if self.inflight is not None and self.inflight.seq == seq else self.superseded.get(seq)
        if req is not None:
            req.not_written += 1
        self.counts['not_written'] += 1

    def poll(self, now):
        """Advance the timers: ack timeouts, retries, the watchdog."""
        for req in [r for r in self.superseded.values() if now >= r.deadline]:
            down = f' ({req.not_written} not written: port down)' if req.not_written else ''
            self._resolve(req, FAILED, f'superseded by seq {req.superseded_by}; no ack within ack_timeout of its '
                          f'last attempt ({req.attempts} sent{down})', None, now)
        cur = self.inflight
        if cur is not None and cur.deadline is not None and now >= cur.deadline:
            if cur.attempts < 1 + self.max_retries:
                self.counts['retries'] += 1
                self._transmit(cur, now)
            else:
                down = f' ({cur.not_written} not written: port down)' if cur.not_written else ''
                garbled = (f'; {cur.unreadable} unreadable frame(s) came meanwhile: garbled ACKs?'
                           if cur.unreadable else '')
                self._resolve(cur, FAILED, f'no ack after {cur.attempts} attempts{down}{garbled}', None, now)
        deadline = self.watchdog_deadline()
        if deadline is not None and now >= deadline:
            self.counts['watchdog_stops'] += 1
            self.submit_stop(now, 'watchdog')

    def watchdog_deadline(self):
        """When the watchdog sends its stop: watchdog_s after the last step's end, or after the last command (or
        failed stop) if later; None while the robot cannot be running or a stop is on its way."""
        if not self.robot_may_run or self.watchdog_from is None or self.dry_run:
            return None
        if self.inflight is not None and self.inflight.kind == 'stop':
            return None
        since = self.watchdog_from if self.step_end is None else max(self.watchdog_from, self.step_end)
        return since + self.watchdog_s

    def next_deadline(self):
        """Earliest time poll() has something to do, or None."""
        times = [t for t in (self.inflight.deadline if self.inflight else None, self.watchdog_deadline(),
                             *(r.deadline for r in self.superseded.values())) if t is not None]
        return min(times) if times else None

    # --- output for the I/O layer -----------------------------------------------------------
    def take_transmissions(self):
        """[(seq, frame bytes)] to write now, in order."""
        tx, self._tx = self._tx, []
        return tx

    def take_outcomes(self):
        out, self._outcomes = self._outcomes, []
        return out

    def take_late_acks(self):
        late, self._late = self._late, []
        return late

    def take_notices(self):
        notices, self._notices = self._notices, []
        return notices

    def has_output(self):
        return bool(self._tx or self._outcomes or self._late or self._notices)

    # --- internals ----------------------------------------------------------------------------
    def _take_seq(self):
        seq = self.next_seq
        self.next_seq = (seq + 1) & 0xFFFF
        return seq

    def _start(self, req, now):
        req.order = self.order
        self.order += 1
        if self.dry_run:
            self._resolve(req, DRY_RUN, 'dry run: no port', None, now, track=False)
            return
        self.inflight = req
        if req.kind == 'command':
            self.robot_may_run = True
            self.last_command_order = req.order
            req.ahead_end = self.step_end
        self._transmit(req, now)

    def _transmit(self, req, now):
        req.attempts += 1
        req.first_sent_at = now if req.first_sent_at is None else req.first_sent_at
        req.last_sent_at = now
        req.deadline = now + self.ack_timeout_s
        if req.kind == 'command':                  # this attempt may be the one the robot runs: its step's end
            ahead = req.ahead_end
            start = now if ahead is None else max(now, min(ahead, now + self.max_step_s))
            end = start + protocol.on_time_s(req.left_ms) + protocol.on_time_s(req.right_ms)
            self.step_end = end if self.step_end is None else max(self.step_end, end)
        self.counts['transmissions'] += 1
        self._tx.append((req.seq, req.frame))

    def _notice(self, kind, seq, detail, now):
        self._notices.append(Notice(kind, seq, detail, now))
        while len(self._notices) > 1000:               # nobody takes them (no I/O layer): keep the newest
            self._notices.pop(0)

    def _resolve(self, req, result, detail, robot_status, now, track=True):
        if req.kind == 'stop' and result == FAILED:
            self.watchdog_from = now                   # a failed stop is tried again one watchdog period later
        out = Outcome(req.seq, req.kind, req.left_ms, req.right_ms, req.reason, result, detail, robot_status,
                      req.attempts, req.submitted_at, req.first_sent_at, req.last_sent_at,
                      now if result == ACKED else None)
        self.counts[result] += 1
        self._outcomes.append(out)
        if self.inflight is req:
            self.inflight = None
        self.superseded.pop(req.seq, None)
        if track:
            self.recent[req.seq] = (out, req.order)
            while len(self.recent) > 256:
                self.recent.popitem(last=False)
