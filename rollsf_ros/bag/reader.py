"""Reading a bag: its messages as recorded (:func:`read_raw`; :func:`stream_raw`) or as arrays."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import yaml

from rollsf_ros.bag.columns import ColumnReader, Keep, KeepMessage, TopicData
from rollsf_ros.bag.errors import BagDamagedError, BagError, one_line
from rollsf_ros.bag.foreign import FOREIGN_SUFFIXES, foreign_chunks, is_foreign
from rollsf_ros.bag.merge import NO_MESSAGE, ChunkSpans, merge_chunks
from rollsf_ros.bag.messages import Messages
from rollsf_ros.bag.read_result import Storage
from rollsf_ros.bag.recovery import damage_error, readable_messages
from rollsf_ros.bag.screen import TimeScreen
from rollsf_ros.bag.storage import read_chunks, read_records_at
from rollsf_ros.bounded_yaml import LimitError, load_yaml, read_text

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator, Mapping

__all__ = ['RawBag', 'RawStream', 'TopicData', 'read_bag', 'read_raw', 'stream_raw']

METADATA_BYTES = 16 << 20
"""Largest metadata.yaml read (a bag of thousands of files and topics is a few MB)."""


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
        meta = load_yaml(read_text(meta_path, limit=METADATA_BYTES))
    except OSError as err:
        msg = f'{meta_path}: cannot read metadata.yaml ({err.strerror})'
        raise BagError(msg) from err
    except (yaml.YAMLError, LimitError) as err:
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


def _renamed(available: Mapping[str, str], rename: Mapping[str, str], path: Path
             ) -> dict[str, str]:
    """Topic read under -> type, each recorded topic renamed by ``rename``.

    Raises:
        BagError: Two recorded topics would be read under one name (their messages merged).
    """
    out: dict[str, str] = {}
    source: dict[str, str] = {}
    for topic, msgtype in available.items():
        name = rename.get(topic, topic)
        if (other := source.setdefault(name, topic)) != topic:
            first, second = sorted((other, topic))
            msg = (f'{path}: {first} and {second} would both be read as {name}; remap the '
                   f'other one away too (e.g. --remap {name}:={name}_recorded)'
                   if name in (first, second) else
                   f'{path}: {first} and {second} are both remapped to {name}; remap one')
            raise BagError(msg)
        out[name] = msgtype
    return out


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
        skipped: Per topic, messages left out (``allow_partial``) by the fault of their
            times (:class:`~rollsf_ros.bag.screen.TimeScreen`).
    """

    path: Path
    types: dict[str, str]
    messages: list[tuple[str, int, bytes]]
    partial: bool = False
    expected: int | None = None
    available: dict[str, str] = field(default_factory=dict)
    damage: str = ''
    skipped: dict[str, dict[str, int]] = field(default_factory=dict)


@dataclass(frozen=True)
class _Opened:
    """A bag's storage file located, before its messages are read."""

    mcap: Path
    expected: int | None
    unclosed: BagDamagedError | None
    rename: dict[str, str]
    names: set[str] | None


def _open(
    path: Path,
    topics: Iterable[str] | Mapping[str, str] | None,
    *,
    allow_partial: bool,
    remap: Mapping[str, str] | None,
) -> _Opened:
    """The storage file of a bag and the recorded names of the topics asked for."""
    rename = dict(remap or {})
    unclosed: BagDamagedError | None = None
    try:
        mcap_path, expected = _locate(path)
    except BagDamagedError as err:  # a recording that was never closed
        if not allow_partial:
            raise
        mcap_path, expected, unclosed = err.storage, None, err
    # what is read under a name: the topics remapped onto it, and its own unless remapped
    # away (a bag recorded under the contract's names needs no rule: ros2 bag play's)
    wanted = None if topics is None else set(topics)
    names = None if wanted is None else (
        {old for old, new in rename.items() if new in wanted}
        | {t for t in wanted if t not in rename})
    return _Opened(mcap_path, expected, unclosed, rename, names)


def _screened_chunks(
    path: Path, opened: _Opened, storage: Storage, screen: TimeScreen
) -> Iterator[Messages]:
    """Each chunk's messages as read, less those ``screen`` drops.

    ``storage`` is filled as the file is read (complete once the iterator is exhausted); a
    foreign bag (sqlite3, ROS 1) is streamed through rosbags, its messages in lists of
    :data:`~.foreign.CHUNK_MESSAGES` as its chunks.

    Raises:
        BagError: The storage file cannot be read.
    """
    try:
        chunks = (map(Messages.of, foreign_chunks(path, storage, opened.names))
                  if is_foreign(opened.mcap) else read_chunks(opened.mcap, storage, opened.names))
        for messages in chunks:
            yield screen(messages, _named(storage, opened.rename))
    except OSError as err:
        msg = f'{opened.mcap}: cannot read the storage file: {err.strerror or one_line(err)}'
        raise BagError(msg) from err


