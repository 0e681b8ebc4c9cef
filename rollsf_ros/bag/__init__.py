"""MCAP recording in rosbag2 layout, and reading a bag back into numpy arrays.

A bag is a folder holding ``metadata.yaml`` (rosbag2 metadata version 9, storage
identifier ``mcap``) and one ``.mcap`` file with the ``ros2`` profile: ros2msg schemas
embedded, CDR messages, each channel's ``offered_qos_profiles`` in its metadata, and
zstd-compressed chunks. ``ros2 bag info``/``ros2 bag play``, Foxglove and the ``mcap``
readers open it. As in bags rosbag2 itself records with MCAP chunk compression,
``metadata.yaml`` has ``compression_format: ''`` and ``compression_mode: ''`` (those
fields are for file/message compression; ``custom_data.chunk_compression`` says ``zstd``).
Writing goes through rosbags (Jazzy typestore), with the CRCs rosbags leaves at 0 filled
in: each chunk's CRC32 of its uncompressed records and the footer's summary CRC. The
messages are stored as the CDR bytes the recorder received, never re-serialized. Reading
checks every chunk on its own (index, decompression, CRC): a damaged chunk is named in a
one-line :class:`BagDamagedError` and, with ``allow_partial``, left out while the chunks
after it are still read. The file is read one chunk at a time, never whole.

Modules:

- :mod:`~rollsf_ros.bag.errors`: :class:`BagError`, :class:`BagDamagedError`.
- :mod:`~rollsf_ros.bag.writer`: :class:`BagWriter`.
- :mod:`~rollsf_ros.bag.reader`: :func:`read_raw`, :func:`stream_raw`, :func:`read_bag`,
  :class:`RawBag`, :class:`RawStream`, :class:`TopicData`.
- :mod:`~rollsf_ros.bag.merge`: chunks merged into log-time order from a window (the
  player's stream).
- :mod:`~rollsf_ros.bag.storage`: the MCAP file read chunk by chunk, each one checked.
- :mod:`~rollsf_ros.bag.messages`: a chunk's messages as numpy columns over its buffer.
- :mod:`~rollsf_ros.bag.columns`: each chunk decoded into per-topic columns as it is read
  (:class:`TopicData`).
- :mod:`~rollsf_ros.bag.cdr`: the CDR layout walker behind :func:`read_bag`, the nodes' field
  readers and their message templates.
- :mod:`~rollsf_ros.bag.recovery`: the error that says what is damaged and readable.
- :mod:`~rollsf_ros.bag.typestore`: the Jazzy typestore both sides share.
"""

from __future__ import annotations

from rollsf_ros.bag.errors import BagDamagedError, BagError
from rollsf_ros.bag.reader import RawBag, RawStream, TopicData, read_bag, read_raw, stream_raw
from rollsf_ros.bag.typestore import jazzy_typestore
from rollsf_ros.bag.writer import COMPRESSIONS, BagWriter

__all__ = [
    'COMPRESSIONS',
    'BagDamagedError',
    'BagError',
    'BagWriter',
    'RawBag',
    'RawStream',
    'TopicData',
    'jazzy_typestore',
    'read_bag',
    'read_raw',
    'stream_raw',
]
