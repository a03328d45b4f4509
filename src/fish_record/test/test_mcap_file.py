"""fish_record.mcap_file beside the pinned mcap package it reads with: each test shows one thing the
package's own readers do not do (they raise, pass damage on, or run out of memory) and what
mcap_file does instead. Small bags (BagWriter with 2 KB chunks), damaged on purpose."""

import glob
import struct

import pytest
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from fish_record import bag as bag_module
from fish_record.bag import BagWriter
from fish_record.mcap_file import McapDamage, McapFile
from synthetic_bags import TS, T

N = 60          # messages, two of three on /a, in 4 chunks
CHUNK_DATA = 9 + 8 + 8 + 8 + 4 + 4 + 8    # where an uncompressed chunk's records start in its record


def string_cdr(text):
    return TS.serialize_cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')


@pytest.fixture
def mcap(tmp_path, monkeypatch):
    """A closed bag's mcap file (chunk and summary CRCs written), 4 chunks."""
    monkeypatch.setattr(bag_module, 'CHUNK_BYTES', 2000)
    w = BagWriter(str(tmp_path / 'bag'))
    w.add_topic('/a', 'std_msgs/msg/String')
    w.add_topic('/b', 'std_msgs/msg/String')
    for k in range(N):
        w.write('/a' if k % 3 else '/b', 10**8 * (k + 1), string_cdr(f'message {k:03d} ' + 'x' * 80))
    w.close()
    (path,) = glob.glob(str(tmp_path / 'bag' / '*.mcap'))
    return path


def chunk_indexes(path):
    with open(path, 'rb') as f:
        return sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def patch(path, offset, data):
    with open(path, 'r+b') as f:
        f.seek(offset)
        f.write(data)


def library_chunk(path, k):
    """Chunk k as the mcap package reads it (the record at its index's offset)."""
    with open(path, 'rb') as f:
        f.seek(chunk_indexes(path)[k].chunk_start_offset + 9)
        return Chunk.read(ReadDataStream(f))


def message_records(path, k):
    """File offsets of chunk k's message records (uncompressed chunk), from its message index."""
    c = chunk_indexes(path)[k]
    out = []
    with open(path, 'rb') as f:
        for offset in c.message_index_offsets.values():
            f.seek(offset)
            index = next(StreamReader(f, skip_magic=True).records)
            assert isinstance(index, MessageIndex)
            out += [c.chunk_start_offset + CHUNK_DATA + at for _, at in index.records]
    return sorted(out)


@pytest.fixture
def read():
    """McapFile(path), closed at the end of the test."""
    opened = []
    yield lambda path: opened.append(McapFile(path)) or opened[-1]
    for mf in opened:
        mf.close()


def messages(mf):
    out = []
    for c in mf.chunks:
        out += mf.read_chunk(c)
    return out


