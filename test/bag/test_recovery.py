"""Damaged storage: single-bit flips inside chunks are detected and name their chunk, and
``allow_partial`` keeps every intact chunk, also those after a damaged one."""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import pytest
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from rollsf_ros.bag import BagDamagedError, BagWriter, read_bag, read_raw
from rollsf_ros.bag.storage import CHUNK_CRC_OFFSET, chunk_records
from rollsf_ros.bag.writer import fill_crcs
from rollsf_ros.cli import main

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / 'bags' / 'gimbal_friction'  # a shipped flight: 28 647 messages, 9 chunks


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    """A copy of the shipped flight, with its CRCs."""
    dst = tmp_path / 'bag'
    shutil.copytree(SOURCE, dst)
    fill_crcs(dst / 'gimbal_friction.mcap')  # no-op when the shipped bag has them already
    return dst


def chunk_contents(mcap: Path) -> list[list[tuple[int, bytes]]]:
    """``(log_time, data)`` of the messages of each chunk, file order (mcap's own reader)."""
    with mcap.open('rb') as stream:
        return [
            [(m.log_time, m.data) for m in breakup_chunk(r) if isinstance(m, Message)]
            for r in StreamReader(stream, emit_chunks=True).records
            if isinstance(r, Chunk)
        ]


def test_every_single_bit_flip_inside_a_chunk_is_detected_and_names_the_chunk(bag: Path) -> None:
    mcap = bag / 'gimbal_friction.mcap'
    data = mcap.read_bytes()
    intact = read_raw(bag).messages
    records = list(chunk_records(memoryview(data)))
    n = len(records)
    rng = random.Random(11)
    outcomes: dict[str, int] = {'detected': 0, 'harmless': 0}
    for _ in range(60):
        number = rng.randrange(n)
        offset, length = records[number]
        pos = offset + rng.randrange(length)
        flipped = bytearray(data)
        flipped[pos] ^= 1 << rng.randrange(8)
        mcap.write_bytes(bytes(flipped))
        try:
            raw = read_raw(bag)
        except BagDamagedError as err:
            error: BagDamagedError | None = err
        else:
            error = None
        if error is not None:
            text = str(error)
            assert '\n' not in text
            assert f'corrupt (chunk {number + 1} of {n} at byte {offset}, ' in text, (pos, text)
            assert ' s of the bag: ' in text
            assert error.damage[0].index == number
            outcomes['detected'] += 1
        else:
            # A bit no reader sees (e.g. one the decompressor ignores): the messages must then
            # be exactly those of the intact bag. None such was hit with this seed.
            assert raw.messages == intact, pos
            outcomes['harmless'] += 1
    assert outcomes == {'detected': 60, 'harmless': 0}


def test_crc_catches_a_flip_that_still_decompresses(bag: Path) -> None:
    """An uncompressed chunk decompresses whatever its bytes: only the CRC sees the flip."""
    raw = read_raw(bag)
    out = bag.parent / 'plain'
    with BagWriter(out, compression='none') as writer:
        for topic, msgtype in raw.types.items():
            writer.add_topic(topic, msgtype)
        for topic, log_ns, data in raw.messages:
            writer.write(topic, log_ns, data)
    plain = out / 'plain.mcap'
    data = bytearray(plain.read_bytes())
    offset, length = list(chunk_records(memoryview(data)))[2]
    data[offset + length - 500] ^= 0x01  # inside a message's float bytes, near the chunk end
    plain.write_bytes(bytes(data))
    with pytest.raises(BagDamagedError, match=r'chunk 3 of \d+ at byte \d+, .*: CRC mismatch'):
        read_bag(out)
    # Without the CRC the same flip reads back as a different value, with no error.
    offset_crc = offset + CHUNK_CRC_OFFSET
    data[offset_crc : offset_crc + 4] = bytes(4)
    plain.write_bytes(bytes(data))
    assert read_raw(out).messages != raw.messages


def test_allow_partial_keeps_the_chunks_after_a_damaged_one(
    bag: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    mcap = bag / 'gimbal_friction.mcap'
    contents = chunk_contents(mcap)
    intact = read_raw(bag).messages
    damaged = 3
    offset, length = list(chunk_records(memoryview(mcap.read_bytes())))[damaged]
    data = bytearray(mcap.read_bytes())
    data[offset + length // 2] ^= 0x80
    mcap.write_bytes(bytes(data))

    with pytest.raises(BagDamagedError) as err:
        read_bag(bag)
    lost = len(contents[damaged])
    assert err.value.lost == lost
    assert err.value.readable == len(intact) - lost
    assert (
        f'{lost} messages lost); {len(intact) - lost} of {len(intact)} messages could be read'
        in str(err.value)
    )

    partial = read_raw(bag, allow_partial=True)
    assert partial.partial
    assert 'chunk 4 of 9' in partial.damage
    gone = contents[damaged]
    kept = [(t, d) for _, t, d in partial.messages]
    assert len(kept) == len(intact) - lost
    assert sorted(kept) == sorted(x for i, c in enumerate(contents) if i != damaged for x in c)
    after = [x for c in contents[damaged + 1 :] for x in c]
    assert len(after) > 10_000  # the chunks after the damage: every one of their messages kept
    assert set(after) <= set(kept)
    assert not set(gone) & set(kept)
    arrays = read_bag(bag, allow_partial=True)
    assert sum(len(td) for td in arrays.values()) == len(kept)

    # The commands: one line naming the chunk without --allow-partial; the report with it.
    code = main(['report', str(bag), '--out', str(bag.parent / 'r')])
    lines = [ln for ln in capfd.readouterr().err.splitlines() if ln.strip()]
    assert code == 2
    assert len(lines) == 1
    assert 'chunk 4 of 9 at byte' in lines[0]
    assert lines[0].endswith(f'run again with --allow-partial to use those {len(kept)} messages')
    code = main(['report', str(bag), '--allow-partial', '--out', str(bag.parent / 'r')])
    assert code == 0
    assert 'PARTIAL' in capfd.readouterr().out


def test_a_truncated_recording_is_read_up_to_its_last_complete_chunk(bag: Path) -> None:
    mcap = bag / 'gimbal_friction.mcap'
    contents = chunk_contents(mcap)
    records = list(chunk_records(memoryview(mcap.read_bytes())))
    (bag / 'metadata.yaml').unlink()  # what SIGKILL leaves
    cut = records[6][0] + records[6][1] // 2  # in the middle of the seventh chunk
    os.truncate(mcap, cut)
    with pytest.raises(BagDamagedError, match=r'not a complete bag: no metadata\.yaml'):
        read_raw(bag)
    partial = read_raw(bag, allow_partial=True)
    assert partial.partial
    assert sorted((t, d) for _, t, d in partial.messages) == sorted(
        x for c in contents[:6] for x in c
    )
