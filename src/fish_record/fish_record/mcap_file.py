"""One mcap file read chunk by chunk, every chunk checked, so a damaged chunk costs that chunk only
and is counted. No ROS, no rosbags (bag.py builds the bag reader on it).

The pinned `mcap` package (1.6.0) does the reading: its StreamReader and record classes parse every
record, make_reader().get_summary() the summary, and breakup_chunk decompresses a chunk (zstd, lz4),
checks its CRC when one was written (rosbags writes 0; fish_record.bag.BagWriter writes them) and
splits it into records. What the package cannot do, and this module adds (each shown by a test in
test/test_mcap_file.py):

- read past damage. Its readers take a file whole: iter_messages ends at the first chunk that fails,
  and a file without a footer (truncated, its writer killed) cannot be opened at all
  (test_the_library_reads_a_damaged_or_truncated_file_whole_or_not_at_all). Here each chunk is
  read alone, where its index says; a file without a usable summary (truncated, no footer, a
  damaged summary) is scanned with StreamReader(emit_chunks=True) up to the first record that does
  not fit the file, and what stops the scan is noted.
- bound its reads. The package reads as many bytes as a length field says: past the end it takes
  what there is, and a huge length makes the buffered file allocate it (MemoryError,
  test_a_damaged_length_is_damage_not_a_memory_error). Every read from the file goes through
  _Bounded, which turns a read past the part being read into McapDamage.
- the summary CRC, which none of its readers checks (validate_crcs covers chunks and the data
  section): a damaged summary parses as it stands (test_the_summary_crc_is_checked_here). Here the
  footer must be intact, the summary's CRC hold when written and every chunk index lie in the data
  section.
- check a chunk against its index and its messages against the chunk: the package takes whatever
  record is at the offset, any compression but zstd and lz4 as none
  (test_an_unknown_compression_is_named), skips a record of a kind it does not know and passes any
  message it can split off (test_what_the_library_passes_a_chunk_check_refuses). Here: the chunk
  record where its index says, of the length and time range it says; a known compression; every
  message on a known channel, stamped within the chunk's time range; per channel as many messages as
  the chunk's message index lists.

Any failure: McapDamage, and the chunk's messages (counts from its message index) are what is lost.
Payload damage in a chunk without a CRC (a third-party writer with CRCs off, a bag rosbags wrote
before BagWriter patched them in) passes these checks; the bag reader's CDR decode is the last check.
"""

import os
import struct
import zlib
from dataclasses import dataclass

from mcap.exceptions import EndOfFile, InvalidMagic, McapError
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE, make_reader
from mcap.records import Channel, DataEnd, Footer, Header, Message, MessageIndex, Schema
from mcap.records import Chunk as ChunkRecord
from mcap.stream_reader import MAGIC_SIZE, CRCValidationError, StreamReader, breakup_chunk
from mcap.writer import MCAP0_MAGIC

# what the package's record parsers raise on bytes that are not what they should be
# (its McapError: EndOfFile ...; struct.error; UnicodeDecodeError; OverflowError on a huge length)
PARSE_ERRORS = (McapError, ValueError, OverflowError, struct.error)
COMPRESSIONS = ('', 'zstd', 'lz4')
SUMMARY_CRC_AT = 1 + 8 + 8 + 8    # in the footer record: after its opcode, length, summary start and offset start


class McapDamage(Exception):
    """A part of an mcap file that cannot be read; the message says where and why."""


class _NoSummary(Exception):
    """The file has no (usable) index: scan it."""


class _Bounded:
    """The file as the package's readers read it, up to `end`: a read past it (or of a negative
    length) raises McapDamage instead of returning short or allocating what a damaged length says."""

    def __init__(self, f, offset, end, what):
        self.f, self.end, self.what = f, end, what
        self.pos = f.seek(offset)

    def read(self, n):
        if n < 0 or self.pos + n > self.end:
            raise McapDamage(f'{self.what} runs past its end (byte {self.pos}, {n} bytes wanted, '
                             f'{self.end - self.pos} left)')
        data = self.f.read(n)
        self.pos += len(data)
        return data

    def seekable(self):
        return True

    def seek(self, offset, whence=os.SEEK_SET):
        self.pos = self.f.seek(offset, whence)
        return self.pos

    def tell(self):
        return self.pos


