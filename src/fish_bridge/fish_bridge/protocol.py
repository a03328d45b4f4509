"""The wire protocol between bridge_node and the robot's radio: COBS-framed, CRC-16 checked.

No ROS here. The layout is documented in docs/protocol.md beside this package; in short, every
frame on the wire is

    0x00  COBS( version | type | seq | payload | crc16 )  0x00

with all multi-byte fields big-endian (network order):

    version  u8   PROTOCOL_VERSION
    type     u8   COMMAND 0x01, STOP 0x02, ACK 0x80
    seq      u16  sequence number, chosen by the bridge, echoed by the robot's ACK
    payload       COMMAND: left_ms u16, right_ms u16 (coil on-times in ms); STOP: none; ACK: status u8
    crc16    u16  CRC-16/CCITT-FALSE over version..payload

The on-times cross from the topics' seconds to the wire's integer milliseconds in one place,
on_time_ms() below (through fish_core.units).
"""

import binascii
import enum
import struct
from dataclasses import dataclass

from fish_core.units import ms_to_s, s_to_ms

PROTOCOL_VERSION = 1
DELIMITER = 0x00
MAX_ON_TIME_MS = 0xFFFF            # what the u16 field can carry; the firmware's limit is lower
MAX_CHUNK = 64                     # longest COBS chunk a decoder keeps (real frames are <= 11 bytes)


class FrameType(enum.IntEnum):
    COMMAND = 0x01
    STOP = 0x02
    ACK = 0x80


class AckStatus(enum.IntEnum):
    OK = 0             # accepted; a command's coil sequence has started, a stop has switched the coils off
    DUPLICATE = 1      # same seq and payload as the last frame accepted: not executed again (a retry)
    OUT_OF_RANGE = 2   # an on-time above the firmware's limit: refused, nothing executed
    BAD_VERSION = 3    # protocol version the firmware does not speak: refused
    UNSUPPORTED = 4    # frame type the firmware does not know: refused


def status_name(status):
    """'ok', 'duplicate', ... for a status this protocol version defines; 'unknown status N' for any other
    (a firmware that speaks something else: the bridge cannot tell what the robot did)."""
    try:
        return AckStatus(status).name.lower()
    except ValueError:
        return f'unknown status {status}'


_HEADER = struct.Struct('>BBH')
_COMMAND = struct.Struct('>HH')
_ACK = struct.Struct('>B')
_CRC = struct.Struct('>H')
_PAYLOAD_SIZE = {FrameType.COMMAND: _COMMAND.size, FrameType.STOP: 0, FrameType.ACK: _ACK.size}


@dataclass(frozen=True)
class Command:
    seq: int
    left_ms: int
    right_ms: int


@dataclass(frozen=True)
class Stop:
    seq: int


@dataclass(frozen=True)
class Ack:
    seq: int
    status: int


@dataclass(frozen=True)
class Unreadable:
    """A frame with a valid CRC (so its seq is the one its sender wrote) that this protocol version cannot read:
    another version, an unknown type, a payload of the wrong length. Receiver gives these to the link, which
    fails the request with that seq: its answer cannot be interpreted."""

    seq: int
    kind: str          # 'version' | 'unsupported' | 'length'
    detail: str


class FrameError(ValueError):
    """A chunk between two delimiters that is not a valid frame."""

    kind = 'format'


class CobsError(FrameError):
    kind = 'cobs'


class CrcError(FrameError):
    kind = 'crc'


class VersionError(FrameError):
    """Valid CRC but another protocol version; seq is known, so the robot can refuse it by ACK."""

    kind = 'version'

    def __init__(self, message, seq):
        super().__init__(message)
        self.seq = seq


class UnsupportedError(FrameError):
    """Valid CRC and version but an unknown frame type."""

    kind = 'unsupported'

    def __init__(self, message, seq):
        super().__init__(message)
        self.seq = seq


class LengthError(FrameError):
    """Valid CRC, version and type, but a payload of the wrong length for that type."""

    kind = 'length'

    def __init__(self, message, seq):
        super().__init__(message)
        self.seq = seq


