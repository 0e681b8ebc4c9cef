"""What one read of an MCAP file found: its channels, its damaged chunks, its counts.

The records :mod:`rollsf_ros.bag.storage` fills as it reads a file chunk by chunk (and
:mod:`rollsf_ros.bag.foreign` for ROS 1 and sqlite3 bags), which the column decoder, the
recovery report and the player read.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field

__all__ = ['Channel', 'ChunkDamage', 'Storage']


@dataclass(frozen=True)
class Channel:
    """A channel of the file: topic, message encoding, schema name, encoding and text."""

    topic: str
    encoding: str
    schema_name: str
    schema_encoding: str
    schema: bytes


@dataclass(frozen=True)
class ChunkDamage:
    """A chunk that failed its checks and was left out.

    Attributes:
        index: The chunk's number in the file, from 0.
        offset: Byte offset of its Chunk record.
        start_ns: ``message_start_time`` of the chunk (log time, ns).
        end_ns: ``message_end_time`` of the chunk (log time, ns).
        messages: Messages the chunk held (from its message index records; None when
            they cannot be read).
        reason: What failed, e.g. ``CRC mismatch``.
    """

    index: int
    offset: int
    start_ns: int
    end_ns: int
    messages: int | None
    reason: str


@dataclass
class Storage:
    """What one read of an MCAP file found.

    Attributes:
        channels: Channel id -> channel, every channel seen.
        messages: ``(channel_id, log_time_ns, data)`` of the messages read (of the topics
            asked for), file order (:func:`read_storage`; :func:`read_chunks` yields them
            chunk by chunk instead).
        count: Messages read, of every topic.
        damage: The damaged chunks left out.
        chunks: Chunks in the file (the summary's count, or those the scan reached).
        truncated: Why the file could not be read to its end ('' when it could): no
            footer, a summary that fails its CRC, or a record that does not parse.
        start_ns: Log time of the bag's first message (its statistics, or the first chunk).
        size: File size in bytes.
        expected: Messages the summary's statistics count (None without them).
        indexed: True when the chunks were found through the summary's chunk indexes
            (``chunks`` is then the file's count, not the count a forward scan reached).
        channel_counts: Channel id -> messages, from the summary's statistics (empty
            without them): what a reader may allocate for.
        offsets: Byte offset of the record (a chunk, or a message outside chunks) each
            chunk of messages :func:`read_chunks` yielded came from, in yield order: where
            :func:`read_records_at` finds it again.
    """

    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    count: int = 0
    damage: list[ChunkDamage] = field(default_factory=list)
    chunks: int = 0
    truncated: str = ''
    start_ns: int | None = None
    size: int = 0
    expected: int | None = None
    indexed: bool = False
    channel_counts: dict[int, int] = field(default_factory=dict)
    offsets: array[int] = field(default_factory=lambda: array('Q'))

    @property
    def intact(self) -> bool:
        """True when every chunk and the summary were read without a fault."""
        return not self.damage and not self.truncated
