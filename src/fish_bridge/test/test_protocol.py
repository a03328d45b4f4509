"""The wire protocol byte for byte: CRC against its catalogue check value and a bitwise reference,
COBS against published vectors, frames against hand-built bytes, and resynchronisation after garbage."""

import random

import pytest

from fish_bridge import protocol
from fish_bridge.protocol import Ack, AckStatus, Command, Receiver, Stop


def crc_reference(data):
    """CRC-16/CCITT-FALSE bit by bit, straight from its definition (independent of binascii)."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def test_crc16_is_ccitt_false():
    assert protocol.crc16(b'123456789') == 0x29B1          # the catalogue's check value
    assert crc_reference(b'123456789') == 0x29B1
    rng = random.Random(1)
    for n in range(0, 40):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert protocol.crc16(data) == crc_reference(data)


# (decoded, encoded) pairs from the COBS description (Cheshire & Baker; the Wikipedia examples)
COBS_VECTORS = [
    (b'\x00', b'\x01\x01'),
    (b'\x00\x00', b'\x01\x01\x01'),
    (b'\x00\x11\x00', b'\x01\x02\x11\x01'),
    (b'\x11\x22\x00\x33', b'\x03\x11\x22\x02\x33'),
    (b'\x11\x22\x33\x44', b'\x05\x11\x22\x33\x44'),
    (b'\x11\x00\x00\x00', b'\x02\x11\x01\x01\x01'),
    (bytes(range(1, 255)), b'\xff' + bytes(range(1, 255))),
    (bytes(range(0, 255)), b'\x01\xff' + bytes(range(1, 255))),
    (bytes(range(1, 256)), b'\xff' + bytes(range(1, 255)) + b'\x02\xff'),
    (bytes(range(2, 256)) + b'\x00', b'\xff' + bytes(range(2, 256)) + b'\x01\x01'),
    (bytes(range(3, 256)) + b'\x00\x01', b'\xfe' + bytes(range(3, 256)) + b'\x02\x01'),
]


@pytest.mark.parametrize('decoded, encoded', COBS_VECTORS, ids=[f'v{i}' for i in range(len(COBS_VECTORS))])
def test_cobs_published_vectors(decoded, encoded):
    assert protocol.cobs_encode(decoded) == encoded
    assert protocol.cobs_decode(encoded) == decoded


def test_cobs_round_trip_random():
    rng = random.Random(2)
    for _ in range(300):
        data = bytes(rng.choice((0, rng.randrange(256))) for _ in range(rng.randrange(0, 600)))
        enc = protocol.cobs_encode(data)
        assert 0 not in enc
        assert protocol.cobs_decode(enc) == data


def test_cobs_rejects_malformed_chunks():
    with pytest.raises(protocol.CobsError):
        protocol.cobs_decode(b'\x05\x11\x22')        # block runs past the end
    with pytest.raises(protocol.CobsError):
        protocol.cobs_decode(b'\x03\x11\x00')        # zero inside


def test_command_frame_byte_for_byte():
    # version 1, type 0x01, seq 0x0102, left 500 ms = 0x01F4, right 300 ms = 0x012C, CRC big-endian
    raw = bytes([0x01, 0x01, 0x01, 0x02, 0x01, 0xF4, 0x01, 0x2C])
    crc = crc_reference(raw)
    assert crc == 0x5056
    expected = bytes([0x00, 0x0B]) + raw + bytes([0x50, 0x56, 0x00])   # no zero inside: one COBS block
    assert protocol.encode(Command(seq=0x0102, left_ms=500, right_ms=300)) == expected
    assert protocol.decode_frame(expected[1:-1]) == Command(0x0102, 500, 300)


def test_stop_and_ack_frames_byte_for_byte():
    # STOP seq 0: raw 01 02 00 00 | crc 9C 14; the two zeros are stuffed
    assert crc_reference(bytes([0x01, 0x02, 0x00, 0x00])) == 0x9C14
    stop = bytes([0x00, 0x03, 0x01, 0x02, 0x01, 0x03, 0x9C, 0x14, 0x00])
    assert protocol.encode(Stop(seq=0)) == stop
    assert protocol.decode_frame(stop[1:-1]) == Stop(0)
    # ACK seq 7 status OK: raw 01 80 00 07 00 | crc FF F2
    assert crc_reference(bytes([0x01, 0x80, 0x00, 0x07, 0x00])) == 0xFFF2
    ack = bytes([0x00, 0x03, 0x01, 0x80, 0x02, 0x07, 0x03, 0xFF, 0xF2, 0x00])
    assert protocol.encode(Ack(seq=7, status=AckStatus.OK)) == ack
    assert protocol.decode_frame(ack[1:-1]) == Ack(7, AckStatus.OK)


def test_round_trip_extremes():
    for msg in (Command(0, 0, 0), Command(0xFFFF, 0xFFFF, 0xFFFF), Command(256, 0x0100, 0x00FF), Stop(0xFFFF),
                Ack(0, AckStatus.UNSUPPORTED), Ack(0x00FF, AckStatus.DUPLICATE)):
        wire = protocol.encode(msg)
        assert wire[0] == 0 and wire[-1] == 0 and 0 not in wire[1:-1]
        assert protocol.decode_frame(wire[1:-1]) == msg
    with pytest.raises(ValueError):
        protocol.encode(Command(1, 70000, 0))
    with pytest.raises(ValueError):
        protocol.encode(Command(1, 1.5, 0))
    with pytest.raises(ValueError):
        protocol.encode(Stop(70000))


def test_decode_errors_say_what_is_wrong():
    raw = bytearray(protocol.encode_raw(Command(5, 100, 200)))
    raw[5] ^= 0x04                                        # one bit flipped in left_ms
    with pytest.raises(protocol.CrcError, match='CRC mismatch'):
        protocol.decode_frame(protocol.cobs_encode(bytes(raw)))
    other_version = protocol.encode(Command(9, 100, 200), version=2)
    with pytest.raises(protocol.VersionError) as e:
        protocol.decode_frame(other_version[1:-1])
    assert e.value.seq == 9
    body = bytes([protocol.PROTOCOL_VERSION, 0x33, 0x00, 0x0A])
    with pytest.raises(protocol.UnsupportedError) as e:
        protocol.decode_frame(protocol.cobs_encode(body + protocol.crc16(body).to_bytes(2, 'big')))
    assert e.value.seq == 10
    body = bytes([protocol.PROTOCOL_VERSION, protocol.FrameType.COMMAND, 0x00, 0x0A, 0x01])  # payload too short
    with pytest.raises(protocol.FrameError, match='payload'):
        protocol.decode_frame(protocol.cobs_encode(body + protocol.crc16(body).to_bytes(2, 'big')))
    with pytest.raises(protocol.FrameError, match='shorter'):
        protocol.decode_frame(b'\x03\x01\x01')


def test_resynchronises_after_garbage():
    rng = random.Random(3)
    messages = [Command(i, 200 + i, 900 - i) for i in range(40)] + [Stop(40), Ack(41, AckStatus.OK)]
    stream = bytearray()
    for msg in messages:
        # garbage of every sort before each frame: random bytes with zeros, a truncated frame, a long run
        kind = rng.randrange(4)
        if kind == 0:
            stream += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 30)))
        elif kind == 1:
            stream += protocol.encode(Command(999, 1, 2))[:rng.randrange(2, 10)]
        elif kind == 2:
            stream += bytes(rng.randrange(1, 256) for _ in range(200))     # no delimiter for 200 bytes
        stream += protocol.encode(msg)
    receiver = Receiver()
    got = []
    i = 0
    while i < len(stream):                                # arbitrary chunking, down to single bytes
        n = rng.choice((1, 2, 7, 64))
        got += receiver.feed(stream[i:i + n])
        i += n
    # every real frame comes out, in order; garbage may only add frames that happen to be valid
    assert [m for m in got if m in messages] == messages
    assert all(m in messages for m in got)
    assert receiver.error_count() > 0


def test_frame_split_across_reads_and_back_to_back():
    wire = protocol.encode(Command(1, 10, 20)) + protocol.encode(Command(2, 30, 40))
    receiver = Receiver()
    assert [m for b in wire for m in receiver.feed(bytes([b]))] == [Command(1, 10, 20), Command(2, 30, 40)]
    # back to back without the leading delimiter still splits (the trailing one suffices)
    lean = protocol.encode(Stop(3))[1:] + protocol.encode(Stop(4))[1:]
    assert Receiver().feed(lean) == [Stop(3), Stop(4)]


def test_corruption_is_never_decoded_as_another_command():
    """Every single-bit error in a command frame is rejected (CRC-16 catches all 1-bit errors)."""
    wire = protocol.encode(Command(77, 450, 550))
    rejected = 0
    for i in range(1, len(wire) - 1):
        for bit in range(8):
            bad = bytearray(wire)
            bad[i] ^= 1 << bit
            got = Receiver().feed(bytes(bad))
            assert got == [], (i, bit, got)
            rejected += 1
    assert rejected == 8 * (len(wire) - 2)


def test_on_time_conversion_rounds_to_ms():
    assert protocol.on_time_ms(0.5) == 500
    assert protocol.on_time_ms(0.2004) == 200
    assert protocol.on_time_ms(0.2006) == 201
    assert protocol.on_time_s(1500) == 1.5
    with pytest.raises(ValueError):
        protocol.on_time_ms(-0.01)
    with pytest.raises(ValueError):
        protocol.on_time_ms(66.0)


def test_frame_time_at_115200_baud():
    # a command is 13 bytes on the wire: 130 bits at 115200 bit/s
    assert len(protocol.encode(Command(1, 500, 500))) == 13
    assert protocol.frame_time_s(Command(1, 500, 500), 115200) == pytest.approx(130 / 115200)
