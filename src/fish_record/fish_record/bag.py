"""rosbag2 bags through the pure-Python `rosbags` library: the writer recorder_node uses and the
reader behind player_node, bag_to_dataset and report_run. No rclpy here.

Bags are written as ROS 2 Jazzy writes them: rosbag2 metadata version 9, mcap storage by default
(sqlite3 by option), CDR serialisation, each topic's message definition and type hash from the
Jazzy type store, and each topic's offered QoS profiles, so `ros2 bag info/play` on a ROS machine,
the mcap tools and rosbags itself all read them. An mcap gets its chunk and summary CRCs on close
(rosbags writes none), so a damaged chunk is told from a good one by any reader.

Reading accounts for every message the bag says it holds. An mcap is read chunk by chunk
(fish_record.mcap_file: a damaged chunk costs that chunk only); sqlite3 through rosbags. After a
read, `BagReader.loss` (ReadLoss) says, per topic, how many messages were expected (metadata.yaml,
and the mcap's own summary), how many were read and how many were lost: unreadable chunks, a
truncated or missing file, messages that do not deserialize, a topic whose type differs between
metadata.yaml and the mcap. A read that lost anything raises BagIncomplete at its end, with that
account in one line, unless the reader was opened with allow_partial=True: then the readable
messages are delivered and `loss` says what was skipped.
"""

import functools
import glob
import heapq
import os
import stat
from collections import Counter
from dataclasses import dataclass, field

import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from .mcap_file import McapDamage, McapFile, patch_crcs

BAG_VERSION = 9  # the rosbag2 metadata version Jazzy writes
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
# mcap chunk size: what one damaged chunk of a recording costs (~350 odometry messages; rosbags' own is 1 MiB)
CHUNK_BYTES = 256 * 1024


class BagError(RuntimeError):
    """A bag that cannot be written or read; the message says which and why."""


class BagIncomplete(BagError):
    """A read that could not deliver every message the bag holds; `loss` (ReadLoss) says what was lost."""

    def __init__(self, loss):
        super().__init__(loss.describe() + '; --allow-partial (player_node: allow_partial:=true) reads the rest')
        self.loss = loss


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    return get_typestore(Stores.ROS2_JAZZY)


def _time(ns):
    ns = max(0, int(ns))
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def make_qos(history, depth, reliability, durability, deadline_ns=0, lifespan_ns=0, liveliness=0,
             liveliness_lease_ns=0, avoid_ros_namespace_conventions=False):
    """rosbags Qos from the rmw enum values (0 system default, 1 keep last / reliable / transient local ...)
    and durations in ns (an infinite one, 2**63 - 1 ns, is stored as rosbag2 stores it)."""
    def enum(cls, value):
        try:
            return cls(int(value))
        except ValueError:
            return cls(cls.UNKNOWN)

    return Qos(enum(QosHistory, history), int(depth), enum(QosReliability, reliability),
               enum(QosDurability, durability), _time(deadline_ns), _time(lifespan_ns),
               enum(QosLiveliness, liveliness), _time(liveliness_lease_ns), bool(avoid_ros_namespace_conventions))


