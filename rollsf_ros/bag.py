"""MCAP recording in rosbag2 layout, and reading a bag back into numpy arrays.

A bag is a folder holding ``metadata.yaml`` (rosbag2 metadata version 9, storage
identifier ``mcap``) and one ``.mcap`` file with the ``ros2`` profile: ros2msg schemas
embedded, CDR messages, each channel's ``offered_qos_profiles`` in its metadata, and
zstd-compressed chunks. ``ros2 bag info``/``ros2 bag play``, Foxglove and the ``mcap``
readers open it. As in bags rosbag2 itself records with MCAP chunk compression,
``metadata.yaml`` has ``compression_format: ''`` and ``compression_mode: ''`` (those
fields are for file/message compression; ``custom_data.chunk_compression`` says ``zstd``).
Writing and reading go through rosbags (Jazzy typestore); the messages are stored as the
CDR bytes the recorder received, never re-serialized.

Reading (:func:`read_bag`) decodes the graph's message types into arrays. Per-message
deserialization in Python costs ≈20 µs, so for the streams that make up the bulk of a run
(Imu, Float64, JointState, Odometry, Clock) the CDR layout of the first message is worked
out once and, when every message on the topic has the same length and the same
string/sequence lengths (which fix the CDR layout), all messages are decoded at once as
a 2-D byte array; otherwise each message is deserialized with rosbags.
"""

from __future__ import annotations

import dataclasses
import functools
import struct
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    ReaderError,
    StoragePlugin,
    Writer,
    WriterError,
)
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_typestore

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence
    from types import TracebackType
    from typing import Self

    from numpy.typing import NDArray
    from rclpy.qos import QoSProfile
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    'COMPRESSIONS',
    'BagDamagedError',
    'BagError',
    'BagWriter',
    'RawBag',
    'TopicData',
    'read_bag',
    'read_raw',
]

COMPRESSIONS = ('zstd', 'none')
"""Accepted values of the ``compression`` option: zstd chunks, or uncompressed chunks."""

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_CDR_LE = b'\x00\x01'
"""First two bytes of the CDR encapsulation header for little-endian plain CDR."""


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
    """

    def __init__(self, msg: str, *, storage: Path, readable: int, expected: int | None) -> None:
        super().__init__(msg)
        self.storage = storage
        self.readable = readable
        self.expected = expected


@functools.cache
def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore (built once: it takes ≈0.1 s)."""
    return get_typestore(Stores.ROS2_JAZZY)


# --------------------------------------------------------------------------- writing


