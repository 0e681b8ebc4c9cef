"""Small YAML files read within limits: a regular file, a size cap, no aliases, bounded nesting.

A parameters file or a bag's metadata.yaml is a few kB. What is read here is refused before
it can block (a FIFO, a device), fill memory (``/dev/zero``, a 50 MB file, a "billion laughs"
of nested aliases) or recurse past Python's stack (``[[[[…``). Aliases are refused, not
expanded: ROS 2's own parameter parser (rcl_yaml_param_parser) refuses them too ("Will not
support aliasing"), so a file that passes here is one ``ros2 run --params-file`` reads.
"""

from __future__ import annotations

import os
import stat
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ['MAX_DEPTH', 'MAX_TEXT_BYTES', 'LimitError', 'load_yaml', 'read_text']

MAX_TEXT_BYTES = 1 << 20
"""Largest file read (1 MiB: the shipped configs are 2 kB)."""
MAX_DEPTH = 32
"""Deepest nesting of sequences and mappings (a parameters file needs 4)."""

_PIECE = 1 << 16
"""Bytes read at a time (a read of `limit` bytes would allocate them all first)."""
_KINDS = (
    (stat.S_ISDIR, 'a folder'),
    (stat.S_ISFIFO, 'a FIFO'),
    (stat.S_ISCHR, 'a character device'),
    (stat.S_ISBLK, 'a block device'),
    (stat.S_ISSOCK, 'a socket'),
)


class LimitError(ValueError):
    """A file that is not read: not a regular file, too large, not UTF-8, or YAML past a limit.

    The message says what and the fix, without the path (the caller names the file).
    """


def read_text(path: Path, *, limit: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file of at most `limit` bytes, read without blocking.

    Args:
        path: The file.
        limit: Largest size read, bytes.

    Returns:
        Its text.

    Raises:
        LimitError: Not a regular file, larger than `limit`, or not UTF-8.
        OSError: The file cannot be opened or read (missing, no permission, name too long).
    """
    # O_NONBLOCK: opening a FIFO without a writer must not wait for one.
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((k for test, k in _KINDS if test(mode)), 'not a regular file')
            msg = f'is {kind}, not a regular file: give a file'
            raise LimitError(msg)
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, min(_PIECE, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    if size > limit:
        msg = f'larger than {limit // 1024} KiB: not a file of this kind (a few kB)'
        raise LimitError(msg)
    try:
        return b''.join(chunks).decode('utf-8')
    except UnicodeDecodeError as err:
        msg = f'not UTF-8 text (byte {err.start} is {b"".join(chunks)[err.start]:#04x})'
        raise LimitError(msg) from None


class _Loader(yaml.SafeLoader):  # type: ignore[misc]  # untyped PyYAML
    """SafeLoader that refuses aliases and nesting deeper than :data:`MAX_DEPTH`."""

    depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        line = event.start_mark.line + 1 if event.start_mark else 0
        if isinstance(event, yaml.AliasEvent):
            msg = (f'an alias (*{event.anchor}) at line {line}: a ROS 2 parameters file takes '
                   'no anchors or aliases (rcl refuses them too); write the value out')
            raise LimitError(msg)
        if isinstance(event, yaml.CollectionStartEvent):
            self.depth += 1
            if self.depth > MAX_DEPTH:
                msg = f'nested deeper than {MAX_DEPTH} levels at line {line}'
                raise LimitError(msg)
            try:
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1
        return super().compose_node(parent, index)


def load_yaml(text: str) -> Any:
    """One YAML document, safely: no aliases, bounded nesting, numbers Python can hold.

    Args:
        text: The document (at most :data:`MAX_TEXT_BYTES`, as :func:`read_text` gives).

    Returns:
        Its value (plain dicts, lists, strings and numbers).

    Raises:
        LimitError: An alias, nesting past :data:`MAX_DEPTH`, or an integer with more
            digits than Python converts.
        yaml.YAMLError: Not valid YAML.
    """
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    except ValueError as err:  # int('1' * 5000): Python's integer string conversion limit
        if isinstance(err, LimitError):
            raise
        msg = f'a number too long to read ({str(err).split(";")[0]})'
        raise LimitError(msg) from None
    finally:
        loader.dispose()
