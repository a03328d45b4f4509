"""What bridge_node counts and says: its log lines, its /diagnostics statuses and its fish/coil_sent reports.

No ROS here (bridge_node turns each into a log call or a DiagnosticArray). Every command in, outcome out,
late ACK, port change and status comes back as plain values:

    reports = BridgeReports(check_bridge(values))
    left_ms, right_ms, says = reports.prepare(reports.received(data), left_s, right_s)   # CommandError ...
    log, sent, failure = reports.outcome(outcome, time.monotonic(), ros_now_ns)          # a LinkCore Outcome
    say, sent = reports.late_ack(late_ack, time.monotonic(), ros_now_ns)   # a link.LateAck: the correction
    say = reports.notice(notice)                       # a link.Notice: what the robot sent that ends no request
    name, level, message, values = reports.link(serial_link.stats(), serial_link.last_port_error)

A Say is one log line (level 'debug' | 'info' | 'warning' | 'error') and, where it has one, the
/diagnostics status that goes with it (name, level 'OK' | 'WARN' | 'ERROR', message, values).
Errors and warnings of one kind are logged at most every LOG_EVERY_S (LogThrottle): a robot that answers
every command with something the bridge cannot read fills neither the log nor /diagnostics, and every
command still gets its fish/coil_sent entry and its ERROR status.
"""

import re
from dataclasses import dataclass

from . import protocol
from .link import ACKED, DRY_RUN, FAILED, prepare_command

LINK_COUNTS = ('connected', 'commands', 'acked', 'failed', 'stops', 'watchdog_stops', 'retries', 'late_acks',
               'stale_acks', 'bad_acks', 'unknown_acks', 'unexpected_frames', 'rx_errors', 'not_written', 'connects',
               'disconnects', 'estop_latched')
COMMAND = 'bridge_node: command'
LINK = 'bridge_node: link'
LATE_ACK = 'bridge_node: late_ack'     # fish/coil_sent: the correction of an outcome reported failed that did run
ACKED_LATE = 'acked_late'
LOG_EVERY_S = 5.0        # an error or warning of one kind is logged at most this often (the rest are counted)


@dataclass(frozen=True)
class Say:
    log: str | None               # 'debug' | 'info' | 'warning' | 'error'; None: no log line, only the status
    text: str
    status: tuple | None = None   # (name, level, message, values) for /diagnostics, or None


class LogThrottle:
    """At most one line of a kind every period_s (on the caller's clock); the next line says how many were held."""

    def __init__(self, period_s=LOG_EVERY_S):
        self.period_s = period_s
        self.last = {}
        self.held = {}

    def __call__(self, key, now, text):
        """text to log now (with the count of lines held back since the last), or None: hold it back."""
        last = self.last.get(key)
        if last is not None and now - last < self.period_s:
            self.held[key] = self.held.get(key, 0) + 1
            return None
        self.last[key] = now
        n = self.held.pop(key, 0)
        return text + (f' [and {n} more like it in the last {now - last:.1f} s]' if n else '')


def kind_of(text):
    """A throttle key of a message: its words without the numbers (seq, counts, values)."""
    return re.sub(r'-?\d+(\.\d+)?', '#', text)


