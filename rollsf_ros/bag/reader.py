"""Reading a bag: its messages as recorded (:func:`read_raw`) or as arrays (:func:`read_bag`)."""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from rollsf_ros.bag.cdr import DECODED_TYPES, decode_columns, empty_arrays, to_builtin
from rollsf_ros.bag.errors import BagDamagedError, BagError, one_line
from rollsf_ros.bag.foreign import FOREIGN_SUFFIXES, is_foreign, read_foreign
from rollsf_ros.bag.recovery import damage_error, readable_messages
from rollsf_ros.bag.storage import read_storage
from rollsf_ros.bag.typestore import jazzy_typestore

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping, Sequence

    from numpy.typing import NDArray
    from rosbags.typesys.store import Typestore

    from rollsf_ros.bag.storage import Storage

__all__ = ['RawBag', 'TopicData', 'read_bag', 'read_raw']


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


def _check_folder(path: Path) -> tuple[Path, int | None]:
    """Validate a bag folder's metadata; return its storage file and message count."""
    meta_path = path / 'metadata.yaml'
    if not meta_path.is_file():
        mcaps = sorted(path.glob('*.mcap'))
        if mcaps:
            readable = readable_messages(mcaps[0])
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
        problem = getattr(err, 'problem', None) or one_line(err)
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
    if path.suffix in ('.mcap', *FOREIGN_SUFFIXES):
        return path, None
    msg = (f'{path}: not a bag (expected a rosbag2 folder with metadata.yaml, or a .mcap, '
           '.db3 or ROS 1 .bag file)')
    raise BagError(msg)


