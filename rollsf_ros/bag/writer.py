"""Writing a bag: rosbag2 layout, MCAP storage, the CDR bytes as received."""

from __future__ import annotations

import threading
import zlib
from collections import Counter
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, BinaryIO

from rosbags.rosbag2 import (
    CompressionFormat,
    CompressionMode,
    StoragePlugin,
    Writer,
    WriterError,
)
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import TypesysError

from rollsf_ros.bag.errors import BagError, one_line
from rollsf_ros.bag.storage import (
    CHUNK_CRC_OFFSET,
    FOOTER_SIZE,
    MCAP_MAGIC,
    chunk_records,
    decompress,
)
from rollsf_ros.bag.typestore import jazzy_typestore

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from types import TracebackType
    from typing import Self

    from rclpy.qos import QoSProfile
    from rosbags.interfaces import Connection

__all__ = ['COMPRESSIONS', 'BagWriter', 'fill_crcs']

COMPRESSIONS = ('zstd', 'none')
"""Accepted values of the ``compression`` option: zstd chunks, or uncompressed chunks."""


class _CrcMcapWriter(McapWriter):
    """rosbags' MCAP storage writer, with the CRCs its records leave at 0 filled in.

    Each chunk gets its ``uncompressed_crc`` (CRC32 of the uncompressed records, as the MCAP
    specification defines it) when it is written, so a chunk of a recording that is killed
    later is protected too; the footer gets its ``summary_crc`` on close. Every other byte
    is what rosbags writes, so the layout stays that of ``ros2 bag record``'s MCAP files.
    """

    def close_chunk(self) -> None:
        """Write the pending chunk and its message indexes, then its CRC."""
        crc = zlib.crc32(self.chunk.bio.getbuffer())
        start = self.bio.tell()
        super().close_chunk()
        end = self.bio.tell()
        self.bio.seek(start + CHUNK_CRC_OFFSET)
        self.bio.write(crc.to_bytes(4, 'little'))
        self.bio.seek(end)

    def close(self, version: int, metadata: str) -> None:
        """Write the summary and footer (as rosbags does), then the footer's summary CRC."""
        super().close(version, metadata)
        with self.path.open('r+b') as stream:
            _fill_summary_crc(stream)


def _fill_summary_crc(stream: BinaryIO) -> None:
    """Write the footer's ``summary_crc`` of a closed MCAP file open for update."""
    size = stream.seek(0, 2)
    footer = size - len(MCAP_MAGIC) - FOOTER_SIZE
    stream.seek(footer + 9)
    summary_start = int.from_bytes(stream.read(8), 'little')
    if summary_start == 0:
        return  # no summary section: no CRC
    stream.seek(summary_start)
    summary = stream.read(footer + FOOTER_SIZE - 4 - summary_start)
    stream.seek(footer + FOOTER_SIZE - 4)
    stream.write(zlib.crc32(summary).to_bytes(4, 'little'))


def fill_crcs(mcap_path: Path) -> int:
    """Write the CRCs a complete MCAP file lacks (chunks, summary), changing no other byte.

    For bags recorded before the writer wrote CRCs: their chunks have ``uncompressed_crc``
    0 (no CRC) and their footer ``summary_crc`` 0.

    Args:
        mcap_path: The ``.mcap`` file; it must have its footer (a closed recording).

    Returns:
        How many chunk CRCs were written (chunks that had one are left as they are).

    Raises:
        BagError: The file has no footer or a chunk does not decompress to its size.
    """
    data = mcap_path.read_bytes()
    if data[-len(MCAP_MAGIC) :] != MCAP_MAGIC or data[: len(MCAP_MAGIC)] != MCAP_MAGIC:
        msg = f'{mcap_path}: not a complete MCAP file (no footer): cannot add CRCs'
        raise BagError(msg)
    buf = memoryview(data)
    filled: list[tuple[int, int]] = []
    try:
        for offset, _ in chunk_records(buf):
            head = offset + CHUNK_CRC_OFFSET
            if int.from_bytes(buf[head : head + 4], 'little'):
                continue
            size = int.from_bytes(buf[head - 8 : head], 'little')
            n = int.from_bytes(buf[head + 4 : head + 8], 'little')
            compression = bytes(buf[head + 8 : head + 8 + n]).decode()
            at = head + 8 + n
            length = int.from_bytes(buf[at : at + 8], 'little')
            raw = decompress(compression, buf[at + 8 : at + 8 + length], size)
            if len(raw) != size:
                msg = f'chunk at byte {offset} decompresses to {len(raw)} bytes, not {size}'
                raise ValueError(msg)
            filled.append((head, zlib.crc32(raw)))
    except (ValueError, UnicodeDecodeError) as err:
        msg = f'{mcap_path}: cannot add CRCs: {one_line(err)}'
        raise BagError(msg) from err
    with mcap_path.open('r+b') as stream:
        for head, crc in filled:
            stream.seek(head)
            stream.write(crc.to_bytes(4, 'little'))
        _fill_summary_crc(stream)
    return len(filled)


class _Writer(Writer):
    """rosbags' rosbag2 writer, its MCAP storage writing CRCs."""

    STORAGE_PLUGINS = MappingProxyType(
        {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _CrcMcapWriter}
    )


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
        self._counts: Counter[str] = Counter()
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
    def tally(self) -> Counter[str]:
        """The same, live (read it, never write it): no copy per look."""
        return self._counts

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
        writer = _Writer(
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
        # rclpy only when writing: reading a bag (the report, Monte Carlo) stays ROS-free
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
