"""BagWriter's CRCs: every chunk carries the CRC32 of its uncompressed records, the footer
the CRC of the summary, and the three MCAP readers (mcap, mcap_ros2, rosbags) check them."""

from __future__ import annotations

import shutil
import zlib
from pathlib import Path

import pytest
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import ReaderError

from rollsf_ros import qos
from rollsf_ros.bag import BagDamagedError, BagWriter, jazzy_typestore, read_raw
from rollsf_ros.bag.storage import CHUNK_CRC_OFFSET, FOOTER_SIZE, chunk_records
from rollsf_ros.bag.writer import fill_crcs

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / 'bags' / 'gimbal_friction'  # a shipped flight: 28 647 messages, 9 chunks


def copy_flight(dst: Path, compression: str = 'zstd') -> Path:
    """The shipped flight rewritten by BagWriter (file order kept)."""
    raw = read_raw(SOURCE)
    with BagWriter(dst, compression=compression) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            bag.write(topic, log_ns, data)
    return dst / f'{dst.name}.mcap'


def chunks(mcap: Path) -> list[Chunk]:
    with mcap.open('rb') as stream:
        return [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]


@pytest.mark.parametrize('compression', ['zstd', 'none'])
def test_every_chunk_has_the_crc_of_its_records(tmp_path: Path, compression: str) -> None:
    mcap = copy_flight(tmp_path / 'bag', compression)
    found = chunks(mcap)
    assert len(found) > 3  # a multi-chunk bag
    for chunk in found:
        assert chunk.compression == ('zstd' if compression == 'zstd' else '')
        data = chunk.data
        if chunk.compression == 'zstd':
            import zstandard

            data = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        assert chunk.uncompressed_crc != 0
        assert chunk.uncompressed_crc == zlib.crc32(data)
    # The footer's summary CRC covers the summary section through summary_offset_start.
    raw = mcap.read_bytes()
    footer = len(raw) - 8 - FOOTER_SIZE
    summary_start = int.from_bytes(raw[footer + 9 : footer + 17], 'little')
    summary_crc = int.from_bytes(raw[footer + 25 : footer + 29], 'little')
    assert summary_crc == zlib.crc32(raw[summary_start : footer + 25]) != 0


def test_mcap_mcap_ros2_and_rosbags_read_it_and_validate_the_crcs(tmp_path: Path) -> None:
    mcap = copy_flight(tmp_path / 'bag')
    expected = read_raw(SOURCE).messages
    with mcap.open('rb') as stream:
        reader = make_reader(stream, validate_crcs=True)
        got = [
            (c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages(log_time_order=True)
        ]
    assert sorted(got, key=lambda m: m[1]) == expected
    assert sum(1 for _ in read_ros2_messages(mcap)) == len(expected)
    with AnyReader([tmp_path / 'bag'], default_typestore=jazzy_typestore()) as reader:
        assert sum(1 for _ in reader.messages()) == len(expected)
    assert read_raw(tmp_path / 'bag').messages == expected

    # One flipped bit in the middle of the fourth chunk's compressed data: all three refuse it.
    offset, length = list(chunk_records(memoryview(mcap.read_bytes())))[3]
    data = bytearray(mcap.read_bytes())
    data[offset + length - length // 3] ^= 0x04
    mcap.write_bytes(bytes(data))
    with mcap.open('rb') as stream, pytest.raises((CRCValidationError, McapError)):
        for _ in make_reader(stream, validate_crcs=True).iter_messages():
            pass
    with (
        AnyReader([tmp_path / 'bag'], default_typestore=jazzy_typestore()) as reader,
        pytest.raises(ReaderError, match=r'[Cc]hecksum|decompress|[Ss]ize|zstd|[Ff]rame'),
    ):
        for _ in reader.messages():
            pass
    with pytest.raises(BagDamagedError, match=f'chunk 4 of {len(chunks(mcap))} at byte {offset},'):
        read_raw(tmp_path / 'bag')


def test_fill_crcs_changes_only_the_crc_fields(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    mcap = bag / 'gimbal_friction.mcap'
    raw = bytearray(mcap.read_bytes())
    offsets = [off for off, _ in chunk_records(memoryview(raw))]
    for off in offsets:  # as the bags were written before the writer wrote CRCs
        raw[off + CHUNK_CRC_OFFSET : off + CHUNK_CRC_OFFSET + 4] = bytes(4)
    raw[-12:-8] = bytes(4)  # the footer's summary_crc
    mcap.write_bytes(bytes(raw))
    before = read_raw(bag).messages
    assert fill_crcs(mcap) == len(offsets)
    after = mcap.read_bytes()
    assert len(after) == len(raw)
    changed = {i for i, (a, b) in enumerate(zip(raw, after, strict=True)) if a != b}
    allowed = {off + CHUNK_CRC_OFFSET + k for off in offsets for k in range(4)}
    allowed |= {len(raw) - 12 + k for k in range(4)}
    assert changed <= allowed
    assert len(changed) > len(offsets)  # the CRCs were written (4 zero bytes each before)
    assert read_raw(bag).messages == before
    assert all(c.uncompressed_crc for c in chunks(mcap))
    assert fill_crcs(mcap) == 0  # idempotent: chunks that have a CRC are left alone