@dataclass
class Chunk:
    index: int             # 0-based, in file order
    offset: int            # of the chunk record
    length: int            # of the whole record (opcode and length included)
    start_ns: int
    end_ns: int
    counts: dict = None    # channel id -> messages its message index lists; None: not known


class McapFile:
    """Index and chunks of one mcap file. `notes`: what is wrong with the file outside its chunks
    (damaged summary, truncation), in words. Raises McapDamage (or OSError) when the file cannot be
    read at all (no mcap header)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        self.f = open(self.path, 'rb')
        try:
            self.size = os.fstat(self.f.fileno()).st_size
            self.schemas = {}       # id -> mcap.records.Schema
            self.channels = {}      # id -> mcap.records.Channel (metadata: rosbag2's offered_qos_profiles)
            self.chunks = []
            self.statistics = None  # channel id -> messages, from the summary
            self.notes = []
            self.indexed = False    # True: chunks and counts from the summary; False: from a scan
            self.bare = []          # (log_time, channel, data) of messages outside chunks (from a scan)
            self.summary_start = None
            self._open()
        except BaseException:
            self.f.close()
            raise

    def close(self):
        self.f.close()

    def _stream(self, offset, what, end=None):
        return _Bounded(self.f, offset, self.size if end is None else end, what)

    def _records(self, stream, **options):
        """The package's StreamReader on a _Bounded stream (no magic expected unless told)."""
        options.setdefault('skip_magic', True)
        return StreamReader(stream, record_size_limit=None, **options).records

    def _open(self):
        if self.size == 0:
            raise McapDamage('the file is empty')
        stream = self._stream(0, 'the mcap header')
        try:
            header = next(self._records(stream, skip_magic=False))
        except InvalidMagic:
            raise McapDamage('not an mcap file (no mcap magic at its start)') from None
        except (McapDamage, *PARSE_ERRORS):
            header = None
        if not isinstance(header, Header):
            raise McapDamage('not an mcap file (no mcap magic at its start)' if self.size < MAGIC_SIZE
                             else 'the mcap header is missing or damaged')
        self.data_start = stream.pos
        try:
            self._read_summary()
            self.indexed = True
        except (McapDamage, _NoSummary) as e:
            if isinstance(e, McapDamage):
                self.notes.append(f'{e}; chunks found by scanning the file')
            self.schemas, self.channels, self.chunks, self.statistics = {}, {}, [], None
            self._scan()

    # --- the summary ------------------------------------------------------------------------------
    def _read_summary(self):
        footer_at = self.size - FOOTER_SIZE - MAGIC_SIZE
        self.f.seek(self.size - MAGIC_SIZE)
        if footer_at < self.data_start or self.f.read(MAGIC_SIZE) != MCAP0_MAGIC:
            raise McapDamage('no footer: the file is truncated, or its writer never closed it')
        try:
            footer = next(self._records(self._stream(footer_at, 'the footer', self.size - MAGIC_SIZE)))
        except (McapDamage, *PARSE_ERRORS):
            footer = None
        if not isinstance(footer, Footer):
            raise McapDamage('the footer is damaged')
        if footer.summary_start == 0:
            raise _NoSummary()
        if not self.data_start <= footer.summary_start <= footer_at:
            raise McapDamage('the footer points outside the file')
        # the summary CRC covers the summary section and the footer up to the CRC itself
        self.f.seek(footer.summary_start)
        covered = self.f.read(footer_at + SUMMARY_CRC_AT - footer.summary_start)
        if footer.summary_crc and zlib.crc32(covered) != footer.summary_crc:
            raise McapDamage('the summary section fails its checksum')
        try:
            stream = self._stream(0, 'a summary record')
            summary = make_reader(stream).get_summary()
        except PARSE_ERRORS as e:
            raise McapDamage(f'the summary is damaged ({type(e).__name__}: {e})') from None
        self.schemas = dict(summary.schemas)
        for channel in summary.channels.values():
            self._channel(channel)
        stats = summary.statistics
        self.statistics = dict(stats.channel_message_counts) if stats is not None else None
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        if stats is not None and stats.chunk_count != len(indexes):
            raise McapDamage(f'the summary indexes {len(indexes)} chunks, its statistics count {stats.chunk_count}')
        if not indexes and (self.statistics is None or sum(self.statistics.values())):
            raise _NoSummary()    # unchunked messages, or no chunk index written: scan
        for c in indexes:
            end = c.chunk_start_offset + c.chunk_length
            if not (self.data_start <= c.chunk_start_offset and end + c.message_index_length <= footer.summary_start
                    and c.chunk_length >= 9):
                raise McapDamage(f'a chunk index points outside the data section (byte {c.chunk_start_offset})')
        for k, c in enumerate(indexes):
            end = c.chunk_start_offset + c.chunk_length
            self.chunks.append(Chunk(k, c.chunk_start_offset, c.chunk_length, c.message_start_time,
                                     c.message_end_time, self._message_index(end, c.message_index_length)))
        self.summary_start = footer.summary_start

    def _channel(self, channel):
        known = self.channels.get(channel.id)
        if known is not None and (known.topic, known.schema_id) != (channel.topic, channel.schema_id):
            raise McapDamage(f'channel {channel.id} is defined twice, as {known.topic} and as {channel.topic}')
        self.channels[channel.id] = channel

    def _message_index(self, offset, length):
        """{channel: count} from the message index records that fill offset .. offset + length; None
        when they are damaged (or there are none)."""
        stream = self._stream(offset, 'a message index', offset + length)
        records, counts = self._records(stream), {}
        try:
            while stream.pos < offset + length:
                index = next(records)
                if not isinstance(index, MessageIndex):
                    return None
                counts[index.channel_id] = counts.get(index.channel_id, 0) + len(index.records)
        except (McapDamage, *PARSE_ERRORS):
            return None
        return counts if length else None

    # --- no summary: scan the data section --------------------------------------------------------
    def _scan(self):
        stream = self._stream(self.data_start, 'a record')
        records = self._records(stream, emit_chunks=True)
        while True:
            at = stream.pos
            try:
                record = next(records)
            except McapDamage as e:
                self.notes.append(self._cut_short(at, e))
                break
            except PARSE_ERRORS as e:
                self.notes.append(f'unreadable from byte {at} on ({self.size - at} bytes: {type(e).__name__}: {e})')
                break
            if isinstance(record, (DataEnd, Footer)):
                break
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                try:
                    self._channel(record)
                except McapDamage as e:
                    self.notes.append(f'{e}; the scan stops there')
                    break
            elif isinstance(record, ChunkRecord):
                self.chunks.append(Chunk(len(self.chunks), at, stream.pos - at, record.message_start_time,
                                         record.message_end_time, None))
            elif isinstance(record, MessageIndex) and self.chunks:
                last = self.chunks[-1]
                last.counts = dict(last.counts or {})
                last.counts[record.channel_id] = last.counts.get(record.channel_id, 0) + len(record.records)
            elif isinstance(record, Message):
                self.bare.append((record.log_time, record.channel_id, record.data))

    def _cut_short(self, at, e):
        """Why the scan stopped at the record at byte `at` (a read past the file's end, `e`): the file ends
        inside it, or one of its fields runs past it. The package's EndOfFile says neither, so the
        record's opcode and length are read here."""
        self.f.seek(at)
        head = self.f.read(9)
        if len(head) < 9:
            return f'the file ends inside a record at byte {at}: truncated'
        op, n = struct.unpack('<BQ', head)
        if at + 9 + n <= self.size:
            return f'{e}; the scan stops there'
        try:
            kind = Opcode(op).name.lower().replace('_', ' ')
        except ValueError:
            kind = f'unknown kind {op}'
        return f'the file ends inside a {kind} record at byte {at} ({self.size - at} of its {9 + n} bytes): truncated'

    # --- reading a chunk --------------------------------------------------------------------------
    def _chunk_record(self, chunk):
        """The chunk record (mcap.records.Chunk) where the index says, of the length it says."""
        stream = self._stream(chunk.offset, f'the chunk record at byte {chunk.offset}', chunk.offset + chunk.length)
        try:
            record = next(self._records(stream, emit_chunks=True))    # McapDamage: longer than its index says
        except PARSE_ERRORS:
            record = None
        if not isinstance(record, ChunkRecord):
            raise McapDamage(f'no chunk record where the index says (byte {chunk.offset})')
        if stream.pos != chunk.offset + chunk.length:
            raise McapDamage(f'the chunk record at byte {chunk.offset} is {stream.pos - chunk.offset} bytes long, '
                             f'its index says {chunk.length}')
        return record

    def read_chunk(self, chunk):
        """[(log_time ns, channel id, data)] of one chunk in time order; McapDamage when it is unreadable."""
        record = self._chunk_record(chunk)
        start, end = record.message_start_time, record.message_end_time
        if (start, end) != (chunk.start_ns, chunk.end_ns):
            raise McapDamage('the chunk\'s time range differs from its index')
        if record.compression not in COMPRESSIONS:
            raise McapDamage(f'unknown chunk compression {record.compression!r}')
        try:
            records = breakup_chunk(record, validate_crc=True)
        except CRCValidationError:
            raise McapDamage('the chunk fails its checksum') from None
        except (EndOfFile, OverflowError, struct.error):    # a length that runs past the chunk's end
            raise McapDamage('a record in the chunk runs past its end') from None
        except PARSE_ERRORS as e:
            raise McapDamage(f'a record in the chunk does not parse ({type(e).__name__}: {e})') from None
        except Exception as e:    # zstandard.ZstdError, lz4's RuntimeError
            raise McapDamage(f'the chunk does not decompress ({record.compression}: {e})') from None
        out, counts = [], {}
        for r in records:
            if isinstance(r, Message):
                if not start <= r.log_time <= end:
                    raise McapDamage('a message is stamped outside its chunk\'s time range')
                out.append((r.log_time, r.channel_id, r.data))
                counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
            elif isinstance(r, Schema):
                self.schemas[r.id] = r
            elif isinstance(r, Channel):
                self._channel(r)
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
        return known.topic if known else None

    def schema_name(self, channel):
        known = self.channels.get(channel)
        schema = self.schemas.get(known.schema_id) if known else None
        return schema.name if schema else None

    def definitions(self):
        """{schema name: (encoding, text)} of the schemas seen so far."""
        out = {}
        for schema in self.schemas.values():
            try:
                out[schema.name] = (schema.encoding, bytes(schema.data).decode('utf-8'))
            except UnicodeDecodeError:
                pass
        return out


