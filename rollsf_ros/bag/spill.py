"""Long columns in a temporary file, mapped: held by the process, not resident in it.

A one-hour flight's decoded 1 kHz streams are hundreds of MB. With ``spill`` the column
reader (:class:`~rollsf_ros.bag.columns.ColumnReader`) allocates each column of at least
:data:`SPILL_BYTES` in an unlinked temporary file mapped shared (:func:`mapped_empty`): the
array is an ordinary ndarray over the mapping, the values are the same bytes, and the
pages it has written or read leave the process's resident set on :func:`release` (the
kernel keeps them in its page cache, or writes them back to the file, and reads them again
where they are used next). A reader releases after each chunk, a consumer between the
stages that use different columns: what is resident is the columns a stage reads, not every
column of the bag.

The file is unlinked when created, so nothing is left behind: its space is freed when the
last array over it is. It lives in :func:`tempfile.gettempdir` (``TMPDIR``): on a disk
the pages are reclaimable cache; on a tmpfs they would stay in memory as shared memory.
"""

from __future__ import annotations

import ctypes
import math
import mmap
import tempfile
import weakref
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

    from numpy.typing import DTypeLike, NDArray

__all__ = [
    'SPILL_BYTES',
    'Columns',
    'give_back_freed',
    'mapped_copy',
    'mapped_empty',
    'release',
    'release_after',
    'release_columns',
    'release_mapped',
]

SPILL_BYTES = 1 << 20
"""Columns at least this long are mapped from a file; shorter ones are not worth a file."""

_M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameter (malloc.h)."""
_DONTNEED = getattr(mmap, 'MADV_DONTNEED', None)
"""Drop a mapping's pages from the resident set (Linux; elsewhere nothing is released)."""

_LIVE: weakref.WeakSet[mmap.mmap] = weakref.WeakSet()
"""Every mapping :func:`mapped_empty` made that an array still holds."""


def give_back_freed() -> None:
    """Have malloc return a long temporary's memory to the system when it is freed (glibc).

    glibc maps an allocation of at least its threshold on its own and unmaps it on free,
    but raises the threshold to each such block freed (up to 32 MB): after the first, a
    one-hour flight's 29 MB temporaries come from the heap, whose freed holes stay resident
    (measured: 25 MB after the stream table, 500 after SINS − GS). A fixed threshold of
    :data:`SPILL_BYTES` keeps each a mapping of its own, for the rest of the process. Where
    there is no ``mallopt`` (not glibc), nothing changes.
    """
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):
        return
    mallopt(_M_MMAP_THRESHOLD, SPILL_BYTES)


def mapped_empty(shape: tuple[int, ...], dtype: DTypeLike) -> NDArray[Any]:
    """An uninitialised array over an unlinked temporary file, mapped shared.

    Args:
        shape: Its shape (more than zero elements).
        dtype: Its element type.

    Returns:
        A writable ndarray whose memory is the file's mapping.
    """
    kind = np.dtype(dtype)
    size = math.prod(shape) * kind.itemsize
    with tempfile.TemporaryFile(prefix='rollsf_columns_') as file:  # unlinked already
        file.truncate(size)
        view = mmap.mmap(file.fileno(), size)  # keeps its own descriptor of the file
    _LIVE.add(view)
    return np.frombuffer(view, dtype=kind).reshape(shape)


def mapped_copy(array: NDArray[Any]) -> NDArray[Any]:
    """An array's values in a mapped temporary file, released (shorter ones: the array).

    For a whole-flight array that a later stage reads again: once its owner drops the
    original, it is held by the process but resident only where it is read.
    """
    if array.nbytes < SPILL_BYTES:
        return array
    out = mapped_empty(array.shape, array.dtype)
    out[...] = array
    release([out])
    return out


def _mapping(array: NDArray[Any]) -> mmap.mmap | None:
    """The file mapping an array (or a view of one) is over, if any."""
    base: Any = array
    while base is not None and not isinstance(base, mmap.mmap):
        # ndarray views chain by .base; np.frombuffer's ends in a memoryview of the mapping
        base = base.obj if isinstance(base, memoryview) else getattr(base, 'base', None)
    return base


def release(arrays: Iterable[NDArray[Any]]) -> None:
    """Drop the resident pages of the arrays that are over a file mapping (values kept)."""
    if _DONTNEED is None:
        return
    done: set[int] = set()
    for array in arrays:
        view = _mapping(array)
        if view is not None and id(view) not in done and not view.closed:
            done.add(id(view))
            view.madvise(_DONTNEED)


def release_mapped() -> None:
    """Drop the resident pages of every mapped array (values kept): after a block is read."""
    if _DONTNEED is None:
        return
    for view in list(_LIVE):
        if not view.closed:
            view.madvise(_DONTNEED)


_READ = [0]
"""Bytes read from mapped arrays since :func:`release_after` last released them."""


def release_after(nbytes: int) -> None:
    """Note a read of ``nbytes``; release every mapped array once 2 MB were read so.

    For readers of many small windows (one per correction interval): a release after each
    would cost a system call per mapping and window, none lets the flight build up.
    """
    _READ[0] += nbytes
    if _READ[0] >= SPILL_BYTES << 1:
        _READ[0] = 0
        release_mapped()


class Columns(Protocol):
    """A topic's columns, as :class:`~rollsf_ros.bag.columns.TopicData` holds them.

    Named by shape: the column reader imports this module, not the other way round.
    """

    @property
    def log_time_ns(self) -> NDArray[np.int64]:
        """Log time of every message, ns."""

    @property
    def arrays(self) -> dict[str, NDArray[Any]]:
        """The decoded fields."""


def release_columns(data: Mapping[str, Columns]) -> None:
    """:func:`release` every column of a bag's topics (those not mapped are left as they are)."""
    release(a for td in data.values() for a in (td.log_time_ns, *td.arrays.values()))
