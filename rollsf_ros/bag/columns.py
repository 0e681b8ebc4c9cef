"""A bag's topics as numpy columns, built chunk by chunk as its storage is read.

:func:`~rollsf_ros.bag.reader.read_bag` hands each chunk's messages to a
:class:`ColumnReader`, which decodes them topic by topic (:func:`.cdr.decode_columns`) into
columns allocated once for the topic's message count (from the summary's statistics; grown
where a file has none): what is held is the decoded columns and the chunk being read, never
every message's bytes. Decoding is message by message (the topics of one type whose
messages share a layout are decoded in one pass), so the columns equal those of the
whole topic decoded at once; at the end each topic is put in log-time order (stable: file
order within a log time), as the messages of the whole bag sorted by log time would be.

A reader that needs only some fields passes ``keep`` (:data:`Keep`): each chunk's decoded
columns are reduced by it before they are stored, so the fields it leaves out are never
held for the whole topic (e.g. the report does not hold `/imu/data`'s orientation); a type
read as dicts is reduced message by message by ``keep_message`` (:data:`KeepMessage`). With
``spill`` the long columns are allocated in a mapped temporary file (:mod:`.spill`) and
their pages released after each chunk: the read holds them without their being resident.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from rollsf_ros.bag.cdr import (
    DECODED_TYPES,
    decode_columns,
    decode_layout,
    empty_arrays,
    to_builtin,
)
from rollsf_ros.bag.errors import BagError, one_line
from rollsf_ros.bag.messages import Messages
from rollsf_ros.bag.spill import SPILL_BYTES, mapped_copy, mapped_empty, release
from rollsf_ros.bag.typestore import jazzy_typestore
from rollsf_ros.estimation.timebase import ascending

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

    from rollsf_ros.bag.read_result import Storage

__all__ = ['ColumnReader', 'Keep', 'KeepMessage', 'TopicData']

_DECODE_ERRORS = (SerdeError, TypesysError, ValueError, KeyError, struct.error)

Keep: TypeAlias = 'Callable[[str, dict[str, NDArray[Any]]], dict[str, NDArray[Any]]]'
"""``(msgtype, decoded columns of some rows) -> the columns stored``: row by row, the same
for any split of the rows (it is applied to each chunk's rows, and to a topic's zero rows)."""

KeepMessage: TypeAlias = 'Callable[[str, dict[str, Any]], Any]'
"""``(msgtype, a message of a type not decoded into columns, as dicts) -> what is stored``."""


@dataclass(frozen=True)
class TopicData:
    """One topic of a bag as arrays, N = message count.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 type name.
        log_time_ns: Log (receive) time of every message, ns, shape (N,), in bag order.
        arrays: Decoded fields; times in s (float64) with an exact ``*_ns`` int64 twin,
            quaternions ``[w, x, y, z]``:

            - ``sensor_msgs/msg/Imu``: ``stamp``, ``orientation`` (N,4),
              ``angular_velocity`` (N,3), ``linear_acceleration`` (N,3).
            - ``std_msgs/msg/Float64``: ``data``.
            - ``sensor_msgs/msg/JointState``: ``stamp``, ``position``, ``velocity`` of
              the first joint (NaN where a message has none).
            - ``nav_msgs/msg/Odometry``: ``stamp``, ``position`` (N,3), ``orientation``
              (N,4), ``linear_velocity`` (N,3), ``angular_velocity`` (N,3) (the twist,
              in the child frame).
            - ``rosgraph_msgs/msg/Clock``: ``clock``.
        messages: For other types (e.g. ``diagnostic_msgs/msg/DiagnosticArray``): every
            message as a dict of its fields, nested messages as dicts.
        skipped: Messages left out, by fault: of their times (``allow_partial``, see
            :class:`~rollsf_ros.bag.screen.TimeScreen`) or ``nonfinite`` samples.
    """

    topic: str
    msgtype: str
    log_time_ns: NDArray[np.int64]
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    messages: list[dict[str, Any]] = field(default_factory=list)
    skipped: dict[str, int] = field(default_factory=dict)

    @property
    def log_time(self) -> NDArray[np.float64]:
        """Log time in s."""
        return (self.log_time_ns * 1e-9).astype(np.float64)

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.arrays[key]



class _Deserializer:
    """``(cdr, msgtype) -> message`` with the bag's own ros2msg schemas (Jazzy's otherwise).

    Of the schemas of ``types`` in the storage; found and made into a typestore on the
    first call only: the column decoder rarely needs it.
    """

    def __init__(self, storage: Storage, types: set[str]) -> None:
        self._storage = storage
        self._types = types
        self._store: Typestore | None = None

    def __call__(self, raw: bytes, msgtype: str) -> Any:
        if self._store is None:
            self._store = _typestore(_schemas(self._storage, self._types))
        return self._store.deserialize_cdr(raw, msgtype)


@functools.lru_cache(maxsize=8)
def _typestore(schemas: tuple[tuple[str, str, bytes], ...]) -> Typestore:
    """A typestore of the bag's embedded ros2msg schemas (Jazzy's when it embeds none)."""
    types: dict[str, Any] = {}
    for name, encoding, text in schemas:
        if encoding != 'ros2msg' or not text:
            return jazzy_typestore()
        try:
            types.update(get_types_from_msg(text.decode(), name))
        except (TypesysError, UnicodeDecodeError) as err:
            msg = f'the schema of {name} embedded in the bag does not parse: {one_line(err)}'
            raise ValueError(msg) from err
    if not types:
        return jazzy_typestore()
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store




class _Columns:
    """One topic's decoded columns and log times, filled chunk by chunk.

    Allocated on the first chunk for the topic's expected count (grown, by doubling, past
    it); ``filled`` rows are valid. With ``spill``, a column of :data:`.spill.SPILL_BYTES`
    or more is allocated in a mapped temporary file (:func:`.spill.mapped_empty`).
    """

    def __init__(self, msgtype: str, expected: int, *, spill: bool = False) -> None:
        self.msgtype = msgtype
        self.expected = expected
        self.spill = spill
        self.filled = 0
        self.log_ns = np.empty(0, dtype=np.int64)
        self.arrays: dict[str, NDArray[Any]] = {}
        self.messages: list[dict[str, Any]] = []
        self.error: Exception | None = None

    def _reserve(self, n: int) -> None:
        """Room for n more rows."""
        need = self.filled + n
        if need <= len(self.log_ns):
            return
        held = len(self.log_ns)
        size = max(need, 2 * held if held else self.expected)
        for name, old in [('', self.log_ns), *self.arrays.items()]:
            shape = (size, *old.shape[1:])
            mapped = self.spill and math.prod(shape) * old.dtype.itemsize >= SPILL_BYTES
            new = mapped_empty(shape, old.dtype) if mapped else np.empty(shape, old.dtype)
            new[: self.filled] = old[: self.filled]
            if name:
                self.arrays[name] = new
            else:
                self.log_ns = new

    def add(self, log_ns: NDArray[np.uint64], arrays: dict[str, NDArray[Any]] | None,
            messages: list[dict[str, Any]]) -> None:
        """Append one chunk's rows (decoded ``arrays``, or ``messages`` for other types)."""
        n = len(log_ns)
        if arrays is not None:
            if not self.arrays:
                self.arrays = {k: np.empty((0, *a.shape[1:]), a.dtype) for k, a in arrays.items()}
            elif arrays.keys() != self.arrays.keys():
                msg = f'fields {sorted(arrays)} differ from {sorted(self.arrays)}'
                raise ValueError(msg)
        self._reserve(n)
        rows = slice(self.filled, self.filled + n)
        self.log_ns[rows] = log_ns
        for name, values in (arrays or {}).items():
            self.arrays[name][rows] = values
        self.messages += messages
        self.filled += n
        if self.spill:  # what this chunk wrote leaves the resident set (it stays in the file)
            release([self.log_ns, *self.arrays.values()])

    def topic_data(self, topic: str, keep: Keep | None = None) -> TopicData:
        """The topic's columns in log-time order (``keep``: as the reader's, for no row)."""
        log_ns = self.log_ns[: self.filled]
        arrays = {k: v[: self.filled] for k, v in self.arrays.items()}
        messages = self.messages
        if self.filled > 1 and not ascending(log_ns):
            order = np.argsort(log_ns, kind='stable')
            # With spill each reordered column is in a file again, one at a time in memory.
            held = mapped_copy if self.spill else np.asarray
            log_ns = held(log_ns[order])
            arrays = {k: held(v[order]) for k, v in arrays.items()}
            messages = [messages[i] for i in order] if messages else messages
        release([log_ns])  # what the check read (a column not mapped is left as it is)
        if not self.filled and self.msgtype in DECODED_TYPES:
            arrays = empty_arrays(self.msgtype)
            arrays = arrays if keep is None else keep(self.msgtype, arrays)
        return TopicData(topic, self.msgtype, log_ns, arrays, messages)


