"""The robot side of the radio link, emulated: firmware protocol handling, fault injection, a pty
(or 127.0.0.1 TCP) endpoint that can be unplugged and replugged, and a driver for the reference
plant so the bridge can take part in closed-loop runs. No ROS here (robot_emulator.py is the node).

    emu = RobotEmulator('/tmp/robot', Faults(drop=0.1, seed=1))   # bridge_node port: /tmp/robot
    emu.start(); ...; emu.unplug(); emu.replug(); ...; emu.close()

The bridge opens `link_path`, a symlink to the slave side of a pty pair whose master the
emulator holds (like a USB dongle's /dev/ttyUSB0 or /dev/serial/by-id/... link). unplug() closes
the pty and removes the symlink, so the bridge's pyserial reads and writes fail with EIO and
reopening fails with ENOENT, as when a dongle is pulled; replug() makes a new pty and points the
symlink at it.

Two threads: the I/O thread reads frames, lets the firmware decide and writes each ACK at once;
the firmware thread then runs what the accepted frames ask for (on_command / on_stop, in order of
receipt, each with its receipt time), so no ACK ever waits for the robot's reaction to a frame.
"""

import collections
import copy
import functools
import itertools
import math
import os
import random
import re
import select
import socket
import threading
import time
import traceback
import tty
from dataclasses import dataclass

from fish_bridge import protocol
from fish_bridge.protocol import Ack, AckStatus, Command, Stop
from fish_core.limits import FIRMWARE_ON_TIME_MAX_MS, FIRMWARE_ON_TIME_MAX_S
from fish_core.schema import Param, Schema
from fish_fdm_sim.walls import PLANT_START, validate_start

# robot_emulator's parameters: the firmware and its link, then the plant it swims (PlantDriver)
EMULATOR = Schema('robot emulator', [
    Param('link_path', '/tmp/fish_robot', 'path of the pty symlink bridge_node opens as its port (created here, '
          'removed on exit); give bridge_node this as port. Nothing may be there but a symlink to a pty (/dev/pts/N, '
          'e.g. left by a killed emulator): a file, folder, device or other link is refused, never replaced',
          unit='path', read_only=True),
    Param('max_on_time', FIRMWARE_ON_TIME_MAX_S, 'firmware limit: longer on-times get ACK OUT_OF_RANGE (lower it to '
          'emulate a stricter robot)', unit='s', lo=0.0, hi=FIRMWARE_ON_TIME_MAX_S, read_only=True),
    Param('drop_rate', 0.0, 'probability that a frame is lost, each frame, each direction', lo=0.0, hi=1.0,
          read_only=True),
    Param('corrupt_rate', 0.0, 'probability that a frame gets one bit flipped, each frame, each direction',
          lo=0.0, hi=1.0, read_only=True),
    Param('delay_rate', 0.0, 'probability that an ACK is delayed by delay_min ... delay_max', lo=0.0, hi=1.0,
          read_only=True),
    Param('delay_min', 0.0, 'shortest ACK delay (uniform)', unit='s', lo=0.0, hi=60.0, read_only=True),
    Param('delay_max', 0.0, 'longest ACK delay', unit='s', lo=0.0, hi=60.0, read_only=True),
    Param('fault_seed', 0, 'seed of the fault injection', lo=0, hi=2**31 - 1, read_only=True),
])
DRIVER = Schema('emulated plant', [
    Param('plant', True, 'run accepted commands on the reference plant in wall-clock time and publish its state',
          read_only=True),
    *PLANT_START,
    Param('idle_publish_period', 1.0, 'while no step runs, re-publish the last odometry this often: with its stamp '
          'after a step, with the current time before the first (the robot is at rest)', unit='s', lo=0.05, hi=60.0,
          read_only=True),
    Param('publish_odom', True, "publish the plant's measured state on fish/odom at each step's end; false when a "
          "camera and tracker_node measure it instead", read_only=True),
    Param('truth_rate', 0.0, 'publish the true state on fish/ground_truth at this rate, on a fixed grid of capture '
          "times (e.g. 30 for camera_emulator); 0: at each step's end only", unit='Hz', lo=0.0, hi=1000.0,
          read_only=True),
])