class BagWriter:
    """Writer of one bag (rosbag2 layout, MCAP storage) from serialized CDR messages.

    Use it as a context manager, or call :meth:`open` and, in a ``finally``, :meth:`close`.
    The bag is finalised (chunk index, summary, footer, ``metadata.yaml``) only by
    :meth:`close`, which is idempotent and also runs when the ``with`` block exits with an
    exception (including ``KeyboardInterrupt``), so everything written before an error or
    a signal stays readable. A process killed with SIGKILL leaves an unreadable bag.

    Args:
        path: Bag folder to create; it must not exist (a bag is never overwritten).
        compression: ``'zstd'`` (zstd-compressed MCAP chunks, ≈4x smaller) or ``'none'``.
        custom_data: Key/value strings for ``metadata.yaml`` ``custom_data``.

    Raises:
        BagError: Unknown compression.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        compression: str = 'zstd',
        custom_data: Mapping[str, str] | None = None,
    ) -> None:
        if compression not in COMPRESSIONS:
            msg = f'compression must be one of {COMPRESSIONS}, got {compression!r}'
            raise BagError(msg)
        self._path = Path(path)
        self._compression = compression
        # metadata.yaml compression_format/mode stay '' as rosbag2 writes them for MCAP chunk
        # compression: a non-empty compression_format makes `ros2 bag play` pick its
        # file/message decompressing reader, which refuses mode ''. custom_data says it.
        self._custom_data = {
            'writer': 'rollsf_ros',
            'chunk_compression': compression,
            **(custom_data or {}),
        }
        self._writer: Writer | None = None
        self._closed = False
        self._connections: dict[str, Connection] = {}
        self._msgtypes: dict[str, str] = {}
        self._counts: dict[str, int] = {}
        # Serialises writes and close: a signal-driven shutdown or a multi-threaded
        # executor must not close the file in the middle of a record.
        self._lock = threading.Lock()

    @property
    def path(self) -> Path:
        """The bag folder."""
        return self._path

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._writer is not None

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, per topic (a copy)."""
        return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        """Registered topics and their message types (a copy)."""
        return dict(self._msgtypes)

    def open(self) -> Self:
        """Create the bag folder and the ``.mcap`` file.

        Returns:
            This writer.

        Raises:
            BagError: The path exists already, the writer was closed, or it cannot be created.
        """
        if self._closed:
            msg = f'{self._path}: bag writer was closed; create a new BagWriter'
            raise BagError(msg)
        if self._writer is not None:
            return self
        if self._path.exists():
            msg = f'{self._path}: exists already; a bag is never overwritten'
            raise BagError(msg)
        writer = Writer(
            self._path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP
        )
        if self._compression == 'zstd':
            # STORAGE mode = compressed MCAP chunks, which every MCAP reader understands
            # (rosbags' MESSAGE mode compresses each payload and mcap readers reject it).
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in self._custom_data.items():
            writer.set_custom_data(key, value)
        try:
            writer.open()
        except (WriterError, OSError) as err:
            msg = f'{self._path}: cannot create bag: {err}'
            raise BagError(msg) from err
        self._writer = writer
        return self

    def __enter__(self) -> Self:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc_val: BaseException | None,
        exc_tb: TracebackType | None,
    ) -> None:
        self.close()

    def add_topic(
        self,
        name: str,
        msgtype: str,
        qos: QoSProfile | Sequence[QoSProfile] = (),
    ) -> None:
        """Register a topic; its schema (from the Jazzy typestore) is embedded in the bag.

        Args:
            name: Topic name, e.g. ``/imu/data``.
            msgtype: ROS 2 type name, e.g. ``sensor_msgs/msg/Imu``.
            qos: The publishers' offered QoS profile(s), stored as ``offered_qos_profiles``
                so that ``ros2 bag play`` offers the same QoS again.

        Raises:
            BagError: Bag not open, topic already registered, or type unknown to Jazzy.
        """
        writer = self._require_open()
        if name in self._connections:
            msg = f'{self._path}: topic {name} is already in the bag (as {self._msgtypes[name]})'
            raise BagError(msg)
        # rclpy only when writing: reading a bag (the report, Monte Carlo) stays ROS-free.
        from rclpy.qos import QoSProfile

        from rollsf_ros.qos import to_rosbags_qos

        profiles = [qos] if isinstance(qos, QoSProfile) else list(qos)
        typestore = jazzy_typestore()
        if msgtype not in typestore.fielddefs:
            msg = f'{self._path}: cannot record {name}: type {msgtype} is not a ROS 2 Jazzy type'
            raise BagError(msg)
        with self._lock:
            try:
                connection = writer.add_connection(
                    name,
                    msgtype,
                    typestore=typestore,
                    offered_qos_profiles=[to_rosbags_qos(x) for x in profiles],
                )
            except (WriterError, TypesysError) as err:
                msg = f'{self._path}: cannot add topic {name} ({msgtype}): {err}'
                raise BagError(msg) from err
            self._connections[name] = connection
            self._msgtypes[name] = msgtype
            self._counts[name] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        """Write one serialized message.

        Args:
            topic: A topic registered with :meth:`add_topic`.
            timestamp_ns: Log time in ns: the receive time on the recorder's clock (the sim
                time in a simulated run), or the header stamp when the caller prefers it.
            data: The CDR bytes as received (``raw=True`` subscription) or serialized.

        Raises:
            BagError: Bag not open, unknown topic, or negative timestamp.
        """
        connection = self._connections.get(topic)
        if connection is None:
            msg = f'{self._path}: topic {topic} was not added to the bag'
            raise BagError(msg)
        if timestamp_ns < 0:
            msg = f'{self._path}: negative timestamp {timestamp_ns} ns on {topic}'
            raise BagError(msg)
        with self._lock:
            writer = self._require_open()
            writer.write(connection, timestamp_ns, data)
            self._counts[topic] += 1

    def close(self) -> None:
        """Finalise the bag (flush the last chunk, write the index and ``metadata.yaml``).

        Idempotent: a second call does nothing.

        Raises:
            BagError: The bag could not be finalised (the storage is then aborted).
        """
        with self._lock:
            writer, self._writer = self._writer, None
            self._closed = True
            if writer is None:
                return
            try:
                writer.close()
            except Exception as err:
                writer.abort()
                msg = f'{self._path}: could not finalise the bag: {err}'
                raise BagError(msg) from err

    def _require_open(self) -> Writer:
        """The rosbags writer, or a BagError naming the bag."""
        if self._writer is None:
            state = 'closed' if self._closed else 'not open'
            msg = f'{self._path}: bag is {state}'
            raise BagError(msg)
        return self._writer


