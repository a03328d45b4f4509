"""One mcap file read chunk by chunk, every record checked, so a damaged chunk costs that chunk only
and is counted. No ROS, no rosbags (bag.py builds the bag reader on it).

rosbags' own mcap reader (0.11.9) reads the summary, then each chunk: a bad record inside a chunk
either raises (OverflowError, a truncated-record error) and ends the whole read, or, when a damaged
length or opcode still fits the chunk, silently skips the rest of that chunk; a truncated file (no
footer) cannot be opened at all. Here:

- the header and the footer must be intact; the summary is read when the footer points at one (its
  CRC checked when the writer wrote one) and every chunk index in it must lie in the data section.
  Without a usable summary (a truncated file, a writer that was killed, a damaged summary) the data
  section is scanned record by record for chunks, up to the first record that does not fit the
  file; what stops the scan is noted.
- each chunk: the record where its index says, of the length it says; decompression (none, zstd,
  lz4); the uncompressed CRC when written (rosbags writes 0; fish_record.bag.BagWriter writes them);
  every record inside in bounds and of a kind a chunk may hold; every message on a known channel,
  stamped within the chunk's time range; and per channel as many messages as the chunk's message
  index lists. Any failure: McapDamage, and the chunk's messages (counts from its message index) are
  what is lost.

Payload damage in a chunk without a CRC (a third-party writer with CRCs off, a bag rosbags wrote
before BagWriter patched them in) passes these checks; the bag reader's CDR decode is the last check.
"""

import os
import struct
import zlib
from dataclasses import dataclass

MAGIC = b'\x89MCAP0\r\n'
(HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, ATTACHMENT, ATTACHMENT_INDEX,
 STATISTICS, METADATA, METADATA_INDEX, SUMMARY_OFFSET, DATA_END) = range(1, 16)
NAMES = {HEADER: 'header', FOOTER: 'footer', SCHEMA: 'schema', CHANNEL: 'channel', MESSAGE: 'message',
         CHUNK: 'chunk', MESSAGE_INDEX: 'message index', CHUNK_INDEX: 'chunk index', ATTACHMENT: 'attachment',
         ATTACHMENT_INDEX: 'attachment index', STATISTICS: 'statistics', METADATA: 'metadata',
         METADATA_INDEX: 'metadata index', SUMMARY_OFFSET: 'summary offset', DATA_END: 'data end'}
FOOTER_SIZE = 1 + 8 + 20 + len(MAGIC)


class McapDamage(Exception):
    """A part of an mcap file that cannot be read; the message says where and why."""


class _NoSummary(Exception):
    """The file has no (usable) index: scan it."""


class _Cursor:
    """Reads little-endian fields from a bytes object; McapDamage when a field runs past its end."""

    def __init__(self, data, base, what):
        self.data, self.pos, self.base, self.what = data, 0, base, what

    def left(self):
        return len(self.data) - self.pos

    def take(self, n):
        if n < 0 or self.pos + n > len(self.data):
            raise McapDamage(f'a {self.what} runs past its end (byte {self.base + self.pos}, {n} bytes wanted, '
                             f'{self.left()} left)')
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt):
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))

    def u16(self):
        return self.unpack('<H')[0]

    def u32(self):
        return self.unpack('<I')[0]

    def u64(self):
        return self.unpack('<Q')[0]

    def string(self):
        raw = self.take(self.u32())
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError as e:
            raise McapDamage(f'a {self.what} holds a string that is not UTF-8 (byte {self.base + self.pos})') from e

    def blob(self):
        return self.take(self.u32())

    def records(self):
        """(opcode, body cursor, file offset of the record) to the end."""
        while self.left():
            at = self.base + self.pos
            op = self.unpack('<B')[0]
            body = self.take(self.u64())
            yield op, _Cursor(body, at + 9, NAMES.get(op, f'record of kind {op}')), at


@dataclass
class Chunk:
    index: int             # 0-based, in file order
    offset: int            # of the chunk record
    length: int            # of the whole record (opcode and length included)
    start_ns: int
    end_ns: int
    counts: dict = None    # channel id -> messages its message index lists; None: not known