PTY_TARGET = re.compile(r'/dev/pts/[0-9]+')     # what a pty slave is called: the only link the emulator replaces


def check_link_path(path):
    """ValueError unless `path` can be the emulator's link: a path in a folder that exists where nothing is, or
    only a symlink to a pty (/dev/pts/N: left by an emulator that was killed, so it never removed it). A regular
    file, a folder, a device, a fifo or a symlink to anything else is refused: the emulator would replace it with
    its link, and remove that on exit, destroying what was there."""
    if not path.strip():
        raise ValueError(f'link_path {path!r}: empty; give the path of the link bridge_node opens as its port, '
                         'e.g. /tmp/fish_robot')
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ValueError(f'link_path {path!r}: folder {folder} ' + ('is not a folder' if os.path.lexists(folder)
                                                                    else 'does not exist'))
    if not os.path.lexists(path):
        return
    keep = 'the emulator replaces only a symlink to a pty; give a path where nothing is, or remove it yourself'
    if os.path.islink(path):
        target = os.readlink(path)
        if not PTY_TARGET.fullmatch(target):
            raise ValueError(f'link_path {path!r} is a symlink to {target}, not to a pty (/dev/pts/N): {keep}')
        return
    what = ('a directory' if os.path.isdir(path) else 'a regular file' if os.path.isfile(path)
            else 'a device or special file')
    raise ValueError(f'link_path {path!r} is {what}: {keep}')


def faults(values):
    """The Faults of checked EMULATOR values; ValueError when delay_min > delay_max."""
    if values['delay_min'] > values['delay_max']:
        raise ValueError(f'delay_min {values["delay_min"]} s > delay_max {values["delay_max"]} s')
    return Faults(drop=values['drop_rate'], corrupt=values['corrupt_rate'], delay=values['delay_rate'],
                  delay_min_s=values['delay_min'], delay_max_s=values['delay_max'], seed=values['fault_seed'])


def check_plant_start(values):
    """ValueError, naming the parameter, unless checked DRIVER values start the plant where fdm_sim_node would
    (fish_fdm_sim.walls.validate_start: finite, the centre inside the walls, the twist within the odometry
    rules); nothing to check with plant: false."""
    if not values['plant']:
        return
    for name, twist in (('initial_pose', (0.0, 0.0, 0.0)), ('initial_twist', values['initial_twist'])):
        try:
            validate_start(values['initial_pose'], twist)
        except ValueError as e:
            raise ValueError(f'{name} {list(values[name])}: {e}') from None


def plant_driver(values):
    """The PlantDriver of checked DRIVER values (the reference plant), or None with plant: false; ValueError when
    the start cannot be (check_plant_start)."""
    check_plant_start(values)
    if not values['plant']:
        return None
    from fish_fdm_sim.plant import Plant, PlantParams
    rate = values['truth_rate']
    return PlantDriver(Plant(PlantParams(), seed=values['seed']), values['initial_pose'], values['initial_twist'],
                       sample_period_s=1.0 / rate if rate > 0 else None)


