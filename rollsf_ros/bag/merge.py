"""Chunks of messages merged into log-time order, holding only the chunks that overlap.

MCAP does not order the chunks of a file by time, nor the messages inside a chunk: chunks
written by several writers, or a recorder's late message, overlap in log time. Sorting the
whole bag orders it but holds every message; :func:`merge_chunks` is the k-way merge that
orders it from a window. A first pass notes each chunk's message count and earliest log
time (:class:`ChunkSpans`); the second takes the chunks by earliest log time
(:meth:`ChunkSpans.order`, file order among equals, chunks without a message left out) and
pushes each one's messages on a heap keyed by (log time, chunk number, place in the chunk).
The heap's least message is yielded once no chunk not yet taken can hold an earlier one:
its (log time, chunk number) is below the (earliest log time, number) of the next chunk to
take, every chunk after which starts no earlier (an equal time in a chunk of a higher
number comes later in file order). The order is exactly a stable sort of the file-order
messages by log time, and what is held is the chunks whose times overlap, however the file
orders them: for a recording, whose chunks follow the flight, one or two.
"""

from __future__ import annotations

import heapq
from array import array
from typing import TYPE_CHECKING, TypeVar

import numpy as np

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

    What a first pass over a bag learns, for the second to take the chunks in time order
    and to know how far the merge may go before it takes the next.
    """

    def __init__(self) -> None:
        self.counts = array('Q')
        self.starts = array('Q')

    def add(self, chunk: Sequence[tuple[object, int, bytes]]) -> None:
        """Note a chunk's messages (as they will be merged)."""
        self.note(len(chunk), min((m[1] for m in chunk), default=NO_MESSAGE))

    def note(self, count: int, start: int) -> None:
        """Note a chunk of ``count`` messages, the earliest at ``start`` (or NO_MESSAGE)."""
        self.counts.append(count)
        self.starts.append(start)

    def order(self) -> array[int]:
        """The numbers of the chunks that have messages, by earliest log time, then number."""
        # numpy, not a sorted list: a file of messages outside chunks has one "chunk" each.
        starts = np.frombuffer(self.starts, dtype=np.uint64)
        numbers = np.flatnonzero(np.frombuffer(self.counts, dtype=np.uint64))
        numbers = numbers[np.argsort(starts[numbers], kind='stable')]
        out = array('Q')
        out.frombytes(numbers.astype(np.uint64).tobytes())
        return out


def merge_chunks(
    chunks: Iterable[Sequence[M]], spans: ChunkSpans, order: Sequence[int], where: str
) -> Iterator[M]:
    """The messages of ``chunks`` in log-time order (file order within a log time).

    Args:
        chunks: The messages of the chunks numbered ``order``, in that order.
        spans: The first pass's notes of every chunk of the file.
        order: :meth:`ChunkSpans.order`.
        where: The bag, for an error.

    Yields:
        Every message, as a stable sort by log time of the file-order messages would.

    Raises:
        BagError: ``chunks`` are not those ``spans`` noted (the file changed in between).
    """
    heap: list[tuple[int, int, int, M]] = []
    taken = 0
    for chunk in chunks:
        if taken >= len(order):
            msg = f'{where}: the bag changed while it was read (more chunks than before)'
            raise BagError(msg)
        number = order[taken]
        if len(chunk) != spans.counts[number] or (
            min((m[1] for m in chunk), default=NO_MESSAGE) != spans.starts[number]
        ):
            msg = f'{where}: the bag changed while it was read (chunk {number + 1} differs)'
            raise BagError(msg)
        for place, message in enumerate(chunk):
            heapq.heappush(heap, (message[1], number, place, message))
        taken += 1
        # Every chunk still to take holds nothing before the next one's (start, number).
        after = order[taken] if taken < len(order) else None
        limit = (NO_MESSAGE, 0) if after is None else (spans.starts[after], after)
        while heap and heap[0][:2] < limit:
            yield heapq.heappop(heap)[3]
    if taken != len(order):
        msg = f'{where}: the bag changed while it was read ({taken} of {len(order)} chunks)'
        raise BagError(msg)
    while heap:
        yield heapq.heappop(heap)[3]