class ColumnReader:
    """Decodes each chunk's messages into per-topic columns (the sink of a bag read).

    A topic that does not decode keeps its first error, raised by :meth:`finish` only if
    the topic is selected (after the read's own checks, as a whole-bag decode would).
    """

    def __init__(self, rename: dict[str, str], keep: Keep | None = None, *,
                 keep_message: KeepMessage | None = None, spill: bool = False) -> None:
        """Read under the names ``rename`` gives (recorded topic -> new name).

        Args:
            rename: Recorded topic -> the name it is read under.
            keep: What to store of each chunk's decoded columns (all when None).
            keep_message: What to store of each message of the other types (the
                message's dicts when None).
            spill: Allocate the long columns in a mapped temporary file (:mod:`.spill`).
        """
        self._rename = rename
        self._keep = keep
        self._keep_message = keep_message
        self._spill = spill
        self._topics: dict[str, _Columns] = {}

    def __call__(self, storage: Storage, chunk: Messages) -> None:
        """Decode one chunk's messages (file order)."""
        # The topics of a decoded type whose first messages have one length are decoded
        # together: in one layout, their rows decode as each topic's alone would.
        together: dict[tuple[str, int], list[tuple[_Columns, Messages, _Deserializer]]] = {}
        for topic, msgtype, rows in self._topic_rows(storage, chunk):
            columns = self._topics.get(topic)
            if columns is None:
                expected = sum(n for c, n in storage.channel_counts.items()
                               if c in storage.channels
                               and self._rename.get(storage.channels[c].topic,
                                                    storage.channels[c].topic) == topic)
                columns = self._topics[topic] = _Columns(msgtype, expected, spill=self._spill)
            if columns.error is not None or columns.msgtype != msgtype:
                continue
            deserialize = _Deserializer(storage, self._types())
            if msgtype in DECODED_TYPES:
                length = int(rows.end[0] - rows.start[0])
                together.setdefault((msgtype, length), []).append((columns, rows, deserialize))
                continue
            try:
                messages = [to_builtin(deserialize(r, msgtype)) for r in rows.datas()]
                if self._keep_message is not None:
                    messages = [self._keep_message(msgtype, m) for m in messages]
                columns.add(rows.log_ns, None, messages)
            except _DECODE_ERRORS as err:
                columns.error = err
        for (msgtype, _), topics in together.items():
            if len(topics) == 1 or not self._add_together(msgtype, topics):
                for columns, rows, deserialize in topics:
                    try:
                        arrays = decode_columns(msgtype, rows, deserialize)
                        if self._keep is not None:
                            arrays = self._keep(msgtype, arrays)
                        columns.add(rows.log_ns, arrays, [])
                    except _DECODE_ERRORS as err:
                        columns.error = err

    def _topic_rows(self, storage: Storage, chunk: Messages
                    ) -> list[tuple[str, str, Messages]]:
        """(topic, message type, messages) of each topic read, in order of first message.

        A topic's type is that of its first channel; the channels of another type are left
        out (a second type on the topic is the read's error), as those of no schema.
        """
        ids, first, inverse = np.unique(chunk.channel, return_index=True, return_inverse=True)
        topics: dict[str, tuple[str, int]] = {}
        of_id = np.full(len(ids), -1, np.int16)  # 16 bits: argsort by radix
        for k in np.argsort(first, kind='stable').tolist():
            channel = storage.channels[int(ids[k])]
            if not channel.schema_name:
                continue  # not a ROS 2 message this reader can type
            topic = self._rename.get(channel.topic, channel.topic)
            msgtype, t = topics.setdefault(topic, (channel.schema_name, len(topics)))
            if msgtype == channel.schema_name:
                of_id[k] = t
        topic_of = of_id[inverse]
        order = np.argsort(topic_of, kind='stable')  # each topic's rows, in file order
        bounds = np.searchsorted(topic_of[order], np.arange(len(topics) + 1)).tolist()
        return [(topic, msgtype, chunk.take(order[bounds[t] : bounds[t + 1]]))
                for topic, (msgtype, t) in topics.items()]

    def _add_together(self, msgtype: str,
                      topics: list[tuple[_Columns, Messages, _Deserializer]]) -> bool:
        """Decode topics' rows at once and add each its own; False: not in one layout."""
        rows = [r for _, r, _ in topics]
        arrays = decode_layout(msgtype, Messages.concat(rows))
        if arrays is None:
            return False
        if self._keep is not None:
            try:
                arrays = self._keep(msgtype, arrays)
            except _DECODE_ERRORS:
                return False  # each topic's own decode says which fails
        at = 0
        for (columns, part, _) in topics:
            n = len(part)
            try:
                columns.add(part.log_ns, {k: v[at : at + n] for k, v in arrays.items()}, [])
            except _DECODE_ERRORS as err:
                columns.error = err
            at += n
        return True

    def _types(self) -> set[str]:
        return {c.msgtype for c in self._topics.values()}

    def finish(self, path: Path, types: dict[str, str]) -> dict[str, TopicData]:
        """``{topic: TopicData}`` of the bag's selected topics (topic -> type), in order.

        Raises:
            BagError: A selected topic does not decode (the message names it).
        """
        result: dict[str, TopicData] = {}
        for topic, msgtype in types.items():
            columns = self._topics.pop(topic, None) or _Columns(msgtype, 0)
            if columns.error is not None:
                err = columns.error
                msg = f'{path}: cannot decode {topic} ({msgtype}): {one_line(err)}'
                raise BagError(msg) from err
            result[topic] = columns.topic_data(topic, self._keep)
        return result


def _schemas(storage: Storage, types: set[str]) -> tuple[tuple[str, str, bytes], ...]:
    """(name, encoding, text) of the storage's schemas of the given types, sorted."""
    found = {c.schema_name: (c.schema_encoding, c.schema)
             for c in storage.channels.values() if c.schema_name in types}
    return tuple(sorted((k, *v) for k, v in found.items()))
