"""Damaged storage: what a forward scan still reads, and the error that says so."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rollsf_ros.bag.errors import BagDamagedError

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ['damaged', 'readable_messages', 'scan']

_MCAP_MAGIC = b'\x89MCAP0\r\n'


def scan(mcap_path: Path) -> tuple[dict[str, str], list[tuple[str, int, bytes]]]:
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


def readable_messages(mcap_path: Path) -> int:
    """How many messages a forward scan of a damaged MCAP file recovers."""
    return len(scan(mcap_path)[1])


def damaged(mcap_path: Path, reason: str, expected: int | None) -> BagDamagedError:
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
    readable = readable_messages(mcap_path)
    of = f' of {expected}' if expected is not None else ''
    msg = f'{mcap_path}: {what}; {readable}{of} messages could be read before the damage'
    return BagDamagedError(msg, storage=mcap_path, readable=readable, expected=expected)