# --------------------------------------------------------------------------- reading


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
    """

    topic: str
    msgtype: str
    log_time_ns: NDArray[np.int64]
    arrays: dict[str, NDArray[Any]] = field(default_factory=dict)
    messages: list[dict[str, Any]] = field(default_factory=list)

    @property
    def log_time(self) -> NDArray[np.float64]:
        """Log time in s."""
        return (self.log_time_ns * 1e-9).astype(np.float64)

    def __len__(self) -> int:
        return int(self.log_time_ns.shape[0])

    def __getitem__(self, key: str) -> NDArray[Any]:
        return self.arrays[key]


class _Layout:
    """CDR layout of one message: where each field sits, found by walking the bytes once.

    Offsets are absolute (the 4-byte encapsulation header included); CDR aligns each
    primitive to its size, relative to the end of that header. ``checks`` holds the
    offsets of the string-length and sequence-count words: when these are equal across
    messages of equal length, every field is at the same offset in all of them.
    """

    def __init__(self, raw: bytes) -> None:
        self.raw = raw
        self.pos = 0
        self.checks: list[int] = []

    def _align(self, size: int) -> None:
        self.pos += -self.pos % size

    def count(self) -> int:
        """Read a uint32 string length or sequence count."""
        self._align(4)
        offset = 4 + self.pos
        if offset + 4 > len(self.raw):
            msg = 'CDR message too short'
            raise ValueError(msg)
        self.checks.append(offset)
        self.pos += 4
        return int(struct.unpack_from('<I', self.raw, offset)[0])

    def string(self) -> None:
        """Skip a string."""
        length = self.count()  # not `self.pos += self.count()`: count() moves pos first
        self.pos += length

    def time(self) -> int:
        """Offset of a builtin_interfaces/Time (int32 sec, uint32 nanosec)."""
        self._align(4)
        offset = 4 + self.pos
        self.pos += 8
        return offset

    def f64(self, n: int) -> int:
        """Offset of ``n`` float64 (no padding for an empty sequence, as Fast-CDR)."""
        if n:
            self._align(8)
        offset = 4 + self.pos
        self.pos += 8 * n
        return offset

    def f64_sequence(self) -> tuple[int, int]:
        """Offset and length of a float64 sequence."""
        n = self.count()
        return self.f64(n), n

    def header(self) -> int:
        """Offset of a std_msgs/Header's stamp (the frame id is skipped)."""
        stamp = self.time()
        self.string()
        return stamp

    def end(self) -> None:
        """Check that the walk stayed inside the message."""
        if 4 + self.pos > len(self.raw):
            msg = 'CDR message too short'
            raise ValueError(msg)


# A field spec: name -> (kind, offset, count); kind 't' (Time), 'f' (float64s) or 'n' (absent).
_Spec = dict[str, tuple[str, int, int]]


