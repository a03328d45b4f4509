"""The robot-side emulator without the bridge: firmware rules, seeded faults, the pty endpoint
(unplug / replug seen through pyserial), the TCP endpoint, and the plant driver."""

import math
import os
import threading
import time

import pytest
import serial

from fish_bridge import protocol
from fish_bridge.protocol import Ack, AckStatus, Command, Receiver, Stop
from fish_emulation.emulator import DRIVER, Faults, Firmware, PlantDriver, RobotEmulator, check_link_path, plant_driver
from fish_fdm_sim.plant import Plant, PlantParams


def test_firmware_decides_first_executes_once_and_acks_retries_as_duplicates():
    ran, stopped = [], []
    fw = Firmware(max_on_time_ms=1500, on_command=lambda b, d, t: ran.append((b, d, t)),
                  on_stop=lambda t: stopped.append(t))
    ack, work = fw.handle(Command(1, 500, 300), 0.0)
    assert ack == Ack(1, AckStatus.OK) and ran == []                         # decided; nothing run yet
    work()
    assert ran == [(500, 300, 0.0)]                                          # with its receipt time
    assert fw.handle(Command(1, 500, 300), 0.1) == (Ack(1, AckStatus.DUPLICATE), None)
    ack, work = fw.handle(Command(2, 500, 300), 0.2)                       # same on-times, new seq: runs
    assert ack == Ack(2, AckStatus.OK)
    work()
    assert fw.handle(Command(3, 1501, 300), 0.3) == (Ack(3, AckStatus.OUT_OF_RANGE), None)
    ack, work = fw.handle(Stop(4), 0.4)
    assert ack == Ack(4, AckStatus.OK)
    work()
    assert fw.handle(Stop(4), 0.5) == (Ack(4, AckStatus.DUPLICATE), None)
    assert fw.handle(Ack(5, 0), 0.6) == (None, None)
    assert ran == [(500, 300, 0.0), (500, 300, 0.2)] and stopped == [0.4]
    assert Firmware.refuse(protocol.VersionError('v2', 9)) == Ack(9, AckStatus.BAD_VERSION)


def test_faults_are_seeded_and_near_their_rates():
    a, b = Faults(drop=0.1, corrupt=0.05, delay=0.2, delay_max_s=0.1, seed=4), Faults(drop=0.1, corrupt=0.05,
                                                                                       delay=0.2, delay_max_s=0.1,
                                                                                       seed=4)
    fa = [a.fate('tx') for _ in range(5000)]
    assert fa == [b.fate('tx') for _ in range(5000)]
    drops = sum(f == 'drop' for f, _ in fa) / len(fa)
    corrupt = sum(f == 'corrupt' for f, _ in fa) / len(fa)
    delayed = sum(d > 0 for _, d in fa) / len(fa)
    assert 0.08 < drops < 0.12 and 0.03 < corrupt < 0.06 and 0.17 < delayed < 0.23
    assert all(f == 'pass' and d == 0 for f, d in (Faults(seed=1).fate('rx') for _ in range(100)))
    with pytest.raises(ValueError):
        Faults(drop=1.5)


def read_acks(port, receiver, n, timeout=10.0):
    got, end = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < end:
        got += receiver.feed(port.read(64))
    return got


def test_pty_endpoint_acks_and_unplugs_like_a_dongle(tmp_path):
    link = str(tmp_path / 'robot')
    with RobotEmulator(link) as emu:
        port = serial.serial_for_url(link, timeout=0.05)
        rx = Receiver()
        port.write(b'\x13\x37garbage' + protocol.encode(Command(7, 400, 500)) + protocol.encode(Stop(8)))
        assert read_acks(port, rx, 2) == [Ack(7, AckStatus.OK), Ack(8, AckStatus.OK)]
        assert [(s, b, d) for _, s, b, d in emu.executed()] == [(7, 400, 500)]
        assert [s for _, s in emu.stops()] == [8]
        emu.unplug()
        assert not os.path.lexists(link)
        with pytest.raises(serial.SerialException):       # EIO / no data: the other end is gone
            port.read(10)
        with pytest.raises(serial.SerialException, match='write failed'):
            port.write(protocol.encode(Command(9, 1, 1)))
        port.close()
        with pytest.raises(serial.SerialException, match='No such file'):
            serial.serial_for_url(link)
        emu.replug()
        port = serial.serial_for_url(link, timeout=0.05)
        port.write(protocol.encode(Command(10, 200, 200)))
        assert read_acks(port, Receiver(), 1) == [Ack(10, AckStatus.OK)]
        port.close()
    assert not os.path.lexists(link)


