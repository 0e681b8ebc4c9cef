"""The MCAP storage file, read chunk by chunk with every chunk checked on its own.

A chunk is checked against its index (offset, length, time span, compression, sizes), then
decompressed and, when it carries one, against its CRC32 of the uncompressed records (MCAP's
``uncompressed_crc``). A chunk that fails any check is damaged: it is left out and named in
:attr:`Storage.damage`, and the chunks after it are still read, found through the summary's
chunk indexes. A file without a readable footer and summary (truncated, killed while
recording, summary CRC mismatch) is scanned forward record by record instead, skipping a
damaged chunk by its record length, up to the end of the readable data.

The file is read by offset, one record at a time (:func:`read_chunks` yields each chunk's
messages as it is read): what is in memory is the chunk being read, never the whole file.
:func:`read_records_at` reads chunks found before again, in any order (a player's second
pass, by time).
"""

from __future__ import annotations

import dataclasses
import os
import struct
import zlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, BinaryIO

import lz4.frame
import numpy as np
import zstandard

from rollsf_ros.bag.messages import Messages
from rollsf_ros.bag.read_result import Channel, ChunkDamage, Storage

if TYPE_CHECKING:
    from collections.abc import Collection, Container, Iterable, Iterator
    from pathlib import Path

    from numpy.typing import NDArray

__all__ = [
    'CHUNK_CRC_OFFSET',
    'FOOTER_SIZE',
    'MCAP_MAGIC',
    'chunk_records',
    'decompress',
    'read_chunks',
    'read_records_at',
    'read_storage',
]

MCAP_MAGIC = b'\x89MCAP0\r\n'

_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _CHUNK_INDEX, _STATISTICS, _DATA_END = 0x07, 0x08, 0x0B, 0x0F
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4
"""Size of the Footer record (opcode, length, summary start, offsets start, CRC)."""
CHUNK_CRC_OFFSET = 1 + 8 + 8 + 8 + 8
"""Offset of ``uncompressed_crc`` in a Chunk record (after opcode, length, times, size)."""

_MAX_CHUNK = 1 << 32
"""Largest uncompressed chunk believed (a flipped high bit of the size is damage)."""
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_RECORD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<HIQQ')
_CHUNK_HEAD = struct.Struct('<QQQI')
_STATISTICS_HEAD = struct.Struct('<QHIIIIQQ')
_CHANNEL_COUNT = struct.Struct('<HQ')


class _CorruptError(ValueError):
    """A record does not parse (its bytes are damaged)."""


# ------------------------------------------------------------------------ primitives


class _File:
    """A storage file read by offset: only the bytes asked for are read into memory."""

    def __init__(self, handle: BinaryIO) -> None:
        self._handle = handle
        self.size = handle.seek(0, os.SEEK_END)

    def read(self, offset: int, n: int) -> bytes:
        """``n`` bytes from ``offset``, fewer at the end of the file (none before its start)."""
        n = min(n, self.size - offset)
        if offset < 0 or n <= 0:
            return b''
        self._handle.seek(offset)
        return self._handle.read(n)


def _string(buf: memoryview, pos: int) -> tuple[str, int]:
    """A uint32-prefixed UTF-8 string at ``pos``, and the position after it."""
    data, pos = _bytes(buf, pos)
    try:
        return data.decode(), pos
    except UnicodeDecodeError as err:
        raise _CorruptError(str(err)) from err


def _bytes(buf: memoryview, pos: int) -> tuple[bytes, int]:
    """uint32-prefixed bytes at ``pos``, and the position after them."""
    if pos + 4 > len(buf):
        msg = 'record too short'
        raise _CorruptError(msg)
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        msg = 'length past the end of its record'
        raise _CorruptError(msg)
    return bytes(buf[pos : pos + n]), pos + n


