"""The bag module: write and read back both storages, and clear errors for bad bags."""

import glob
import os

import pytest
from rosbags.interfaces import QosDurability, QosReliability

from fish_record.bag import BagError, BagReader, BagWriter
from synthetic_bags import LATCHED, RELIABLE, command_cdr, odom_cdr  # noqa: E402


def write_bag(path, storage='mcap', n=5):
    w = BagWriter(str(path), storage)
    w.add_topic('/fish/odom', 'nav_msgs/msg/Odometry', [RELIABLE])
    w.add_topic('/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray', [LATCHED])
    for k in range(n):
        w.write('/fish/odom', 10**9 * k, odom_cdr(10**9 * k, (0.1 + 0.01 * k, 0.3, 0.0, 0.01, 0.0, 0.0)))
        w.write('/fish/coil_cmd', 10**9 * k + 1000, command_cdr(0.3, 0.4))
    w.close()
    return w


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_write_then_read_back(tmp_path, storage):
    w = write_bag(tmp_path / 'bag', storage)
    assert w.counts == {'/fish/odom': 5, '/fish/coil_cmd': 5}
    with BagReader(tmp_path / 'bag') as bag:
        topics = bag.topics()
        assert {t: (i.msgtype, i.count) for t, i in topics.items()} == {
            '/fish/odom': ('nav_msgs/msg/Odometry', 5), '/fish/coil_cmd': ('std_msgs/msg/Float64MultiArray', 5)}
        q = topics['/fish/coil_cmd'].qos[0]
        assert (q.reliability, q.durability) == (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
        msgs = list(bag.decoded())
    stamps = [m.timestamp_ns for m, _ in msgs]
    assert stamps == sorted(stamps) and len(msgs) == 10
    xs = [d.pose.pose.position.x for m, d in msgs if m.topic == '/fish/odom']
    assert xs == pytest.approx([0.10, 0.11, 0.12, 0.13, 0.14])
    assert [list(d.data) for m, d in msgs if m.topic == '/fish/coil_cmd'][0] == [0.3, 0.4]


def test_metadata_is_version_9_as_jazzy_writes(tmp_path):
    import yaml
    write_bag(tmp_path / 'bag')
    meta = yaml.safe_load(open(tmp_path / 'bag' / 'metadata.yaml'))['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    assert all(t['topic_metadata']['type_description_hash'].startswith('RIHS01_')
               for t in meta['topics_with_message_count'])


def test_never_overwrites(tmp_path):
    write_bag(tmp_path / 'bag')
    with pytest.raises(BagError, match='exists already'):
        BagWriter(str(tmp_path / 'bag'))


def test_missing_bag_is_a_clear_error(tmp_path):
    with pytest.raises(BagError, match='no such bag'):
        BagReader(tmp_path / 'nothing')


def test_unclosed_bag_is_a_clear_error(tmp_path):
    write_bag(tmp_path / 'bag')
    os.remove(tmp_path / 'bag' / 'metadata.yaml')   # what a killed recorder leaves
    with pytest.raises(BagError, match='never closed'):
        BagReader(tmp_path / 'bag')


def test_truncated_mcap_is_a_clear_error(tmp_path):
    write_bag(tmp_path / 'bag', n=50)
    (mcap,) = glob.glob(str(tmp_path / 'bag' / '*.mcap'))
    data = open(mcap, 'rb').read()
    open(mcap, 'wb').write(data[:len(data) // 2])
    with pytest.raises(BagError, match='truncated'):
        with BagReader(tmp_path / 'bag') as bag:
            list(bag.messages())


def test_unknown_topic_filter_is_a_clear_error(tmp_path):
    write_bag(tmp_path / 'bag')
    with BagReader(tmp_path / 'bag') as bag:
        with pytest.raises(BagError, match='no topic'):
            list(bag.messages(['/fish/nothing']))
