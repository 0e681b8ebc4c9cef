"""How well a recorded bag survives damage: single-bit flips inside chunks, and truncation.

On a copy of a shipped bag (never the bag itself), in a temporary folder:

1. ``--flips`` single-bit flips at random positions (fixed ``--seed``) inside the bag's
   Chunk records (header fields and compressed data, each byte equally likely). Each flip is
   read back with ``read_raw`` and classed as **detected** (a one-line BagDamagedError
   naming the flipped chunk), **harmless** (no error and every message byte-identical to
   the intact bag: the bit is one no reader sees) or **silent** (no error but other
   messages: what the report would turn into nonsense). The same flips are also made on a
   copy whose chunk CRCs are 0, as the bags were written before, for comparison. For each
   detected flip, ``allow_partial`` must return every message but those of the flipped
   chunk (counted from the chunk itself with the ``mcap`` package's reader).
2. ``--truncations`` cuts at random byte offsets (what SIGKILL leaves, without
   ``metadata.yaml``): messages recovered with ``allow_partial`` against those in the
   intact bag and those in the chunks wholly before the cut (the most any reader can get).

Exit 0 when no flip was silent on the CRC bag and every check held, 1 otherwise.
"""

from __future__ import annotations

import argparse
import random
import shutil
import sys
import tempfile
import time
from pathlib import Path

from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from rollsf_ros.bag import BagDamagedError, read_raw
from rollsf_ros.bag.storage import CHUNK_CRC_OFFSET, chunk_records
from rollsf_ros.bag.writer import fill_crcs

ROOT = Path(__file__).resolve().parents[1]


def chunk_messages(mcap: Path) -> list[int]:
    """Messages in each chunk, file order, counted by the mcap package's reader."""
    counts = []
    with mcap.open('rb') as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                counts.append(sum(isinstance(r, Message) for r in breakup_chunk(record)))
    return counts


def classify(
    bag: Path, mcap: Path, data: bytes, pos: int, bit: int, chunk: tuple[int, int, int], total: int
) -> tuple[str, str]:
    """Flip one bit, read the bag back; (outcome, detail)."""
    number, offset, count = chunk
    flipped = bytearray(data)
    flipped[pos] ^= 1 << bit
    mcap.write_bytes(bytes(flipped))
    try:
        raw = read_raw(bag)
    except BagDamagedError as err:
        text = str(err)
        if (
            '\n' in text
            or f'chunk {number + 1} of ' not in text
            or f'at byte {offset},' not in text
        ):
            return 'misnamed', text
        partial = read_raw(bag, allow_partial=True)
        if len(partial.messages) != total - count:
            return 'partial-short', f'{len(partial.messages)} != {total} - {count}'
        return 'detected', text
    finally:
        mcap.write_bytes(data)
    return ('harmless' if raw.messages == INTACT[bag] else 'silent'), ''


INTACT: dict[Path, list[tuple[str, int, bytes]]] = {}


def flips(bag: Path, mcap: Path, n: int, rng: random.Random) -> dict[str, list[str]]:
    """``n`` single-bit flips inside the chunks; outcome -> details."""
    data = mcap.read_bytes()
    counts = chunk_messages(mcap)
    chunks = [(i, off, length) for i, (off, length) in enumerate(chunk_records(memoryview(data)))]
    total = len(INTACT[bag])
    weights = [length for _, _, length in chunks]
    outcomes: dict[str, list[str]] = {}
    for _ in range(n):
        number, offset, length = rng.choices(chunks, weights)[0]
        pos = offset + rng.randrange(length)
        bit = rng.randrange(8)
        outcome, detail = classify(
            bag, mcap, data, pos, bit, (number, offset, counts[number]), total
        )
        where = 'header' if pos - offset < CHUNK_CRC_OFFSET + 4 else 'data'
        outcomes.setdefault(outcome, []).append(
            f'byte {pos} bit {bit} ({where}) {detail}'.rstrip()
        )
    return outcomes