# --- units -----------------------------------------------------------------------------------
def on_time_ms(seconds):
    """On-time in s (topics) -> integer ms (wire), rounded to the nearest ms. ValueError outside u16."""
    ms = int(round(s_to_ms(float(seconds))))
    if not 0 <= ms <= MAX_ON_TIME_MS:
        raise ValueError(f'on-time {seconds} s is not representable on the wire (0-{MAX_ON_TIME_MS} ms)')
    return ms


def on_time_s(ms):
    """Wire ms -> s."""
    return ms_to_s(float(ms))


# --- CRC and COBS --------------------------------------------------------------------------
def crc16(data):
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final XOR (check 0x29B1)."""
    return binascii.crc_hqx(bytes(data), 0xFFFF)


def cobs_encode(data):
    """Consistent Overhead Byte Stuffing: the result has no 0x00 byte (delimiter not included)."""
    out = bytearray(b'\x00')
    code_at, code = 0, 1
    n = len(data)
    for i, byte in enumerate(data):
        if byte == 0:
            out[code_at] = code
            code_at, code = len(out), 1
            out.append(0)
            continue
        out.append(byte)
        code += 1
        if code == 0xFF:
            out[code_at] = code
            code = 1
            if i + 1 < n:               # a full block at the very end needs no empty block after it
                code_at = len(out)
                out.append(0)
            else:
                code_at = None
    if code_at is not None:
        out[code_at] = code
    return bytes(out)


def cobs_decode(data):
    """Inverse of cobs_encode; CobsError on a zero byte or a block running past the end."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError('zero byte inside a COBS chunk')
        end = i + code
        if end > n:
            raise CobsError(f'COBS block of {code - 1} bytes runs past the end of a {n}-byte chunk')
        block = data[i + 1:end]
        if 0 in block:
            raise CobsError('zero byte inside a COBS chunk')
        out += block
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# --- frames ----------------------------------------------------------------------------------
def _body(message):
    if isinstance(message, Command):
        for side, ms in (('left', message.left_ms), ('right', message.right_ms)):
            if not (isinstance(ms, int) and 0 <= ms <= MAX_ON_TIME_MS):
                raise ValueError(f'{side} on-time must be an integer 0-{MAX_ON_TIME_MS} ms, got {ms!r}')
        return FrameType.COMMAND, _COMMAND.pack(message.left_ms, message.right_ms)
    if isinstance(message, Stop):
        return FrameType.STOP, b''
    if isinstance(message, Ack):
        return FrameType.ACK, _ACK.pack(int(message.status))
    raise TypeError(f'not a protocol message: {message!r}')


def encode_raw(message, version=PROTOCOL_VERSION):
    """The frame before COBS: version, type, seq, payload, CRC."""
    if not 0 <= message.seq <= 0xFFFF:
        raise ValueError(f'seq must be 0-65535, got {message.seq}')
    ftype, payload = _body(message)
    raw = _HEADER.pack(version, ftype, message.seq) + payload
    return raw + _CRC.pack(crc16(raw))


def encode(message, version=PROTOCOL_VERSION):
    """The bytes to write: delimiter, COBS-encoded frame, delimiter."""
    return bytes([DELIMITER]) + cobs_encode(encode_raw(message, version)) + bytes([DELIMITER])


