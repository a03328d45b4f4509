"""Damaged and wrong bags against every tool that reads them: bag_to_dataset, report_run (in process)
and player_node (a process from the source tree, DDS discovery off). Each case builds its bag from a
good synthetic session (3 mcap chunks, or one sqlite3 file) and damages it one way; per tool and mode
(strict, --allow-partial / allow_partial:=true) the table gives the exit status and what the output
must say. Every refusal is one `[fatal] ...` line naming the bag or its file, never a Traceback; a
partial read says how much it skipped. The loss counts are checked against the mcap package's own
message reader (make_reader().iter_messages(), which fish_record.mcap_file does not use: it shares
only the package's record parsers) in test_a_damaged_chunk_costs_exactly_its_messages."""

import glob
import math
import os
import random
import shutil
import struct
import subprocess
import sys
from dataclasses import dataclass, field

import pytest
import yaml

from fish_record.bag import BagError, BagIncomplete, BagReader, BagWriter
from fish_record.bag_dataset import main as dataset_main
from fish_record.report import main as report_main
from synthetic_bags import LATCHED, RELIABLE, TS, T, command_cdr, odom_cdr, path_cdr, sent_cdr

SECONDS, RATE, V = 24.0, 30.0, 0.01     # a 24 s session at 30 Hz: ~720 odometry, 3 mcap chunks
X0, Y0, YAW = 0.3, 0.15, math.pi / 2
COMMANDS = [0.5 + 0.6 * k for k in range(38)]


# --- the good session and its variants ------------------------------------------------------------
def write_session(path, storage='mcap', frame='tank', odom_type='nav_msgs/msg/Odometry', garbage_odom=(),
                  messages=True):
    """A recorded session: latched path, 30 Hz odometry swimming +y, a command every 0.6 s with its
    fish/coil_sent. garbage_odom: indices of odometry messages written as bytes that do not deserialize."""
    w = BagWriter(str(path), storage)
    w.add_topic('/fish/path', 'nav_msgs/msg/Path', [LATCHED])
    w.add_topic('/fish/odom', odom_type, [RELIABLE])
    w.add_topic('/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray', [RELIABLE])
    w.add_topic('/fish/coil_sent', 'diagnostic_msgs/msg/DiagnosticArray', [RELIABLE])
    if messages:
        w.write('/fish/path', 1_000_000, path_cdr(0, [(X0, 0.1 + 0.01 * k, YAW) for k in range(41)]))
        events = [(round(k / RATE * 1e9), 'odom', k) for k in range(int(SECONDS * RATE))]
        events += [(round(t * 1e9), 'cmd', t) for t in COMMANDS]
        for t, kind, item in sorted(events):
            if kind == 'odom':
                data = (odom_cdr(t, (X0, Y0 + V * t * 1e-9, YAW, 0.0, V, 0.0), frame) if odom_type.endswith('Odometry')
                        else string_cdr(f'odom {item}'))
                if item in garbage_odom:
                    data = b'\x00\x01\x00\x00' + b'\xff' * 9
                w.write('/fish/odom', t + 2_000_000, data)
            else:
                w.write('/fish/coil_cmd', t + 1_000_000, command_cdr(0.2, 0.3))
                w.write('/fish/coil_sent', t + 1_500_000, sent_cdr(t, {
                    'kind': 'command', 'result': 'acked', 'sent_ns': t, 'left_on_time_s': 0.2,
                    'right_on_time_s': 0.3}))
    w.close()


def string_cdr(text):
    return TS.serialize_cdr(T['std_msgs/msg/String'](data=text), 'std_msgs/msg/String')


def storage_file(bag):
    (f,) = glob.glob(os.path.join(bag, '*.mcap')) + glob.glob(os.path.join(bag, '*.db3'))
    return f


def chunk_indexes(mcap):
    """The chunk indexes of a good mcap, read by the mcap package (not by the code under test)."""
    from mcap.reader import make_reader
    with open(mcap, 'rb') as f:
        return sorted(make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset)