def _records(
    buf: memoryview, start: int = 0, end: int | None = None
) -> Iterator[tuple[int, int, int]]:
    """``(opcode, body start, body end)`` of each record in ``buf[start:end]``."""
    end = len(buf) if end is None else end
    pos = start
    while pos < end:
        if pos + 9 > end:
            msg = f'record header cut at byte {pos}'
            raise _CorruptError(msg)
        opcode, length = _RECORD.unpack_from(buf, pos)
        body = pos + 9
        if length > end - body:
            msg = f'record at byte {pos} runs past the end ({length} bytes)'
            raise _CorruptError(msg)
        yield opcode, body, body + length
        pos = body + length


def _schema(body: memoryview) -> tuple[int, tuple[str, str, bytes]]:
    (schema_id,) = _U16.unpack_from(body, 0)
    name, pos = _string(body, 2)
    encoding, pos = _string(body, pos)
    data, _ = _bytes(body, pos)
    return schema_id, (name, encoding, data)


def _channel(body: memoryview) -> tuple[int, int, str, str]:
    channel_id, schema_id = struct.unpack_from('<HH', body, 0)
    topic, pos = _string(body, 4)
    encoding, _ = _string(body, pos)
    return channel_id, schema_id, topic, encoding


class _Builder:
    """Schemas and channels as they are met; channels resolved to their schema."""

    def __init__(self, storage: Storage) -> None:
        self.storage = storage
        self.schemas: dict[int, tuple[str, str, bytes]] = {}

    def record(self, opcode: int, body: memoryview) -> None:
        if opcode == _SCHEMA:
            schema_id, schema = _schema(body)
            self.schemas[schema_id] = schema
        elif opcode == _CHANNEL:
            channel_id, schema_id, topic, encoding = _channel(body)
            name, schema_encoding, data = self.schemas.get(schema_id, ('', '', b''))
            self.storage.channels[channel_id] = Channel(
                topic, encoding, name, schema_encoding, data
            )


# ---------------------------------------------------------------------------- chunks


@dataclass(frozen=True)
class _Index:
    """A chunk's index entry (from the summary), or its own header (forward scan)."""

    start_ns: int
    end_ns: int
    offset: int
    length: int | None
    index_length: int | None
    compression: str | None
    compressed_size: int | None
    uncompressed_size: int | None


def _chunk_index(body: memoryview) -> _Index:
    start_ns, end_ns, offset, length = struct.unpack_from('<QQQQ', body, 0)
    (offsets_len,) = _U32.unpack_from(body, 32)
    pos = 36 + offsets_len
    (index_length,) = _U64.unpack_from(body, pos)
    compression, pos = _string(body, pos + 8)
    compressed, uncompressed = struct.unpack_from('<QQ', body, pos)
    return _Index(
        start_ns, end_ns, offset, length, index_length, compression, compressed, uncompressed
    )


def decompress(compression: str, data: bytes | memoryview, size: int) -> bytes:
    """The uncompressed records of a chunk.

    Args:
        compression: The chunk's compression: ``''``, ``'zstd'`` or ``'lz4'``.
        data: Its compressed records.
        size: Its ``uncompressed_size`` (an upper bound for zstd).

    Returns:
        The records.

    Raises:
        ValueError: The data do not decompress, or the compression is unknown.
    """
    if compression == '':
        return bytes(data)
    if size > _MAX_CHUNK:
        msg = f'uncompressed size {size} bytes is not credible'
        raise _CorruptError(msg)
    try:
        if compression == 'zstd':
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        if compression == 'lz4':
            return bytes(lz4.frame.decompress(bytes(data)))
    except (zstandard.ZstdError, RuntimeError) as err:
        msg = f'{compression} data does not decompress ({err})'
        raise _CorruptError(msg) from err
    msg = f'unknown chunk compression {compression!r}'
    raise _CorruptError(msg)