class BridgeReports:
    """bridge_node's counts (commands received, rejected, clamped; the last round trip) and what it says, from
    checked BRIDGE values (link.check_bridge)."""

    def __init__(self, values, log_every_s=LOG_EVERY_S):
        self.p = values
        self.hardware_id = 'dry_run' if values['dry_run'] else values['port']
        self.frame_time_s = protocol.frame_time_s(protocol.Command(0, 0, 0), values['baudrate'])
        self.counts = {'received': 0, 'rejected': 0, 'clamped': 0}
        self.last_rtt_ms = None
        self.throttle = LogThrottle(log_every_s)

    # --- commands in ------------------------------------------------------------------------
    def received(self, data):
        """Count a command (fish/coil_cmd's data); returns it as a list, the way the texts show it."""
        self.counts['received'] += 1
        return list(data)

    def prepare(self, data, left_s, right_s):
        """(left_ms, right_ms, [Say]) of a command in s as the protocol sends it: clamped with a WARN when
        clamp_to_range (no step is too long for the watchdog: it counts from the step's end).
        CommandError or ValueError when it must not be forwarded."""
        left_ms, right_ms, note = prepare_command(left_s, right_s, self.p)
        says = []
        if note:
            self.counts['clamped'] += 1
            text = f'command {data} clamped ({note})'
            says.append(Say('warning', text, (COMMAND, 'WARN', text, {'clamped': self.counts['clamped']})))
        return left_ms, right_ms, says

    def rejected(self, data, why, mono_now=None):
        """The ERROR of a command that is not sent (invalid, or refused by the link): its status every time, its log
        line at most every LOG_EVERY_S for one kind of reason (given the monotonic time now; None: always)."""
        self.counts['rejected'] += 1
        text = f'rejected command {data}: {why}'
        status = (COMMAND, 'ERROR', text, {'rejected': self.counts['rejected']})
        line = text if mono_now is None else self.throttle(('rejected', kind_of(str(why))), mono_now, text)
        return Say(None if line is None else 'error', text if line is None else line, status)

    # --- outcomes out -----------------------------------------------------------------------
    def outcome(self, o, mono_now, ros_now_ns):
        """How Outcome o is reported, given the monotonic time and the ROS time (ns) now: (log Say or None, the
        fish/coil_sent status (stamp_ns, name, hardware_id, level, message, values), failure Say or None).
        Stamped when it was (last) sent; the failure is the ERROR status of outcome_report's failed, every time;
        its log line (the first Say) is held back (None) when one like it was logged within LOG_EVERY_S."""
        if o.rtt_s is not None:
            self.last_rtt_ms = o.rtt_s * 1e3
        level, text, failed = outcome_report(o)
        ros_ns = ros_stamps(mono_now, ros_now_ns)
        when = o.sent_at if o.sent_at is not None else o.submitted_at
        status = ('ERROR', f'failed: {o.detail}') if o.result == FAILED else ('OK', o.result)
        name = f'bridge_node: {o.kind}'
        sent = (ros_ns(when), name, self.hardware_id, *status, sent_values(o, ros_ns))
        failure = Say(level, text, (name, 'ERROR', text, {'seq': o.seq, 'attempts': o.attempts})) if failed else None
        if level in ('error', 'warning'):
            text = self.throttle(('outcome', o.kind, kind_of(o.detail)), mono_now, text)
        return (None if text is None else Say(level, text)), sent, failure

    def notice(self, n):
        """The Say of a link.Notice (at its own time n.at), or None when one like it was said within LOG_EVERY_S:
        an ERROR log and status for an answer that cannot be interpreted, a warning for bytes that cannot be read
        or a frame that is not an ACK (the link status counts those)."""
        error = n.kind in ('bad_ack', 'unknown_ack')
        text = self.throttle(('notice', n.kind, kind_of(n.detail)), n.at, n.detail)
        if text is None:
            return None
        if error:
            return Say('error', text, (COMMAND, 'ERROR', text, {'seq': '' if n.seq is None else n.seq}))
        return Say('warning', text)

    def late_ack(self, la, mono_now=None, ros_now_ns=None):
        """What a LateAck (a request reported failed did run) is reported as, given the monotonic and the ROS time
        now: (Say, the fish/coil_sent correction (stamp_ns, name, hardware_id, level, message, values), or None
        without the times or la.outcome). The Say
        is a WARN status every time, its log line at most every LOG_EVERY_S (a flood of late ACKs is one line
        and a count); the correction is a second status for the seq, `bridge_node: late_ack` with kind
        'late_ack' (so a reader of kind 'command' still sees one outcome per command), of_kind the request's
        kind, result 'acked_late', the on-times and times of the outcome it corrects and acked_ns."""
        text = (f'{la.kind} seq {la.seq} was reported failed ({la.previous_detail}) but the robot acknowledged '
                f'it late: it did run')
        status = (COMMAND, 'WARN', text, {'seq': la.seq})
        line = self.throttle(('late_ack', la.kind, kind_of(la.previous_detail)), la.at, text)
        say = Say(None if line is None else 'warning', text if line is None else line, status)
        o = la.outcome
        if mono_now is None or ros_now_ns is None or o is None:
            return say, None
        ros_ns = ros_stamps(mono_now, ros_now_ns)
        values = {**sent_values(o, ros_ns), 'kind': 'late_ack', 'of_kind': o.kind, 'result': ACKED_LATE,
                  'detail': text, 'robot_status': protocol.status_name(la.status), 'acked_ns': ros_ns(la.at)}
        when = o.sent_at if o.sent_at is not None else o.submitted_at
        return say, (ros_ns(when), LATE_ACK, self.hardware_id, 'WARN', f'{ACKED_LATE}: {text}', values)

    # --- the link ---------------------------------------------------------------------------
    def link(self, stats, port_error):
        """The bridge_node: link status (name, level, message, values) of SerialLink.stats() and its last port
        error."""
        level, message = link_status(stats, self.p['dry_run'], port_error)
        values = {'port': self.p['port'], 'dry_run': self.p['dry_run'], **self.counts,
                  **{k: stats.get(k, 0) for k in LINK_COUNTS},
                  'last_rtt_ms': '' if self.last_rtt_ms is None else f'{self.last_rtt_ms:.3f}',
                  'frame_time_ms': f'{self.frame_time_s * 1e3:.3f}', 'watchdog_period_s': self.p['watchdog_period']}
        return LINK, level, message, values