def damage(file, offset, n, seed=0):
    data = bytearray(open(file, 'rb').read())
    r = random.Random(seed)
    for i in range(offset, min(offset + n, len(data))):
        data[i] = r.randrange(256)
    open(file, 'wb').write(bytes(data))


def cut(file, size):
    data = open(file, 'rb').read()
    open(file, 'wb').write(data[:size])


def edit_metadata(bag, change):
    path = os.path.join(bag, 'metadata.yaml')
    doc = yaml.safe_load(open(path))
    change(doc['rosbag2_bagfile_information'])
    open(path, 'w').write(yaml.safe_dump(doc))


def topic_entry(info, name):
    return next(t for t in info['topics_with_message_count'] if t['topic_metadata']['name'] == name)


def damage_chunk(bag, k=1, n=2000):
    mcap = storage_file(bag)
    c = chunk_indexes(mcap)[k]
    damage(mcap, c.chunk_start_offset + c.chunk_length // 2 - n // 2, n)


def zero_crcs(bag):
    """What a writer without CRCs leaves (rosbags itself, older recordings)."""
    mcap = storage_file(bag)
    with open(mcap, 'r+b') as f:
        for c in chunk_indexes(mcap):
            f.seek(c.chunk_start_offset + 9 + 24)
            f.write(struct.pack('<I', 0))
        f.seek(os.path.getsize(mcap) - 8 - 4)
        f.write(struct.pack('<I', 0))


def damage_summary(bag):
    from mcap.stream_reader import StreamReader
    mcap = storage_file(bag)
    footer_at = os.path.getsize(mcap) - 37     # the footer record (29 bytes) and the closing magic
    with open(mcap, 'rb') as f:
        f.seek(footer_at)
        start = next(StreamReader(f, skip_magic=True).records).summary_start
    damage(mcap, start + (footer_at - start) // 2, 64)


def overcount(bag):
    edit_metadata(bag, lambda info: topic_entry(info, '/fish/odom').__setitem__(
        'message_count', topic_entry(info, '/fish/odom')['message_count'] + 100))


def retype_coil_cmd(bag):
    edit_metadata(bag, lambda info: topic_entry(info, '/fish/coil_cmd')['topic_metadata'].__setitem__(
        'type', 'foo_msgs/msg/Bar'))


def drop_topics_key(bag):
    edit_metadata(bag, lambda info: info.pop('topics_with_message_count'))


def kill_recorder(bag):
    """What a recorder killed while writing its third chunk leaves: two chunks, part of the third."""
    mcap = storage_file(bag)
    third = chunk_indexes(mcap)[2]
    os.remove(os.path.join(bag, 'metadata.yaml'))
    cut(mcap, third.chunk_start_offset + 500)


def empty_dir(bag):
    shutil.rmtree(bag)
    os.mkdir(bag)


def mcap_path(bag):
    return storage_file(bag)


def typo(bag):
    return bag + '_typo'


@dataclass
class Case:
    name: str
    build: dict                 # write_session arguments
    mutate: object = None       # f(bag dir) -> None, or the path to give the tools instead
    strict: tuple = (0, '')     # (exit status, text the output must hold) without the partial flag
    partial: tuple = None       # the same with it (None: as strict)
    tools: dict = field(default_factory=dict)   # tool -> (strict, partial) where it differs


CASES = [
    Case('good mcap', {}),
    Case('good sqlite3', {'storage': 'sqlite3'}),
    Case('damaged chunk', {}, damage_chunk, (2, 'fails its checksum'), (0, 'skipped')),
    Case('damaged chunk without CRCs', {}, lambda b: (zero_crcs(b), damage_chunk(b)), (2, 'unreadable'),
         (0, 'skipped')),
    Case('truncated mcap', {}, lambda b: cut(storage_file(b), int(os.path.getsize(storage_file(b)) * 0.75)),
         (2, 'truncated'), (0, 'truncated')),
    Case('mcap cut inside its header', {}, lambda b: cut(storage_file(b), 40), (2, 'header')),
    Case('empty mcap file', {}, lambda b: cut(storage_file(b), 0), (2, 'is empty')),
    Case('not an mcap', {}, lambda b: open(storage_file(b), 'wb').write(random.Random(1).randbytes(4096)),
         (2, 'not an mcap file')),
    Case('damaged summary', {}, damage_summary, (0, 'summary section fails its checksum')),
    Case('metadata.yaml garbage', {}, lambda b: open(os.path.join(b, 'metadata.yaml'), 'wb').write(
        random.Random(2).randbytes(300)), (2, 'metadata.yaml: damaged')),
    Case('metadata.yaml of something else', {}, lambda b: open(os.path.join(b, 'metadata.yaml'), 'w').write(
        'hello: 1\n'), (2, 'no rosbag2_bagfile_information')),
    Case('metadata.yaml without topics', {}, drop_topics_key, (2, 'metadata.yaml: damaged')),
    Case('metadata.yaml lists more than stored', {}, overcount, (2, '/fish/odom 100 of'), (0, 'skipped')),
    Case('metadata.yaml missing', {}, lambda b: os.remove(os.path.join(b, 'metadata.yaml')), (2, 'never closed'),
         (0, 'never closed, recovered from 3 chunks')),
    Case('recorder killed: no metadata.yaml, mcap cut in a chunk', {}, kill_recorder, (2, 'never closed'),
         (0, 'recovered from 2 chunks')),
    Case('storage file missing', {}, lambda b: os.remove(storage_file(b)), (2, 'missing')),
    Case('a directory that is not a bag', {}, empty_dir, (2, 'not a rosbag2 bag')),
    Case('the mcap file given', {}, mcap_path, (2, 'is a file of a bag')),
    Case('path typo', {}, typo, (2, 'no such bag')),
    Case('odometry of another type', {'odom_type': 'std_msgs/msg/String'}, None,
         (2, 'recorded as std_msgs/msg/String'), tools={'player': ((0, ''), (0, ''))}),
    Case('a topic of an unknown type', {}, retype_coil_cmd, (0, 'foo_msgs/msg/Bar in metadata.yaml'),
         tools={'player': ((2, 'cannot publish foo_msgs/msg/Bar'), (0, 'not played: /fish/coil_cmd'))}),
    Case('messages that do not deserialize', {'garbage_odom': (100, 101, 102, 400, 600)}, None,
         (2, '5 on /fish/odom unusable'), (0, 'skipped')),
    Case('empty bag', {'messages': False}, None, (2, 'recorded empty'),
         tools={'player': ((2, 'nothing to play'), None)}),
    Case('odometry all refused by validation', {'frame': 'world'}, None, (2, 'is a valid odometry'),
         tools={'player': ((0, ''), (0, ''))}),
    Case('damaged sqlite3', {'storage': 'sqlite3'},
         lambda b: damage(storage_file(b), os.path.getsize(storage_file(b)) // 2, 2000), (2, 'malformed'),
         (0, 'salvaged row by row')),
    Case('truncated sqlite3', {'storage': 'sqlite3'}, lambda b: cut(storage_file(b), 300_000), (2, 'malformed'),
         (2, 'topics table is unreadable')),
    Case('sqlite3 header destroyed', {'storage': 'sqlite3'}, lambda b: damage(storage_file(b), 0, 100),
         (2, 'not a database')),
    Case('sqlite3 metadata.yaml lists more than stored', {'storage': 'sqlite3'}, overcount,
         (2, '/fish/odom 100 of'), (0, 'skipped')),
    Case('sqlite3 messages that do not deserialize', {'storage': 'sqlite3', 'garbage_odom': (5, 6)}, None,
         (2, '2 on /fish/odom unusable'), (0, 'skipped')),
]


@pytest.fixture(scope='module')
def good_bags(tmp_path_factory):
    base = tmp_path_factory.mktemp('good')
    return base


def make_case_bag(good_base, tmp_path, case):
    """The case's bag in tmp_path/bag (built once per variant, copied) and the path to give the tools."""
    key = '-'.join(f'{k}={v}' for k, v in sorted(case.build.items())) or 'default'
    template = good_base / key
    if not template.exists():
        write_session(template, **case.build)
    bag = str(tmp_path / 'bag')
    shutil.copytree(template, bag)
    given = case.mutate(bag) if case.mutate else None
    return given if isinstance(given, str) else bag


def expectation(case, tool, partial):
    strict_e, partial_e = case.tools.get(tool, (case.strict, case.partial))
    if partial:
        return partial_e or strict_e
    return strict_e


def check_output(status, out, err, expected, bag, partial):
    code, text = expected
    assert 'Traceback' not in out + err, err
    assert status == code, f'exit {status}, expected {code}:\n{out}\n{err}'
    if code == 2:
        fatal = [line for line in err.splitlines() if line.startswith('[fatal] ')]
        assert len(fatal) == 1, err
        assert os.path.basename(bag.rstrip('/')) in fatal[0] or bag in fatal[0], fatal
        assert text in fatal[0], fatal
    elif text:
        assert text in err, err
    if partial and code == 0 and text == 'skipped':
        assert 'messages skipped' in err, err


def run_cli(tool, bag, tmp_path, partial, capsys):
    flag = ['--allow-partial'] if partial else []
    if tool == 'dataset':
        status = dataset_main([bag, '--out', str(tmp_path / 'out' / 'ds.npz'), *flag])
    else:
        status = report_main([bag, '--out', str(tmp_path / 'report'), *flag])
    out, err = capsys.readouterr()
    return status, out, err


def refused_either_way(case, tool):
    """The partial flag cannot change the outcome: refused, with the same words, in both modes (not a sqlite3
    bag: with allow_partial its reader salvages row by row, another path to the refusal)."""
    return (expectation(case, tool, True) == expectation(case, tool, False) and expectation(case, tool, False)[0] == 2
            and case.build.get('storage') != 'sqlite3')


# the --allow-partial row only where it can differ: a bag refused either way is run strict only (the flag goes
# nowhere but into BagReader through read_bag, where the refusal comes from: test_the_partial_flag_changes_no_refusal)
CLI_RUNS = [(c, tool, p) for c in CASES for tool in ('dataset', 'report') for p in (False, True)
            if not p or not refused_either_way(c, tool)]


@pytest.mark.parametrize('case, tool, partial', CLI_RUNS,
                         ids=[f'{c.name}-{tool}-{"partial" if p else "strict"}' for c, tool, p in CLI_RUNS])
def test_cli_on_a_bad_bag(case, tool, partial, good_bags, tmp_path, capsys):
    bag = make_case_bag(good_bags, tmp_path, case)
    status, out, err = run_cli(tool, bag, tmp_path, partial, capsys)
    check_output(status, out, err, expectation(case, tool, partial), bag, partial)
    if tool == 'dataset':
        assert os.path.exists(tmp_path / 'out' / 'ds.npz') == (status == 0)


REFUSED_EITHER_WAY = [c for c in CASES if refused_either_way(c, 'dataset') and refused_either_way(c, 'report')]


@pytest.mark.parametrize('case', REFUSED_EITHER_WAY, ids=[c.name for c in REFUSED_EITHER_WAY])
def test_the_partial_flag_changes_no_refusal(case, good_bags, tmp_path):
    """For the rows test_cli_on_a_bad_bag runs strict only: read_bag (both tools' first read, and the only place
    --allow-partial goes) refuses the bag with the same BagError with allow_partial=True as without."""
    from fish_record.bag_dataset import read_bag
    bag = make_case_bag(good_bags, tmp_path, case)
    refusals = []
    for partial in (False, True):
        with pytest.raises(BagError) as e:
            read_bag(bag, allow_partial=partial)
        refusals.append(str(e.value))
    assert refusals[0] == refusals[1] and case.strict[1] in refusals[1], refusals


def player_env():
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in sys.path if p)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'     # its messages reach no other process
    env.setdefault('ROS_DOMAIN_ID', '101')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def run_player(bag, partial, extra=()):
    cmd = [sys.executable, '-m', 'fish_record.player_node', '--ros-args', '-p', f'bag:={bag}',
           '-p', 'rate:=1000.0', '-p', 'start_delay:=0.0', '-p', f'allow_partial:={str(partial).lower()}', *extra]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, env=player_env())
    return r.returncode, r.stdout, r.stderr


# the partial run only where it can differ: a bag refused at the start either way is run once
PLAYER_RUNS = [(c, p) for c in CASES for p in (False, True)
               if not p or expectation(c, 'player', True) != expectation(c, 'player', False) or c.strict[0] == 0]


@pytest.mark.integration                # a player_node process per row
@pytest.mark.parametrize('case, partial', PLAYER_RUNS,
                         ids=[f'{c.name}-{"partial" if p else "strict"}' for c, p in PLAYER_RUNS])
def test_player_on_a_bad_bag(case, partial, good_bags, tmp_path):
    expected = expectation(case, 'player', partial)
    bag = make_case_bag(good_bags, tmp_path, case)
    status, out, err = run_player(bag, partial)
    check_output(status, out, err, expected, bag, partial)
    if status == 0:
        assert 'played' in out + err


# --- the loss counts, against an independent reader ----------------------------------------------
def test_a_damaged_chunk_costs_exactly_its_messages(tmp_path):
    from mcap.reader import make_reader
    bag = str(tmp_path / 'bag')
    write_session(bag)
    mcap = storage_file(bag)
    chunks = chunk_indexes(mcap)
    assert len(chunks) == 3
    with open(mcap, 'rb') as f:
        everything = [(ch.topic, m.log_time) for _, ch, m in make_reader(f, validate_crcs=True).iter_messages()]
    lost = [(t, ns) for t, ns in everything if chunks[1].message_start_time <= ns <= chunks[1].message_end_time]
    assert 0 < len(lost) < len(everything)
    damage_chunk(bag)
    with pytest.raises(Exception, match='(?i)crc'):      # the CRC BagWriter wrote is a real one
        with open(mcap, 'rb') as f:
            list(make_reader(f, validate_crcs=True).iter_messages())
    with BagReader(bag) as reader:
        with pytest.raises(BagIncomplete) as e:
            list(reader.messages())
    loss = e.value.loss
    per_topic = {}
    for t, _ in lost:
        per_topic[t] = per_topic.get(t, 0) + 1
    assert loss.lost() == per_topic and loss.chunks == 3 and len(loss.bad_chunks) == 1
    assert f'{len(lost)} of {len(everything)} messages unreadable' in str(e.value)
    with BagReader(bag, allow_partial=True) as reader:
        got = [(m.topic, m.timestamp_ns) for m in reader.messages()]
    assert sorted(got) == sorted(set(everything) - set(lost)) and len(got) == len(everything) - len(lost)
    assert [ns for _, ns in got] == sorted(ns for _, ns in got)


@pytest.mark.parametrize('crcs', [True, False], ids=['with CRCs', 'without CRCs'])
def test_random_damage_never_crashes_and_with_crcs_never_delivers_a_wrong_message(tmp_path, crcs):
    """60 seeded random damages (cuts, 1 to 2000 bytes anywhere): the reader raises only BagError, and
    with CRCs every message it delivers is one of the good bag's, byte for byte. Without CRCs a damaged
    payload that still parses is delivered (counted here, documented in docs/recording.md)."""
    good_bag = str(tmp_path / 'good')
    write_session(good_bag)
    if not crcs:
        zero_crcs(good_bag)
    with BagReader(good_bag) as reader:
        good = {(m.topic, m.timestamp_ns): m.data for m in reader.messages()}
    size = os.path.getsize(storage_file(good_bag))
    r, wrong, refused = random.Random(7), 0, 0
    for trial in range(60):
        bag = str(tmp_path / f'bag{trial}')
        shutil.copytree(good_bag, bag)
        if r.random() < 0.15:
            cut(storage_file(bag), r.randrange(size))
        else:
            damage(storage_file(bag), r.randrange(size), r.choice([1, 4, 16, 200, 2000]), seed=trial)
        try:
            with BagReader(bag, allow_partial=True) as reader:
                got = [(m.topic, m.timestamp_ns, m.data) for m in reader.messages(check=True)]
        except BagError:
            refused += 1
            continue
        finally:
            shutil.rmtree(bag)
        wrong += sum(good.get((t, ns)) != data for t, ns, data in got)
    assert refused < 60
    if crcs:
        assert wrong == 0


def test_a_partial_data_set_says_what_was_skipped(tmp_path, capsys):
    from fish_core import dataset
    bag = str(tmp_path / 'bag')
    write_session(bag)
    assert dataset_main([bag, '--out', str(tmp_path / 'good.npz')]) == 0
    damage_chunk(bag)
    assert dataset_main([bag, '--out', str(tmp_path / 'part.npz'), '--allow-partial']) == 0
    good, _ = dataset.load(str(tmp_path / 'good.npz'))
    part, meta = dataset.load(str(tmp_path / 'part.npz'))
    assert 0 < len(part['state']) < len(good['state'])
    (skipped,) = meta['skipped'].values()
    assert 'messages skipped' in skipped and 'fails its checksum' in skipped


def test_truncated_mcap_keeps_the_chunks_before_the_cut(tmp_path):
    bag = str(tmp_path / 'bag')
    write_session(bag)
    mcap = storage_file(bag)
    chunks = chunk_indexes(mcap)
    cut(mcap, chunks[2].chunk_start_offset + 100)      # inside the third chunk: two whole chunks before it
    with BagReader(bag, allow_partial=True) as reader:
        got = list(reader.messages())
        loss = reader.loss
    assert len(got) == sum(1 for m in got if m.timestamp_ns <= chunks[1].message_end_time) > 0
    assert any('truncated' in n for n in loss.notes) and not loss.complete


@pytest.mark.parametrize('mode', ['STORAGE', 'MESSAGE'])
def test_compressed_bags_read_and_a_damaged_compressed_chunk_is_counted(tmp_path, mode):
    """zstd chunks (read here, chunk by chunk) and zstd messages (read through rosbags)."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

    from fish_record.bag import jazzy_typestore
    bag = str(tmp_path / 'bag')
    w = Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP)
    w.set_compression(getattr(CompressionMode, mode), CompressionFormat.ZSTD)
    w.open()
    c = w.add_connection('/fish/odom', 'nav_msgs/msg/Odometry', typestore=jazzy_typestore())
    for k in range(200):
        w.write(c, k * 10**8, odom_cdr(k * 10**8, (0.3, 0.3, 0.0, 0.0, 0.0, 0.0)))
    w.close()
    with BagReader(bag) as reader:
        assert len(list(reader.decoded())) == 200 and reader.loss.complete
    if mode == 'STORAGE':
        damage_chunk(bag, k=0, n=50)
        with BagReader(bag, allow_partial=True) as reader:
            assert list(reader.decoded()) == []
            assert reader.loss.lost() == {'/fish/odom': 200} and 'decompress' in reader.loss.bad_chunks[0]


# --- the output and the options ---------------------------------------------------------------------
def test_an_existing_data_set_is_replaced_only_with_force(tmp_path, capsys):
    bag = str(tmp_path / 'bag')
    write_session(bag)
    out = tmp_path / 'ds.npz'
    out.write_bytes(b'precious')
    assert dataset_main([bag, '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('[fatal] --out') and 'exists already' in err and out.read_bytes() == b'precious'
    assert dataset_main([bag, '--out', str(out), '--force']) == 0
    assert out.read_bytes() != b'precious'
    assert not glob.glob(str(tmp_path / '*.tmp'))


@pytest.mark.parametrize('args, text', [
    (['--max-speed', 'nan'], '--max-speed'),
    (['--max-speed', '0'], '--max-speed'),
    (['--settle-time', '-0.1'], '--settle-time'),
    (['--tank-size', 'inf'], '--tank-size'),
    (['--max-turn', 'abc'], '--max-turn'),
])
def test_bad_cut_options_are_fatal(tmp_path, capsys, args, text):
    bag = str(tmp_path / 'bag')
    write_session(bag, messages=False)
    with pytest.raises(SystemExit) as e:
        dataset_main([bag, '--out', str(tmp_path / 'ds.npz'), *args])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.splitlines()[-1].startswith('[fatal]') and text in err.splitlines()[-1]


@pytest.mark.parametrize('args, text', [(['--goal-tolerance', '0'], '--goal-tolerance'),
                                        (['--tolerance', 'nan'], '--tolerance')])
def test_bad_report_options_are_fatal(tmp_path, capsys, args, text):
    with pytest.raises(SystemExit) as e:
        report_main([str(tmp_path), *args])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.splitlines()[-1].startswith('[fatal]') and text in err.splitlines()[-1]


def test_the_same_bag_twice_is_refused(tmp_path, capsys):
    bag = str(tmp_path / 'bag')
    write_session(bag)
    assert dataset_main([bag, bag + '/', '--out', str(tmp_path / 'ds.npz')]) == 2
    assert 'given twice' in capsys.readouterr().err


@pytest.mark.parametrize('name, text', [
    ('', 'no bag given'),
    ('a\0b', 'not a path'),
    ('x' * 5000, 'File name too long'),
    ('plain_file', 'is a file, not a bag directory'),
    ('.', 'not a rosbag2 bag'),
])
def test_a_path_that_is_no_bag_is_one_fatal_line(tmp_path, capsys, monkeypatch, name, text):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'plain_file').write_text('x')
    assert dataset_main([name, '--out', str(tmp_path / 'ds.npz')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('[fatal] ') and text in err, err


def test_outputs_inside_a_bag_are_refused(tmp_path, capsys):
    bag = str(tmp_path / 'bag')
    write_session(bag)
    metadata = open(os.path.join(bag, 'metadata.yaml')).read()
    assert dataset_main([bag, '--out', str(tmp_path / 'ds.npz'), '--report', os.path.join(bag, 'metadata.yaml'),
                         '--force']) == 2
    assert 'inside the bag' in capsys.readouterr().err
    assert open(os.path.join(bag, 'metadata.yaml')).read() == metadata
    assert report_main([bag, '--out', bag]) == 2
    assert 'inside the bag' in capsys.readouterr().err and sorted(os.listdir(bag)) == ['bag.mcap', 'metadata.yaml']


def test_report_out_that_is_a_file_is_fatal(tmp_path, capsys):
    bag = str(tmp_path / 'bag')
    write_session(bag)
    (tmp_path / 'file').write_text('x')
    assert report_main([bag, '--out', str(tmp_path / 'file')]) == 2
    assert capsys.readouterr().err.startswith('[fatal] --out')


# --- recorder_node's output ------------------------------------------------------------------------
def run_recorder(output, monkeypatch, tmp_path, capfd):
    """recorder_node's main() in this process (tests/ros_probe.exit_of_node_in_process), DDS discovery off."""
    from ros_probe import exit_of_node_in_process
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'OFF')
    monkeypatch.setenv('ROS_DOMAIN_ID', player_env()['ROS_DOMAIN_ID'])
    status = exit_of_node_in_process(monkeypatch, tmp_path, 'fish_record', 'recorder_node', ['-p', f'output:={output}'])
    out, err = capfd.readouterr()
    return status, out + err


@pytest.mark.parametrize('setup, text', [
    ('exists', 'exists already'),
    ('parent is a file', 'cannot make its folder'),
])
def test_the_recorder_refuses_an_output_it_cannot_write(tmp_path, monkeypatch, capfd, setup, text):
    if setup == 'exists':
        write_session(tmp_path / 'bag', messages=False)
        output = tmp_path / 'bag'
        before = sorted(os.listdir(output))
    else:
        (tmp_path / 'file').write_text('x')
        output = tmp_path / 'file' / 'bag'
    status, log = run_recorder(output, monkeypatch, tmp_path, capfd)
    fatal = [line for line in log.splitlines() if line.startswith('[fatal] ')]
    assert status == 2 and 'Traceback' not in log and len(fatal) == 1 and text in fatal[0], log
    if setup == 'exists':
        assert sorted(os.listdir(output)) == before