def _available(storage: Storage, path: Path) -> dict[str, str]:
    """Topic -> type of the channels of a storage file (a topic with two types is an error)."""
    available: dict[str, str] = {}
    for channel in storage.channels.values():
        if not channel.schema_name:
            continue  # no schema: not a ROS 2 message this reader can type
        known = available.setdefault(channel.topic, channel.schema_name)
        if known != channel.schema_name:
            msg = (
                f'{path}: topic {channel.topic} has two types, {known} and '
                f'{channel.schema_name}'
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
        partial: True when the storage was damaged and only its readable part was read
            (``allow_partial``): every intact chunk, before and after a damaged one.
        expected: Messages the metadata says the whole bag holds (None when unknown).
        available: Topic -> message type of every topic in the bag (read or not).
        damage: When ``partial``, what was damaged and lost, on one line (the text of the
            :class:`BagDamagedError` a read without ``allow_partial`` raises).
    """

    path: Path
    types: dict[str, str]
    messages: list[tuple[str, int, bytes]]
    partial: bool = False
    expected: int | None = None
    available: dict[str, str] = field(default_factory=dict)
    damage: str = ''


def _read(
    path: Path,
    topics: Iterable[str] | Mapping[str, str] | None,
    *,
    allow_partial: bool,
    remap: Mapping[str, str] | None = None,
) -> tuple[RawBag, dict[str, tuple[str, bytes]]]:
    """The one core of :func:`read_raw` and :func:`read_bag`.

    Returns:
        The messages, and the schema (encoding, text) of each selected type.
    """
    rename = dict(remap or {})
    recorded = {new: old for old, new in rename.items()}
    unclosed: BagDamagedError | None = None
    try:
        mcap_path, expected = _locate(path)
    except BagDamagedError as err:  # a recording that was never closed
        if not allow_partial:
            raise
        mcap_path, expected, unclosed = err.storage, None, err
    names = None if topics is None else {recorded.get(t, t) for t in topics}
    try:
        if is_foreign(mcap_path):  # sqlite3 and ROS 1 bags: through rosbags
            storage = read_foreign(path, names)
            expected = storage.expected
        else:
            storage = read_storage(mcap_path, names)
    except OSError as err:
        msg = f'{mcap_path}: cannot read the storage file: {err.strerror or one_line(err)}'
        raise BagError(msg) from err
    error = None if storage.intact else damage_error(mcap_path, storage, storage.count, expected)
    if error is not None and not allow_partial:
        raise error
    available = {rename.get(t, t): ty for t, ty in _available(storage, path).items()}
    selected = _select(available, path, topics)
    channels = storage.channels
    messages = [(rename.get(channels[c].topic, channels[c].topic), t, data)
                for c, t, data in storage.messages]
    messages.sort(key=lambda m: m[1])  # stable: file order within a log time
    schemas = {
        c.schema_name: (c.schema_encoding, c.schema)
        for c in channels.values()
        if c.schema_name in selected.values()
    }
    damage = error or unclosed
    raw = RawBag(
        path,
        selected,
        messages,
        partial=damage is not None,
        expected=expected,
        available=available,
        damage='' if damage is None else str(damage),
    )
    return raw, schemas


def read_raw(
    path: str | Path,
    topics: Iterable[str] | Mapping[str, str] | None = None,
    *,
    allow_partial: bool = False,
    remap: Mapping[str, str] | None = None,
) -> RawBag:
    """Read a bag's messages as the CDR bytes recorded, in log-time order (for a player).

    Args:
        path: Bag folder or bare ``.mcap`` file.
        topics: Topics to read (all when None); a mapping also checks each type.
        allow_partial: When the storage is damaged, return the messages of every intact
            chunk (before and after a damaged one; up to the damage in a truncated file)
            instead of raising.
        remap: Recorded topic -> the name it is read under (``ros2 bag play --remap``);
            ``topics`` and the result use the new names.

    Returns:
        The messages and their topics' types.

    Raises:
        BagError: As :func:`read_bag`; :class:`BagDamagedError` for damaged storage unless
            ``allow_partial``.
    """
    return _read(Path(path), topics, allow_partial=allow_partial, remap=remap)[0]


def read_bag(
    path: str | Path,
    topics: Iterable[str] | Mapping[str, str] | None = None,
    *,
    allow_partial: bool = False,
    remap: Mapping[str, str] | None = None,
) -> dict[str, TopicData]:
    """Read a bag back into numpy arrays, per topic.

    Args:
        path: Bag folder (``metadata.yaml`` + ``.mcap``), or a bare ``.mcap`` file.
        topics: Topics to read (all when None); a mapping ``{topic: msgtype}`` also checks
            each topic's type.
        allow_partial: When the storage is truncated, corrupt or was never closed, read the
            messages of every intact chunk instead of raising :class:`BagDamagedError`.
        remap: Recorded topic -> the name it is read under (as :func:`read_raw`).

    Returns:
        ``{topic: TopicData}`` in the requested (or the bag's sorted) order; messages in
        log-time order.

    Raises:
        BagError: Path missing, not a bag, metadata.yaml unparsable, storage truncated or
            corrupt (:class:`BagDamagedError`: the message names the damage and says how
            many messages could still be read), a requested topic missing or of another
            type.
    """
    raw, schemas = _read(Path(path), topics, allow_partial=allow_partial, remap=remap)
    deserializer = _Deserializer(tuple(sorted((k, *v) for k, v in schemas.items())))
    return _decode_raw(raw, deserializer)


class _Deserializer:
    """``(cdr, msgtype) -> message`` with the bag's own ros2msg schemas (Jazzy's otherwise).

    The typestore is built on the first call only: the column decoder rarely needs it.
    """

    def __init__(self, schemas: tuple[tuple[str, str, bytes], ...]) -> None:
        self._schemas = schemas

    def __call__(self, raw: bytes, msgtype: str) -> Any:
        return _typestore(self._schemas).deserialize_cdr(raw, msgtype)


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


def _decode_raw(
    raw: RawBag, deserialize: Callable[[bytes, str], Any]
) -> dict[str, TopicData]:
    """Decode every topic of a RawBag (a BagError names the topic that does not decode)."""
    raws: dict[str, list[bytes]] = {x: [] for x in raw.types}
    times: dict[str, list[int]] = {x: [] for x in raw.types}
    for topic, timestamp, data in raw.messages:
        if topic in raws:
            raws[topic].append(data)
            times[topic].append(timestamp)
    result: dict[str, TopicData] = {}
    for topic, msgtype in raw.types.items():
        log_time_ns = np.asarray(times[topic], dtype=np.int64)
        try:
            result[topic] = _decode_topic(topic, msgtype, raws[topic], log_time_ns, deserialize)
        except (SerdeError, TypesysError, ValueError, KeyError, struct.error) as err:
            msg = f'{raw.path}: cannot decode {topic} ({msgtype}): {one_line(err)}'
            raise BagError(msg) from err
    return result


def _decode_topic(
    topic: str,
    msgtype: str,
    raws: Sequence[bytes],
    log_time_ns: NDArray[np.int64],
    deserialize: Callable[[bytes, str], Any],
) -> TopicData:
    """Decode one topic's messages."""
    if msgtype not in DECODED_TYPES:
        messages = [to_builtin(deserialize(raw, msgtype)) for raw in raws]
        return TopicData(topic, msgtype, log_time_ns, {}, messages)
    if not raws:
        return TopicData(topic, msgtype, log_time_ns, empty_arrays(msgtype))
    return TopicData(topic, msgtype, log_time_ns, decode_columns(msgtype, raws, deserialize))