def truncations(bag: Path, mcap: Path, n: int, rng: random.Random) -> list[str]:
    """``n`` random cuts; a line for each."""
    data = mcap.read_bytes()
    counts = chunk_messages(mcap)
    chunks = list(chunk_records(memoryview(data)))
    total = len(INTACT[bag])
    cut_bag = bag.parent / f'{bag.name}_cut'
    lines = []
    for _ in range(n):
        cut = rng.randrange(8, len(data))
        shutil.rmtree(cut_bag, ignore_errors=True)
        cut_bag.mkdir()
        (cut_bag / mcap.name).write_bytes(data[:cut])  # no metadata.yaml, as SIGKILL leaves
        most = sum(
            c for (off, length), c in zip(chunks, counts, strict=True) if off + length <= cut
        )
        got = len(read_raw(cut_bag, allow_partial=True).messages)
        ok = 'PASS' if got == most else 'FAIL'
        lines.append(
            f'cut at byte {cut:>9,} of {len(data):,} ({100 * cut / len(data):5.1f} %): '
            f'{got:>6} of {total} messages recovered ({100 * got / total:5.1f} %), '
            f'{most} in the complete chunks before the cut {ok}'
        )
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--bag', type=Path, default=ROOT / 'bags' / 'paper_3600')
    parser.add_argument('--flips', type=int, default=200)
    parser.add_argument('--truncations', type=int, default=5)
    parser.add_argument('--seed', type=int, default=2026)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        crc_bag = Path(tmp) / 'crc' / args.bag.name
        shutil.copytree(args.bag, crc_bag)
        mcap = next(crc_bag.glob('*.mcap'))
        filled = fill_crcs(mcap)
        no_crc = Path(tmp) / 'no_crc' / args.bag.name
        shutil.copytree(crc_bag, no_crc)
        no_crc_mcap = next(no_crc.glob('*.mcap'))
        raw = bytearray(no_crc_mcap.read_bytes())
        for offset, _ in chunk_records(memoryview(raw)):
            raw[offset + CHUNK_CRC_OFFSET : offset + CHUNK_CRC_OFFSET + 4] = bytes(4)
        no_crc_mcap.write_bytes(bytes(raw))
        INTACT[crc_bag] = INTACT[no_crc] = read_raw(crc_bag).messages
        n_chunks = len(chunk_messages(mcap))
        print(
            f'bag {args.bag.relative_to(ROOT) if args.bag.is_relative_to(ROOT) else args.bag}: '
            f'{len(INTACT[crc_bag])} messages in {n_chunks} chunks, {mcap.stat().st_size:,} bytes'
            f'{f" ({filled} chunk CRCs added to the copy)" if filled else " (CRCs as shipped)"}'
        )
        print(f'{args.flips} single-bit flips inside chunks, seed {args.seed}:')
        ok = True
        for label, bag, file in (('with CRCs', crc_bag, mcap), ('CRCs 0', no_crc, no_crc_mcap)):
            start = time.perf_counter()
            outcomes = flips(bag, file, args.flips, random.Random(args.seed))
            elapsed = time.perf_counter() - start
            counts = {k: len(outcomes.get(k, [])) for k in ('detected', 'harmless', 'silent')}
            other = {k: len(v) for k, v in outcomes.items() if k not in counts}
            print(
                f'  {label:<9}: detected {counts["detected"]:>3} of {args.flips}, '
                f'harmless {counts["harmless"]:>3} (messages identical), '
                f'silent {counts["silent"]:>3} (other messages, no error)'
                + (f', checks failed {other}' if other else '')
                + f'  [{elapsed:.1f} s]'
            )
            if label == 'with CRCs':
                ok = ok and not counts['silent'] and not other
                for detail in outcomes.get('harmless', [])[:5]:
                    print(f'    harmless: {detail}')
                if outcomes.get('detected'):
                    print(f'    e.g. {outcomes["detected"][0].split(") ", 1)[1]}')
            for detail in [*outcomes.get('silent', []), *(x for k in other for x in outcomes[k])][
                :3
            ]:
                print(f'    {label}: {detail}')
        print(
            f'with --allow-partial each detected flip keeps every other chunk: '
            f'{"PASS" if ok else "FAIL"}'
        )
        print(
            f'{args.truncations} truncations at random points (no metadata.yaml), --allow-partial:'
        )
        for line in truncations(crc_bag, mcap, args.truncations, random.Random(args.seed + 1)):
            print(f'  {line}')
            ok = ok and line.endswith('PASS')
    print(f'no silent flip, every recovery complete: {"PASS" if ok else "FAIL"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
