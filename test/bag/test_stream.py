"""The player's stream: read_raw's messages, in its order, from a window of chunks."""

from __future__ import annotations

import itertools
import random
import shutil
import struct
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from hostile import derive_bag
from mcap.writer import CompressionType, Writer

from rollsf_ros.bag import BagDamagedError, BagError, read_raw, stream_raw
from rollsf_ros.bag import reader as reader_module
from rollsf_ros.bag.merge import ChunkSpans, merge_chunks
from rollsf_ros.bag.read_result import Storage
from rollsf_ros.bag.screen import BagStampError
from rollsf_ros.bag.storage import chunk_records, read_chunks
from rollsf_ros.topics import SENSOR_TOPICS

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted(p for p in (ROOT / 'bags').iterdir() if p.is_dir())
FLOAT64 = 'std_msgs/msg/Float64'
Message = tuple[str, int, bytes]


def _float64(value: float) -> bytes:
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


@pytest.mark.parametrize('bag', SHIPPED, ids=lambda p: p.name)
@pytest.mark.parametrize('topics', [None, list(SENSOR_TOPICS)], ids=['all', 'sensors'])
def test_stream_is_read_raw_on_every_shipped_bag(bag: Path, topics: list[str] | None) -> None:
    raw = read_raw(bag, None if topics is None else [t for t in topics if t in read_raw(
        bag, []).available])
    stream = stream_raw(bag, topics)
    assert len(raw.messages) > 1000
    assert list(stream.messages()) == raw.messages  # topic, log time, bytes, order
    assert stream.bag.types == raw.types
    assert stream.counts == {t: sum(m[0] == t for m in raw.messages) for t in raw.types}
    assert (stream.first_ns, stream.last_ns) == (raw.messages[0][1], raw.messages[-1][1])
    if topics is not None:  # the player's: no lane output, no truth it does not publish
        assert set(stream.bag.types) <= set(SENSOR_TOPICS)
        assert set(stream.bag.available) - set(SENSOR_TOPICS)


