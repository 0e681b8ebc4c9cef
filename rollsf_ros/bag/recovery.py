"""Damaged storage: the one-line error that says what is damaged and what is still readable.

:func:`rollsf_ros.bag.storage.read_storage` leaves out every chunk that fails its checks
(CRC, decompression, index) and still reads the chunks after it; a truncated file is read
up to its last complete chunk. :func:`damage_error` turns what it found into the
:class:`BagDamagedError` that :func:`read_raw`/:func:`read_bag` raise unless
``allow_partial``, e.g.::

    bag.mcap: corrupt (chunk 3 of 9 at byte 2104311, 4.012..5.020 s of the bag: CRC
    mismatch, 4123 messages lost); 36011 of 40134 messages could be read from the intact
    chunks
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rollsf_ros.bag.errors import BagDamagedError
from rollsf_ros.bag.storage import read_storage

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.bag.read_result import ChunkDamage, Storage

__all__ = ['damage_error', 'describe_damage', 'readable_messages']

_LISTED = 3
"""Damaged chunks named one by one in the message; more are counted."""


def _chunk(damage: ChunkDamage, storage: Storage) -> str:
    """One damaged chunk: number, offset, time span in s of the bag, reason, loss."""
    start_ns = storage.start_ns
    t0 = start_ns if start_ns is not None and start_ns <= damage.start_ns else damage.start_ns
    lost = f'{damage.messages} messages lost' if damage.messages is not None else 'messages lost'
    of = f'of {storage.chunks}' if storage.indexed else f'(of the {storage.chunks} reached)'
    return (
        f'chunk {damage.index + 1} {of} at byte {damage.offset}, '
        f'{(damage.start_ns - t0) * 1e-9:.3f}..{(damage.end_ns - t0) * 1e-9:.3f} s of the bag: '
        f'{damage.reason}, {lost}'
    )


def describe_damage(storage: Storage) -> str:
    """What is wrong with a storage file, in words, on one line (no ``'; '`` in it).

    Args:
        storage: What :func:`read_storage` found (with some damage).

    Returns:
        ``truncated (...)`` for a file cut short, ``corrupt (...)`` for damaged chunks or
        summary, naming each damaged chunk, its time span and its lost messages.
    """
    chunks = [_chunk(x, storage) for x in storage.damage[:_LISTED]]
    if len(storage.damage) > _LISTED:
        more = storage.damage[_LISTED:]
        counts = [x.messages for x in more]
        lost = f', {sum(x or 0 for x in counts)} messages lost' if None not in counts else ''
        chunks.append(f'{len(more)} more damaged chunks{lost}')
    parts = []
    if storage.size == 0:
        parts.append('truncated (empty file)')
    elif storage.truncated.startswith('no MCAP footer'):
        parts.append(f'truncated ({storage.truncated})')
    elif storage.truncated:
        parts.append(f'corrupt ({storage.truncated})')
    if chunks:
        parts.append(f'corrupt ({" and ".join(chunks)})')
    return ', and '.join(parts)


def damage_error(
    mcap_path: Path, storage: Storage, readable: int, expected: int | None
) -> BagDamagedError:
    """The BagDamagedError of a storage file with damage.

    Args:
        mcap_path: The ``.mcap`` file.
        storage: What :func:`read_storage` found in it.
        readable: Messages read from it (of the topics asked for, or all).
        expected: Messages the metadata says the bag holds (None when unknown).

    Returns:
        The error: one line naming the file and the damage, and how many messages are
        readable.
    """
    of = f' of {expected}' if expected is not None else ''
    where = ' from the intact chunks' if storage.damage else ' before the damage'
    msg = (
        f'{mcap_path}: {describe_damage(storage)}; {readable}{of} messages could be read{where}'
    )
    lost = [x.messages for x in storage.damage]
    return BagDamagedError(
        msg,
        storage=mcap_path,
        readable=readable,
        expected=expected,
        damage=tuple(storage.damage),
        lost=None if None in lost else sum(x or 0 for x in lost),
    )


def readable_messages(mcap_path: Path) -> int:
    """How many messages can be read from a (damaged) MCAP file.

    Args:
        mcap_path: The ``.mcap`` file.

    Returns:
        The messages of its intact chunks.
    """
    return read_storage(mcap_path, ()).count