def _spec_imu(w: _Layout) -> _Spec:
    stamp = w.header()
    orientation = w.f64(4)
    w.f64(9)
    angular_velocity = w.f64(3)
    w.f64(9)
    linear_acceleration = w.f64(3)
    w.f64(9)
    w.end()
    return {
        'stamp': ('t', stamp, 1),
        'orientation': ('f', orientation, 4),
        'angular_velocity': ('f', angular_velocity, 3),
        'linear_acceleration': ('f', linear_acceleration, 3),
    }


def _spec_float64(w: _Layout) -> _Spec:
    data = w.f64(1)
    w.end()
    return {'data': ('f', data, 1)}


def _spec_joint_state(w: _Layout) -> _Spec:
    stamp = w.header()
    for _ in range(w.count()):
        w.string()
    position, n_position = w.f64_sequence()
    velocity, n_velocity = w.f64_sequence()
    w.f64_sequence()
    w.end()
    return {
        'stamp': ('t', stamp, 1),
        'position': ('f', position, 1) if n_position else ('n', 0, 1),
        'velocity': ('f', velocity, 1) if n_velocity else ('n', 0, 1),
    }


def _spec_odometry(w: _Layout) -> _Spec:
    stamp = w.header()
    w.string()
    position = w.f64(3)
    orientation = w.f64(4)
    w.f64(36)
    linear = w.f64(3)
    angular = w.f64(3)
    w.f64(36)
    w.end()
    return {
        'stamp': ('t', stamp, 1),
        'position': ('f', position, 3),
        'orientation': ('f', orientation, 4),
        'linear_velocity': ('f', linear, 3),
        'angular_velocity': ('f', angular, 3),
    }


def _spec_clock(w: _Layout) -> _Spec:
    clock = w.time()
    w.end()
    return {'clock': ('t', clock, 1)}


def _ns(t: Any) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def _first(values: Any) -> float:
    """First element of a float sequence, NaN when empty."""
    return float(values[0]) if len(values) else float('nan')


def _xyz(v: Any) -> list[float]:
    return [v.x, v.y, v.z]


def _xyzw(q: Any) -> list[float]:
    return [q.x, q.y, q.z, q.w]


# Per type: the layout walker (fast path) and the same fields from a deserialized message
# (fallback), both in message order (quaternions x, y, z, w; times in ns), so that
# `_finish` turns either into the same arrays.
_DECODERS: dict[str, tuple[Callable[[_Layout], _Spec], Callable[[Any], dict[str, Any]]]] = {
    'sensor_msgs/msg/Imu': (
        _spec_imu,
        lambda m: {
            'stamp': _ns(m.header.stamp),
            'orientation': _xyzw(m.orientation),
            'angular_velocity': _xyz(m.angular_velocity),
            'linear_acceleration': _xyz(m.linear_acceleration),
        },
    ),
    'std_msgs/msg/Float64': (_spec_float64, lambda m: {'data': m.data}),
    'sensor_msgs/msg/JointState': (
        _spec_joint_state,
        lambda m: {
            'stamp': _ns(m.header.stamp),
            'position': _first(m.position),
            'velocity': _first(m.velocity),
        },
    ),
    'nav_msgs/msg/Odometry': (
        _spec_odometry,
        lambda m: {
            'stamp': _ns(m.header.stamp),
            'position': _xyz(m.pose.pose.position),
            'orientation': _xyzw(m.pose.pose.orientation),
            'linear_velocity': _xyz(m.twist.twist.linear),
            'angular_velocity': _xyz(m.twist.twist.angular),
        },
    ),
    'rosgraph_msgs/msg/Clock': (_spec_clock, lambda m: {'clock': _ns(m.clock)}),
}

_QUATERNION_FIELDS = ('orientation',)
"""Fields stored x, y, z, w in ROS messages, returned w, x, y, z."""