def _file(path):
    path.write_text('the lab notes\n')


def _folder(path):
    path.mkdir()
    (path / 'inside.txt').write_text('kept\n')


def _link_to_file(path):
    (path.parent / 'target.txt').write_text('the lab notes\n')
    path.symlink_to(path.parent / 'target.txt')


# (what is at link_path before the emulator starts, words of the refusal (None: taken, the link replaced))
LINK_PATHS = [
    ('a regular file', _file, 'is a regular file: the emulator replaces only a symlink to a pty'),
    ('an empty file', lambda p: p.write_bytes(b''), 'is a regular file'),
    ('a folder', _folder, 'is a directory'),
    ('a fifo', lambda p: os.mkfifo(p), 'is a device or special file'),
    ('a symlink to a regular file', _link_to_file, 'is a symlink to'),
    ('a symlink to /dev/null', lambda p: p.symlink_to('/dev/null'), 'is a symlink to /dev/null, not to a pty'),
    ('a dangling symlink elsewhere', lambda p: p.symlink_to('/nonexistent/robot'), 'not to a pty'),
    ('a relative symlink to a pts name', lambda p: p.symlink_to('pts/3'), 'not to a pty'),
    ('a stale pty link (killed emulator)', lambda p: p.symlink_to('/dev/pts/99999'), None),
    ('nothing', lambda p: None, None),
]


def _snapshot(path):
    """What is at path (and under it), to tell that a refusal left it as it was."""
    if os.path.islink(path):
        return ('link', os.readlink(path), _snapshot(os.path.realpath(path)) if os.path.exists(path) else None)
    if os.path.isdir(path):
        return ('dir', sorted((n, _snapshot(os.path.join(path, n))) for n in os.listdir(path)))
    if os.path.isfile(path):
        return ('file', open(path, 'rb').read())
    return ('other', os.path.exists(path))


@pytest.mark.parametrize('what, make, words', LINK_PATHS, ids=[c[0] for c in LINK_PATHS])
def test_link_path_is_refused_unless_nothing_or_a_pty_link_is_there(tmp_path, what, make, words):
    link = tmp_path / 'robot'
    make(link)
    before = _snapshot(str(link))
    if words is not None:
        with pytest.raises(ValueError) as e:
            check_link_path(str(link))
        assert str(e.value).startswith(f'link_path {str(link)!r}') and words in str(e.value), str(e.value)
        with pytest.raises(ValueError, match='link_path'):
            RobotEmulator(str(link)).start()
        assert _snapshot(str(link)) == before                    # left exactly as it was
        return
    check_link_path(str(link))
    with RobotEmulator(str(link)) as emu:
        assert os.readlink(link) == emu.link_target and emu.link_target.startswith('/dev/pts/')
        port = serial.serial_for_url(str(link), timeout=0.05)
        port.write(protocol.encode(Command(1, 200, 200)))
        assert read_acks(port, Receiver(), 1) == [Ack(1, AckStatus.OK)]
        port.close()
    assert not os.path.lexists(link)                              # its own link, removed on exit
    assert [p.name for p in tmp_path.iterdir()] == []             # and no temporary link left behind


@pytest.mark.parametrize('path, words', [('', 'empty; give the path of the link'),
                                         ('{tmp}/missing/robot', 'missing does not exist'),
                                         ('{tmp}/file.txt/robot', 'file.txt is not a folder')])
def test_link_path_needs_a_folder(tmp_path, path, words):
    (tmp_path / 'file.txt').write_text('x\n')
    with pytest.raises(ValueError, match='link_path') as e:
        check_link_path(path.replace('{tmp}', str(tmp_path)))
    assert words in str(e.value)


def test_the_emulator_removes_only_its_own_link(tmp_path):
    link = tmp_path / 'robot'
    emu = RobotEmulator(str(link)).start()
    link.unlink()
    link.write_text('a file someone put there meanwhile\n')
    emu.close()                                                    # not its link any more: left alone
    assert link.read_text() == 'a file someone put there meanwhile\n'
    link.unlink()
    with RobotEmulator(str(link)) as emu:
        emu.unplug()
        assert not os.path.lexists(link)
        link.write_text('taken while unplugged\n')
        with pytest.raises(ValueError, match='is a regular file'):
            emu.replug()                                           # raised in the caller, the I/O thread lives
        assert link.read_text() == 'taken while unplugged\n' and emu.thread.is_alive()
        link.unlink()
        emu.replug()
        assert os.readlink(link) == emu.link_target
    assert not os.path.lexists(link)


