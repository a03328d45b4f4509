"""The robot-side emulator without the bridge: firmware rules, seeded faults, the pty endpoint
(unplug / replug seen through pyserial), the TCP endpoint, and the plant driver."""

import os
import time

import pytest
import serial

from fish_bridge import protocol
from fish_bridge.emulator import Faults, Firmware, PlantDriver, RobotEmulator
from fish_bridge.protocol import Ack, AckStatus, Command, Receiver, Stop
from fish_fdm_sim.plant import Plant, PlantParams


def test_firmware_executes_once_and_acks_retries_as_duplicates():
    ran, stopped = [], []
    fw = Firmware(max_on_time_ms=1500, on_command=lambda b, d, t: ran.append((b, d)),
                  on_stop=lambda t: stopped.append(t))
    assert fw.handle(Command(1, 500, 300), 0.0) == Ack(1, AckStatus.OK)
    assert fw.handle(Command(1, 500, 300), 0.1) == Ack(1, AckStatus.DUPLICATE)
    assert fw.handle(Command(2, 500, 300), 0.2) == Ack(2, AckStatus.OK)      # same on-times, new seq: runs
    assert fw.handle(Command(3, 1501, 300), 0.3) == Ack(3, AckStatus.OUT_OF_RANGE)
    assert fw.handle(Stop(4), 0.4) == Ack(4, AckStatus.OK)
    assert fw.handle(Stop(4), 0.5) == Ack(4, AckStatus.DUPLICATE)
    assert fw.handle(Ack(5, 0), 0.6) is None
    assert ran == [(500, 300), (500, 300)] and stopped == [0.4]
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


def read_acks(port, receiver, n, timeout=2.0):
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


def test_faults_on_the_pty_drop_corrupt_and_delay(tmp_path):
    link = str(tmp_path / 'robot')
    with RobotEmulator(link, Faults(drop=1.0)) as emu:
        port = serial.serial_for_url(link, timeout=0.05)
        port.write(protocol.encode(Command(1, 400, 400)))
        assert read_acks(port, Receiver(), 1, timeout=0.3) == []
        assert emu.executed() == [] and emu.count('dropped') == 1
        port.close()
    with RobotEmulator(link, Faults(corrupt=1.0, seed=3)) as emu:
        port = serial.serial_for_url(link, timeout=0.05)
        port.write(protocol.encode(Command(1, 400, 400)))
        assert read_acks(port, Receiver(), 1, timeout=0.3) == []
        assert emu.executed() == [] and emu.count('corrupted') == 1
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