def _decompress(data, compression, size):
    if compression == '':
        return data
    try:
        if compression == 'zstd':
            try:
                from compression import zstd  # Python 3.14
            except ImportError:
                from backports import zstd  # a dependency of rosbags
            return zstd.decompress(data)
        if compression == 'lz4':
            import lz4.frame
            return lz4.frame.decompress(data)
    except ImportError as e:
        raise McapDamage(f'{compression} chunks cannot be read here ({e})') from e
    except Exception as e:
        raise McapDamage(f'the chunk does not decompress ({compression}: {e})') from e
    raise McapDamage(f'unknown chunk compression {compression!r}')


class McapFile:
    """Index and chunks of one mcap file. `notes`: what is wrong with the file outside its chunks
    (damaged summary, truncation), in words. Raises McapDamage (or OSError) when the file cannot be
    read at all (no mcap header)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.f = open(self.path, 'rb')
        try:
            self.size = os.fstat(self.f.fileno()).st_size
            self.schemas = {}       # id -> (name, encoding, data)
            self.channels = {}      # id -> (topic, schema id)
            self.channel_metadata = {}   # id -> {key: value} (rosbag2: offered_qos_profiles)
            self.chunks = []
            self.statistics = None  # channel id -> messages, from the summary
            self.notes = []
            self.indexed = False    # True: chunks and counts from the summary; False: from a scan
            self.bare = []          # (log_time, channel, data) of messages outside chunks (from a scan)
            self._open()
        except BaseException:
            self.f.close()
            raise

    def close(self):
        self.f.close()

    def _read(self, offset, n):
        self.f.seek(offset)
        return self.f.read(n)

    def _open(self):
        head = self._read(0, len(MAGIC) + 9)
        if len(head) == 0:
            raise McapDamage('the file is empty')
        if head[:len(MAGIC)] != MAGIC:
            raise McapDamage('not an mcap file (no mcap magic at its start)')
        if len(head) < len(MAGIC) + 9 or head[len(MAGIC)] != HEADER:
            raise McapDamage('the mcap header is missing or damaged')
        n = struct.unpack_from('<Q', head, len(MAGIC) + 1)[0]
        self.data_start = len(MAGIC) + 9 + n
        if self.data_start > self.size:
            raise McapDamage('the mcap header is missing or damaged')
        try:
            self._read_summary()
            self.indexed = True
        except (McapDamage, _NoSummary) as e:
            if isinstance(e, McapDamage):
                self.notes.append(f'{e}; chunks found by scanning the file')
            self.schemas, self.channels, self.chunks, self.statistics = {}, {}, [], None
            self.channel_metadata = {}
            self._scan()

    # --- the summary ------------------------------------------------------------------------------
    def _read_summary(self):
        if self.size < self.data_start + FOOTER_SIZE:
            raise McapDamage('no footer: the file is truncated, or its writer never closed it')
        tail = self._read(self.size - FOOTER_SIZE, FOOTER_SIZE)
        if tail[-len(MAGIC):] != MAGIC:
            raise McapDamage('no footer: the file is truncated, or its writer never closed it')
        if tail[0] != FOOTER or struct.unpack_from('<Q', tail, 1)[0] != 20:
            raise McapDamage('the footer is damaged')
        summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
        if summary_start == 0:
            raise _NoSummary()
        footer_at = self.size - FOOTER_SIZE
        if not self.data_start <= summary_start <= footer_at:
            raise McapDamage('the footer points outside the file')
        data = self._read(summary_start, footer_at - summary_start)
        if summary_crc and zlib.crc32(tail[:25], zlib.crc32(data)) != summary_crc:
            raise McapDamage('the summary section fails its checksum')
        chunk_indexes, chunk_count = [], None
        for op, rec, _ in _Cursor(data, summary_start, 'summary record').records():
            if op == SCHEMA:
                self._schema(rec)
            elif op == CHANNEL:
                self._channel(rec)
            elif op == CHUNK_INDEX:
                chunk_indexes.append(self._chunk_index(rec, summary_start))
            elif op == STATISTICS:
                message_count, _, _, _, _, chunk_count, _, _ = rec.unpack('<QHIIIIQQ')
                pairs = _Cursor(rec.blob(), 0, 'statistics record')
                self.statistics = {}
                while pairs.left():
                    channel, count = pairs.unpack('<HQ')
                    self.statistics[channel] = count
        if chunk_count is not None and chunk_count != len(chunk_indexes):
            raise McapDamage(f'the summary indexes {len(chunk_indexes)} chunks, its statistics count {chunk_count}')
        if not chunk_indexes and (self.statistics is None or sum(self.statistics.values())):
            raise _NoSummary()    # unchunked messages, or no chunk index written: scan
        for k, (offset, length, start, end, index_at, index_length) in enumerate(
                sorted(chunk_indexes, key=lambda c: c[0])):
            self.chunks.append(Chunk(k, offset, length, start, end, self._message_index(index_at, index_length)))
        self.data_end = summary_start

    def _schema(self, rec):
        key = rec.u16()
        self.schemas[key] = (rec.string(), rec.string(), rec.blob())

    def _channel(self, rec):
        key, schema = rec.u16(), rec.u16()
        topic = rec.string()
        rec.string()    # message encoding
        meta = _Cursor(rec.blob(), rec.base, 'channel metadata')
        known = self.channels.get(key)
        if known is not None and known != (topic, schema):
            raise McapDamage(f'channel {key} is defined twice, as {known[0]} and as {topic}')
        self.channels[key] = (topic, schema)
        while meta.left():
            name, value = meta.string(), meta.string()
            self.channel_metadata.setdefault(key, {})[name] = value

    def _chunk_index(self, rec, summary_start):
        start, end, offset, length = rec.unpack('<QQQQ')
        rec.blob()     # message index offsets: the message index records follow the chunk
        index_length = rec.u64()
        rec.string()
        rec.unpack('<QQ')
        if not (self.data_start <= offset and offset + length + index_length <= summary_start and length >= 9):
            raise McapDamage(f'a chunk index points outside the data section (byte {offset})')
        return offset, length, start, end, offset + length, index_length

    def _message_index(self, offset, length):
        """{channel: count} from the message index records at offset; None when they are damaged."""
        try:
            counts = {}
            for op, rec, _ in _Cursor(self._read(offset, length), offset, 'message index').records():
                if op != MESSAGE_INDEX:
                    raise McapDamage('not a message index')
                channel, n = rec.u16(), rec.u32()
                if n % 16:
                    raise McapDamage('a message index of odd length')
                counts[channel] = counts.get(channel, 0) + n // 16
            return counts if length else None
        except McapDamage:
            return None

    # --- no summary: scan the data section --------------------------------------------------------
    def _scan(self):
        pos, end = self.data_start, self.size
        while pos < end:
            head = self._read(pos, 9)
            if len(head) < 9:
                self.notes.append(f'the file ends inside a record at byte {pos}: truncated')
                break
            op, n = head[0], struct.unpack_from('<Q', head, 1)[0]
            if op not in NAMES or op == HEADER:
                self.notes.append(f'unreadable from byte {pos} on ({end - pos} bytes: a record of unknown kind {op})')
                break
            if pos + 9 + n > end:
                self.notes.append(f'the file ends inside a {NAMES[op]} record at byte {pos} '
                                  f'({end - pos} of its {9 + n} bytes): truncated')
                break
            if op in (DATA_END, FOOTER):
                break
            if op in (SCHEMA, CHANNEL, CHUNK, MESSAGE_INDEX, MESSAGE):
                rec = _Cursor(self._read(pos + 9, n) if op != CHUNK else self._read(pos + 9, 16), pos + 9,
                              NAMES[op])
                try:
                    if op == SCHEMA:
                        self._schema(rec)
                    elif op == CHANNEL:
                        self._channel(rec)
                    elif op == CHUNK:
                        start, stop = rec.unpack('<QQ')
                        self.chunks.append(Chunk(len(self.chunks), pos, 9 + n, start, stop, None))
                    elif op == MESSAGE_INDEX and self.chunks:
                        last = self.chunks[-1]
                        channel, m = rec.u16(), rec.u32()
                        last.counts = dict(last.counts or {})
                        last.counts[channel] = last.counts.get(channel, 0) + m // 16
                    elif op == MESSAGE:
                        channel, _, log_time, _ = rec.unpack('<HIQQ')
                        self.bare.append((log_time, channel, bytes(rec.take(rec.left()))))
                except McapDamage as e:
                    self.notes.append(f'{e}; the scan stops there')
                    break
            pos += 9 + n
        self.data_end = pos

    # --- reading a chunk --------------------------------------------------------------------------
    def read_chunk(self, chunk):
        """[(log_time ns, channel id, data)] of one chunk in time order; McapDamage when it is unreadable."""
        head = self._read(chunk.offset, 9)
        if len(head) < 9 or head[0] != CHUNK:
            raise McapDamage(f'no chunk record where the index says (byte {chunk.offset})')
        n = struct.unpack_from('<Q', head, 1)[0]
        if 9 + n != chunk.length or chunk.offset + 9 + n > self.size:
            raise McapDamage(f'the chunk record at byte {chunk.offset} is {9 + n} bytes long, its index says '
                             f'{chunk.length}')
        rec = _Cursor(self._read(chunk.offset + 9, n), chunk.offset + 9, 'chunk')
        start, end, size, crc = rec.unpack('<QQQI')
        if (start, end) != (chunk.start_ns, chunk.end_ns):
            raise McapDamage('the chunk\'s time range differs from its index')
        compression = rec.string()
        raw = _decompress(rec.take(rec.u64()), compression, size)
        if len(raw) != size:
            raise McapDamage(f'the chunk holds {len(raw)} bytes, its header says {size}')
        if crc and zlib.crc32(raw) != crc:
            raise McapDamage('the chunk fails its checksum')
        out, counts = [], {}
        for op, r, at in _Cursor(raw, 0, 'record in the chunk').records():
            if op == MESSAGE:
                channel, _, log_time, _ = r.unpack('<HIQQ')
                if not start <= log_time <= end:
                    raise McapDamage('a message is stamped outside its chunk\'s time range')
                out.append((log_time, channel, bytes(r.take(r.left()))))
                counts[channel] = counts.get(channel, 0) + 1
            elif op == SCHEMA:
                self._schema(r)
            elif op == CHANNEL:
                self._channel(r)
            else:
                raise McapDamage(f'a record of kind {op} inside the chunk (byte {at} of it)')
        unknown = sorted(c for c in counts if c not in self.channels)
        if unknown:
            raise McapDamage(f'messages on channel {unknown[0]}, which no channel record defines')
        if chunk.counts is not None and counts != {c: m for c, m in chunk.counts.items() if m}:
            raise McapDamage(f'the chunk holds {sum(counts.values())} messages, its message index lists '
                             f'{sum(chunk.counts.values())}')
        out.sort(key=lambda m: m[0])
        return out

    def topic_of(self, channel):
        known = self.channels.get(channel)
        return known[0] if known else None

    def schema_name(self, channel):
        known = self.channels.get(channel)
        schema = self.schemas.get(known[1]) if known else None
        return schema[0] if schema else None

    def definitions(self):
        """{schema name: (encoding, text)} of the schemas seen so far."""
        out = {}
        for name, encoding, data in self.schemas.values():
            try:
                out[name] = (encoding, bytes(data).decode('utf-8'))
            except UnicodeDecodeError:
                pass
        return out


def patch_crcs(path):
    """Write the chunk CRCs and the summary CRC into an mcap file that rosbags wrote (it writes 0: no
    check), in place, so any reader can tell a damaged chunk or summary. Only uncompressed chunks;
    returns how many chunks got a CRC. McapDamage if the file is not a closed mcap."""
    mf = McapFile(path)
    try:
        if not mf.indexed:
            raise McapDamage('; '.join(mf.notes) or 'no summary')
        patched = 0
        with open(path, 'r+b') as f:
            for chunk in mf.chunks:
                f.seek(chunk.offset + 9)
                body = f.read(chunk.length - 9)
                rec = _Cursor(body, chunk.offset + 9, 'chunk')
                _, _, size, crc = rec.unpack('<QQQI')
                compression = rec.string()
                data = rec.take(rec.u64())
                if compression != '' or crc:
                    continue
                f.seek(chunk.offset + 9 + 24)
                f.write(struct.pack('<I', zlib.crc32(data)))
                patched += 1
            # the summary CRC covers the summary and the footer up to the CRC itself
            f.seek(mf.size - FOOTER_SIZE)
            tail = f.read(FOOTER_SIZE)
            summary_start = struct.unpack_from('<Q', tail, 9)[0]
            f.seek(summary_start)
            summary = f.read(mf.size - FOOTER_SIZE - summary_start)
            f.seek(mf.size - FOOTER_SIZE + 25)
            f.write(struct.pack('<I', zlib.crc32(tail[:25], zlib.crc32(summary))))
        return patched
    finally:
        mf.close()