def decode_frame(chunk):
    """One COBS chunk (without delimiters) -> Command | Stop | Ack; FrameError when invalid."""
    raw = cobs_decode(chunk)
    if len(raw) < _HEADER.size + _CRC.size:
        raise FrameError(f'frame of {len(raw)} bytes is shorter than header and CRC')
    body, (crc,) = raw[:-_CRC.size], _CRC.unpack(raw[-_CRC.size:])
    if crc16(body) != crc:
        raise CrcError(f'CRC mismatch: frame says {crc:#06x}, content gives {crc16(body):#06x}')
    version, ftype, seq = _HEADER.unpack(body[:_HEADER.size])
    payload = body[_HEADER.size:]
    if version != PROTOCOL_VERSION:
        raise VersionError(f'protocol version {version}, expected {PROTOCOL_VERSION}', seq)
    if ftype not in _PAYLOAD_SIZE:
        raise UnsupportedError(f'unknown frame type {ftype:#04x}', seq)
    ftype = FrameType(ftype)
    if len(payload) != _PAYLOAD_SIZE[ftype]:
        raise LengthError(f'{ftype.name} payload of {len(payload)} bytes, expected {_PAYLOAD_SIZE[ftype]}', seq)
    if ftype == FrameType.COMMAND:
        return Command(seq, *_COMMAND.unpack(payload))
    if ftype == FrameType.STOP:
        return Stop(seq)
    return Ack(seq, _ACK.unpack(payload)[0])


def raw_frame(version, ftype, seq, payload=b'', crc=None):
    """The wire bytes of any frame, valid or not (for tests and emulators): delimiters, COBS, the header, the
    payload as given and the CRC (None: the right one)."""
    body = _HEADER.pack(version, ftype, seq) + bytes(payload)
    raw = body + _CRC.pack(crc16(body) if crc is None else crc)
    return bytes([DELIMITER]) + cobs_encode(raw) + bytes([DELIMITER])


def frame_time_s(message, baudrate, bits_per_byte=10):
    """Time one encoded frame takes on a UART at baudrate (8N1: 10 bits a byte)."""
    return len(encode(message)) * bits_per_byte / float(baudrate)


class FrameSplitter:
    """Cuts a byte stream into COBS chunks at the delimiters; garbage only costs the chunk it is in.

    A chunk longer than MAX_CHUNK cannot be a frame: it is dropped up to the next delimiter, so a
    stream of noise without zeros never grows memory.
    """

    def __init__(self, max_chunk=MAX_CHUNK):
        self.max_chunk = max_chunk
        self.buffer = bytearray()
        self.overflowing = False
        self.overflows = 0

    def feed(self, data):
        chunks = []
        for byte in bytes(data):
            if byte == DELIMITER:
                if self.buffer and not self.overflowing:
                    chunks.append(bytes(self.buffer))
                self.buffer.clear()
                self.overflowing = False
            elif not self.overflowing:
                self.buffer.append(byte)
                if len(self.buffer) > self.max_chunk:
                    self.buffer.clear()
                    self.overflowing = True
                    self.overflows += 1
        return chunks

    def reset(self):
        self.buffer.clear()
        self.overflowing = False


class Receiver:
    """Bytes in, decoded messages out; invalid chunks are counted by kind (crc, cobs, length, ...).

    A chunk with a valid CRC that this version cannot read comes out as an Unreadable (its seq is known);
    the others (bad CRC, broken COBS, too short, too long) are only counted, and kept for take_errors().
    """

    def __init__(self):
        self.splitter = FrameSplitter()
        self.errors = {}
        self._pending = []
        self._overflows_seen = 0

    def feed(self, data):
        messages = []
        for chunk in self.splitter.feed(data):
            try:
                messages.append(decode_frame(chunk))
            except FrameError as e:
                self.errors[e.kind] = self.errors.get(e.kind, 0) + 1
                seq = getattr(e, 'seq', None)
                if seq is None:
                    self._pending.append((e.kind, str(e)))
                else:
                    messages.append(Unreadable(seq, e.kind, str(e)))
        if self.splitter.overflows > self._overflows_seen:
            n = self.splitter.overflows - self._overflows_seen
            self._overflows_seen = self.splitter.overflows
            self._pending.append(('overflow', f'{n} chunk(s) longer than {self.splitter.max_chunk} bytes dropped'))
        return messages

    def take_errors(self):
        """[(kind, detail)] of the unreadable chunks without a seq since the last call."""
        pending, self._pending = self._pending, []
        return pending

    def error_count(self):
        return sum(self.errors.values()) + self.splitter.overflows

    def reset(self):
        self.splitter.reset()
