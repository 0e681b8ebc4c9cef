"""The errors of reading and writing bags."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.bag.read_result import ChunkDamage

__all__ = ['BagDamagedError', 'BagError', 'one_line']


class BagError(Exception):
    """A bag cannot be written or read; the message names the file and the reason."""


class BagDamagedError(BagError):
    """The bag's storage is truncated, corrupt or was never closed.

    The messages before the damage can still be read: pass ``allow_partial=True`` to
    :func:`read_bag` or :func:`read_raw`.

    Args:
        msg: The one-line message (names the file, says how many messages are readable).
        storage: The ``.mcap`` file.
        readable: Messages a forward scan recovers.
        expected: Messages the metadata says the bag holds (None when unknown).
        damage: The damaged chunks, left out of a partial read (empty when the file is
            only truncated).
        lost: Messages in the damaged chunks (None when unknown: their message index is
            damaged too, or the file is truncated).
    """

    def __init__(
        self,
        msg: str,
        *,
        storage: Path,
        readable: int,
        expected: int | None,
        damage: tuple[ChunkDamage, ...] = (),
        lost: int | None = None,
    ) -> None:
        super().__init__(msg)
        self.storage = storage
        self.readable = readable
        self.expected = expected
        self.damage = damage
        self.lost = lost


def one_line(err: BaseException) -> str:
    """An exception's text on one line.

    Args:
        err: Any exception.

    Returns:
        Its message with every run of whitespace made one space (its type name when empty).
    """
    return ' '.join(str(err).split()) or type(err).__name__