def test_reply_answers_in_place_of_the_firmware_and_none_restores_it(tmp_path):
    link = str(tmp_path / 'robot')
    with RobotEmulator(link) as emu:
        port = serial.serial_for_url(link, timeout=0.05)
        emu.reply = lambda ack: protocol.encode(Ack(ack.seq, 99)) * 2
        port.write(protocol.encode(Command(1, 300, 300)))
        assert read_acks(port, Receiver(), 2) == [Ack(1, 99)] * 2
        emu.reply = lambda ack: protocol.raw_frame(protocol.PROTOCOL_VERSION, protocol.FrameType.ACK, ack.seq, b'')
        port.write(protocol.encode(Command(2, 300, 300)))
        (got,) = read_acks(port, Receiver(), 1)
        assert got == protocol.Unreadable(2, 'length', 'ACK payload of 0 bytes, expected 1')
        emu.reply = lambda ack: b''                      # nothing at all
        port.write(protocol.encode(Command(3, 300, 300)))
        assert read_acks(port, Receiver(), 1, timeout=0.3) == []
        emu.reply = None
        port.write(protocol.encode(Command(4, 300, 300)))
        assert read_acks(port, Receiver(), 1) == [Ack(4, AckStatus.OK)]
        port.close()
    # the firmware still decided (and ran) each command; only its answers were replaced
    assert [s for _, s, _, _ in emu.executed()] == [1, 2, 3, 4] and emu.count('ack_replaced') == 3


def test_faults_on_the_pty_drop_corrupt_and_delay(tmp_path):
    link = str(tmp_path / 'robot')
    for faults, what in ((Faults(drop=1.0), 'dropped'), (Faults(corrupt=1.0, seed=3), 'corrupted')):
        with RobotEmulator(link, faults) as emu:
            port = serial.serial_for_url(link, timeout=0.05)
            port.write(protocol.encode(Command(1, 400, 400)))
            assert emu.wait_for(lambda: emu.count(what) == 1, 10), emu.snapshot()
            assert emu.executed() == [] and emu.count('ack_sent') == 0 and emu.work_pending() == 0
            assert read_acks(port, Receiver(), 1, timeout=0.1) == []
            port.close()
    with RobotEmulator(link, Faults(delay=1.0, delay_min_s=0.2, delay_max_s=0.2)) as emu:
        port = serial.serial_for_url(link, timeout=0.05)
        t0 = time.monotonic()
        port.write(protocol.encode(Command(1, 400, 400)))
        assert read_acks(port, Receiver(), 1) == [Ack(1, AckStatus.OK)]
        assert time.monotonic() - t0 >= 0.2
        port.close()


def test_tcp_endpoint_on_loopback():
    with RobotEmulator(tcp_port=0) as emu:
        assert emu.url.startswith('socket://127.0.0.1:')
        port = serial.serial_for_url(emu.url, timeout=0.05)
        port.write(protocol.encode(Command(3, 250, 650)))
        assert read_acks(port, Receiver(), 1) == [Ack(3, AckStatus.OK)]
        port.close()
        assert [(s, b, d) for _, s, b, d in emu.executed()] == [(3, 250, 650)]


def plant():
    return Plant(PlantParams().noiseless(), seed=0)


NAN, INF = float('nan'), float('inf')
# robot_emulator's plant start (initial_pose, initial_twist), both sides of each wall (fdm_sim_node's rule,
# fish_fdm_sim.walls.validate_start: the centre stays 0.025 m from the walls of the 0.6 m tank); None: taken
PLANT_STARTS = [
    ('the default', [0.10, 0.45, 0.0], [0.0, 0.0, 0.0], None),
    ('on the low wall', [0.025, 0.025, 0.0], [0.0, 0.0, 0.0], None),
    ('past the low wall', [0.0249, 0.3, 0.0], [0.0, 0.0, 0.0],
     'initial_pose [0.0249, 0.3, 0.0]: start position x = 0.0249 m is outside [0.025, 0.575] m'),
    ('on the high wall', [0.575, 0.575, 3.0], [0.0, 0.0, 0.0], None),
    ('past the high wall', [0.3, 0.5751, 0.0], [0.0, 0.0, 0.0],
     'initial_pose [0.3, 0.5751, 0.0]: start position y = 0.5751 m is outside'),
    ('far outside (9, 9)', [9.0, 9.0, 0.0], [0.0, 0.0, 0.0], 'initial_pose [9.0, 9.0, 0.0]: start position x = 9.0 m'),
    ('NaN x', [NAN, 0.3, 0.0], [0.0, 0.0, 0.0], 'initial_pose must be finite'),
    ('infinite yaw', [0.3, 0.3, INF], [0.0, 0.0, 0.0], 'initial_pose must be finite'),
    ('a fast start', [0.3, 0.3, 0.0], [0.5, 0.1, 0.0], 'initial_twist [0.5, 0.1, 0.0]: start twist'),
    ('a start at max_speed', [0.3, 0.3, 0.0], [0.5, 0.0, 0.0], None),
    ('NaN twist', [0.3, 0.3, 0.0], [0.0, NAN, 0.0], 'initial_twist must be finite'),
]