def _named(storage: Storage, rename: Mapping[str, str]) -> dict[int, tuple[str, str]]:
    """Channel id -> (topic read under, message type) of the channels known so far."""
    return {c: (rename.get(ch.topic, ch.topic), ch.schema_name)
            for c, ch in storage.channels.items()}


def _read(
    path: Path,
    topics: Iterable[str] | Mapping[str, str] | None,
    *,
    allow_partial: bool,
    remap: Mapping[str, str] | None = None,
    sink: Callable[[Storage, Messages], None],
    present_only: bool = False,
) -> tuple[RawBag, dict[str, tuple[str, bytes]], _Opened]:
    """The one core of the readers: the file read chunk by chunk.

    Each chunk's messages go to ``sink`` as they are read (the storage's channels known by
    then beside them), less those whose times cannot be used (:class:`.screen.TimeScreen`:
    refused once the whole file is read, or skipped and counted with ``allow_partial``);
    nothing is kept here.

    Args:
        path: The bag.
        topics: Topics to read (all when None).
        allow_partial: As :func:`read_raw`.
        remap: As :func:`read_raw`.
        sink: Takes each chunk's usable messages.
        present_only: Read those of ``topics`` the bag has, the others not an error.

    Returns:
        The bag (its ``messages`` empty), the schema (encoding, text) of each selected
        type, and the storage file located (to read it again).
    """
    opened = _open(path, topics, allow_partial=allow_partial, remap=remap)
    storage = Storage()
    screen = TimeScreen(path, allow_partial=allow_partial)
    for chunk in _screened_chunks(path, opened, storage, screen):
        sink(storage, chunk)
    if is_foreign(opened.mcap):
        opened = dataclasses.replace(opened, expected=storage.expected)
    error = (
        None
        if storage.intact
        else damage_error(opened.mcap, storage, storage.count, opened.expected)
    )
    if error is not None and not allow_partial:
        raise error
    rename = opened.rename
    available = _renamed(_available(storage, path), rename, path)
    if present_only and topics is not None:
        topics = [t for t in topics if t in available]
    selected = _select(available, path, topics)
    skipped = screen.finish()
    schemas = {
        c.schema_name: (c.schema_encoding, c.schema)
        for c in storage.channels.values()
        if c.schema_name in selected.values()
    }
    damage = error or opened.unclosed
    raw = RawBag(
        path,
        selected,
        [],
        partial=damage is not None,
        expected=opened.expected,
        available=available,
        damage='' if damage is None else str(damage),
        skipped=skipped,
    )
    return raw, schemas, opened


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
    rename = dict(remap or {})
    messages: list[tuple[str, int, bytes]] = []

    def keep(storage: Storage, chunk: Messages) -> None:
        channels = storage.channels
        messages.extend((rename.get(channels[c].topic, channels[c].topic), t, data)
                        for c, t, data in chunk.tuples())

    raw, _, _ = _read(Path(path), topics, allow_partial=allow_partial, remap=remap,
                      sink=keep)
    messages.sort(key=lambda m: m[1])  # stable: file order within a log time
    return dataclasses.replace(raw, messages=messages)


@dataclass(frozen=True)
class RawStream:
    """A bag checked whole and ready to be streamed in log-time order (:func:`stream_raw`).

    Attributes:
        bag: What :func:`read_raw` says of the bag (its ``messages`` empty): types of the
            topics streamed, damage, skipped messages.
        counts: Messages that will be streamed, per topic.
        first_ns: Log time of the first of them (None: no message).
        last_ns: Log time of the last of them (None: no message).
    """

    bag: RawBag
    counts: dict[str, int]
    first_ns: int | None
    last_ns: int | None
    _opened: _Opened
    _storage: Storage
    _spans: ChunkSpans

    def messages(self) -> Iterator[tuple[str, int, bytes]]:
        """``(topic, log_time_ns, cdr_bytes)``: :func:`read_raw`'s messages, in its order.

        The chunks that hold a message streamed are read again, by earliest log time, and
        merged (:func:`.merge.merge_chunks`): what is held is the chunks that overlap in
        log time, not the bag. A foreign bag is streamed through rosbags again.

        Raises:
            BagError: The file cannot be read, or changed since :func:`stream_raw` read it.
        """
        opened, path, first = self._opened, self.bag.path, self._storage
        order = self._spans.order()
        rename = opened.rename
        # The first pass refused what had to be refused; this one drops the same messages.
        screen = TimeScreen(path, allow_partial=True)

        def chunks() -> Iterator[list[tuple[str, int, bytes]]]:
            if is_foreign(opened.mcap):
                storage = Storage()
                for chunk in _screened_chunks(path, opened, storage, screen):
                    topics = {c: rename.get(ch.topic, ch.topic)
                              for c, ch in storage.channels.items()}
                    if len(chunk):  # as the first pass's order, which leaves out empty chunks
                        yield [(topics[c], t, data) for c, t, data in chunk.tuples()]
                return
            topics = {c: rename.get(ch.topic, ch.topic) for c, ch in first.channels.items()}
            named = {c: (topics[c], ch.schema_name) for c, ch in first.channels.items()}
            offsets = (first.offsets[n] for n in order)
            try:
                for chunk in read_records_at(opened.mcap, first, offsets, opened.names):
                    yield [(topics[c], t, data)
                           for c, t, data in screen(chunk, named).tuples()]
            except OSError as err:
                msg = (f'{opened.mcap}: cannot read the storage file: '
                       f'{err.strerror or one_line(err)}')
                raise BagError(msg) from err
            except ValueError as err:
                msg = f'{path}: the bag changed while it was read ({one_line(err)})'
                raise BagError(msg) from err

        return merge_chunks(chunks(), self._spans, order, str(path))