def _overlapping(path: Path, seed: int = 7) -> list[Message]:
    """A bare .mcap of small chunks whose log times overlap and repeat; the messages."""
    rng = random.Random(seed)
    written: list[Message] = []
    with path.open('wb') as handle:
        writer = Writer(handle, chunk_size=400, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(FLOAT64, 'ros2msg', b'float64 data')
        channels = {t: writer.register_channel(t, 'cdr', schema) for t in ('/a', '/b')}
        for k in range(600):
            # A clock that jumps back up to 40 ms: chunks start before the last one ended.
            log_ns = 10**9 + k * 1_000_000 - rng.randrange(0, 40) * 1_000_000
            topic = rng.choice(('/a', '/b'))
            data = _float64(k)
            writer.add_message(channels[topic], log_ns, data, log_ns, k)
            written.append((topic, log_ns, data))
        writer.finish()
    return written


def test_overlapping_chunks_are_merged_into_read_raws_order(tmp_path: Path) -> None:
    path = tmp_path / 'overlap.mcap'
    written = _overlapping(path)
    spans = [[m[1] for m in chunk] for chunk in read_chunks(path, Storage())]
    assert len(spans) > 20
    # The bag is what the test says it is: chunks that overlap, times out of order in them.
    assert sum(min(b) < max(a) for a, b in itertools.pairwise(spans)) > 10
    assert any(s != sorted(s) for s in spans)
    raw = read_raw(path)
    assert raw.messages == sorted(written, key=lambda m: m[1])  # stable: file order in a tie
    assert len({m[1] for m in written}) < len(written)  # ties across chunks exist
    assert list(stream_raw(path).messages()) == raw.messages
    assert list(stream_raw(path, ['/b', '/nothing']).messages()) == [
        m for m in raw.messages if m[0] == '/b']


def _chunks(chunks: Sequence[list[Message]], order: Sequence[int],
            taken: list[int]) -> Iterator[list[Message]]:
    for number in order:
        taken.append(number)
        yield chunks[number]


@pytest.mark.parametrize('backwards', [False, True], ids=['file in time order', 'reversed'])
def test_merge_holds_only_the_chunks_that_overlap(backwards: bool) -> None:
    # 200 chunks of 50 messages, each reaching 3 ms into the next one in time; in the
    # file either in time order or the other way round.
    chunks = [[('/a', c * 50_000 + i * 1000 + (3000 if i >= 47 else 0), b'%d' % i)
               for i in range(50)] for c in range(200)]
    if backwards:
        chunks.reverse()
    spans = ChunkSpans()
    for chunk in chunks:
        spans.add(chunk)
    order = spans.order()
    assert list(order) == (list(range(199, -1, -1)) if backwards else list(range(200)))
    taken: list[int] = []
    out: list[Message] = []
    for message in merge_chunks(_chunks(chunks, order, taken), spans, order, 'bag'):
        # a message leaves before two more chunks than its own are read: a window of two
        chunk = next(n for n, ch in enumerate(chunks) if message in ch)
        assert len(taken) <= taken.index(chunk) + 2
        out.append(message)
    assert out == sorted((m for ch in chunks for m in ch), key=lambda m: m[1])


def test_merge_refuses_chunks_other_than_those_noted() -> None:
    chunks = [[('/a', 5, b'x'), ('/a', 3, b'y')], [], [('/a', 4, b'z'), ('/a', 3, b'w')]]
    spans = ChunkSpans()
    for chunk in chunks:
        spans.add(chunk)
    order = spans.order()
    assert list(order) == [0, 2]  # by earliest time, then number; the empty chunk not read
    merged = list(merge_chunks([chunks[0], chunks[2]], spans, order, 'b'))
    assert merged == [chunks[0][1], chunks[2][1], chunks[2][0], chunks[0][0]]
    with pytest.raises(BagError, match=r'b: the bag changed while it was read \(chunk 3'):
        list(merge_chunks([chunks[0], [('/a', 2, b'z')]], spans, order, 'b'))
    with pytest.raises(BagError, match=r'\(1 of 2 chunks\)'):
        list(merge_chunks(chunks[:1], spans, order, 'b'))
    with pytest.raises(BagError, match='more chunks than before'):
        list(merge_chunks([chunks[0], chunks[2], chunks[2]], spans, order, 'b'))


def test_chunks_written_back_in_time_are_read_by_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / 'backwards.mcap'
    with path.open('wb') as handle:
        writer = Writer(handle, chunk_size=300, compression=CompressionType.ZSTD)
        writer.start(profile='ros2', library='test')
        channel = writer.register_channel(
            '/a', 'cdr', writer.register_schema(FLOAT64, 'ros2msg', b'float64 data'))
        for block in range(30, 0, -1):  # the last block written is the earliest
            for i in range(20):
                log_ns = block * 10**9 + i * 10**6
                writer.add_message(channel, log_ns, _float64(i), log_ns)
        writer.finish()
    read: list[int] = []
    real = reader_module.read_records_at

    def spy(path: Path, storage: Storage, offsets: Iterable[int],
            topics: set[str] | None) -> Iterator[list[tuple[int, int, bytes]]]:
        wanted = list(offsets)
        read.extend(wanted)
        return real(path, storage, wanted, topics)

    monkeypatch.setattr(reader_module, 'read_records_at', spy)
    assert list(stream_raw(path).messages()) == read_raw(path).messages
    storage = Storage()
    start = {}
    for chunk in read_chunks(path, storage):
        start[storage.offsets[-1]] = min(m[1] for m in chunk)
    assert len(read) == len(start) > 10
    assert [start[o] for o in read] == sorted(start.values())  # the chunks by time
    assert read[0] > read[len(read) // 2] > read[-1]  # so the file roughly backwards


def _bad_stamp(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
    if topic == '/gimbal/joint_states' and i == 6000:  # near the end: in a late chunk
        data = data[:4] + struct.pack('<iI', 3, 10**9) + data[12:]
    return log_ns, data


def test_a_bad_time_is_refused_before_a_message_is_streamed(tmp_path: Path) -> None:
    bag = derive_bag(tmp_path / 'bag', _bad_stamp)
    with pytest.raises(BagStampError) as raw_error:
        read_raw(bag)
    with pytest.raises(BagStampError) as stream_error:
        stream_raw(bag)  # the first pass: nothing to iterate yet
    assert str(stream_error.value) == str(raw_error.value)
    assert 'message 6001 of 7001' in str(stream_error.value)
    raw = read_raw(bag, allow_partial=True)
    stream = stream_raw(bag, allow_partial=True)
    assert stream.bag.skipped == raw.skipped == {'/gimbal/joint_states': {'nanosec': 1}}
    assert list(stream.messages()) == raw.messages


def test_a_damaged_chunk_is_refused_or_left_out_as_read_raw_does(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(ROOT / 'bags' / 'paper_3600', bag)
    mcap = bag / 'paper_3600.mcap'
    data = bytearray(mcap.read_bytes())
    offset, length = list(chunk_records(memoryview(bytes(data))))[4]
    data[offset + length - 10] ^= 0xFF  # inside the fifth chunk's compressed records
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagDamagedError) as raw_error:
        read_raw(bag)
    with pytest.raises(BagDamagedError) as stream_error:
        stream_raw(bag)
    assert str(stream_error.value) == str(raw_error.value)
    raw = read_raw(bag, allow_partial=True)
    stream = stream_raw(bag, allow_partial=True)
    assert stream.bag.partial
    assert stream.bag.damage == raw.damage
    got = list(stream.messages())
    assert got == raw.messages
    assert len(got) < len(read_raw(ROOT / 'bags' / 'paper_3600').messages)


def test_a_remapped_topic_is_streamed_under_its_new_name() -> None:
    bag = ROOT / 'bags' / 'gimbal_friction'
    remap = {'/imu/data': '/vehicle/imu'}
    raw = read_raw(bag, ['/vehicle/imu', '/gimbal/imu'], remap=remap)
    stream = stream_raw(bag, ['/vehicle/imu', '/imu/data', '/gimbal/imu'], remap=remap)
    assert list(stream.bag.types) == ['/vehicle/imu', '/gimbal/imu']  # the order asked
    assert stream.counts['/vehicle/imu'] == sum(m[0] == '/vehicle/imu' for m in raw.messages)
    assert list(stream.messages()) == raw.messages


def test_a_rule_for_a_topic_the_bag_lacks_leaves_its_own_names_read() -> None:
    """One remap for a fleet of bags: a bag recorded under the contract's names needs none
    (ros2 bag play's rules: a topic no rule names plays under its own)."""
    bag = ROOT / 'bags' / 'gimbal_friction'
    topics = ['/imu/data', '/gimbal/imu']
    raw = read_raw(bag, topics)
    assert read_raw(bag, topics, remap={'/ardrone/imu': '/imu/data'}).messages == raw.messages
    stream = stream_raw(bag, topics, remap={'/ardrone/imu': '/imu/data'})
    assert list(stream.messages()) == raw.messages


def test_two_topics_read_under_one_name_are_refused_with_the_fix() -> None:
    bag = ROOT / 'bags' / 'gimbal_friction'
    onto_own = {'/gimbal/imu': '/imu/data'}  # the bag records /imu/data as well
    for read in (read_raw, stream_raw):
        with pytest.raises(BagError) as err:
            read(bag, ['/imu/data'], remap=onto_own)
        assert str(err.value) == (
            f'{bag}: /gimbal/imu and /imu/data would both be read as /imu/data; remap the '
            'other one away too (e.g. --remap /imu/data:=/imu/data_recorded)')
    with pytest.raises(BagError, match='/gimbal/imu and /imu/data are both remapped to /x'):
        read_raw(bag, remap={'/imu/data': '/x', '/gimbal/imu': '/x'})
    # the fix it names: the gimbal's messages read as /imu/data, the vehicle's put aside
    swapped = read_raw(bag, ['/imu/data', '/imu/data_recorded'],
                       remap={**onto_own, '/imu/data': '/imu/data_recorded'})
    gimbal = [m[1:] for m in read_raw(bag, ['/gimbal/imu']).messages]
    vehicle = [m[1:] for m in read_raw(bag, ['/imu/data']).messages]
    assert [m[1:] for m in swapped.messages if m[0] == '/imu/data'] == gimbal
    assert [m[1:] for m in swapped.messages if m[0] == '/imu/data_recorded'] == vehicle


def test_a_file_read_by_forward_scan_streams_as_read_raw_reads_it(tmp_path: Path) -> None:
    # Messages outside chunks (an unchunked file) and chunks of a truncated file (no
    # summary): found record by record, then found again at their offsets.
    loose = tmp_path / 'loose.mcap'
    with loose.open('wb') as handle:
        writer = Writer(handle, use_chunking=False)
        writer.start(profile='ros2', library='test')
        channel = writer.register_channel(
            '/a', 'cdr', writer.register_schema(FLOAT64, 'ros2msg', b'float64 data'))
        for k in range(200):
            log_ns = 10**9 + (k * 7919 % 200) * 10**6  # out of order
            writer.add_message(channel, log_ns, _float64(k), log_ns)
        writer.finish()
    assert list(stream_raw(loose).messages()) == read_raw(loose).messages
    cut = tmp_path / 'cut.mcap'
    written = _overlapping(cut)
    cut.write_bytes(cut.read_bytes()[: cut.stat().st_size * 2 // 3])
    raw = read_raw(cut, allow_partial=True)
    assert raw.partial
    assert 100 < len(raw.messages) < len(written)
    assert list(stream_raw(cut, allow_partial=True).messages()) == raw.messages
