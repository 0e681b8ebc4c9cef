"""Bags of other tools through rosbags: ROS 1 .bag, rosbag2 sqlite3 and MCAP, bare files.

Every format of the same recording gives rosbags' own message counts and the same decoded
samples as the project's reader of the MCAP conversion.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from rosbags.convert import convert
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.typesys import Stores, get_typestore

from rollsf_ros.bag import BagError, read_bag, read_raw, stream_raw
from rollsf_ros.bag.foreign import CHUNK_MESSAGES, foreign_chunks, is_foreign, read_foreign
from rollsf_ros.bag.read_result import Storage

if TYPE_CHECKING:
    from pathlib import Path

BAGS = {'test1.bag': '/imu/data', 'test3.bag': '/ardrone/imu'}


def _convert(src: Path, dst: Path, storage: str) -> Path:
    """The bag converted with rosbags' own converter (rosbags-convert)."""
    if not dst.exists():
        convert([src], dst, storage, 9, None, 'none', None, None, [], [], [], [])
    return dst


@pytest.fixture(scope='module')
def formats(real_bags: Path,
            tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Path]]:
    """Each real bag in every format: ROS 1, rosbag2 sqlite3/MCAP folders, bare files."""
    tmp = tmp_path_factory.mktemp('formats')
    out: dict[str, dict[str, Path]] = {}
    for name in BAGS:
        src = real_bags / name
        stem = src.stem
        db3 = _convert(src, tmp / f'{stem}_sqlite3', 'sqlite3')
        mcap = _convert(src, tmp / f'{stem}_mcap', 'mcap')
        out[name] = {
            'ros1': src,
            'sqlite3 folder': db3,
            'mcap folder': mcap,
            'bare .db3': next(db3.glob('*.db3')),
            'bare .mcap': next(mcap.glob('*.mcap')),
        }
    return out


def _rosbags_counts(path: Path) -> Counter[str]:
    """Messages per topic, counted by iterating rosbags' own Reader."""
    reader = Reader1(path) if path.suffix == '.bag' else Reader2(path)
    with reader:
        return Counter(conn.topic for conn, _, _ in reader.messages())


@pytest.mark.parametrize('name', sorted(BAGS))
def test_counts_equal_rosbags_in_every_format(name: str,
                                              formats: dict[str, dict[str, Path]]) -> None:
    reference = _rosbags_counts(formats[name]['ros1'])
    assert reference[BAGS[name]] > 10000
    for kind, path in formats[name].items():
        raw = read_raw(path)
        got = Counter(topic for topic, _, _ in raw.messages)
        assert got == reference, kind
        assert got == _rosbags_counts(path), kind
        if kind != 'bare .mcap':  # a bare MCAP has no metadata.yaml to count against
            assert raw.expected == sum(reference.values()), kind
        assert not raw.partial, kind


@pytest.mark.parametrize('name', sorted(BAGS))
def test_every_format_streams_as_read_raw_reads_it(name: str,
                                                   formats: dict[str, dict[str, Path]]) -> None:
    """The player's stream: a foreign bag streamed in each pass, the same messages."""
    for kind, path in formats[name].items():
        raw = read_raw(path, [BAGS[name]])
        stream = stream_raw(path, [BAGS[name], '/not/there'])
        assert stream.counts == {BAGS[name]: len(raw.messages)}, kind
        assert list(stream.messages()) == raw.messages, kind


@pytest.mark.parametrize('name', sorted(BAGS))
def test_every_format_decodes_to_the_same_samples(name: str,
                                                  formats: dict[str, dict[str, Path]]) -> None:
    """The ROS 1 bytes migrated to ROS 2 CDR decode to what rosbags-convert wrote."""
    topic = BAGS[name]
    reference = read_bag(formats[name]['mcap folder'], [topic])[topic]
    assert not is_foreign(next(formats[name]['mcap folder'].glob('*.mcap')))
    for kind, path in formats[name].items():
        imu = read_bag(path, {topic: 'sensor_msgs/msg/Imu'})[topic]
        assert np.array_equal(imu['stamp_ns'], reference['stamp_ns']), kind
        assert np.array_equal(imu.log_time_ns, reference.log_time_ns), kind
        for field in ('angular_velocity', 'linear_acceleration', 'orientation'):
            assert np.array_equal(imu[field], reference[field]), (kind, field)
    # and the values are the ROS 1 bag's own, read by rosbags
    with Reader1(formats[name]['ros1']) as reader:
        store = get_typestore(Stores.ROS1_NOETIC)
        conn = next(c for c in reader.connections if c.topic == topic)
        first = next(reader.messages([conn]))
        msg: Any = store.deserialize_ros1(first[2], conn.msgtype)
    assert reference['stamp_ns'][0] == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert reference['angular_velocity'][0, 2] == msg.angular_velocity.z


def test_remap_of_a_ros1_topic(formats: dict[str, dict[str, Path]]) -> None:
    """The AR.Drone's /ardrone/imu read as the contract's /imu/data."""
    data = read_bag(formats['test3.bag']['ros1'], ['/imu/data'],
                    remap={'/ardrone/imu': '/imu/data'})
    assert len(data['/imu/data']) == _rosbags_counts(formats['test3.bag']['ros1'])['/ardrone/imu']


def test_a_file_that_is_no_bag(tmp_path: Path) -> None:
    bad = tmp_path / 'x.bag'
    bad.write_bytes(b'not a rosbag at all')
    with pytest.raises(BagError, match=r'x\.bag: rosbags cannot open the bag') as err:
        read_raw(bad)
    assert '\n' not in str(err.value)
    (tmp_path / 'x.txt').write_text('', encoding='utf-8')
    with pytest.raises(BagError, match=r'not a bag \(expected a rosbag2 folder'):
        read_raw(tmp_path / 'x.txt')


@pytest.mark.parametrize('kind', ['ros1', 'sqlite3 folder'])
def test_a_foreign_bag_is_streamed_a_list_at_a_time(kind: str,
                                                     formats: dict[str, dict[str, Path]]) -> None:
    """Never the whole bag in one list: lists of ``size``, the bag's messages in its order."""
    path = formats['test1.bag'][kind]
    storage = Storage()
    lists = [len(chunk) for chunk in foreign_chunks(path, storage, size=1000)]
    whole = read_foreign(path)
    assert len(lists) > 1
    assert max(lists) == 1000
    assert sum(lists) == storage.count == whole.count == len(whole.messages)
    assert storage.channels == whole.channels
    assert storage.expected == whole.expected
    assert sum(storage.channel_counts.values()) == storage.expected
    assert whole.count > CHUNK_MESSAGES  # the readers' own lists are smaller than the bag
    joined = [m for chunk in foreign_chunks(path, Storage(), size=1000) for m in chunk]
    assert joined == whole.messages