class BagWriter:
    """Write raw CDR messages to a new bag directory. Not thread-safe: call from one thread."""

    def __init__(self, path, storage='mcap'):
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}; use one of {sorted(STORAGES)}')
        if os.path.lexists(path):
            raise BagError(f'{path} exists already; a bag is never overwritten')
        self.path = os.fspath(path)
        self.storage = storage
        self.counts = {}
        self._connections = {}
        try:
            self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
            self._writer.open()
        except Exception as e:
            raise BagError(f'cannot create bag {path}: {e}') from e

    def add_topic(self, topic, msgtype, qos_profiles=()):
        """Register a topic ('nav_msgs/msg/Odometry' style type) before writing to it."""
        if topic in self._connections:
            return
        try:
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, typestore=jazzy_typestore(), offered_qos_profiles=list(qos_profiles))
        except KeyError as e:
            raise BagError(f'{topic}: type {msgtype} is not in the Jazzy type store') from e
        self.counts[topic] = 0

    def write(self, topic, timestamp_ns, data):
        """Raises BagError when the storage refuses (disk full, file gone)."""
        try:
            self._writer.write(self._connections[topic], int(timestamp_ns), bytes(data))
            storage = getattr(self._writer, 'storage', None)    # rosbags' McapWriter (pinned 0.11.9)
            chunk = getattr(storage, 'chunk', None)
            if chunk is not None and chunk.bio.tell() > CHUNK_BYTES:
                storage.close_chunk()
        except (OSError, ValueError) as e:
            raise BagError(f'{self.path}: cannot write a message on {topic}: {e}') from e
        self.counts[topic] += 1

    def close(self):
        """Finish the bag (mcap summary and CRCs, metadata.yaml); safe to call twice. BagError when that fails."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if self.storage == 'mcap':
                for name in sorted(glob.glob(os.path.join(glob.escape(self.path), '*.mcap'))):
                    patch_crcs(name)
        except (OSError, ValueError, McapDamage) as e:
            raise BagError(f'{self.path}: cannot close the bag: {e}') from e


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int       # messages the bag says it holds (metadata.yaml; the larger of it and the mcap's summary)
    qos: list


@dataclass
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int   # when the recorder received it
    data: bytes         # CDR


@dataclass
class ReadLoss:
    """What one read of a bag delivered, of what the bag says it holds, per topic read."""
    path: str
    expected: dict                                   # topic -> messages the bag lists
    read: Counter = field(default_factory=Counter)   # topic -> messages read from the storage
    bad: Counter = field(default_factory=Counter)    # topic -> read but unusable (do not deserialize ...)
    unchecked: Counter = field(default_factory=Counter)   # topic -> not deserialised (type unknown here)
    why_bad: dict = field(default_factory=dict)      # topic -> the first reason
    chunks: int = 0                                  # chunks the read needed
    bad_chunks: list = field(default_factory=list)   # each: which chunk, why, what it held
    notes: list = field(default_factory=list)        # file-level problems (summary, truncation, missing file)

    def missing(self):
        """{topic: messages listed but not read}."""
        return {t: n - self.read[t] for t, n in self.expected.items() if n > self.read[t]}

    def lost(self):
        """{topic: messages the read could not deliver (missing + unusable)}."""
        out = Counter(self.missing())
        out.update(self.bad)
        return {t: n for t, n in sorted(out.items()) if n}

    @property
    def delivered(self):
        return sum(self.read.values()) - sum(self.bad.values())

    @property
    def complete(self):
        return not self.lost()

    def describe(self, verb='unreadable'):
        """One line: how many of how many messages were lost, per topic, and why."""
        lost = self.lost()
        total = sum(self.expected.values())
        per_topic = ', '.join(f'{t} {n} of {self.expected.get(t, self.read[t])}' for t, n in lost.items())
        parts = [f'{self.path}: {sum(lost.values())} of {total} messages {verb} ({per_topic})' if lost
                 else f'{self.path}: all {total} messages read']
        if self.bad_chunks:
            parts.append(f'{len(self.bad_chunks)} of {self.chunks} chunks unreadable: ' + '; '.join(self.bad_chunks[:3])
                         + (f'; ... {len(self.bad_chunks) - 3} more' if len(self.bad_chunks) > 3 else ''))
        for t, n in sorted(self.bad.items()):
            parts.append(f'{n} on {t} unusable: {self.why_bad[t]}')
        parts += self.notes
        return '; '.join(parts)

    def as_dict(self):
        return {'expected': dict(self.expected), 'read': dict(self.read), 'lost': self.lost(),
                'unusable': dict(self.bad), 'chunks': self.chunks, 'bad_chunks': list(self.bad_chunks),
                'notes': list(self.notes)}


def _fail(path, what):
    raise BagError(f'{path}: {what}')


def _check_bag_path(path):
    if not path:
        raise BagError('no bag given (the path is empty)')
    try:
        st = os.stat(path)
    except FileNotFoundError:
        parent = os.path.dirname(os.path.abspath(path))
        hint = '' if os.path.isdir(parent) else f' ({parent} does not exist either)'
        raise BagError(f'{path}: no such bag{hint}') from None
    except PermissionError:
        raise BagError(f'{path}: permission denied') from None
    except OSError as e:
        raise BagError(f'{path}: cannot be read as a bag ({e.strerror})') from None
    except ValueError as e:     # an embedded NUL byte
        raise BagError(f'{path!r}: not a path ({e})') from None
    if not stat.S_ISDIR(st.st_mode):
        if os.path.basename(path) == 'metadata.yaml' or path.endswith(('.mcap', '.db3')):
            raise BagError(f'{path} is a file of a bag: give the bag directory, {os.path.dirname(path) or "."}')
        raise BagError(f'{path} is a file, not a bag directory (a rosbag2 bag is a directory with metadata.yaml)')
    if not os.access(path, os.R_OK | os.X_OK):
        raise BagError(f'{path}: permission denied')
    metadata = os.path.join(path, 'metadata.yaml')
    if not os.path.lexists(metadata):
        if glob.glob(os.path.join(glob.escape(path), '*.mcap')) or glob.glob(os.path.join(glob.escape(path), '*.db3')):
            raise NeverClosed(f'{path}: no metadata.yaml: a recording that was never closed (recorder killed, or '
                              'still recording); '
                              'a bag closed on SIGINT/SIGTERM has one (--allow-partial recovers what an mcap '
                              'recording had written)')
        raise BagError(f'{path}: no metadata.yaml: not a rosbag2 bag')
    return metadata


class NeverClosed(BagError):
    """A bag directory with storage files but no metadata.yaml."""


def _read_metadata(path, metadata):
    """(storage, compression mode, [file names], {topic: TopicInfo}) from metadata.yaml; BagError naming
    the file and what is wrong."""
    from rosbags.rosbag2.metadata import parse_qos
    try:
        with open(metadata, 'rb') as f:
            text = f.read()
    except OSError as e:
        raise BagError(f'{metadata}: cannot be read ({e.strerror})') from None
    try:
        doc = yaml.safe_load(text.decode('utf-8'))
    except (UnicodeDecodeError, yaml.YAMLError) as e:
        mark = getattr(e, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise BagError(f'{metadata}: damaged (not YAML{where})') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        _fail(metadata, 'damaged (no rosbag2_bagfile_information)')
    try:
        version = int(info['version'])
        storage = str(info['storage_identifier'])
        files = [os.path.basename(str(p)) for p in info['relative_file_paths']]
        entries = info['topics_with_message_count'] or []
        mode = str(info.get('compression_mode') or '').lower()
        topics = {}
        for entry in entries:
            meta = entry['topic_metadata']
            name, msgtype, count = str(meta['name']), str(meta['type']), int(entry['message_count'])
            if meta.get('serialization_format', 'cdr') != 'cdr':
                _fail(metadata, f'{name} is serialised as {meta["serialization_format"]!r}; only cdr is read')
            if count < 0 or msgtype.count('/') != 2:
                _fail(metadata, f'damaged (topic {name}: type {msgtype!r}, {count} messages)')
            try:
                qos = parse_qos(meta.get('offered_qos_profiles', []))
            except Exception:
                qos = []
            if name in topics:
                topics[name].count += count
            else:
                topics[name] = TopicInfo(name, msgtype, count, qos)
    except BagError:
        raise
    except KeyError as e:
        raise BagError(f'{metadata}: damaged (no {e.args[0]!r})') from None
    except (TypeError, ValueError, AttributeError) as e:
        raise BagError(f'{metadata}: damaged ({type(e).__name__}: {e})') from None
    if version > 9:
        _fail(metadata, f'rosbag2 version {version}; this reader knows up to 9')
    if storage not in STORAGES:
        _fail(metadata, f'storage {storage!r} is not one of {sorted(STORAGES)}')
    if not files:
        _fail(metadata, 'lists no storage file')
    return storage, mode if mode != 'none' else '', files, topics


def _channel_qos(mf, channel):
    """The offered QoS profiles rosbag2 keeps in an mcap channel's metadata ([] if none)."""
    from rosbags.rosbag2.metadata import parse_qos
    try:
        return parse_qos(mf.channels[channel].metadata.get('offered_qos_profiles', ''))
    except Exception:
        return []