def patch_crcs(path):
    """Write the chunk CRCs and the summary CRC into an mcap file that rosbags wrote (it writes 0: no
    check), in place, so any reader can tell a damaged chunk or summary. Only uncompressed chunks;
    returns how many chunks got a CRC. McapDamage if the file is not a closed mcap. Own code: the
    mcap package writes CRCs only into a file it writes itself (mcap.writer.Writer)."""
    mf = McapFile(path)
    try:
        if not mf.indexed:
            raise McapDamage('; '.join(mf.notes) or 'no summary')
        patched = 0
        with open(path, 'r+b') as f:
            for chunk in mf.chunks:
                record = mf._chunk_record(chunk)
                if record.compression != '' or record.uncompressed_crc:
                    continue
                f.seek(chunk.offset + 9 + 8 + 8 + 8)    # opcode, length, start, end, uncompressed size
                f.write(struct.pack('<I', zlib.crc32(record.data)))
                patched += 1
            footer_at = mf.size - FOOTER_SIZE - MAGIC_SIZE
            f.seek(mf.summary_start)
            summary = f.read(footer_at + SUMMARY_CRC_AT - mf.summary_start)
            f.seek(footer_at + SUMMARY_CRC_AT)
            f.write(struct.pack('<I', zlib.crc32(summary)))
        return patched
    finally:
        mf.close()
