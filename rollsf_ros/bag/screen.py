"""Messages of a bag whose times cannot be used: refused, or skipped and counted.

:class:`TimeScreen` runs on the raw messages at the one place they are read, chunk by
chunk (:func:`rollsf_ros.bag.reader.read_raw` and ``read_bag``, so the report and the
replay's player alike): a log
time MCAP can hold but a signed 64-bit ns count cannot (≥ 2^63 ns, past 2262-04-11), and a
header stamp that no clock gives (``nanosec`` ≥ 10^9, negative ``sec``). Without
``allow_partial`` the first is refused in one line naming its topic and its index on that
topic; with it every such message is left out and counted per topic. (The report's own
screen, of non-finite IMU samples, is :mod:`rollsf_ros.report.samples`.)
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag.cdr import STAMPED_TYPES
from rollsf_ros.bag.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

__all__ = ['MAX_LOG_TIME_NS', 'BagStampError', 'TimeScreen', 'screen_times']

MAX_LOG_TIME_NS = 2**63 - 1
"""Latest log time read, ns (int64, as rosbag2's rcutils_time_point_value_t)."""
_NS = 1_000_000_000
_FAULTS = ('log_time', 'nanosec', 'negative_sec')

Message = tuple[str, int, bytes]
Keyed = tuple[Any, int, bytes]
"""A message as read: its channel (or topic), log time ns and CDR bytes."""


class BagStampError(BagError):
    """A message with a time that cannot be used; ``--allow-partial`` skips such messages."""


def _what(fault: str, log_ns: int, sec: int, nanosec: int) -> str:
    if fault == 'log_time':
        return f'log time {log_ns} ns is past 2262 (≥ 2^63 ns, not a time rosbag2 can hold)'
    if fault == 'nanosec':
        return f'header stamp nanosec = {nanosec} is not below 10^9'
    return f'header stamp sec = {sec} is negative (before 1970)'


def _stamps(datas: Sequence[bytes]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Sec and nanosec of the Time each message starts with (its header stamp or clock).

    The CDR encapsulation header says the byte order (0x0001 little-endian); a message
    too short for a stamp reads as 0, 0 here and is refused by the decoder.
    """
    head = np.frombuffer(b''.join(d[:12].ljust(12, b'\0') for d in datas), np.uint8)
    head = head.reshape(len(datas), 12)
    little = (head[:, 1] & 1).astype(bool)
    le = np.ascontiguousarray(head[:, 4:12]).view('<i4, <u4').ravel()
    be = np.ascontiguousarray(head[:, 4:12]).view('>i4, >u4').ravel()
    sec = np.where(little, le['f0'], be['f0']).astype(np.int64)
    nanosec = np.where(little, le['f1'], be['f1']).astype(np.int64)
    return sec, nanosec


def _faults(topic_messages: Sequence[Message], stamped: bool) -> NDArray[np.int64]:
    """Per message: 0 usable, else 1 + the index in ``_FAULTS`` of its first fault."""
    n = len(topic_messages)
    log = np.fromiter((m[1] for m in topic_messages), dtype=np.uint64, count=n)
    fault = np.where(log > MAX_LOG_TIME_NS, 1, 0)
    if stamped:
        sec, nanosec = _stamps([m[2] for m in topic_messages])
        fault = np.where(fault == 0, np.where(nanosec >= _NS, 2, 0), fault)
        fault = np.where(fault == 0, np.where(sec < 0, 3, 0), fault)
    return fault


class TimeScreen:
    """The messages whose times cannot be used, screened as a bag is read chunk by chunk.

    Each call takes one chunk's messages and returns the usable ones (order kept);
    :meth:`finish`, once the whole file is read, refuses the first unusable message
    (without ``allow_partial``: the totals it names are the whole bag's) or gives the
    counts of those left out. A message's index is its place on its topic in file order.
    """

    def __init__(self, path: Path, *, allow_partial: bool) -> None:
        self._path = path
        self._allow_partial = allow_partial
        self._seen: dict[str, int] = {}
        self._counts: dict[str, NDArray[np.int64]] = {}
        self._first: dict[str, tuple[int, int, int, bytes]] = {}  # index, fault, log, cdr

    def __call__(self, messages: Sequence[Keyed], names: Mapping[Any, tuple[str, str]]
                 ) -> list[Keyed]:
        """The usable messages of a chunk.

        Args:
            messages: ``(key, log_time_ns, cdr)`` in file order.
            names: Key -> (topic, message type); the header stamps of
                :data:`~rollsf_ros.bag.cdr.STAMPED_TYPES` are checked.

        Returns:
            The messages whose times can be used, in their order.
        """
        by_topic: dict[str, list[int]] = {}
        for i, m in enumerate(messages):
            by_topic.setdefault(names[m[0]][0], []).append(i)
        bad: NDArray[np.bool_] | None = None
        for topic, where in by_topic.items():
            seen = self._seen.get(topic, 0)
            self._seen[topic] = seen + len(where)
            stamped = names[messages[where[0]][0]][1] in STAMPED_TYPES
            fault = _faults([messages[i] for i in where], stamped)
            hits = np.flatnonzero(fault)
            if not hits.size:
                continue
            if topic not in self._first:
                k = int(hits[0])
                _, log_ns, data = messages[where[k]]
                self._first[topic] = (seen + k, int(fault[k]), log_ns, data)
            counts = np.bincount(fault[hits], minlength=len(_FAULTS) + 1)
            self._counts[topic] = self._counts.get(topic, 0) + counts
            if bad is None:
                bad = np.zeros(len(messages), dtype=bool)
            bad[np.asarray(where)[hits]] = True
        if bad is None:
            return list(messages)
        return [m for m, b in zip(messages, bad.tolist(), strict=True) if not b]

    def finish(self) -> dict[str, dict[str, int]]:
        """Per topic, the messages left out by fault (``log_time``, ``nanosec``, ``negative_sec``).

        Raises:
            BagStampError: Without ``allow_partial``, for the first such message: one line
                naming its topic, its index on the topic and the fault.
        """
        if self._first and not self._allow_partial:
            topic, (index, fault, log_ns, data) = next(iter(self._first.items()))
            sec, nanosec = (int(x[0]) for x in _stamps([data]))
            what = _what(_FAULTS[fault - 1], log_ns, sec, nanosec)
            such = int(self._counts[topic].sum())
            msg = (f'{self._path}: {topic} message {index + 1} of {self._seen[topic]}: {what} '
                   f'({such} such on {topic}); run again with --allow-partial to skip them')
            raise BagStampError(msg)
        return {topic: {f: int(c[i + 1]) for i, f in enumerate(_FAULTS) if c[i + 1]}
                for topic, c in self._counts.items()}


def screen_times(
    messages: Sequence[Message], types: Mapping[str, str], path: Path, *, allow_partial: bool
) -> tuple[list[Message], dict[str, dict[str, int]]]:
    """Refuse, or leave out and count, the messages whose times cannot be used.

    :class:`TimeScreen` over one list of messages.

    Args:
        messages: ``(topic, log_time_ns, cdr)`` in file order.
        types: Topic -> message type of the topics read (the header stamps of
            :data:`~rollsf_ros.bag.cdr.STAMPED_TYPES` are checked).
        path: The bag, for the message.
        allow_partial: Leave such messages out instead of raising.

    Returns:
        The usable messages (order kept), and per topic the messages left out by fault.

    Raises:
        BagStampError: As :meth:`TimeScreen.finish`.
    """
    screen = TimeScreen(path, allow_partial=allow_partial)
    kept = screen(messages, {m[0]: (m[0], types.get(m[0], '')) for m in messages})
    return kept, screen.finish()