@pytest.mark.parametrize('case, pose, twist, words', PLANT_STARTS, ids=[c[0] for c in PLANT_STARTS])
def test_the_plant_start_is_checked_like_fdm_sim_nodes(case, pose, twist, words):
    if words is None:
        d = plant_driver(DRIVER.check({'initial_pose': pose, 'initial_twist': twist}))
        assert d.true_pose == pytest.approx(tuple(pose))
        return
    with pytest.raises(ValueError) as e:
        plant_driver(DRIVER.check({'initial_pose': pose, 'initial_twist': twist}))
    assert words in str(e.value), str(e.value)
    assert plant_driver(DRIVER.check({'plant': False, 'initial_pose': [0.3, 0.3, 0.0]})) is None


def test_plant_driver_reports_a_step_when_it_ends():
    drv = PlantDriver(plant(), (0.1, 0.3, 0.0))
    drv.command(0.5, 0.5, now=100.0)
    assert drv.poll(100.5) == [] and drv.busy
    (step,) = drv.poll(102.0)
    expected = plant()
    expected.reset((0.1, 0.3, 0.0))
    full = expected.step(0.5, 0.5)
    assert step.duration_s == pytest.approx(full.duration_s) and step.end_at == pytest.approx(100.0 + full.duration_s)
    assert step.true_pose == pytest.approx(tuple(full.pose)) and step.true_pose[0] > 0.1   # swam forward
    assert not step.stopped and not drv.busy


def test_plant_driver_queues_and_stop_cuts_the_step_short():
    drv = PlantDriver(plant(), (0.1, 0.3, 0.0))
    drv.command(0.9, 0.9, now=0.0)
    drv.command(0.9, 0.9, now=0.1)                 # queued behind the first
    drv.stop(now=0.5)
    (step,) = drv.poll(0.5)
    assert step.stopped and step.duration_s == pytest.approx(0.5)
    assert step.left_s == pytest.approx(0.5 - PlantParams().link_delay_s) and step.right_s == 0.0
    assert drv.poll(10.0) == [] and not drv.busy   # the queued command was dropped by the stop
    whole = plant()
    whole.reset((0.1, 0.3, 0.0))
    assert whole.step(0.9, 0.9).pose[0] > step.true_pose[0] > 0.1


# --- the ACK goes out on receipt; the robot's work follows on the firmware thread ----------------
def test_acks_leave_before_the_firmware_work_and_never_wait_for_it(tmp_path):
    link = str(tmp_path / 'robot')
    started, release, ran = threading.Event(), threading.Event(), []

    def on_command(left_ms, right_ms, now):
        started.set()
        assert release.wait(30)                    # the work of command 1 blocks until the test lets it go
        ran.append(('command', left_ms, right_ms))

    fw = Firmware(on_command=on_command, on_stop=lambda now: ran.append(('stop',)))
    try:
        with RobotEmulator(link, firmware=fw) as emu:
            port = serial.serial_for_url(link, timeout=0.05)
            rx = Receiver()
            port.write(protocol.encode(Command(1, 400, 500)))
            assert read_acks(port, rx, 1) == [Ack(1, AckStatus.OK)]
            assert started.wait(10)                # its work is running now and cannot finish ...
            port.write(protocol.encode(Stop(2)) + protocol.encode(Command(3, 200, 200)))
            assert read_acks(port, rx, 2) == [Ack(2, AckStatus.OK), Ack(3, AckStatus.OK)]   # ... yet ACKs flow
            assert ran == [] and emu.work_pending() == 3
            release.set()
            assert emu.wait_for(lambda: emu.work_pending() == 0, 10)
            port.close()
    finally:
        release.set()
    assert ran == [('command', 400, 500), ('stop',), ('command', 200, 200)]     # in the order received
    assert emu.error is None


def gated_plant(calls, gate=None, entered=None):
    """A noiseless Plant that logs its coasts and steps; with gate, each coast waits until it is set."""
    class GatedPlant(Plant):
        def coast(self, duration_s, sample_period_s=None):
            calls.append(('coast', duration_s))
            if entered is not None:
                entered.set()
            if gate is not None:
                assert gate.wait(30)
            return super().coast(duration_s, sample_period_s)

        def step(self, left_on_time_s, right_on_time_s, sample_period_s=None):
            calls.append(('step', left_on_time_s, right_on_time_s))
            return super().step(left_on_time_s, right_on_time_s, sample_period_s)

    return GatedPlant(PlantParams().noiseless(), seed=0)