def _read_chunk(
    file: _File, index: _Index, builder: _Builder, wanted: Container[int] | None,
    listed: NDArray[np.int64] | None = None,
) -> tuple[Messages, int]:
    """The messages of one chunk (of the channels wanted, and how many of all channels).

    The chunk is checked against its index and its CRC first. ``listed``: the offsets its
    message index records give, if read (:func:`_walk`).

    Raises:
        _CorruptError: The chunk fails a check; the message says which.
    """
    pos = index.offset
    head = file.read(pos, 9)
    if len(head) < 9 or head[0] != _CHUNK:
        msg = 'no chunk record at its offset'
        raise _CorruptError(msg)
    (length,) = _U64.unpack_from(head, 1)
    if index.length is not None and length + 9 != index.length:
        msg = 'record length differs from the index'
        raise _CorruptError(msg)
    body = memoryview(file.read(pos + 9, length))
    if len(body) != length or length < _CHUNK_HEAD.size + 12:
        msg = 'chunk record cut short'
        raise _CorruptError(msg)
    start_ns, end_ns, size, crc = _CHUNK_HEAD.unpack_from(body, 0)
    compression, at = _string(body, _CHUNK_HEAD.size)
    (compressed_size,) = _U64.unpack_from(body, at)
    data = body[at + 8 : at + 8 + compressed_size]
    if (start_ns, end_ns) != (index.start_ns, index.end_ns):
        msg = 'time span differs from the index'
        raise _CorruptError(msg)
    if index.compression is not None and compression != index.compression:
        msg = 'compression differs from the index'
        raise _CorruptError(msg)
    if at + 8 + compressed_size != length or (
        index.compressed_size is not None and compressed_size != index.compressed_size
    ):
        msg = 'compressed size differs from the record or the index'
        raise _CorruptError(msg)
    if index.uncompressed_size is not None and size != index.uncompressed_size:
        msg = 'uncompressed size differs from the index'
        raise _CorruptError(msg)
    raw = decompress(compression, data, size)
    if len(raw) != size:
        msg = f'decompressed to {len(raw)} bytes, not {size}'
        raise _CorruptError(msg)
    if crc and zlib.crc32(raw) != crc:
        msg = 'CRC mismatch'
        raise _CorruptError(msg)
    return _chunk_messages(raw, builder, wanted, listed)


def _chunk_messages(
    raw: bytes, builder: _Builder, wanted: Container[int] | None,
    listed: NDArray[np.int64] | None = None,
) -> tuple[Messages, int]:
    """The messages of a chunk's records (of the channels wanted), and how many of all.

    The records are walked at once (:func:`_walk`); the schema and channel records met are
    then taken in order, each run of messages between them checked against the channels
    known by then, so a fault is the first one in record order.

    Raises:
        _CorruptError: A record does not parse.
    """
    rows, log, (code, pos, length) = _walk(raw, listed)
    opcode, channel = rows[:, 0], np.maximum(rows[:, 3], 0)
    message = opcode == _MESSAGE
    keep = np.zeros(len(rows), dtype=bool)
    records = np.flatnonzero((opcode == _SCHEMA) | (opcode == _CHANNEL)).tolist()
    first = 0
    for last in [*records, len(rows)]:
        ids = channel[first:last][message[first:last]]
        present = np.flatnonzero(np.bincount(ids)).tolist()
        undefined = [c for c in present if c not in builder.storage.channels]
        if undefined:
            msg = (f'message on channel {ids[np.isin(ids, undefined).argmax()]}, which the '
                   f'file does not define')
            raise _CorruptError(msg)
        taken = np.zeros(max(present, default=0) + 1, dtype=bool)
        taken[[c for c in present if wanted is None or c in wanted]] = True
        keep[first:last] = message[first:last] & taken[np.minimum(channel[first:last],
                                                                   len(taken) - 1)]
        if last < len(rows):
            start, end = rows[last, 1], rows[last, 2]
            builder.record(int(opcode[last]), memoryview(raw)[start:end])
        first = last + 1
    if code:
        msg = (f'record header cut at byte {pos}' if code == _CUT
               else f'record at byte {pos} runs past the end ({length} bytes)'
               if code == _PAST_END else 'message record too short')
        raise _CorruptError(msg)
    picked = np.flatnonzero(keep)
    return Messages(raw, channel[picked].astype(np.uint16), log[picked],
                    rows[picked, 1] + _MESSAGE_HEAD.size, rows[picked, 2]), int(message.sum())


