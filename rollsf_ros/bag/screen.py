"""Messages of a bag whose times cannot be used: refused, or skipped and counted.

:func:`screen_times` runs on the raw messages at the one place they are read
(:func:`rollsf_ros.bag.reader.read_raw`, so the report and the replay's player alike): a log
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

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

__all__ = ['MAX_LOG_TIME_NS', 'BagStampError', 'screen_times']

MAX_LOG_TIME_NS = 2**63 - 1
"""Latest log time read, ns (int64, as rosbag2's rcutils_time_point_value_t)."""
_NS = 1_000_000_000
_FAULTS = ('log_time', 'nanosec', 'negative_sec')

Message = tuple[str, int, bytes]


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


def screen_times(
    messages: Sequence[Message], types: Mapping[str, str], path: Path, *, allow_partial: bool
) -> tuple[list[Message], dict[str, dict[str, int]]]:
    """Refuse, or leave out and count, the messages whose times cannot be used.

    Args:
        messages: ``(topic, log_time_ns, cdr)`` in file order.
        types: Topic -> message type of the topics read (the header stamps of
            :data:`~rollsf_ros.bag.cdr.STAMPED_TYPES` are checked).
        path: The bag, for the message.
        allow_partial: Leave such messages out instead of raising.

    Returns:
        The usable messages (order kept), and per topic the messages left out by fault
        (``log_time``, ``nanosec``, ``negative_sec``); empty when none was.

    Raises:
        BagStampError: Without ``allow_partial``, at the first such message: one line
            naming its topic, its index on the topic and the fault.
    """
    by_topic: dict[str, list[int]] = {}
    for i, m in enumerate(messages):
        by_topic.setdefault(m[0], []).append(i)
    bad = np.zeros(len(messages), dtype=bool)
    skipped: dict[str, dict[str, int]] = {}
    for topic, where in by_topic.items():
        fault = _faults([messages[i] for i in where], types.get(topic) in STAMPED_TYPES)
        if not fault.any():
            continue
        hits = np.flatnonzero(fault)
        if not allow_partial:
            k = int(hits[0])
            _, log_ns, data = messages[where[k]]
            sec, nanosec = (int(x[0]) for x in _stamps([data]))
            what = _what(_FAULTS[int(fault[k]) - 1], log_ns, sec, nanosec)
            msg = (f'{path}: {topic} message {k + 1} of {len(where)}: {what} ({hits.size} such '
                   f'on {topic}); run again with --allow-partial to skip them')
            raise BagStampError(msg)
        bad[np.asarray(where)[hits]] = True
        counts = np.bincount(fault[hits], minlength=len(_FAULTS) + 1)
        skipped[topic] = {f: int(counts[i + 1]) for i, f in enumerate(_FAULTS) if counts[i + 1]}
    if not skipped:
        return list(messages), skipped
    return [m for m, b in zip(messages, bad.tolist(), strict=True) if not b], skipped