def test_after_a_long_idle_gap_the_ack_does_not_wait_for_the_plant_to_coast_it(tmp_path):
    link = str(tmp_path / 'robot')
    now = [1000.0]                                 # the emulator's clock: 60 s pass without waiting
    calls, gate, entered = [], threading.Event(), threading.Event()
    drv = PlantDriver(gated_plant(calls, gate, entered), (0.1, 0.3, 0.0))
    fw = Firmware(on_command=lambda b, d, t: drv.command(protocol.on_time_s(b), protocol.on_time_s(d), t),
                  on_stop=drv.stop)
    drv.poll(now[0])
    now[0] += 60.0                                 # idle, and no poll: the command has all 60 s to coast
    try:
        with RobotEmulator(link, firmware=fw, clock=lambda: now[0]) as emu:
            port = serial.serial_for_url(link, timeout=0.05)
            rx = Receiver()
            port.write(protocol.encode(Command(1, 300, 300)))
            assert read_acks(port, rx, 1) == [Ack(1, AckStatus.OK)]
            assert entered.wait(10)                # coasting the gap, held there by the gate
            assert calls == [('coast', pytest.approx(60.0))]
            port.write(protocol.encode(Command(2, 200, 400)))
            assert read_acks(port, rx, 1) == [Ack(2, AckStatus.OK)]   # not held up by the coast either
            gate.set()
            assert emu.wait_for(lambda: emu.work_pending() == 0, 30)
            port.close()
    finally:
        gate.set()
    first, second = drv.poll(now[0] + 10.0)
    assert first.started_at == 1060.0 and (first.left_s, first.right_s) == (0.3, 0.3)
    assert second.started_at == first.end_at and (second.left_s, second.right_s) == (0.2, 0.4)
    assert emu.error is None


def test_polls_coast_the_idle_time_so_a_command_coasts_only_the_last_ms():
    calls = []
    drv = PlantDriver(gated_plant(calls), (0.1, 0.3, 0.0))
    dt = PlantParams().dt_s
    for k in range(121):                           # 6 s idle, a poll every 50 ms
        drv.poll(k * 0.05)
    coasts = [d for what, d, *_ in calls]
    assert all(what == 'coast' for what, *_ in calls) and len(coasts) > 100
    assert all(math.isclose(d / dt, round(d / dt), abs_tol=1e-6) for d in coasts)   # whole substeps
    assert 6.0 - 2 * dt - 1e-9 < sum(coasts) <= 6.0 - dt + 1e-9       # one or two substeps left behind
    calls.clear()
    drv.command(0.3, 0.3, 6.0 + 0.03)
    (what, last), step = calls
    assert what == 'coast' and 0.03 + dt - 1e-9 <= last < 0.03 + 2 * dt + 1e-9
    assert step == ('step', 0.3, 0.3)


def test_coasting_in_pieces_leaves_the_physics_unchanged():
    start = (0.1, 0.3, 0.0)
    ref = plant()                                  # by hand: a step, one coast over the whole gap, a step
    ref.reset(start)
    first = ref.step(0.5, 0.5)
    ref.coast(3.0 - first.duration_s)
    second = ref.step(0.3, 0.7)
    for polls in (0, 600):                         # no poll in the gap, or one every 5 ms
        drv = PlantDriver(plant(), start)
        drv.command(0.5, 0.5, 0.0)
        done = [s for k in range(polls) for s in drv.poll(k * 0.005)]
        drv.command(0.3, 0.7, 3.0)
        done += drv.poll(10.0)
        assert [s.started_at for s in done] == [0.0, 3.0]
        assert done[0].true_pose == pytest.approx(tuple(first.pose), abs=1e-12)
        assert done[1].true_pose == pytest.approx(tuple(second.pose), abs=1e-9)
        assert done[1].true_twist == pytest.approx(tuple(second.twist), abs=1e-9)
        assert done[1].true_pose[0] > done[0].true_pose[0] > start[0]


def test_a_command_received_after_a_step_ended_starts_when_received():
    drv = PlantDriver(plant(), (0.1, 0.3, 0.0))
    drv.command(0.2, 0.2, now=0.0)                 # ends at 0.42 s; no poll before the next command
    drv.command(0.2, 0.2, now=1.0)
    assert [s.started_at for s in drv.poll(5.0)] == [0.0, 1.0]