def test_the_library_reads_a_damaged_or_truncated_file_whole_or_not_at_all(mcap, read):
    """A damaged chunk ends the package's iter_messages; a file cut short (a recorder killed) it
    cannot open. mcap_file loses that chunk only, and scans the cut file for the chunks before it."""
    good = messages(read(mcap))
    assert len(good) == N and len(chunk_indexes(mcap)) == 4
    second = chunk_indexes(mcap)[1]
    patch(mcap, second.chunk_start_offset + second.chunk_length // 2, b'\xff' * 16)
    with open(mcap, 'rb') as f, pytest.raises(ValueError, match='crc validation failed'):
        list(make_reader(f, validate_crcs=True).iter_messages())
    mf = read(mcap)
    with pytest.raises(McapDamage, match='fails its checksum'):
        mf.read_chunk(mf.chunks[1])
    rest = [m for c in mf.chunks if c.index != 1 for m in mf.read_chunk(c)]
    assert rest == [m for m in good if not second.message_start_time <= m[0] <= second.message_end_time]
    assert len(rest) == N - sum(mf.chunks[1].counts.values())

    fourth = chunk_indexes(mcap)[3]
    with open(mcap, 'rb') as f:
        data = f.read(fourth.chunk_start_offset + 100)
    with open(mcap, 'wb') as f:
        f.write(data)
    with open(mcap, 'rb') as f, pytest.raises(McapError):      # no footer: what it reads there is no record
        make_reader(f).get_summary()
    mf = read(mcap)
    assert not mf.indexed and len(mf.chunks) == 3 and any('truncated' in n for n in mf.notes)
    assert [m for c in mf.chunks if c.index != 1 for m in mf.read_chunk(c)] == [
        m for m in rest if m[0] < fourth.message_start_time]


def test_a_damaged_length_is_damage_not_a_memory_error(mcap, read):
    """The package reads as many bytes as a length field says: a chunk whose data length is damaged
    to 2**62 makes its StreamReader allocate that (MemoryError). mcap_file bounds every read."""
    first = chunk_indexes(mcap)[0]
    patch(mcap, first.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4, struct.pack('<Q', 2**62))
    with open(mcap, 'rb') as f, pytest.raises(MemoryError):
        f.seek(first.chunk_start_offset)
        next(StreamReader(f, skip_magic=True, emit_chunks=True).records)
    mf = read(mcap)
    with pytest.raises(McapDamage, match='runs past'):
        mf.read_chunk(mf.chunks[0])
    assert sum(len(mf.read_chunk(c)) for c in mf.chunks[1:]) == N - sum(mf.chunks[0].counts.values())


def test_the_summary_crc_is_checked_here(mcap, read):
    """No reader of the package checks the summary CRC: a topic name damaged in the summary is read
    as it stands. mcap_file refuses the summary and finds the chunks by a scan."""
    with open(mcap, 'rb') as f:
        data = f.read()
    at = data.rindex(b'/a\x03\x00\x00\x00cdr')     # the summary's channel record of /a
    patch(mcap, at, b'/z')
    with open(mcap, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert '/z' in {c.topic for c in summary.channels.values()}
    mf = read(mcap)
    assert not mf.indexed and any('the summary section fails its checksum' in n for n in mf.notes)
    assert len(messages(mf)) == N
    assert {mf.topic_of(c) for c in mf.channels} == {'/a', '/b'}


def no_crc(path, k):
    patch(path, chunk_indexes(path)[k].chunk_start_offset + 9 + 24, struct.pack('<I', 0))


@pytest.mark.parametrize('damage, text', [
    ('time', 'stamped outside its chunk\'s time range'),
    ('channel', 'messages on channel 99, which no channel record defines'),
    ('opcode', 'its message index lists'),
])
def test_what_the_library_passes_a_chunk_check_refuses(mcap, read, damage, text):
    """A chunk without a CRC (rosbags' own, a writer with CRCs off), one message record damaged:
    breakup_chunk splits it without complaint (a record of unknown kind it skips). mcap_file
    checks the messages against the chunk's index and refuses the chunk."""
    no_crc(mcap, 0)
    message = message_records(mcap, 0)[2]
    if damage == 'time':
        patch(mcap, message + 9 + 2 + 4, struct.pack('<Q', 10**15))
    elif damage == 'channel':
        patch(mcap, message + 9, struct.pack('<H', 99))
    else:
        patch(mcap, message, b'\x80')
    listed = sum(read(mcap).chunks[0].counts.values())
    split = [r for r in breakup_chunk(library_chunk(mcap, 0), validate_crc=True) if isinstance(r, Message)]
    if damage == 'time':
        assert len(split) == listed and split[2].log_time == 10**15
    elif damage == 'channel':
        assert len(split) == listed and split[2].channel_id == 99
    else:
        assert len(split) == listed - 1
    mf = read(mcap)
    assert mf.indexed
    with pytest.raises(McapDamage, match=text):
        mf.read_chunk(mf.chunks[0])


def test_an_unknown_compression_is_named(tmp_path, read):
    """breakup_chunk takes any compression but zstd and lz4 for none and splits the compressed
    bytes as records: here into none, an empty chunk. mcap_file names the compression it cannot read."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    bag = tmp_path / 'bag'
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    w.open()
    c = w.add_connection('/a', 'std_msgs/msg/String', typestore=TS)
    for k in range(50):
        w.write(c, 10**8 * (k + 1), string_cdr(f'message {k}'))
    w.close()
    (path,) = glob.glob(str(bag / '*.mcap'))
    offset = chunk_indexes(path)[0].chunk_start_offset
    patch(path, offset + 9 + 8 + 8 + 8 + 4 + 4, b'zsta')
    chunk = library_chunk(path, 0)
    assert chunk.compression == 'zsta'
    assert breakup_chunk(chunk, validate_crc=True) == []     # zstd bytes split as records: none
    mf = read(path)
    with pytest.raises(McapDamage, match="unknown chunk compression 'zsta'"):
        mf.read_chunk(mf.chunks[0])
