"""The CDR decoder: a topic's messages decoded at once into arrays, or one message's fields.

Per-message deserialization in Python costs ≈20 µs, so for the streams that make up the
bulk of a run (Imu, Float64, JointState, Odometry, Clock) the CDR layout of the first
message is worked out once and, when every message on the topic has the same length and
the same string/sequence lengths (which fix the CDR layout), all messages are decoded at
once as a 2-D byte array; otherwise each message is deserialized with rosbags.

The same layout serves the nodes' raw subscriptions and publishers: :class:`FieldReader`
reads chosen fields of one message with one ``struct`` call, :class:`MessageTemplate`
writes chosen fields into a message's bytes, so no Python message is built per sample.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag.messages import Messages

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

__all__ = [
    'DECODED_TYPES',
    'STAMPED_TYPES',
    'FieldReader',
    'MessageTemplate',
    'canonical',
    'decode_columns',
    'decode_layout',
    'empty_arrays',
    'to_builtin',
]

_CDR_LE = b'\x00\x01'
"""First two bytes of the CDR encapsulation header for little-endian plain CDR."""


class _Layout:
    """CDR layout of one message: where each field sits, found by walking the bytes once.

    Offsets are absolute (the 4-byte encapsulation header included); CDR aligns each
    primitive to its size, relative to the end of that header. ``checks`` holds the
    offsets of the string-length and sequence-count words: when these are equal across
    messages of equal length, every field is at the same offset in all of them. ``pads``
    holds the alignment padding, as (start, end) offsets.
    """

    def __init__(self, raw: bytes) -> None:
        self.raw = raw
        self.pos = 0
        self.checks: list[int] = []
        self.pads: list[tuple[int, int]] = []

    def _align(self, size: int) -> None:
        pad = -self.pos % size
        if pad:
            self.pads.append((4 + self.pos, 4 + self.pos + pad))
        self.pos += pad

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


def _decode_fast(msgtype: str, rows: Messages) -> dict[str, NDArray[Any]] | None:
    """Decode all messages at once; None when their layouts differ (use the fallback)."""
    walker, _ = _DECODERS[msgtype]
    length = int(rows.end[0] - rows.start[0])
    first = rows.buf[rows.start[0] : rows.end[0]]
    if first[:2] != _CDR_LE or ((rows.end - rows.start) != length).any():
        return None
    layout = _Layout(first)
    try:
        spec = walker(layout)
    except (ValueError, struct.error):
        return None
    # Of each message, the bytes up to the end of its last field, in one copy.
    words = [0, *layout.checks]
    top = max([w + 4 for w in words] + [offset + (8 if kind == 't' else 8 * count)
                                        for kind, offset, count in spec.values() if kind != 'n'])
    buf = rows.at(0, top)
    # The encapsulation header and every length word must be those of the first message.
    word = buf[:, np.add.outer(words, np.arange(4)).ravel()]
    if not (word == word[0]).all():
        return None
    out: dict[str, NDArray[Any]] = {}
    n = len(rows)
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


def empty_arrays(msgtype: str) -> dict[str, NDArray[Any]]:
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


def to_builtin(value: Any) -> Any:
    """A deserialized rosbags message as plain dicts, lists, numbers and strings."""
    kind = type(value)
    if kind in _PLAIN:
        return value
    if kind not in _PUBLIC_FIELDS:
        _PUBLIC_FIELDS[kind] = (
            tuple(f.name for f in dataclasses.fields(kind) if not f.name.startswith('_'))
            if dataclasses.is_dataclass(kind) else None)
    names = _PUBLIC_FIELDS[kind]
    if names is not None:
        return {name: to_builtin(getattr(value, name)) for name in names}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, list | tuple):
        return [to_builtin(x) for x in value]
    return value


_PUBLIC_FIELDS: dict[type, tuple[str, ...] | None] = {}
"""Per type, the fields :func:`to_builtin` gives of it (None: not a dataclass)."""
_PLAIN = frozenset({str, int, float, bool, bytes, type(None)})
"""Types :func:`to_builtin` returns as they are (most of a message's values)."""


DECODED_TYPES = frozenset(_DECODERS)
"""The message types decoded into arrays; others are returned as dicts."""
STAMPED_TYPES = frozenset(t for t in _DECODERS if t != 'std_msgs/msg/Float64')
"""The decoded types whose first field is a Time (a header stamp, or a clock): its
``sec``, ``nanosec`` are the 8 bytes after the encapsulation header."""


def decode_columns(
    msgtype: str, raws: Sequence[bytes] | Messages, deserialize: Callable[[bytes, str], Any]
) -> dict[str, NDArray[Any]]:
    """Decode one topic's messages into arrays (one row per message).

    Args:
        msgtype: One of :data:`DECODED_TYPES`.
        raws: The CDR bytes of every message (at least one), or the messages in a buffer.
        deserialize: ``(cdr, msgtype) -> message``, used when the layouts differ.

    Returns:
        The fields as arrays, sorted by name: times in s with an exact ``*_ns`` twin,
        quaternions w-first.

    Raises:
        ValueError: A message does not decode (also :class:`struct.error` or the
            deserializer's own errors).
    """
    rows = raws if isinstance(raws, Messages) else Messages.of([(0, 0, r) for r in raws])
    arrays = _decode_fast(msgtype, rows)
    if arrays is None:
        arrays = _decode_each(msgtype, rows.datas(), deserialize)
    return _finish(arrays)



def decode_layout(msgtype: str, rows: Messages) -> dict[str, NDArray[Any]] | None:
    """What :func:`decode_columns` gives when every message has the first's layout.

    Args:
        msgtype: One of :data:`DECODED_TYPES`.
        rows: At least one message.

    Returns:
        The arrays, or None when the layouts differ (or do not decode).
    """
    arrays = _decode_fast(msgtype, rows)
    return None if arrays is None else _finish(arrays)

_COMPONENTS = 'xyzw'

"""Field suffixes: the element of a vector or quaternion, in message order (x, y, z, w)."""
_NS = 1_000_000_000


def canonical(raw: bytes, msgtype: str) -> bytes:
    """A message's CDR bytes as a DDS publisher sends them: padding zero, nothing after the end.

    rclpy's ``serialize_message`` leaves the alignment padding as it was in memory and may
    end with unused bytes (8 on a JointState with empty sequences); what a typed publisher
    sends, and the recorder stores, has neither.

    Args:
        raw: Little-endian CDR bytes of one message of a :data:`DECODED_TYPES` type.
        msgtype: Its type, e.g. ``sensor_msgs/msg/Imu``.

    Returns:
        The same message in the bytes a typed publisher would send.

    Raises:
        ValueError: Not little-endian plain CDR, or too short for its layout.
    """
    layout, _ = _walk(raw, msgtype)
    out = bytearray(raw[: 4 + layout.pos])
    for start, end in layout.pads:
        out[start:end] = bytes(end - start)
    return bytes(out)


def _walk(raw: bytes | bytearray, msgtype: str) -> tuple[_Layout, _Spec]:
    """The layout of one message and its fields' offsets."""
    if raw[:2] != _CDR_LE:
        msg = f'{msgtype}: not little-endian plain CDR (header {bytes(raw[:4]).hex()})'
        raise ValueError(msg)
    layout = _Layout(bytes(raw))
    try:
        spec = _DECODERS[msgtype][0](layout)
    except struct.error as err:
        msg = f'{msgtype}: CDR message too short'
        raise ValueError(msg) from err
    return layout, spec


class _Fields:
    """Chosen fields of one message type in CDR bytes of one layout: one ``struct`` for all.

    Args:
        msgtype: One of :data:`DECODED_TYPES`.
        fields: Field names of the column decoder (``stamp``, ``angular_velocity``,
            ``position`` ...), each optionally one element (``angular_velocity.x``,
            ``orientation.w``), in message order.
        raw: One message of the layout.

    Raises:
        ValueError: An unknown field, fields out of message order, or a message that does
            not decode.
    """

    def __init__(self, msgtype: str, fields: Sequence[str], raw: bytes | bytearray) -> None:
        layout, spec = _walk(raw, msgtype)
        self.length = len(raw)
        # The header and every length word, read as one struct: what fixes the layout.
        words, end = '<I', 4
        for offset in layout.checks:
            words, end = f'{words}{offset - end}xI', offset + 4
        self._words = struct.Struct(words)
        self.words = self._words.unpack_from(raw)
        fmt, pos = '<', 0
        kinds: list[tuple[str, int]] = []
        runs: list[tuple[int, str, int]] = []  # contiguous fields: (offset, format, values)
        for name in fields:
            base, _, part = name.partition('.')
            if base not in spec or (part and _COMPONENTS.find(part) not in range(spec[base][2])):
                msg = f'{msgtype} has no field {name!r} (fields: {", ".join(spec)})'
                raise ValueError(msg)
            kind, offset, count = spec[base]
            if part:
                offset, count = offset + 8 * _COMPONENTS.index(part), 1
            kinds.append((kind, count))
            if kind == 'n':
                continue
            if offset < pos:
                msg = f'{msgtype}: fields {", ".join(fields)} are not in message order'
                raise ValueError(msg)
            piece, values = ('iI', 2) if kind == 't' else (f'{count}d', count)
            fmt += f'{offset - pos}x{piece}'
            if runs and offset == pos:
                start, run, n = runs.pop()
                runs.append((start, run + piece, n + values))
            else:
                runs.append((offset, piece, values))
            pos = offset + 8 * values if kind == 'f' else offset + 8
        self.struct = struct.Struct(fmt)
        """Unpacks every field at once (packing would zero the bytes between fields)."""
        self.runs = tuple((offset, struct.Struct('<' + run), n) for offset, run, n in runs)
        """Packs each run of adjacent fields in place: (offset, struct, number of values)."""
        self.kinds = tuple(kinds)
        rest = [k for k, _ in kinds[1:]]
        self.plain = all(k == 'f' for k, _ in kinds)
        """Floats only: the struct's values are the fields."""
        self.stamped = bool(kinds) and kinds[0][0] == 't' and all(k == 'f' for k in rest)
        """A time, then floats: the struct's first two values (sec, nanosec) are one field."""

    def matches(self, raw: bytes) -> bool:
        """Whether a message has this layout (same length, header and length words)."""
        return len(raw) == self.length and self._words.unpack_from(raw) == self.words

    def assemble(self, values: tuple[Any, ...]) -> tuple[Any, ...]:
        """The fields from the struct's values in the general case (several times, NaNs)."""
        out: list[Any] = []
        i = 0
        for kind, count in self.kinds:
            if kind == 't':
                out.append(values[i] * _NS + values[i + 1])
                i += 2
            elif kind == 'f':
                out.extend(values[i : i + count])
                i += count
            else:
                out.extend([float('nan')] * count)
        return tuple(out)


class FieldReader:
    """Reads chosen fields of one message type from its CDR bytes (a raw subscription's).

    One ``struct`` call per message, at the offsets the column decoder's layout walker
    found; a message of another layout (another length, or string or sequence lengths) is
    walked again, so every message is read right. Times are int ns; a sequence field
    (JointState ``position``) is its first element, NaN when empty.

    Args:
        msgtype: One of :data:`DECODED_TYPES`, e.g. ``sensor_msgs/msg/Imu``.
        fields: The fields returned, in message order, e.g. ``('stamp', 'angular_velocity.x')``
            (names as :func:`decode_columns` gives them; ``.x`` ... ``.w`` picks one element).

    Raises:
        ValueError: At the first message: an unknown field or fields out of order; at any
            message: not little-endian plain CDR, or too short.
    """

    def __init__(self, msgtype: str, fields: Sequence[str]) -> None:
        self.msgtype = msgtype
        self.fields = tuple(fields)
        self._at: _Fields | None = None

    def __call__(self, raw: bytes) -> tuple[Any, ...]:
        """The fields of one message, flattened (a 3-vector gives three floats)."""
        at = self._at
        if at is None or not at.matches(raw):
            at = self._at = _Fields(self.msgtype, self.fields, raw)
        values = at.struct.unpack_from(raw)
        if at.plain:
            return values
        if at.stamped:
            return (values[0] * _NS + values[1], *values[2:])
        return at.assemble(values)


class MessageTemplate:
    """One message as CDR bytes with chosen fields rewritten per publish (a raw publisher's).

    Publishing the bytes skips rclpy's conversion of a Python message (≈10 µs for an Imu,
    ≈60 µs for an Odometry with its covariances) and sends what a typed publisher would.

    Args:
        msgtype: One of :data:`DECODED_TYPES`.
        raw: The message with every other field set, serialized (``serialize_message``);
            made :func:`canonical` here.
        fields: The fields written per message, in message order: floats only, or a time
            (``stamp``, ``clock``) first and then floats.

    Raises:
        ValueError: Fields that are not in the message, out of order, or not of that form.
    """

    def __init__(self, msgtype: str, raw: bytes, fields: Sequence[str]) -> None:
        self._buffer = bytearray(canonical(raw, msgtype))
        at = _Fields(msgtype, fields, self._buffer)
        if not (at.plain or at.stamped):
            msg = f'{msgtype}: a template writes floats, or a time and then floats: {fields}'
            raise ValueError(msg)
        self._runs = tuple((offset, run.pack_into, n) for offset, run, n in at.runs)
        self._stamped = at.stamped

    def __call__(self, *values: float) -> bytes:
        """The message with these field values (a time as int ns, vectors flattened)."""
        if self._stamped:
            values = (*divmod(int(values[0]), _NS), *values[1:])
        buffer, i = self._buffer, 0
        for offset, pack, n in self._runs:
            pack(buffer, offset, *values[i : i + n])
            i += n
        return bytes(buffer)
