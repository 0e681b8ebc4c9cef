"""The ROS 2 Jazzy typestore that writing and reading share."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ['jazzy_typestore']


@functools.cache
def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore (built once: it takes ≈0.1 s)."""
    return get_typestore(Stores.ROS2_JAZZY)