def _decode_fast(msgtype: str, raws: Sequence[bytes]) -> dict[str, NDArray[Any]] | None:
    """Decode all messages at once; None when their layouts differ (use the fallback)."""
    walker, _ = _DECODERS[msgtype]
    first = raws[0]
    length = len(first)
    if first[:2] != _CDR_LE or any(len(x) != length for x in raws):
        return None
    layout = _Layout(first)
    try:
        spec = walker(layout)
    except (ValueError, struct.error):
        return None
    buf = np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(len(raws), length)
    for offset in [0, *layout.checks]:
        # The encapsulation header and every length word must be those of the first message.
        if not (buf[:, offset : offset + 4] == buf[0, offset : offset + 4]).all():
            return None
    out: dict[str, NDArray[Any]] = {}
    n = len(raws)
    for name, (kind, offset, count) in spec.items():
        if kind == 't':
            sec = np.ascontiguousarray(buf[:, offset : offset + 4]).view('<i4')[:, 0]
            nsec = np.ascontiguousarray(buf[:, offset + 4 : offset + 8]).view('<u4')[:, 0]
            out[f'{name}_ns'] = sec.astype(np.int64) * 1_000_000_000 + nsec.astype(np.int64)
        elif kind == 'f':
            values = np.ascontiguousarray(buf[:, offset : offset + 8 * count]).view('<f8')
            out[name] = values[:, 0].copy() if count == 1 else values.reshape(n, count)
        else:
            out[name] = np.full(n, np.nan)
    return out


def _decode_each(
    msgtype: str, raws: Sequence[bytes], deserialize: Callable[[bytes, str], Any]
) -> dict[str, NDArray[Any]]:
    """Decode message by message with rosbags (any layout)."""
    _, extract = _DECODERS[msgtype]
    rows = [extract(deserialize(raw, msgtype)) for raw in raws]
    out: dict[str, NDArray[Any]] = {}
    for name in rows[0] if rows else ():
        column = [row[name] for row in rows]
        if name in {'stamp', 'clock'}:
            out[f'{name}_ns'] = np.asarray(column, dtype=np.int64)
        else:
            out[name] = np.asarray(column, dtype=np.float64)
    return out