# --- firmware --------------------------------------------------------------------------------
class Firmware:
    """Protocol handling of the robot's firmware: ACK every valid frame on receipt, run each command once.

    A frame with the same type, seq and payload as the last one accepted is a retry (its ACK was
    lost or late): it is acknowledged DUPLICATE and not executed again. handle() only decides
    (cheap: OK, DUPLICATE, OUT_OF_RANGE); what an accepted frame asks for, on_command(left_ms,
    right_ms, now) or on_stop(now), comes back as work to run once the ACK is on its way, so the
    robot's reaction (e.g. a plant simulation) never holds up an ACK.
    """

    def __init__(self, max_on_time_ms=FIRMWARE_ON_TIME_MAX_MS, on_command=None, on_stop=None):
        self.max_on_time_ms = int(max_on_time_ms)
        self.on_command = on_command
        self.on_stop = on_stop
        self.last_accepted = None

    def handle(self, msg, now):
        """A decoded frame received at now -> (the Ack to send, the work to run after it).

        The Ack is None for frames that get none; the work is None or a callable without arguments:
        on_command or on_stop bound to the frame and its receipt time (the time the robot acts on).
        """
        if isinstance(msg, Command):
            key = ('command', msg.seq, msg.left_ms, msg.right_ms)
            if key == self.last_accepted:
                return Ack(msg.seq, AckStatus.DUPLICATE), None
            if msg.left_ms > self.max_on_time_ms or msg.right_ms > self.max_on_time_ms:
                return Ack(msg.seq, AckStatus.OUT_OF_RANGE), None
            self.last_accepted = key
            hook = self.on_command
            work = None if hook is None else functools.partial(hook, msg.left_ms, msg.right_ms, now)
            return Ack(msg.seq, AckStatus.OK), work
        if isinstance(msg, Stop):
            key = ('stop', msg.seq)
            if key == self.last_accepted:
                return Ack(msg.seq, AckStatus.DUPLICATE), None
            self.last_accepted = key
            hook = self.on_stop
            return Ack(msg.seq, AckStatus.OK), None if hook is None else functools.partial(hook, now)
        return None, None                               # an ACK sent to the robot: ignored

    @staticmethod
    def refuse(error):
        """The ACK for a frame with a valid CRC the firmware cannot take (other version, type)."""
        if isinstance(error, protocol.VersionError):
            return Ack(error.seq, AckStatus.BAD_VERSION)
        if isinstance(error, protocol.UnsupportedError):
            return Ack(error.seq, AckStatus.UNSUPPORTED)
        return None


# --- faults ----------------------------------------------------------------------------------
@dataclass
class Faults:
    """Seeded fault injection, decided frame by frame in each direction.

    drop and corrupt apply to every frame, independently, both to what the robot receives and to
    the ACKs it sends (a corrupted frame has one random bit flipped). delay applies to ACKs: with
    that probability an ACK leaves delay_min_s..delay_max_s (uniform) late.
    """

    drop: float = 0.0
    corrupt: float = 0.0
    delay: float = 0.0
    delay_min_s: float = 0.0
    delay_max_s: float = 0.0
    seed: int = 0

    def __post_init__(self):
        for name in ('drop', 'corrupt', 'delay'):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f'{name} probability must be in [0, 1], got {v}')
        if not 0.0 <= self.delay_min_s <= self.delay_max_s:
            raise ValueError(f'need 0 <= delay_min_s <= delay_max_s, got {self.delay_min_s}, {self.delay_max_s}')
        self.rng = random.Random(self.seed)

    def fate(self, direction):
        """('pass' | 'drop' | 'corrupt', delay_s); four draws per frame, whatever the outcome."""
        r_drop, r_corrupt, r_delay, r_amount = (self.rng.random() for _ in range(4))
        delay = 0.0
        if direction == 'tx' and r_delay < self.delay:
            delay = self.delay_min_s + r_amount * (self.delay_max_s - self.delay_min_s)
        if r_drop < self.drop:
            return 'drop', delay
        if r_corrupt < self.corrupt:
            return 'corrupt', delay
        return 'pass', delay

    def flip_bit(self, data):
        data = bytearray(data)
        i = self.rng.randrange(len(data))
        data[i] ^= 1 << self.rng.randrange(8)
        return bytes(data)


@dataclass(frozen=True)
class Event:
    """One thing the emulator saw or did, for tests and benchmarks (times on the emulator's clock)."""

    at: float
    what: str           # received: executed (accepted, its work runs after the ACK) duplicate refused
    #                     ignored dropped corrupted;
    #                     ACKs: ack_sent ack_dropped ack_corrupted write_failed
    kind: str           # command | stop | ack | ?
    seq: int | None
    left_ms: int | None = None
    right_ms: int | None = None
    status: int | None = None
    delay_s: float = 0.0