_CUT, _PAST_END, _SHORT = 1, 2, 3
"""Where :func:`_walk` stops: a record header cut, a record past the end, a short message."""
_Walk = tuple['NDArray[np.int64]', 'NDArray[np.uint64]', tuple[int, int, int]]


def _walk(raw: bytes, listed: NDArray[np.int64] | None) -> _Walk:
    """Every record of a chunk in order, up to the first that does not parse.

    Where the message index lists every record and they follow one another to the end,
    the walk is checked in numpy; otherwise it is made record by record.

    Returns:
        A row ``(opcode, body start, body end, channel id)`` per record walked (channel id
        -1 but for a message), the log time of each (0 but for a message), and where the
        walk stopped: ``(0, 0, 0)`` at the end, else (``_CUT``, ``_PAST_END`` or ``_SHORT``,
        the record's byte, its length).
    """
    walked = None if listed is None else _walk_listed(raw, listed)
    return walked if walked is not None else _walk_each(raw)


def _walk_listed(raw: bytes, at: NDArray[np.int64]) -> _Walk | None:
    """:func:`_walk` when ``at`` are every record, all messages, back to back (else None).

    The walk from byte 0 then meets exactly these records: each one's end is the next
    one's start, and the last ends the chunk.
    """
    size = len(raw)
    if not len(at) or at[0] != 0 or at[-1] + 9 + _MESSAGE_HEAD.size > size:
        return None
    head = Messages(raw, at.astype(np.uint16), at.astype(np.uint64), at, at).at(0, 9 + 22)
    length = np.ascontiguousarray(head[:, 1:9]).view('<u8')[:, 0]
    if not ((head[:, 0] == _MESSAGE).all() and (length >= _MESSAGE_HEAD.size).all()
            and (length <= np.uint64(size) - (at + 9).astype(np.uint64)).all()):
        return None
    end = at + 9 + length.astype(np.int64)
    if end[-1] != size or (end[:-1] != at[1:]).any():
        return None
    channel = np.ascontiguousarray(head[:, 9:11]).view('<u2')[:, 0].astype(np.int64)
    log = np.ascontiguousarray(head[:, 15:23]).view('<u8')[:, 0]
    rows = np.stack([np.full(len(at), _MESSAGE, np.int64), at + 9, end, channel], axis=1)
    return rows, log, (0, 0, 0)


def _walk_each(raw: bytes) -> _Walk:
    """:func:`_walk`, record by record."""
    rows: list[tuple[int, int, int, int]] = []
    logs: list[int] = []
    unpack_record, unpack_message = _RECORD.unpack_from, _MESSAGE_HEAD.unpack_from
    stop, pos, size = (0, 0, 0), 0, len(raw)
    while pos < size:
        if pos + 9 > size:
            stop = (_CUT, pos, 0)
            break
        opcode, length = unpack_record(raw, pos)
        start = pos + 9
        if length > size - start:
            stop = (_PAST_END, pos, length)
            break
        end = start + length
        channel, log = -1, 0
        if opcode == _MESSAGE:
            if length < _MESSAGE_HEAD.size:
                stop = (_SHORT, pos, 0)
                break
            channel, _, log, _ = unpack_message(raw, start)
        rows.append((opcode, start, end, channel))
        logs.append(log)
        pos = end
    return (np.array(rows, np.int64).reshape(-1, 4), np.array(logs, np.uint64), stop)