def port_say(event):
    """The log line of SerialLink's on_port event (up, text): info when it came up, else an error."""
    up, text = event
    return Say('info', text) if up else Say('error', f'{text}; retrying')


def startup_text(values):
    """bridge_node's start-up log line for checked BRIDGE values."""
    v = values
    return (f'bridge on {"no port (dry run)" if v["dry_run"] else v["port"]} at {v["baudrate"]} bit/s: ack timeout '
            f'{v["ack_timeout"]} s x {1 + v["max_retries"]} attempts, watchdog {v["watchdog_period"]} s (stop sent '
            f'{v["watchdog_lead"]} s early), on-times [{v["on_time_min"]}, {v["on_time_max"]}] s'
            f'{" clamped" if v["clamp_to_range"] else ""}')


def release_reply(was_latched):
    """(success, message) of the e-stop release service."""
    return True, 'e-stop released: commands are forwarded again' if was_latched else 'e-stop was not latched'


def shutdown_report(out):
    """(confirmed, Say) of bridge_node's shutdown stop's Outcome (None: none in time): an ERROR unless the robot
    acknowledged it (or a dry run); the node then exits non-zero."""
    if out is None or out.result == FAILED:
        return False, Say('error', f'shutdown stop not confirmed: {out.detail if out else "no outcome in time"}; '
                                   'the robot may still be running')
    return True, Say('info', f'shutdown stop seq {out.seq} {out.result}')


def sent_values(o, ros_ns):
    """The fish/coil_sent values of Outcome o; ros_ns(t) turns a monotonic time into a ROS stamp (ns or '')."""
    return {
        'seq': o.seq, 'kind': o.kind, 'result': o.result, 'detail': o.detail,
        'left_on_time_s': '' if o.left_ms is None else f'{protocol.on_time_s(o.left_ms):.3f}',
        'right_on_time_s': '' if o.right_ms is None else f'{protocol.on_time_s(o.right_ms):.3f}',
        'stop_reason': o.reason,
        'robot_status': '' if o.robot_status is None else protocol.status_name(o.robot_status),
        'attempts': o.attempts,
        'rtt_ms': '' if o.rtt_s is None else f'{o.rtt_s * 1e3:.3f}',
        'submitted_ns': ros_ns(o.submitted_at), 'first_sent_ns': ros_ns(o.first_sent_at),
        'sent_ns': ros_ns(o.sent_at), 'acked_ns': ros_ns(o.acked_at),
    }


def link_status(stats, dry_run, port_error):
    """(level, message) of the link: 'OK' | 'WARN' | 'ERROR'; stats as SerialLink.stats()."""
    if dry_run:
        return 'OK', 'dry run: no port'
    if not stats['connected']:
        return 'ERROR', f'disconnected: {port_error}'
    if stats['estop_latched']:
        return 'WARN', 'connected, e-stop latched'
    return 'OK', 'connected'


def outcome_report(o):
    """How bridge_node logs Outcome o: (log level 'error' | 'info' | 'debug', text, failed). A failed outcome
    also gets an ERROR status, except a watchdog stop superseded by a command (the controller came back)."""
    what = f'{o.kind} seq {o.seq}' + (f' [{o.left_ms}, {o.right_ms}] ms' if o.kind == 'command' else f' ({o.reason})')
    benign = o.kind == 'stop' and o.detail.startswith('superseded')
    if o.result == FAILED and not benign:
        return 'error', f'{what} failed: {o.detail}', True
    if o.kind == 'stop' or o.result == DRY_RUN:
        return 'info', f'{what} {o.result} ({o.detail})', False
    return 'debug', f'{what} acked after {o.attempts} attempt(s)', False


def estop_reply(seq, out):
    """(success, message) of the e-stop service for stop seq and its Outcome (None: none yet)."""
    if out is None:
        return False, f'stop seq {seq} sent, no outcome yet; commands refused until fish/estop_release'
    return out.result in (ACKED, DRY_RUN), (f'stop seq {seq} {out.result} ({out.detail}); commands refused until '
                                            'fish/estop_release')


def ros_stamps(mono_now, ros_now_ns):
    """t (monotonic s, or None) -> the ROS time then (ns, or '')."""
    return lambda t: '' if t is None else ros_now_ns - int(round((mono_now - t) * 1e9))