def _finish(arrays: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """Add the seconds twin of every ``*_ns`` time and reorder quaternions to w-first."""
    for name in list(arrays):
        if name.endswith('_ns'):
            arrays[name[:-3]] = arrays[name] * 1e-9
    for name in _QUATERNION_FIELDS:
        if name in arrays:
            arrays[name] = np.ascontiguousarray(arrays[name][:, [3, 0, 1, 2]])
    return dict(sorted(arrays.items()))


def _empty_arrays(msgtype: str) -> dict[str, NDArray[Any]]:
    """Arrays of zero rows with the right shapes for a topic without messages."""
    shapes = {
        'sensor_msgs/msg/Imu': {
            'stamp_ns': 0,
            'orientation': 4,
            'angular_velocity': 3,
            'linear_acceleration': 3,
        },
        'std_msgs/msg/Float64': {'data': 0},
        'sensor_msgs/msg/JointState': {'stamp_ns': 0, 'position': 0, 'velocity': 0},
        'nav_msgs/msg/Odometry': {
            'stamp_ns': 0,
            'position': 3,
            'orientation': 4,
            'linear_velocity': 3,
            'angular_velocity': 3,
        },
        'rosgraph_msgs/msg/Clock': {'clock_ns': 0},
    }[msgtype]
    out: dict[str, NDArray[Any]] = {}
    for name, width in shapes.items():
        dtype = np.int64 if name.endswith('_ns') else np.float64
        out[name] = np.zeros((0, width) if width else (0,), dtype=dtype)
    return _finish(out)


def _to_builtin(value: Any) -> Any:
    """A deserialized rosbags message as plain dicts, lists, numbers and strings."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {
            f.name: _to_builtin(getattr(value, f.name))
            for f in dataclasses.fields(value)
            if not f.name.startswith('_')
        }
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [_to_builtin(x) for x in value]
    return value


def _scan(mcap_path: Path) -> tuple[dict[str, str], list[tuple[str, int, bytes]]]:
    """Forward scan of a damaged MCAP file: topic types and every message before the damage.

    Returns:
        ``{topic: msgtype}`` of the channels seen, and ``(topic, log_time_ns, data)`` of
        every message read, in file order.
    """
    # Imported here: only damaged files need the second reader.
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    messages: list[tuple[str, int, bytes]] = []
    try:
        with mcap_path.open('rb') as stream:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    topic = channels.get(record.channel_id)
                    if topic is not None:
                        messages.append((topic[0], record.log_time, bytes(record.data)))
                elif isinstance(record, Channel):
                    channels[record.id] = (record.topic, record.schema_id)
                elif isinstance(record, Schema):
                    schemas[record.id] = record.name
    except Exception:  # any failure ends the scan: the damage is reached
        pass
    types = {topic: schemas.get(schema, '') for topic, schema in channels.values()}
    return types, messages


def _readable_messages(mcap_path: Path) -> int:
    """How many messages a forward scan of a damaged MCAP file recovers."""
    return len(_scan(mcap_path)[1])


def _damaged(mcap_path: Path, reason: str, expected: int | None) -> BagDamagedError:
    """BagDamagedError for an MCAP file that cannot be read to the end."""
    with mcap_path.open('rb') as stream:
        stream.seek(0, 2)
        size = stream.tell()
        stream.seek(max(0, size - len(_MCAP_MAGIC)))
        footer = stream.read() == _MCAP_MAGIC
    if size == 0:
        what = 'truncated (empty file)'
    elif not footer:
        what = f'truncated (no MCAP footer, {size} bytes)'
    else:
        what = f'corrupt ({reason.rstrip(".")})'
    readable = _readable_messages(mcap_path)
    of = f' of {expected}' if expected is not None else ''
    msg = f'{mcap_path}: {what}; {readable}{of} messages could be read before the damage'
    return BagDamagedError(msg, storage=mcap_path, readable=readable, expected=expected)


def _one_line(err: BaseException) -> str:
    """An exception's text on one line."""
    return ' '.join(str(err).split()) or type(err).__name__


def _check_folder(path: Path) -> tuple[Path, int | None]:
    """Validate a bag folder's metadata; return its storage file and message count."""
    meta_path = path / 'metadata.yaml'
    if not meta_path.is_file():
        mcaps = sorted(path.glob('*.mcap'))
        if mcaps:
            readable = _readable_messages(mcaps[0])
            msg = (
                f'{path}: not a complete bag: no metadata.yaml beside {mcaps[0].name} '
                f'(a recording that was never closed?); {readable} messages could be read'
            )
            raise BagDamagedError(msg, storage=mcaps[0], readable=readable, expected=None)
        msg = f'{path}: not a bag folder (no metadata.yaml and no .mcap file)'
        raise BagError(msg)
    try:
        meta = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        where = ''
        if isinstance(err, yaml.MarkedYAMLError) and err.problem_mark is not None:
            where = f' at line {err.problem_mark.line + 1}, column {err.problem_mark.column + 1}'
        problem = getattr(err, 'problem', None) or _one_line(err)
        msg = f'{meta_path}: metadata.yaml does not parse: {problem}{where}'
        raise BagError(msg) from err
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    if not isinstance(info, dict):
        msg = f'{meta_path}: not rosbag2 metadata (no rosbag2_bagfile_information mapping)'
        raise BagError(msg)
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not files:
        msg = f'{meta_path}: no relative_file_paths in the metadata'
        raise BagError(msg)
    storage = path / Path(str(files[0])).name
    if not storage.is_file():
        msg = f'{storage}: storage file named in metadata.yaml does not exist'
        raise BagError(msg)
    count = info.get('message_count')
    return storage, count if isinstance(count, int) else None


def _select(
    available: Mapping[str, str], path: Path, topics: Iterable[str] | Mapping[str, str] | None
) -> dict[str, str]:
    """Topics to read (name -> type), checking requested names and types."""
    if topics is None:
        return dict(sorted(available.items()))
    wanted = dict(topics) if isinstance(topics, dict) else dict.fromkeys(topics, '')
    if missing := [x for x in wanted if x not in available]:
        msg = (
            f'{path}: no topic {", ".join(missing)} in the bag '
            f'(it has: {", ".join(sorted(available)) or "no topics"})'
        )
        raise BagError(msg)
    if wrong := [
        f'{x} is {available[x]}, expected {t}'
        for x, t in wanted.items()
        if t and available[x] != t
    ]:
        msg = f'{path}: wrong message type: {"; ".join(wrong)}'
        raise BagError(msg)
    return {x: available[x] for x in wanted}


def _locate(path: Path) -> tuple[Path, int | None]:
    """The storage file of a bag folder or bare ``.mcap`` file, and its expected count."""
    if not path.exists():
        msg = f'{path}: no such bag (path does not exist)'
        raise BagError(msg)
    if path.is_dir():
        return _check_folder(path)
    if path.suffix == '.mcap':
        return path, None
    msg = f'{path}: not a bag (expected a folder with metadata.yaml, or a .mcap file)'
    raise BagError(msg)


def _open(path: Path, storage: Path, expected: int | None) -> AnyReader:
    """An open AnyReader on the bag (BagDamagedError when the storage cannot be opened)."""
    try:
        reader = AnyReader([path], default_typestore=jazzy_typestore())
        reader.open()
    except (AnyReaderError, ReaderError, OSError, KeyError, ValueError) as err:
        raise _damaged(storage, _one_line(err), expected) from err
    return reader


def _available(reader: AnyReader, path: Path) -> dict[str, str]:
    """Topic -> type of an open bag (a topic with two types is an error)."""
    available: dict[str, str] = {}
    for connection in reader.connections:
        known = available.setdefault(connection.topic, connection.msgtype)
        if known != connection.msgtype:
            msg = (
                f'{path}: topic {connection.topic} has two types, {known} and {connection.msgtype}'
            )
            raise BagError(msg)
    return available


@dataclass(frozen=True)
class RawBag:
    """The serialized messages of a bag, as recorded.

    Attributes:
        path: The bag.
        types: Topic -> message type of the topics read.
        messages: ``(topic, log_time_ns, cdr_bytes)`` of every message, in log-time order.
        partial: True when the storage was damaged and only the messages before the
            damage were read (``allow_partial``).
        expected: Messages the metadata says the whole bag holds (None when unknown).
        available: Topic -> message type of every topic in the bag (read or not).
    """

    path: Path
    types: dict[str, str]
    messages: list[tuple[str, int, bytes]]
    partial: bool = False
    expected: int | None = None
    available: dict[str, str] = field(default_factory=dict)


def read_raw(
    path: str | Path,
    topics: Iterable[str] | Mapping[str, str] | None = None,
    *,
    allow_partial: bool = False,
) -> RawBag:
    """Read a bag's messages as the CDR bytes recorded, in log-time order (for a player).

    Args:
        path: Bag folder or bare ``.mcap`` file.
        topics: Topics to read (all when None); a mapping also checks each type.
        allow_partial: When the storage is damaged, return the messages before the damage
            instead of raising.

    Returns:
        The messages and their topics' types.

    Raises:
        BagError: As :func:`read_bag`; :class:`BagDamagedError` for damaged storage unless
            ``allow_partial``.
    """
    path = Path(path)
    try:
        storage, expected = _locate(path)
        reader = _open(path, storage, expected)
        try:
            available = _available(reader, path)
            selected = _select(available, path, topics)
            connections = [x for x in reader.connections if x.topic in selected]
            try:
                messages = [
                    (connection.topic, timestamp, bytes(raw))
                    for connection, timestamp, raw in reader.messages(connections=connections)
                ]
            except Exception as err:  # zstd, lz4, rosbags or OS errors: damaged storage
                raise _damaged(storage, _one_line(err), expected) from err
        finally:
            reader.close()
    except BagDamagedError as err:
        if not allow_partial:
            raise
        types, scanned = _scan(err.storage)
        available = {t: ty for t, ty in types.items() if ty}
        selected = _select(available, path, topics)
        kept = [m for m in scanned if m[0] in selected]
        kept.sort(key=lambda m: m[1])  # stable: file order within a log time
        return RawBag(
            path, selected, kept, partial=True, expected=err.expected, available=available
        )
    return RawBag(path, selected, messages, partial=False, expected=expected, available=available)


def read_bag(
    path: str | Path,
    topics: Iterable[str] | Mapping[str, str] | None = None,
    *,
    allow_partial: bool = False,
) -> dict[str, TopicData]:
    """Read a bag back into numpy arrays, per topic.

    Args:
        path: Bag folder (``metadata.yaml`` + ``.mcap``), or a bare ``.mcap`` file.
        topics: Topics to read (all when None); a mapping ``{topic: msgtype}`` also checks
            each topic's type.
        allow_partial: When the storage is truncated, corrupt or was never closed, read the
            messages before the damage instead of raising :class:`BagDamagedError`.

    Returns:
        ``{topic: TopicData}`` in the requested (or the bag's sorted) order; messages in
        log-time order.

    Raises:
        BagError: Path missing, not a bag, metadata.yaml unparsable, storage truncated or
            corrupt (:class:`BagDamagedError`: the message says how many messages could still
            be read), a requested topic missing or of another type.
    """
    path = Path(path)
    try:
        storage, expected = _locate(path)
        reader = _open(path, storage, expected)
        try:
            selected = _select(_available(reader, path), path, topics)
            connections = [x for x in reader.connections if x.topic in selected]
            raws: dict[str, list[bytes]] = {x: [] for x in selected}
            times: dict[str, list[int]] = {x: [] for x in selected}
            try:
                for connection, timestamp, raw in reader.messages(connections=connections):
                    raws[connection.topic].append(raw)
                    times[connection.topic].append(timestamp)
            except Exception as err:  # zstd, lz4, rosbags or OS errors: damaged storage
                raise _damaged(storage, _one_line(err), expected) from err
            return _decode_all(storage, selected, raws, times, reader.deserialize)
        finally:
            reader.close()
    except BagDamagedError:
        if not allow_partial:
            raise
        return _decode_raw(read_raw(path, topics, allow_partial=True))


def _decode_all(
    storage: Path,
    selected: Mapping[str, str],
    raws: Mapping[str, Sequence[bytes]],
    times: Mapping[str, Sequence[int]],
    deserialize: Callable[[bytes, str], Any],
) -> dict[str, TopicData]:
    """Decode every selected topic (a BagError names the topic that does not decode)."""
    result: dict[str, TopicData] = {}
    for topic, msgtype in selected.items():
        log_time_ns = np.asarray(times[topic], dtype=np.int64)
        try:
            result[topic] = _decode_topic(topic, msgtype, raws[topic], log_time_ns, deserialize)
        except (AnyReaderError, SerdeError, ValueError, struct.error) as err:
            msg = f'{storage}: cannot decode {topic} ({msgtype}): {_one_line(err)}'
            raise BagError(msg) from err
    return result


def _decode_raw(raw: RawBag) -> dict[str, TopicData]:
    """Decode a RawBag (the readable part of a damaged bag) with the Jazzy typestore."""
    raws: dict[str, list[bytes]] = {x: [] for x in raw.types}
    times: dict[str, list[int]] = {x: [] for x in raw.types}
    for topic, timestamp, data in raw.messages:
        raws[topic].append(data)
        times[topic].append(timestamp)
    typestore = jazzy_typestore()
    return _decode_all(raw.path, raw.types, raws, times, typestore.deserialize_cdr)


def _decode_topic(
    topic: str,
    msgtype: str,
    raws: Sequence[bytes],
    log_time_ns: NDArray[np.int64],
    deserialize: Callable[[bytes, str], Any],
) -> TopicData:
    """Decode one topic's messages."""
    if msgtype not in _DECODERS:
        messages = [_to_builtin(deserialize(raw, msgtype)) for raw in raws]
        return TopicData(topic, msgtype, log_time_ns, {}, messages)
    if not raws:
        return TopicData(topic, msgtype, log_time_ns, _empty_arrays(msgtype))
    arrays = _decode_fast(msgtype, raws)
    if arrays is None:
        arrays = _decode_each(msgtype, raws, deserialize)
    return TopicData(topic, msgtype, log_time_ns, _finish(arrays))