# --- the emulator ---------------------------------------------------------------------------
class RobotEmulator:
    """Firmware + faults on a pty (link_path) or a 127.0.0.1 TCP port (tcp_port, 0 = any free).

    clock (default time.monotonic) stamps receipt times, events and ACK delays; a test may pass its
    own. wait_for(predicate, timeout) blocks until predicate() holds, re-checked whenever an event
    is logged or a piece of the firmware's work is done; work_pending() counts the accepted frames
    whose work has not finished yet.

    reply, when set (any time, from any thread), answers in place of the firmware: reply(ack) gets each
    Ack the firmware would send and returns the bytes to write instead (b'' writes nothing), or None to
    send the ACK as usual (faults then apply). A test makes a robot that answers with an unknown status,
    a wrong length, another seq, garbage, twice ... with protocol.raw_frame().
    """

    def diagnostics(self):
        """(level 'OK' | 'WARN' | 'ERROR', message, values by name) of the emulator's state."""
        with self.lock:
            counts = {(what if kind in ('ack', '?') else f'{kind}_{what}'): n
                      for (what, kind), n in self.counts.items()}
        values = {'link_path': self.link_path, 'plugged': self.plugged, **counts}
        if self.error is not None:
            return 'ERROR', f'emulator thread failed: {self.error!r}', values
        return ('OK', 'plugged', values) if self.plugged else ('WARN', 'unplugged', values)

    def __init__(self, link_path=None, faults=None, firmware=None, tcp_port=None, clock=time.monotonic):
        if (link_path is None) == (tcp_port is None):
            raise ValueError('give exactly one of link_path (pty) or tcp_port (127.0.0.1)')
        self.link_path = link_path
        self.tcp_port = tcp_port
        self.faults = faults or Faults()
        self.firmware = firmware or Firmware()
        self.clock = clock
        self.reply = None                 # reply(ack) -> bytes in place of the ACK, or None (see above)
        self.events = []
        self.counts = collections.Counter()   # (what, kind) -> number, kept however long the run
        self.max_events = 200_000
        self.lock = threading.Lock()
        self.splitter = protocol.FrameSplitter()
        self.master = self.slave = None
        self.link_target = None           # the pty link_path points at, while this emulator's link is there
        self.listener = self.conn = None
        self.plugged = False
        self.delayed = []                 # (due, bytes)
        self.calls = []                   # (fn, done Event) to run on the I/O thread
        self.wake_r, self.wake_w = os.pipe()
        self.thread = None
        self.closing = False
        self.error = None                 # what stopped the I/O thread, or the firmware thread's first failure
        self.changed = threading.Condition()   # notified on every event logged and every work done
        self.work = collections.deque()   # what accepted frames ask for, run by the firmware thread
        self.work_queued = self.work_done = 0
        self.worker = None
        self.worker_closing = False

    # --- lifecycle ---------------------------------------------------------------------------
    def start(self):
        self._plug()
        self.worker = threading.Thread(target=self._work, name='robot-firmware', daemon=True)
        self.worker.start()
        self.thread = threading.Thread(target=self._run, name='robot-emulator', daemon=True)
        self.thread.start()
        return self

    def close(self):
        if self.thread is not None:
            self.closing = True
            os.write(self.wake_w, b'x')
            self.thread.join(timeout=5.0)
            self.thread = None
        if self.worker is not None:       # after the I/O thread: it queues no more; what is queued still runs
            with self.changed:
                self.worker_closing = True
                self.changed.notify_all()
            self.worker.join(timeout=5.0)
            self.worker = None
        self._unplug()
        for fd in (self.wake_r, self.wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self.wake_r = self.wake_w = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def url(self):
        """What to give bridge_node as its port parameter."""
        if self.link_path is not None:
            return self.link_path
        return f'socket://127.0.0.1:{self.tcp_port}'

    def unplug(self):
        """The dongle is pulled: the pty closes and its path disappears (TCP: the connection drops)."""
        self._call(self._unplug)

    def replug(self):
        """The dongle is back: a new pty behind the same path (TCP: listening again)."""
        self._call(self._plug)

    # --- what happened -------------------------------------------------------------------------
    def snapshot(self):
        with self.lock:
            return list(self.events)

    def executed(self):
        """[(at, seq, left_ms, right_ms)] of commands run, in order."""
        return [(e.at, e.seq, e.left_ms, e.right_ms) for e in self.snapshot() if e.what == 'executed'
                and e.kind == 'command']

    def stops(self):
        """[(at, seq)] of stops received and executed (retries of the same stop excluded)."""
        return [(e.at, e.seq) for e in self.snapshot() if e.what == 'executed' and e.kind == 'stop']

    def count(self, what, kind=None):
        return sum(1 for e in self.snapshot() if e.what == what and (kind is None or e.kind == kind))

    def work_pending(self):
        """Accepted frames whose work (on_command / on_stop) has not finished yet."""
        with self.changed:
            return self.work_queued - self.work_done

    def wait_for(self, predicate, timeout):
        """Block until predicate() holds or timeout s pass; returns its last value."""
        with self.changed:
            return self.changed.wait_for(predicate, timeout)

    # --- endpoint ------------------------------------------------------------------------------
    def _plug(self):
        if self.plugged:
            return
        if self.link_path is not None:
            check_link_path(self.link_path)         # nothing of anyone else's is replaced (nor after an unplug)
            master, slave = os.openpty()
            try:
                tty.setraw(slave)                   # no echo or line editing, as a serial port
                os.set_blocking(master, False)      # never stall on a full buffer: such writes are lost
                target = os.ttyname(slave)
                self._link(target)
            except BaseException:
                os.close(master)
                os.close(slave)
                raise
            self.master, self.slave, self.link_target = master, slave, target
        else:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind(('127.0.0.1', self.tcp_port))
            sock.listen(1)
            self.tcp_port = sock.getsockname()[1]
            self.listener = sock
        self.splitter.reset()
        self.plugged = True

    def _link(self, target):
        """Make link_path a symlink to target: created where nothing is; a stale pty link (check_link_path) is
        replaced atomically through a temporary link of a name nobody has."""
        try:
            os.symlink(target, self.link_path)
            return
        except FileExistsError:
            check_link_path(self.link_path)         # it appeared since the check: still only a pty link
        for i in itertools.count():
            tmp = f'{self.link_path}.{os.getpid()}.{i}.tmp'
            try:
                os.symlink(target, tmp)
                break
            except FileExistsError:
                continue
        os.replace(tmp, self.link_path)

    def _unplug(self):
        if not self.plugged:
            return
        self.plugged = False
        if self.link_path is not None:
            # only the link this emulator made: whatever has taken its place since is not its to remove
            try:
                if os.path.islink(self.link_path) and os.readlink(self.link_path) == self.link_target:
                    os.remove(self.link_path)
            except FileNotFoundError:
                pass
            self.link_target = None
        for attr in ('master', 'slave'):
            fd = getattr(self, attr)
            if fd is not None:
                os.close(fd)
                setattr(self, attr, None)
        for attr in ('conn', 'listener'):
            s = getattr(self, attr)
            if s is not None:
                s.close()
                setattr(self, attr, None)
        self.delayed.clear()

    def _call(self, fn):
        """Run fn on the I/O thread (now, when there is none); what it raises is raised here."""
        if self.thread is None:
            fn()
            return
        done, raised = threading.Event(), []
        with self.lock:
            self.calls.append((fn, done, raised))
        os.write(self.wake_w, b'x')
        if not done.wait(timeout=5.0):
            raise RuntimeError('robot emulator thread did not respond')
        if raised:
            raise raised[0]

    def _io_fd(self):
        if self.master is not None:
            return self.master
        if self.conn is not None:
            return self.conn.fileno()
        return None

    # --- the I/O thread ----------------------------------------------------------------------
    def _run(self):
        try:
            while not self.closing:
                now = self.clock()
                timeout = 0.2
                if self.delayed:
                    timeout = max(0.0, min(d for d, _ in self.delayed) - now)
                fds = [self.wake_r]
                io_fd = self._io_fd()
                if io_fd is not None:
                    fds.append(io_fd)
                if self.listener is not None and self.conn is None:
                    fds.append(self.listener.fileno())
                ready, _, _ = select.select(fds, [], [], timeout)
                if self.wake_r in ready:
                    os.read(self.wake_r, 1024)
                    with self.lock:
                        calls, self.calls = self.calls, []
                    for fn, done, raised in calls:
                        try:
                            fn()
                        except Exception as e:  # e.g. replug: link_path taken meanwhile; the caller gets it
                            raised.append(e)
                        done.set()
                    continue                        # the descriptors may have changed
                if self.listener is not None and self.listener.fileno() in ready:
                    self.conn, _ = self.listener.accept()
                    self.conn.setblocking(False)
                    self.splitter.reset()
                if io_fd is not None and io_fd in ready:
                    self._read(io_fd)
                self._send_due(self.clock())
        except Exception as e:  # keep the cause for the test or node that owns the emulator
            self.error = e
            raise

    def _read(self, fd):
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b''
        if not data:                                # TCP peer gone (a pty master keeps its slave open)
            if self.conn is not None:
                self.conn.close()
                self.conn = None
            return
        now = self.clock()
        for chunk in self.splitter.feed(data):
            self._receive(chunk, now)

    def _receive(self, chunk, now):
        fate, _ = self.faults.fate('rx')
        if fate == 'drop':
            self._log(Event(now, 'dropped', '?', None))
            return
        if fate == 'corrupt':
            chunk = self.faults.flip_bit(chunk)
        try:
            msg = protocol.decode_frame(chunk)
        except protocol.FrameError as e:
            ack = self.firmware.refuse(e)
            self._log(Event(now, 'refused' if ack else 'corrupted', '?', getattr(e, 'seq', None)))
            if ack is not None:
                self._send(ack, now)
            return
        with self.lock:
            ack, work = self.firmware.handle(msg, now)
        kind = 'command' if isinstance(msg, Command) else 'stop' if isinstance(msg, Stop) else 'ack'
        what = 'ignored' if ack is None else {AckStatus.OK: 'executed', AckStatus.DUPLICATE: 'duplicate'}.get(
            ack.status, 'refused')
        self._log(Event(now, what, kind, msg.seq, getattr(msg, 'left_ms', None), getattr(msg, 'right_ms', None),
                        None if ack is None else int(ack.status)))
        if ack is not None:
            self._send(ack, now)          # the ACK first (written now, or queued if delayed) ...
        if work is not None:              # ... then what the frame asks for, on the firmware thread
            with self.changed:
                self.work.append(work)
                self.work_queued += 1
                self.changed.notify_all()

    def _send(self, ack, now):
        reply = self.reply
        wire = None if reply is None else reply(ack)
        if wire is not None:
            self._log(Event(now, 'ack_replaced', 'ack', ack.seq, status=int(ack.status)))
            self._write(bytes(wire))
            return
        fate, delay = self.faults.fate('tx')
        wire = protocol.encode(ack)
        if fate == 'drop':
            self._log(Event(now, 'ack_dropped', 'ack', ack.seq, status=int(ack.status)))
            return
        if fate == 'corrupt':
            wire = wire[:1] + self.faults.flip_bit(wire[1:-1]) + wire[-1:]
        self._log(Event(now, 'ack_corrupted' if fate == 'corrupt' else 'ack_sent', 'ack', ack.seq,
                        status=int(ack.status), delay_s=delay))
        if delay > 0.0:
            self.delayed.append((now + delay, wire))
        else:
            self._write(wire)

    def _send_due(self, now):
        due = [w for d, w in self.delayed if d <= now]
        if due:
            self.delayed = [(d, w) for d, w in self.delayed if d > now]
            for wire in due:
                self._write(wire)

    def _write(self, wire):
        fd = self._io_fd()
        if fd is None:
            return
        try:
            os.write(fd, wire)
        except (BlockingIOError, OSError):
            self._log(Event(self.clock(), 'write_failed', 'ack', None))

    def _log(self, event):
        with self.lock:
            self.counts[(event.what, event.kind)] += 1
            self.events.append(event)
            if len(self.events) > self.max_events:
                del self.events[:len(self.events) - self.max_events]
        with self.changed:
            self.changed.notify_all()

    # --- the firmware thread -----------------------------------------------------------------
    def _work(self):
        while True:
            with self.changed:
                while not self.work and not self.worker_closing:
                    self.changed.wait()
                if not self.work:
                    return
                work = self.work.popleft()
            try:
                work()
            except Exception as e:  # keep the cause (the node reports it) and go on with the next frame
                if self.error is None:
                    self.error = e
                traceback.print_exc()
            with self.changed:
                self.work_done += 1
                self.changed.notify_all()


# --- the plant behind the firmware --------------------------------------------------------
@dataclass(frozen=True)
class StepDone:
    started_at: float
    end_at: float
    left_s: float
    right_s: float
    duration_s: float
    pose: tuple           # measured (x, y, yaw), tank frame
    twist: tuple          # measured body twist
    true_pose: tuple
    true_twist: tuple
    stopped: bool         # cut short by a stop


class PlantDriver:
    """Runs the firmware's commands on a Plant in wall-clock time (fish_fdm_sim's reference plant).

    A command starts a step at its receipt time now, or when the running step ends (commands
    queue); the step's motion is computed at once but reported by poll() only when its duration
    (link delay + b + d) has passed. A stop cuts the running step at the moment it arrives (the
    step is recomputed from a snapshot with the on-times truncated to the time elapsed) and drops
    queued commands. Between steps the robot coasts with both coils off, so plant time follows the
    wall clock: every call (poll() above all, called often) coasts the plant up to less than two
    integration substeps behind its now, so a command after a long idle gap has only those few ms
    left to coast and the cost of idling is spread over the polls. With sample_period_s the true
    state is also sampled on that grid of wall times (a camera's capture times); take them with
    take_samples(now).

    pose, twist (measured) and true_pose, true_twist hold the state at the end of the last step (at
    reset before the first). Thread-safe: command() and stop() are meant for the emulator's firmware
    thread, poll() for a timer; each call does its simulation under the driver's lock.
    """

    def __init__(self, plant, pose, twist=(0.0, 0.0, 0.0), sample_period_s=None):
        self.plant = plant
        self.lock = threading.Lock()
        measured = plant.reset(pose, twist)
        self.pose, self.twist = (tuple(float(v) for v in x) for x in measured)
        self.true_pose = tuple(float(v) for v in plant.state.pose())
        self.true_twist = tuple(float(v) for v in plant.state.twist())
        self.queue = []                   # (left_s, right_s, received at) not started yet
        self.running = None               # (started_at, left_s, right_s, snapshot, StepResult)
        self.done = []
        self.steps = 0
        self.sample_period_s = sample_period_s
        self.offset = None                # wall time of plant time 0 (set by the first call)
        self.simulated_until = None       # wall time the plant has been simulated to
        self.samples = []                 # (wall t, true pose, true twist), computed ahead of time

    @property
    def noise_std(self):
        """(pose std, twist std) of the plant's measurement noise, as fish/odom's covariance reports it."""
        p = self.plant.params
        return ((p.position_noise_m, p.position_noise_m, p.yaw_noise_rad),
                (p.velocity_noise_m_s, p.velocity_noise_m_s, p.yaw_rate_noise_rad_s))

    def command(self, left_s, right_s, now):
        with self.lock:
            self._clock(now)
            self.queue.append((float(left_s), float(right_s), now))
            self._advance(now)

    def stop(self, now):
        with self.lock:
            self._clock(now)
            self._advance(now)            # what ended before the stop is over; what was due has started
            self.queue.clear()
            if self.running is None:
                return
            started, left, right, snapshot, _ = self.running
            elapsed = max(0.0, now - started)
            delay = snapshot.params.link_delay_s
            cut_left = min(left, max(0.0, elapsed - delay))
            cut_right = min(right, max(0.0, elapsed - delay - left))
            self.plant = snapshot
            self.samples = [x for x in self.samples if x[0] <= started]
            self.running = (started, cut_left, cut_right, None, self._step(cut_left, cut_right, started))
            self._finish(started + elapsed, stopped=True)

    def poll(self, now):
        """Steps that have ended by now, oldest first (and the plant coasted up to about now)."""
        with self.lock:
            self._clock(now)
            self._advance(now)
            done, self.done = self.done, []
            return done

    def take_samples(self, now):
        """True-state samples whose wall time has come: [(t, pose (3,), twist (3,))], oldest first."""
        with self.lock:
            due = [x for x in self.samples if x[0] <= now]
            self.samples = [x for x in self.samples if x[0] > now]
            return due

    @property
    def busy(self):
        with self.lock:
            return self.running is not None or bool(self.queue)

    def _clock(self, now):
        if self.offset is None:
            self.offset = now - self.plant.time_s
            self.simulated_until = now

    def _advance(self, now):
        """Finish the steps that ended by now, start the queued commands that are due, coast the rest."""
        while True:
            if self.running is not None:
                started, *_, result = self.running
                if started + result.duration_s > now:
                    return
                self._finish(started + result.duration_s, stopped=False)
            elif self.queue and self.queue[0][2] <= now:
                left, right, received = self.queue.pop(0)
                # received before the plant's frontier only when a poll read its clock later but took the
                # lock first (a race of microseconds): the step starts at the frontier then
                start = max(received, self.simulated_until)
                self._coast(start - self.simulated_until)
                self._start(left, right, start)
            else:
                # whole substeps, and at least one left for the command that ends the coast: a coast shorter
                # than half a substep would let plant time pass without integrating it
                dt = self.plant.params.dt_s
                n = math.floor((now - self.simulated_until) / dt) - 1
                if n >= 1:
                    self._coast(n * dt)
                return

    def _keep(self, samples):
        if samples is not None:
            times, poses, twists = samples
            self.samples += [(self.offset + t, p, w) for t, p, w in zip(times, poses, twists)]

    def _coast(self, duration_s):
        if duration_s > 0.0:
            self._keep(self.plant.coast(duration_s, self.sample_period_s))
            self.simulated_until += duration_s

    def _step(self, left, right, started):
        result = self.plant.step(left, right, sample_period_s=self.sample_period_s)
        self._keep(result.samples)
        self.simulated_until = started + result.duration_s
        return result

    def _start(self, left, right, start):
        snapshot = copy.deepcopy(self.plant)
        self.running = (start, left, right, snapshot, self._step(left, right, start))

    def _finish(self, end_at, stopped):
        started, left, right, _, r = self.running
        self.running = None
        self.steps += 1
        self.pose = tuple(float(v) for v in r.measured_pose)
        self.twist = tuple(float(v) for v in r.measured_twist)
        self.true_pose = tuple(float(v) for v in r.pose)
        self.true_twist = tuple(float(v) for v in r.twist)
        self.done.append(StepDone(started, end_at, left, right, end_at - started, self.pose, self.twist,
                                  self.true_pose, self.true_twist, stopped))
