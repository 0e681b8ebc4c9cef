"""Add the chunk and summary CRCs to bags recorded before the writer wrote them.

Changes only the 4-byte ``uncompressed_crc`` of each chunk that has none (0) and the
footer's ``summary_crc``: every message, every other byte and the file size stay as they
are. Checks that each bag reads back with the same messages, byte for byte.

    python -m tools.add_bag_crcs bags/paper_3600 bags/spin_decay_15_5hz bags/gimbal_friction
"""

from __future__ import annotations

import sys
from pathlib import Path

from rollsf_ros.bag import BagError, read_raw
from rollsf_ros.bag.writer import fill_crcs


def add_crcs(bag: Path) -> str:
    """Fill the CRCs of one bag folder; return a line saying what was done."""
    before = read_raw(bag)
    mcaps = sorted(bag.glob('*.mcap')) if bag.is_dir() else [bag]
    size = sum(p.stat().st_size for p in mcaps)
    filled = sum(fill_crcs(p) for p in mcaps)
    after = read_raw(bag)
    if after.messages != before.messages or sum(p.stat().st_size for p in mcaps) != size:
        msg = f'{bag}: messages or size changed while adding CRCs'
        raise BagError(msg)
    return f'{bag}: {filled} chunk CRCs written, {len(after.messages)} messages unchanged'


def main(argv: list[str]) -> int:
    """Add CRCs to every bag named; exit 2 with one line on a bag that cannot be used."""
    try:
        for arg in argv:
            print(add_crcs(Path(arg)))
    except BagError as err:
        print(f'add_bag_crcs: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
