"""One chunk's messages as columns over its buffer: what the readers pass from storage on.

A chunk of a bag holds thousands of messages; as Python tuples each costs a few µs to
build, screen and regroup. :class:`Messages` keeps them as numpy columns (channel, log
time, where each message's CDR bytes lie in the chunk's buffer) so the screen and the
column decoder work on whole chunks; :meth:`Messages.tuples` gives the
``(channel_id, log_time_ns, cdr)`` tuples where a caller wants them (the player).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

    from numpy.typing import NDArray

__all__ = ['Messages']


@dataclass(frozen=True)
class Messages:
    """Messages in file order: message ``i`` is ``buf[start[i]:end[i]]``.

    Attributes:
        buf: The bytes the messages lie in (a chunk's uncompressed records).
        channel: Channel id of each message (MCAP's uint16; sorts by radix).
        log_ns: Log time of each message, ns (uint64, as MCAP stores it).
        start: Offset in ``buf`` of each message's CDR bytes.
        end: Offset in ``buf`` after them.
    """

    buf: bytes
    channel: NDArray[np.uint16]
    log_ns: NDArray[np.uint64]
    start: NDArray[np.int64]
    end: NDArray[np.int64]

    @classmethod
    def of(cls, messages: Sequence[tuple[int, int, bytes]]) -> Messages:
        """The messages of ``(key, log_time_ns, cdr)`` tuples."""
        n = len(messages)
        sizes = np.fromiter((len(m[2]) for m in messages), dtype=np.int64, count=n)
        end = np.cumsum(sizes)
        return cls(b''.join(m[2] for m in messages),
                   np.fromiter((m[0] for m in messages), dtype=np.uint16, count=n),
                   np.fromiter((m[1] for m in messages), dtype=np.uint64, count=n),
                   end - sizes, end)

    @classmethod
    def concat(cls, parts: Sequence[Messages]) -> Messages:
        """The messages of ``parts`` (of one buffer), one after the other."""
        return cls(parts[0].buf, *(np.concatenate([getattr(p, name) for p in parts])
                                   for name in ('channel', 'log_ns', 'start', 'end')))

    def __len__(self) -> int:
        return len(self.channel)

    def __iter__(self) -> Iterator[tuple[int, int, bytes]]:
        return iter(self.tuples())

    def take(self, rows: NDArray[Any]) -> Messages:
        """The messages ``rows`` picks (indices or a mask), in that order."""
        return Messages(self.buf, self.channel[rows], self.log_ns[rows], self.start[rows],
                        self.end[rows])

    def at(self, offset: int, width: int) -> NDArray[np.uint8]:
        """The ``width`` bytes at ``offset`` in each message, one row each.

        Each row is copied as one item of a view of every ``width`` bytes of the buffer, so
        the messages must hold them (``offset + width`` at most their length).
        """
        items = np.ndarray((len(self.buf) - width + 1,), np.dtype((np.void, width)),
                           buffer=self.buf, strides=(1,))
        return items[self.start + offset].view(np.uint8).reshape(len(self), width)

    def datas(self) -> list[bytes]:
        """The CDR bytes of each message."""
        buf = self.buf
        return [buf[s:e] for s, e in zip(self.start.tolist(), self.end.tolist(), strict=True)]

    def tuples(self) -> list[tuple[int, int, bytes]]:
        """``(channel_id, log_time_ns, cdr)`` of each message."""
        return list(zip(self.channel.tolist(), self.log_ns.tolist(), self.datas(), strict=True))
