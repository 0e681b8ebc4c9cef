"""Chunks of messages merged into log-time order, holding only the chunks that overlap.

MCAP does not order the chunks of a file by time, nor the messages inside a chunk: chunks
written by several writers, or a recorder's late message, overlap in log time. Sorting the
whole bag orders it but holds every message; :func:`merge_chunks` is the k-way merge that
orders it from a window. The chunks are taken in file order, each one's messages pushed on a
heap keyed by (log time, chunk number, place in the chunk); the heap's least message is
yielded once no chunk not yet taken can hold an earlier one, i.e. its log time is at most
the earliest log time of every chunk after it (an equal time in a later chunk comes later in
file order). The order is exactly a stable sort of the file-order messages by log time, and
what is held is the chunks whose times reach past the start of the next one: for a
recording, whose chunks follow the flight, one or two.
"""

from __future__ import annotations

import heapq
from array import array
from typing import TYPE_CHECKING, TypeVar

from rollsf_ros.bag.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence

__all__ = ['NO_MESSAGE', 'ChunkSpans', 'merge_chunks']

M = TypeVar('M', bound=tuple[object, int, bytes])
"""A message: (key, log time ns, bytes); only the log time is read here."""

NO_MESSAGE = 2**64 - 1
"""The earliest log time of a chunk without a message (later than any log time)."""


class ChunkSpans:
    """Each chunk's message count and earliest log time, in file order (8 bytes apiece).

    What a first pass over a bag learns, for the merge of the second to know how far it
    may go without reading ahead.
    """

    def __init__(self) -> None:
        self.counts = array('Q')
        self.starts = array('Q')

    def add(self, chunk: Sequence[tuple[object, int, bytes]]) -> None:
        """Note a chunk's messages (as they will be merged)."""
        self.counts.append(len(chunk))
        self.starts.append(min((m[1] for m in chunk), default=NO_MESSAGE))

    def limits(self) -> array[int]:
        """Per chunk, the earliest log time of it and of every chunk after it.

        One entry more than the chunks: :data:`NO_MESSAGE`, past the last.
        """
        out = array('Q', self.starts)
        out.append(NO_MESSAGE)
        for i in range(len(out) - 2, -1, -1):
            out[i] = min(out[i], out[i + 1])
        return out


def merge_chunks(chunks: Iterable[Sequence[M]], spans: ChunkSpans, where: str) -> Iterator[M]:
    """The messages of ``chunks`` in log-time order (file order within a log time).

    Args:
        chunks: Each chunk's messages, in file order: the same chunks ``spans`` noted.
        spans: The first pass's notes of those chunks.
        where: The bag, for an error.

    Yields:
        Every message, as a stable sort by log time of the file-order messages would.

    Raises:
        BagError: ``chunks`` are not those ``spans`` noted (the file changed in between).
    """
    limits = spans.limits()
    heap: list[tuple[int, int, int, M]] = []
    taken = 0
    for number, chunk in enumerate(chunks):
        if number >= len(spans.counts) or len(chunk) != spans.counts[number] or (
            min((m[1] for m in chunk), default=NO_MESSAGE) != spans.starts[number]
        ):
            msg = f'{where}: the bag changed while it was read (chunk {number + 1} differs)'
            raise BagError(msg)
        for place, message in enumerate(chunk):
            heapq.heappush(heap, (message[1], number, place, message))
        taken = number + 1
        # Every chunk still to come starts at or after this: what is at most it is final.
        limit = limits[taken]
        while heap and heap[0][0] <= limit:
            yield heapq.heappop(heap)[3]
    if taken != len(spans.counts):
        msg = f'{where}: the bag changed while it was read ({taken} of {len(spans.counts)} chunks)'
        raise BagError(msg)
    while heap:
        yield heapq.heappop(heap)[3]
