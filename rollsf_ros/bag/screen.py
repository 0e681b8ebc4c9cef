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

from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.bag.cdr import STAMPED_TYPES
from rollsf_ros.bag.errors import BagError
from rollsf_ros.bag.messages import Messages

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
"""A message as read: its topic, log time ns and CDR bytes."""


class BagStampError(BagError):
    """A message with a time that cannot be used; ``--allow-partial`` skips such messages."""


def _what(fault: str, log_ns: int, sec: int, nanosec: int) -> str:
    if fault == 'log_time':
        return f'log time {log_ns} ns is past 2262 (≥ 2^63 ns, not a time rosbag2 can hold)'
    if fault == 'nanosec':
        return f'header stamp nanosec = {nanosec} is not below 10^9'
    return f'header stamp sec = {sec} is negative (before 1970)'


def _stamps(messages: Messages) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Sec and nanosec of the Time each message starts with (its header stamp or clock).

    The CDR encapsulation header says the byte order (0x0001 little-endian); a message
    too short for a stamp reads as 0, 0 here and is refused by the decoder.
    """
    if (messages.end - messages.start >= 12).all():
        head = messages.at(0, 12)
    else:  # the bytes past a message's end read as 0
        at = messages.start[:, None] + np.arange(12)
        inside = at < messages.end[:, None]
        head = np.zeros(at.shape, np.uint8)
        head[inside] = np.frombuffer(messages.buf, np.uint8)[at[inside]]
    little = (head[:, 1] & 1).astype(bool)
    le = np.ascontiguousarray(head[:, 4:12]).view('<i4, <u4').ravel()
    be = np.ascontiguousarray(head[:, 4:12]).view('>i4, >u4').ravel()
    sec = np.where(little, le['f0'], be['f0']).astype(np.int64)
    nanosec = np.where(little, le['f1'], be['f1']).astype(np.int64)
    return sec, nanosec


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
        self._first: dict[str, tuple[int, int, int, int, int]] = {}  # index, fault, log, stamp

    def __call__(self, messages: Messages, names: Mapping[int, tuple[str, str]]) -> Messages:
        """The usable messages of a chunk.

        Args:
            messages: In file order.
            names: Channel -> (topic, message type); the header stamps of
                :data:`~rollsf_ros.bag.cdr.STAMPED_TYPES` are checked.

        Returns:
            The messages whose times can be used, in their order.
        """
        if not len(messages):
            return messages
        # Topics in order of their first message; a topic's type is that of its first.
        ids, first, inverse = np.unique(messages.channel, return_index=True,
                                        return_inverse=True)
        topics: dict[str, int] = {}
        stamped: list[bool] = []
        of_id = np.empty(len(ids), np.int16)
        for k in np.argsort(first, kind='stable').tolist():
            topic, msgtype = names[int(ids[k])]
            if topic not in topics:
                topics[topic] = len(topics)
                stamped.append(msgtype in STAMPED_TYPES)
            of_id[k] = topics[topic]
        topic_of = of_id[inverse]
        fault = np.where(messages.log_ns > MAX_LOG_TIME_NS, 1, 0)
        checked = np.asarray(stamped)[topic_of]
        sec = nanosec = np.zeros(len(messages), np.int64)
        if checked.any():
            sec, nanosec = _stamps(messages)
            fault = np.where((fault == 0) & checked & (nanosec >= _NS), 2, fault)
            fault = np.where((fault == 0) & checked & (sec < 0), 3, fault)
        counts = np.bincount(topic_of, minlength=len(topics)).tolist()
        hit = np.flatnonzero(fault)
        hit_topics = set(topic_of[hit].tolist())
        for topic, t in topics.items():
            seen = self._seen.get(topic, 0)
            self._seen[topic] = seen + counts[t]
            if t not in hit_topics:
                continue
            where = np.flatnonzero(topic_of == t)
            faults = fault[where]
            hits = np.flatnonzero(faults)
            if topic not in self._first:
                k = int(hits[0])
                i = int(where[k])
                self._first[topic] = (seen + k, int(faults[k]), int(messages.log_ns[i]),
                                      int(sec[i]), int(nanosec[i]))
            n = np.bincount(faults[hits], minlength=len(_FAULTS) + 1)
            self._counts[topic] = self._counts.get(topic, 0) + n
        return messages if not hit.size else messages.take(fault == 0)

    def finish(self) -> dict[str, dict[str, int]]:
        """Per topic, the messages left out by fault (``log_time``, ``nanosec``, ``negative_sec``).

        Raises:
            BagStampError: Without ``allow_partial``, for the first such message: one line
                naming its topic, its index on the topic and the fault.
        """
        if self._first and not self._allow_partial:
            topic, (index, fault, log_ns, sec, nanosec) = next(iter(self._first.items()))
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
    topics = list(dict.fromkeys(m[0] for m in messages))
    key = {topic: i for i, topic in enumerate(topics)}
    names = {i: (topic, types.get(topic, '')) for i, topic in enumerate(topics)}
    kept = screen(Messages.of([(key[m[0]], m[1], m[2]) for m in messages]), names)
    return [(topics[c], t, data) for c, t, data in kept], screen.finish()
