"""Bags in the formats other tools write, read through rosbags into the project's storage.

The project's own bags (rosbag2 folders with MCAP storage, or a bare ``.mcap``) are read by
:mod:`~rollsf_ros.bag.storage`, chunk by chunk with every CRC checked. Everything else a
fleet holds is read here with rosbags' :class:`~rosbags.highlevel.AnyReader`: a rosbag2
folder with sqlite3 storage (or several storage files), a bare ``.db3``, and a ROS 1
``.bag``. The result is the same :class:`~rollsf_ros.bag.read_result.Storage` the MCAP reader
gives, with every message as ROS 2 CDR bytes, so the decoders, the player and the report
see one kind of bag.

A ROS 1 message is converted to CDR as ``rosbags-convert`` does it: the bytes re-encoded
where the ROS 2 type has the same wire format, otherwise deserialized, migrated field by
field onto the ROS 2 type (``std_msgs/Header`` loses ``seq``) and serialized again. Its
type then is Jazzy's where Jazzy has it, else the bag's own definition.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.convert.converter import is_same_wireformat, migrate_message
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore

from rollsf_ros.bag.errors import BagError, one_line
from rollsf_ros.bag.read_result import Channel, Storage
from rollsf_ros.bag.typestore import jazzy_typestore

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator

    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = ['CHUNK_MESSAGES', 'FOREIGN_SUFFIXES', 'foreign_chunks', 'is_foreign', 'read_foreign']

FOREIGN_SUFFIXES = ('.bag', '.db3')
"""Storage files read through rosbags (a folder holding one is read through rosbags too)."""


def is_foreign(storage_file: Path) -> bool:
    """True when a bag's storage file is not MCAP: rosbags reads it, not the MCAP reader."""
    return storage_file.suffix != '.mcap'


def _ros2_converter(
    src: Typestore, dst: Typestore, msgtype: str
) -> Callable[[bytes], bytes]:
    """ROS 1 bytes -> ROS 2 CDR bytes of ``msgtype`` (registered in ``dst`` if missing)."""
    if msgtype not in dst.fielddefs:
        text = src.generate_msgdef(msgtype, ros_version=2)[0]
        types = get_types_from_msg(text, msgtype)
        types.pop('std_msgs/msg/Header', None)  # ROS 2's own, without seq
        dst.register(types)
    if is_same_wireformat(src, dst, msgtype, msgtype):
        return lambda data: bytes(dst.ros1_to_cdr(data, msgtype))
    cache: dict[str, object] = {}

    def migrate(data: bytes) -> bytes:
        message = migrate_message(src, dst, msgtype, msgtype, cache,
                                  src.deserialize_ros1(data, msgtype))
        return bytes(dst.serialize_cdr(message, msgtype))
    return migrate


def _schema(store: Typestore, conn: Connection, *, ros1: bool) -> tuple[str, bytes]:
    """(encoding, text) of a connection's ros2msg schema ('' when the bag has none)."""
    if ros1:
        return 'ros2msg', store.generate_msgdef(conn.msgtype, ros_version=2)[0].encode()
    if conn.msgdef.format == MessageDefinitionFormat.MSG and conn.msgdef.data:
        return 'ros2msg', conn.msgdef.data.encode()
    return '', b''  # IDL or none: the Jazzy typestore decodes it


def _open(path: Path) -> AnyReader:
    """An open AnyReader of a bag (a bag without type definitions uses Jazzy's)."""
    reader = AnyReader([path], default_typestore=jazzy_typestore())
    try:
        reader.open()
    except (AnyReaderError, TypesysError, OSError, ValueError) as err:
        msg = f'{path}: rosbags cannot open the bag: {one_line(err)}'
        raise BagError(msg) from err
    return reader


CHUNK_MESSAGES = 4096
"""Messages per list :func:`foreign_chunks` yields: what is held of a foreign bag at once."""


def foreign_chunks(
    path: Path, storage: Storage, topics: Collection[str] | None = None,
    size: int = CHUNK_MESSAGES,
) -> Iterator[list[tuple[int, int, bytes]]]:
    """Stream a sqlite3, ROS 1 or multi-file bag through rosbags, ``size`` messages a list.

    rosbags iterates the bag's messages in log-time order; they are converted and handed on
    a list at a time, so what is held is one list, not the bag (the same messages, in the
    same order, as one read of the whole bag).

    Args:
        path: A rosbag2 folder, a bare ``.db3`` or a ROS 1 ``.bag``.
        storage: Filled as the bag is read: its channels (one per topic and type) and
            ``expected`` (the count rosbags' index gives) before the first list, ``count``
            and ``start_ns`` complete once the iterator is exhausted.
        topics: Topics whose messages to read (all when None); every topic is listed.
        size: Messages per list.

    Yields:
        ``(channel_id, log_time_ns, cdr)`` of up to ``size`` messages, in log-time order.

    Raises:
        BagError: rosbags cannot open the bag or a message does not convert.
    """
    reader = _open(path)
    try:
        ros1 = not reader.is2
        dst = get_typestore(Stores.ROS2_JAZZY) if ros1 else reader.typestore
        storage.size = path.stat().st_size if path.is_file() else 0
        ids: dict[tuple[str, str], int] = {}
        by_conn: dict[int, int] = {}
        convert: dict[str, Callable[[bytes], bytes]] = {}
        for conn in reader.connections:
            key = (conn.topic, conn.msgtype)
            if key not in ids:
                if ros1 and conn.msgtype not in convert:
                    convert[conn.msgtype] = _ros2_converter(reader.typestore, dst,
                                                            conn.msgtype)
                encoding, text = _schema(dst if ros1 else reader.typestore, conn, ros1=ros1)
                ids[key] = len(ids)
                storage.channels[ids[key]] = Channel(conn.topic, 'cdr', conn.msgtype,
                                                     encoding, text)
            by_conn[id(conn)] = ids[key]
            channel = ids[key]
            storage.channel_counts[channel] = storage.channel_counts.get(channel, 0) + (
                conn.msgcount)
        wanted = [c for c in reader.connections if topics is None or c.topic in topics]
        storage.expected = sum(c.msgcount for c in reader.connections)
        storage.start_ns = reader.start_time if reader.message_count else None
        messages: list[tuple[int, int, bytes]] = []
        for conn, log_ns, data in reader.messages(wanted) if wanted else ():
            raw = convert[conn.msgtype](data) if ros1 else bytes(data)
            messages.append((by_conn[id(conn)], log_ns, raw))
            if len(messages) >= size:
                storage.count += len(messages)
                yield messages
                messages = []
        storage.count += len(messages)
        if messages:
            yield messages
    except (AnyReaderError, SerdeError, TypesysError, KeyError, ValueError) as err:
        msg = f'{path}: a message does not convert to ROS 2: {one_line(err)}'
        raise BagError(msg) from err
    finally:
        reader.close()


def read_foreign(path: Path, topics: Collection[str] | None = None) -> Storage:
    """Read a sqlite3, ROS 1 or multi-file bag through rosbags, whole.

    Args:
        path: A rosbag2 folder, a bare ``.db3`` or a ROS 1 ``.bag``.
        topics: Topics whose messages to keep (all when None); every topic is listed.

    Returns:
        The storage: as :func:`foreign_chunks` fills it, with every message (ROS 2 CDR
        bytes, log-time order) in ``messages``.

    Raises:
        BagError: rosbags cannot open the bag or a message does not convert.
    """
    storage = Storage()
    for chunk in foreign_chunks(path, storage, topics):
        storage.messages += chunk
    return storage