def stream_raw(
    path: str | Path,
    topics: Iterable[str] | None = None,
    *,
    allow_partial: bool = False,
    remap: Mapping[str, str] | None = None,
) -> RawStream:
    """Check a bag as :func:`read_raw` reads it, keeping counts only, to stream it after.

    The whole file is read once here, every chunk checked and every time screened, so a bag
    :func:`read_raw` refuses is refused here, with the same error, before a message is
    streamed; what is kept is each chunk's offset, message count and earliest log time
    (24 bytes a chunk). :meth:`RawStream.messages` then reads it again. A foreign bag
    (sqlite3, ROS 1) is streamed through rosbags in each pass.

    Args:
        path: Bag folder or bare ``.mcap`` file.
        topics: Topics to stream where the bag has them (all when None); a topic the bag
            does not have is left out, not an error.
        allow_partial: As :func:`read_raw`.
        remap: As :func:`read_raw`.

    Returns:
        The stream.

    Raises:
        BagError: As :func:`read_raw`.
    """
    spans = ChunkSpans()
    counts: dict[str, int] = {}
    bounds: list[int] = []
    found = Storage()  # the storage read (one object through the pass)

    def note(storage: Storage, chunk: Messages) -> None:
        nonlocal found
        found = storage
        spans.note(len(chunk), int(chunk.log_ns.min()) if len(chunk) else NO_MESSAGE)
        ids, first, n = np.unique(chunk.channel, return_index=True, return_counts=True)
        for k in np.argsort(first, kind='stable').tolist():  # topics in order of first message
            topic = storage.channels[int(ids[k])].topic
            counts[topic] = counts.get(topic, 0) + int(n[k])
        if len(chunk):
            lo, hi = int(chunk.log_ns.min()), int(chunk.log_ns.max())
            bounds[:] = [min(lo, bounds[0]), max(hi, bounds[1])] if bounds else [lo, hi]

    raw, _, opened = _read(Path(path), topics, allow_partial=allow_partial, remap=remap,
                           sink=note, present_only=True)
    rename = opened.rename
    named = {rename.get(t, t): n for t, n in counts.items()}
    return RawStream(raw, named, bounds[0] if bounds else None,
                     bounds[1] if bounds else None, opened, found, spans)


def read_bag(
    path: str | Path,
    topics: Iterable[str] | Mapping[str, str] | None = None,
    *,
    allow_partial: bool = False,
    remap: Mapping[str, str] | None = None,
    keep: Keep | None = None,
    keep_message: KeepMessage | None = None,
    spill: bool = False,
) -> dict[str, TopicData]:
    """Read a bag back into numpy arrays, per topic.

    Args:
        path: Bag folder (``metadata.yaml`` + ``.mcap``), or a bare ``.mcap`` file.
        topics: Topics to read (all when None); a mapping ``{topic: msgtype}`` also checks
            each topic's type.
        allow_partial: When the storage is truncated, corrupt or was never closed, read the
            messages of every intact chunk instead of raising :class:`BagDamagedError`.
        remap: Recorded topic -> the name it is read under (as :func:`read_raw`).
        keep: What to hold of each chunk's decoded columns (:data:`.columns.Keep`; every
            field when None): a reader that needs a few fields of a long flight holds only
            those.
        keep_message: What to hold of each message of a type read as dicts
            (:data:`.columns.KeepMessage`; its dicts when None).
        spill: Hold the long columns in a mapped temporary file, released after each chunk
            (:mod:`.spill`; :func:`.spill.release_columns` releases them again after use).

    Returns:
        ``{topic: TopicData}`` in the requested (or the bag's sorted) order; messages in
        log-time order.

    Raises:
        BagError: Path missing, not a bag, metadata.yaml unparsable, storage truncated or
            corrupt (:class:`BagDamagedError`: the message names the damage and says how
            many messages could still be read), a requested topic missing or of another
            type.
    """
    columns = ColumnReader(dict(remap or {}), keep, keep_message=keep_message, spill=spill)
    raw, _, _ = _read(Path(path), topics, allow_partial=allow_partial, remap=remap,
                      sink=columns)
    result = columns.finish(raw.path, raw.types)
    return {topic: dataclasses.replace(td, skipped=raw.skipped[topic]) if topic in raw.skipped
            else td for topic, td in result.items()}