class BagReader:
    """Read a rosbag2 bag (mcap or sqlite3, any version rosbags supports); a context manager.
    allow_partial: a read that loses messages delivers the rest and records the loss in `loss`
    instead of raising BagIncomplete at its end."""

    def __init__(self, path, allow_partial=False):
        path = os.fspath(path)
        self.path, self.allow_partial = path, allow_partial
        self.notes, self.loss = [], None
        self._files, self._rosbags, self._salvage = [], None, None
        self.typestore = jazzy_typestore()
        try:
            metadata = _check_bag_path(path)
        except NeverClosed:
            mcaps = sorted(os.path.basename(f) for f in glob.glob(os.path.join(glob.escape(path), '*.mcap')))
            if not allow_partial or not mcaps:
                raise
            self._recover(mcaps)
            return
        self.storage, compression, files, self._topics = _read_metadata(path, metadata)
        missing = [f for f in files if not os.path.exists(os.path.join(path, f))]
        if missing:
            what = f'{", ".join(missing)} (listed in metadata.yaml) missing'
            if not allow_partial or len(missing) == len(files):
                raise BagError(f'{path}: {what}')
            self.notes.append(what)
        if self.storage == 'mcap' and not compression:
            self._open_mcap([f for f in files if f not in missing])
        else:
            self._open_rosbags([f for f in files if f not in missing])

    def _open_mcap(self, files, check_metadata=True):
        definitions, counts = {}, Counter()
        for name in files:
            full = os.path.join(self.path, name)
            try:
                mf = McapFile(full)
            except (McapDamage, OSError) as e:
                what = f'{full}: {e.strerror if isinstance(e, OSError) and e.strerror else e}'
                if not self.allow_partial or len(files) == 1:
                    self.close()
                    raise BagError(what) from None
                self.notes.append(what)
                continue
            self._files.append((name, mf))
            self.notes += [f'{name}: {n}' for n in mf.notes]
            definitions.update(mf.definitions())
            if mf.indexed and mf.statistics is not None:
                for channel, n in mf.statistics.items():
                    counts[mf.topic_of(channel)] += n
        if not check_metadata:
            return
        for name, mf in self._files:
            for channel in mf.channels:
                topic, schema = mf.topic_of(channel), mf.schema_name(channel)
                info = self._topics.get(topic)
                if info is None:
                    self.notes.append(f'{name} has a topic {topic} that metadata.yaml does not list (not read)')
                elif schema and schema != info.msgtype:
                    self.notes.append(f'{topic} is {info.msgtype} in metadata.yaml, {schema} in {name}')
        if all(mf.indexed and mf.statistics is not None for _, mf in self._files) and len(self._files) == len(files):
            for topic, info in self._topics.items():
                if counts[topic] != info.count:
                    self.notes.append(f'metadata.yaml lists {info.count} messages on {topic}, the mcap '
                                      f'{counts[topic]}')
                    info.count = max(info.count, counts[topic])
        self._register_types(definitions)

    def _recover(self, files):
        """A recording that was never closed: its topics and types from the mcap's own records (read
        through once), its counts unknown (the messages read are what is expected; what the recorder
        still held when it died is lost uncounted)."""
        self.storage, self._topics = 'mcap', {}
        self._open_mcap(files, check_metadata=False)
        counts = Counter()
        for _, mf in self._files:
            for c in mf.chunks:
                try:
                    for _, ch, _ in mf.read_chunk(c):
                        counts[mf.topic_of(ch)] += 1
                except McapDamage:
                    pass
            for _, ch, _ in mf.bare:
                counts[mf.topic_of(ch)] += 1
        for name, mf in self._files:
            for channel in mf.channels:
                topic = mf.topic_of(channel)
                if topic not in self._topics and mf.schema_name(channel):
                    self._topics[topic] = TopicInfo(topic, mf.schema_name(channel), counts[topic],
                                                    _channel_qos(mf, channel))
        self._register_types({k: v for _, mf in self._files for k, v in mf.definitions().items()})
        chunks = sum(len(mf.chunks) for _, mf in self._files)
        self.notes.insert(0, f'no metadata.yaml: a recording that was never closed, recovered from {chunks} chunks '
                             f'({sum(counts.values())} messages); what the recorder had not written yet is lost, '
                             'uncounted')

    def _open_rosbags(self, files):
        self._salvage = None
        try:
            self._rosbags = Reader(self.path)
            self._rosbags.open()
        except Exception as e:
            self._rosbags = None
            what = f'cannot open its {self.storage} storage ({type(e).__name__}: {e})'
            if not (self.allow_partial and self.storage == 'sqlite3'):
                total = sum(i.count for i in self._topics.values())
                hint = '; --allow-partial salvages the rows that still read' if self.storage == 'sqlite3' else ''
                raise BagError(f'{self.path}: {what}: its {total} messages unreadable{hint}') from None
            self._salvage = files
            self.notes.append(f'{what}; salvaged row by row')
            return
        self._register_types({c.msgtype: ('ros2msg' if c.msgdef.format.name == 'MSG' else 'ros2idl', c.msgdef.data)
                              for c in self._rosbags.connections if c.msgdef and c.msgdef.data})

    def _register_types(self, definitions):
        """Types the Jazzy store lacks, from the definitions the bag carries (else their messages stay raw)."""
        extra = {}
        for msgtype, (encoding, text) in definitions.items():
            if msgtype in self.typestore.fielddefs or not text:
                continue
            try:
                extra.update(get_types_from_idl(text) if encoding == 'ros2idl' else get_types_from_msg(text, msgtype))
            except Exception:
                pass
        if extra:
            self.typestore = get_typestore(Stores.ROS2_JAZZY)
            try:
                self.typestore.register(extra)
            except Exception:
                self.typestore = jazzy_typestore()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        for _, mf in self._files:
            mf.close()
        self._files = []
        if self._rosbags is not None:
            self._rosbags.close()
            self._rosbags = None

    def topics(self):
        """{topic: TopicInfo} from the bag's metadata."""
        return {t: TopicInfo(i.name, i.msgtype, i.count, list(i.qos)) for t, i in self._topics.items()}

    def _wanted(self, topics):
        if topics is None:
            return set(self._topics)
        missing = set(topics) - set(self._topics)
        if missing:
            raise BagError(f'{self.path}: no topic {sorted(missing)} in the bag (it has {sorted(self._topics)})')
        return set(topics)

    def _raw_mcap(self, wanted, loss):
        """(topic, time, data, conflict) of the readable messages of the wanted topics, file by file."""
        for name, mf in self._files:
            def needed(c, mf=mf):
                # from a scan, channels are known only once the chunk that defines them is read: read all
                return (not mf.indexed or c.counts is None
                        or any(n and mf.topic_of(ch) in wanted for ch, n in c.counts.items()))

            def source(c, mf=mf, name=name):
                yield c.start_ns, c.index, -1, None, None     # places the chunk in time before it is read
                try:
                    messages = mf.read_chunk(c)
                except McapDamage as e:
                    held = Counter()
                    for ch, n in (c.counts or {}).items():
                        if mf.topic_of(ch) in wanted:
                            held[mf.topic_of(ch)] += n
                    what = ', '.join(f'{n} on {t}' for t, n in sorted(held.items())) or 'contents unknown'
                    loss.bad_chunks.append(f'{name} chunk {c.index + 1} of {len(mf.chunks)} at byte {c.offset} '
                                           f'({what}): {e}')
                    return
                for k, (t, ch, data) in enumerate(messages):
                    if mf.topic_of(ch) in wanted:
                        yield t, c.index, k, ch, data

            chunks = [c for c in mf.chunks if needed(c)]
            loss.chunks += len(chunks)
            sources = [source(c) for c in chunks]
            sources.append(sorted(((t, -1, k, ch, d) for k, (t, ch, d) in enumerate(mf.bare)
                                   if mf.topic_of(ch) in wanted), key=lambda m: (m[0], m[2])))
            for t, _, k, ch, data in heapq.merge(*sources, key=lambda m: (m[0], m[1], m[2])):
                if k < 0:
                    continue
                topic, schema = mf.topic_of(ch), mf.schema_name(ch)
                msgtype = self._topics[topic].msgtype
                conflict = (f'recorded as {schema} in {name}, as {msgtype} in metadata.yaml'
                            if schema and schema != msgtype else None)
                yield topic, t, data, conflict

    def _raw_rosbags(self, wanted, loss):
        conns = [c for c in self._rosbags.connections if c.topic in wanted]
        if not conns:
            return
        try:
            for c, t, raw in self._rosbags.messages(connections=conns):
                yield c.topic, t, raw, None
        except Exception as e:
            loss.notes.append(f'reading stopped after {sum(loss.read.values())} messages ({type(e).__name__}: {e})')

    def _raw_salvaged(self, wanted, loss):
        """A damaged sqlite3 file read in rowid ranges, a failing range halved down to single rows, so
        only the rows on damaged pages are lost (sqlite3 has no checksums: what still parses is read)."""
        import apsw
        for name in self._salvage:
            full = os.path.join(self.path, name)
            rows, bad = [], [0]
            try:
                conn = apsw.Connection(f'file:{full}?immutable=1',
                                       flags=apsw.SQLITE_OPEN_READONLY | apsw.SQLITE_OPEN_URI)
                topics = {i: t for i, t in conn.execute('SELECT id, name FROM topics') if t in wanted}
            except apsw.Error as e:
                loss.notes.append(f'{name}: its topics table is unreadable ({e})')
                continue
            try:
                last = conn.execute('SELECT max(id) FROM messages').fetchone()[0] or 0
            except apsw.Error:       # rosbag2 numbers rows 1, 2, ... in the order written
                last = sum(i.count for i in self._topics.values()) + 1000

            def take(a, b):
                try:
                    rows.extend(conn.execute('SELECT topic_id, timestamp, data FROM messages WHERE id >= ? AND id < ?',
                                             (a, b)))
                except apsw.Error:
                    if b - a == 1:
                        bad[0] += 1
                    else:
                        take(a, (a + b) // 2)
                        take((a + b) // 2, b)

            for a in range(0, last + 1, 256):
                take(a, a + 256)
            conn.close()
            if bad[0]:
                loss.notes.append(f'{name}: {bad[0]} rows unreadable')
            rows = sorted((r for r in rows if r[0] in topics), key=lambda r: r[1])
            for topic_id, t, data in rows:
                yield topics[topic_id], t, bytes(data), None

    def _read(self, topics, decode):
        wanted = self._wanted(topics)
        loss = ReadLoss(self.path, {t: self._topics[t].count for t in sorted(wanted)}, notes=list(self.notes))
        self.loss = loss
        raw = (self._raw_salvaged if self._salvage is not None else
               self._raw_mcap if self._rosbags is None else self._raw_rosbags)
        for topic, t, data, conflict in raw(wanted, loss):
            loss.read[topic] += 1
            msgtype = self._topics[topic].msgtype
            if conflict:
                self._unusable(loss, topic, conflict)
                continue
            m, obj = BagMessage(topic, msgtype, t, data), None
            if decode:
                if msgtype not in self.typestore.fielddefs:
                    if decode == 'check':
                        loss.unchecked[topic] += 1
                        yield m, None
                    else:
                        self._unusable(loss, topic, f'type {msgtype} is unknown to the reader')
                    continue
                try:
                    obj = self.typestore.deserialize_cdr(data, msgtype)
                except Exception as e:
                    self._unusable(loss, topic, f'a {msgtype} that does not deserialize ({type(e).__name__}: {e})')
                    continue
            yield m, obj
        if not loss.complete and not self.allow_partial:
            raise BagIncomplete(loss)

    @staticmethod
    def _unusable(loss, topic, why):
        loss.bad[topic] += 1
        loss.why_bad.setdefault(topic, why)

    def messages(self, topics=None, check=False):
        """BagMessage per readable message in timestamp order (per storage file), optionally only the
        given topics. check: deserialise each (where the type is known) and skip those that do not."""
        for m, _ in self._read(topics, 'check' if check else None):
            yield m

    def decode(self, message):
        """The message as a rosbags object (attributes like the ROS message's)."""
        try:
            return self.typestore.deserialize_cdr(message.data, message.msgtype)
        except Exception as e:
            raise BagError(f'{self.path}: cannot decode a {message.msgtype} on {message.topic}: {e}') from e

    def decoded(self, topics=None):
        """(BagMessage, decoded message) pairs in timestamp order; a message that does not deserialise
        counts as lost."""
        yield from self._read(topics, 'decode')

    def verify(self, topics=None):
        """Read (and deserialise where the type is known) every message of the topics; the ReadLoss.
        Never raises BagIncomplete."""
        allow, self.allow_partial = self.allow_partial, True
        try:
            for _ in self._read(topics, 'check'):
                pass
        finally:
            self.allow_partial = allow
        return self.loss


def warn_read_losses(bag, account):
    """Print (stderr) what a partial read skipped and how many messages validation refused per topic; `account`
    holds `skipped`, `refused` and `first_refusal` (bag_to_dataset's per-bag summary, report_run's report)."""
    import sys
    if account['skipped']:
        print(f'warning: {account["skipped"]}', file=sys.stderr)
    for topic, n in account['refused'].items():
        print(f'warning: {bag}: {n} messages on {topic} refused ({account["first_refusal"][topic]})', file=sys.stderr)