def _listed(file: _File, start: int, end: int) -> NDArray[np.int64] | None:
    """The message offsets the MessageIndex records in ``[start, end)`` list, sorted.

    None where they do not parse or list none: the chunk is then walked record by record.
    """
    buf = memoryview(file.read(start, end - start))
    parts = []
    try:
        for opcode, body, stop in _records(buf):
            if opcode != _MESSAGE_INDEX:
                return None
            (size,) = _U32.unpack_from(buf, body + 2)
            if body + 6 + size != stop or size % 16:
                return None
            parts.append(np.frombuffer(buf, '<u8', size // 16 * 2, body + 6)[1::2])
    except (_CorruptError, struct.error):
        return None
    offsets = np.unique(np.concatenate(parts)) if parts else np.empty(0, np.uint64)
    return offsets.astype(np.int64) if offsets.size and offsets[-1] < 1 << 62 else None


def chunk_records(buf: memoryview) -> Iterator[tuple[int, int]]:
    """``(offset, length)`` of every Chunk record of the data section, in file order.

    Args:
        buf: A whole MCAP file.

    Yields:
        The offset of each Chunk record and its length (header included).

    Raises:
        ValueError: A record does not parse.
    """
    for opcode, body, end in _records(buf, len(MCAP_MAGIC)):
        if opcode in {_DATA_END, _FOOTER}:
            return
        if opcode == _CHUNK:
            yield body - 9, end - body + 9


def _index_count(file: _File, start: int, end: int) -> int | None:
    """Messages listed by the MessageIndex records in ``[start, end)`` (None: unreadable)."""
    buf = memoryview(file.read(start, end - start))
    count = 0
    try:
        for opcode, body, _ in _records(buf):
            if opcode != _MESSAGE_INDEX:
                break
            count += _U32.unpack_from(buf, body + 2)[0] // 16
    except (_CorruptError, struct.error):
        return None
    return count


# ------------------------------------------------------------------------- the file


def _summary(file: _File, storage: Storage) -> list[_Index] | None:
    """Chunk indexes, channels and start time from the summary (None: no usable summary)."""
    size = file.size
    if size < 2 * len(MCAP_MAGIC) + FOOTER_SIZE or file.read(size - 8, 8) != MCAP_MAGIC:
        storage.truncated = f'no MCAP footer, {size} bytes'
        return None
    footer = size - 8 - FOOTER_SIZE
    tail = file.read(footer, FOOTER_SIZE)
    opcode, length = _RECORD.unpack_from(tail, 0)
    summary_start, _, summary_crc = struct.unpack_from('<QQI', tail, 9)
    if opcode != _FOOTER or length != FOOTER_SIZE - 9:
        storage.truncated = 'footer does not parse'
        return None
    if not 8 <= summary_start <= footer:
        storage.truncated = 'no summary section' if summary_start == 0 else 'footer corrupt'
        return None
    # The summary section and the footer up to its CRC (what the CRC covers).
    buf = memoryview(file.read(summary_start, footer + FOOTER_SIZE - 4 - summary_start))
    if summary_crc and zlib.crc32(buf) != summary_crc:
        storage.truncated = 'summary section CRC mismatch'
        return None
    builder = _Builder(storage)
    indexes: list[_Index] = []
    try:
        for opcode, start, end in _records(buf, 0, footer - summary_start):
            body = buf[start:end]
            if opcode == _CHUNK_INDEX:
                indexes.append(_chunk_index(body))
            elif opcode == _STATISTICS:
                count, *_rest, message_start, _end = _STATISTICS_HEAD.unpack_from(body, 0)
                storage.start_ns = message_start if count else None
                storage.expected = count
                storage.channel_counts = _channel_counts(body)
            else:
                builder.record(opcode, body)
    except (_CorruptError, struct.error) as err:
        storage.channels.clear()
        storage.truncated = f'summary does not parse ({err})'
        return None
    return sorted(indexes, key=lambda x: x.offset)


def _channel_counts(body: memoryview) -> dict[int, int]:
    """The Statistics record's ``channel_message_counts`` (channel id -> messages).

    Empty where they do not parse: they only size a reader's columns.
    """
    start = _STATISTICS_HEAD.size + 4
    if start > len(body):
        return {}
    (size,) = _U32.unpack_from(body, start - 4)
    if start + size > len(body) or size % _CHANNEL_COUNT.size:
        return {}
    return dict(_CHANNEL_COUNT.iter_unpack(body[start : start + size]))


def _stop(storage: Storage, why: str) -> None:
    """Say why a forward scan stopped before the end of the data."""
    storage.truncated = f'{storage.truncated}, {why}' if storage.truncated else why


class _TopicFilter:
    """Channel ids whose topic is wanted, resolved as the channels are met (forward scan)."""

    def __init__(self, channels: dict[int, Channel], topics: Collection[str]) -> None:
        self._channels = channels
        self._topics = topics

    def __contains__(self, channel_id: object) -> bool:
        channel = self._channels.get(channel_id) if isinstance(channel_id, int) else None
        return channel is not None and channel.topic in self._topics


def _scan_forward(
    file: _File, storage: Storage, wanted: Container[int] | None
) -> Iterator[Messages]:
    """Read the file record by record from its start (no usable summary).

    Yields:
        The wanted messages of each intact chunk (a message outside a chunk on its own).
    """
    builder = _Builder(storage)
    pos = len(MCAP_MAGIC)
    last: ChunkDamage | None = None
    while pos < file.size:
        head = file.read(pos, 9)
        if len(head) < 9:
            return
        opcode, length = _RECORD.unpack_from(head, 0)
        end = pos + 9 + length
        if opcode in {_DATA_END, _FOOTER}:
            return
        if end > file.size:
            return  # the record was being written when the file ended
        if opcode == _MESSAGE_INDEX and last is not None and last.messages is not None:
            listed = _index_count(file, pos, end)
            lost = None if listed is None else last.messages + listed
            storage.damage[-1] = last = dataclasses.replace(last, messages=lost)
        elif opcode != _MESSAGE_INDEX:
            last = None
        if opcode == _CHUNK:
            try:
                start_ns, end_ns = struct.unpack_from('<QQ', file.read(pos + 9, 16), 0)
            except struct.error:
                return
            if storage.start_ns is None or start_ns < storage.start_ns:
                storage.start_ns = start_ns
            index = _Index(start_ns, end_ns, pos, None, None, None, None, None)
            try:
                messages, count = _read_chunk(file, index, builder, wanted)
                storage.count += count
                storage.offsets.append(pos)
                yield messages
            except (_CorruptError, struct.error) as err:
                last = ChunkDamage(storage.chunks, pos, start_ns, end_ns, 0, str(err))
                storage.damage.append(last)
            storage.chunks += 1
        elif opcode in {_SCHEMA, _CHANNEL, _MESSAGE}:
            body = memoryview(file.read(pos + 9, length))
            try:
                if opcode == _MESSAGE:
                    channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body, 0)
                    if channel_id not in storage.channels:
                        _stop(storage, f'message at byte {pos} on an undefined channel')
                        return
                    storage.count += 1
                    if wanted is None or channel_id in wanted:
                        storage.offsets.append(pos)
                        yield Messages.of([(channel_id, log_time, bytes(body[22:]))])
                else:
                    builder.record(opcode, body)
            except (_CorruptError, struct.error):
                _stop(storage, f'record at byte {pos} does not parse')
                return
        elif opcode == 0:
            # Not a record: the data is damaged from here on.
            _stop(storage, f'no record at byte {pos}')
            return
        pos = end


def _read_indexed(
    file: _File, storage: Storage, indexes: list[_Index], wanted: Container[int] | None
) -> Iterator[Messages]:
    """Read the chunks the summary indexes, in file order, each checked on its own.

    Yields:
        The wanted messages of each intact chunk.
    """
    builder = _Builder(storage)
    storage.chunks = len(indexes)
    storage.indexed = True
    for number, index in enumerate(indexes):
        if storage.start_ns is None or index.start_ns < storage.start_ns:
            storage.start_ns = index.start_ns
        after = index.offset + (index.length or 0)
        try:
            offsets = _listed(file, after, after + (index.index_length or 0))
            messages, count = _read_chunk(file, index, builder, wanted, offsets)
        except (_CorruptError, struct.error) as err:
            listed = _index_count(file, after, after + (index.index_length or 0))
            storage.damage.append(
                ChunkDamage(number, index.offset, index.start_ns, index.end_ns, listed, str(err))
            )
            continue
        storage.count += count
        storage.offsets.append(index.offset)
        yield messages


def read_chunks(
    path: Path, storage: Storage, topics: Collection[str] | None = None
) -> Iterator[Messages]:
    """Read an MCAP file chunk by chunk, leaving out (and naming) the chunks that fail.

    ``storage`` is filled as the file is read (channels first where the summary has them,
    count, damage, truncation): complete once the iterator is exhausted. Only the chunk
    being read is in memory.

    Args:
        path: The ``.mcap`` file.
        storage: Where to put what is found (a new :class:`Storage`).
        topics: Topics whose messages to yield (all when None); every channel is listed.

    Yields:
        The wanted messages of each intact chunk (:class:`.messages.Messages`: iterated,
        ``(channel_id, log_time_ns, data)``), file order.

    Raises:
        OSError: The file cannot be read.
    """
    with path.open('rb') as handle:
        file = _File(handle)
        storage.size = file.size
        magic = file.read(0, len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            storage.truncated = 'empty file' if not file.size else 'not an MCAP file (no magic)'
            return
        indexes = _summary(file, storage)
        if indexes is not None and not indexes and storage.expected:
            indexes = None  # messages outside chunks (an unchunked file): read it in order
        if indexes is None:
            # Channels are met as the scan goes: each message's topic is checked then.
            wanted = None if topics is None else _TopicFilter(storage.channels, topics)
            yield from _scan_forward(file, storage, wanted)
            return
        wanted_ids = (
            None
            if topics is None
            else {i for i, c in storage.channels.items() if c.topic in topics}
        )
        yield from _read_indexed(file, storage, indexes, wanted_ids)


class _Known(_Builder):
    """The channels of a file read before, kept as they are.

    Read out of file order, a chunk's channel record may name a schema met in a chunk not
    read yet: the records met again change nothing.
    """

    def record(self, opcode: int, body: memoryview) -> None:
        pass


def read_records_at(
    path: Path, storage: Storage, offsets: Iterable[int], topics: Collection[str] | None = None
) -> Iterator[Messages]:
    """Read again, in the order given, records that :func:`read_chunks` read before.

    Each chunk is checked again as :func:`read_chunks` checks it.

    Args:
        path: The ``.mcap`` file.
        storage: What :func:`read_chunks` found in it (its channels are used, not changed).
        offsets: Of :attr:`Storage.offsets`, in the order they are wanted.
        topics: Topics whose messages to yield (all when None).

    Yields:
        The wanted messages of each record (:class:`.messages.Messages`).

    Raises:
        OSError: The file cannot be read.
        ValueError: A record is no longer what it was (the file changed).
    """
    wanted = (
        None if topics is None else {i for i, c in storage.channels.items() if c.topic in topics}
    )
    builder = _Known(storage)
    with path.open('rb') as handle:
        file = _File(handle)
        for offset in offsets:
            head = file.read(offset, 9 + 16)
            if len(head) < 9 + 16:
                msg = f'no record at byte {offset}'
                raise _CorruptError(msg)
            opcode, length = _RECORD.unpack_from(head, 0)
            if opcode == _CHUNK:
                start_ns, end_ns = struct.unpack_from('<QQ', head, 9)
                index = _Index(start_ns, end_ns, offset, None, None, None, None, None)
                try:
                    yield _read_chunk(file, index, builder, wanted)[0]
                except struct.error as err:
                    raise _CorruptError(str(err)) from err
                continue
            body = file.read(offset + 9, length)
            if opcode != _MESSAGE or len(body) != length or length < _MESSAGE_HEAD.size:
                msg = f'no chunk or message record at byte {offset}'
                raise _CorruptError(msg)
            channel_id, _, log_time, _ = _MESSAGE_HEAD.unpack_from(body, 0)
            keep = wanted is None or channel_id in wanted
            yield Messages.of([(channel_id, log_time, body[22:])] if keep else [])


def read_storage(path: Path, topics: Collection[str] | None = None) -> Storage:
    """Read an MCAP file whole, leaving out (and naming) the chunks that fail their checks.

    Args:
        path: The ``.mcap`` file.
        topics: Topics whose messages to keep (all when None); every channel is listed.

    Returns:
        The channels, the messages of every intact chunk in file order, the damage.

    Raises:
        OSError: The file cannot be read.
    """
    storage = Storage()
    for messages in read_chunks(path, storage, topics):
        storage.messages += messages.tuples()
    return storage
