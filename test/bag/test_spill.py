"""Long temporaries freed leave the process's resident set (glibc's malloc told so)."""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.bag import spill

STATM = Path('/proc/self/statm')


def _resident_mb() -> float:
    return int(STATM.read_text().split()[1]) * 4096 / 2**20


@pytest.mark.skipif(not STATM.exists() or platform.libc_ver()[0] != 'glibc',
                    reason='glibc on Linux')
def test_a_long_temporary_freed_after_a_longer_one_is_given_back() -> None:
    """glibc alone would take the second from its heap (its threshold raised by the first
    freed) and keep its pages resident once freed."""
    spill.give_back_freed()
    longer = np.ones(3 << 20)  # 24 MB
    del longer
    before = _resident_mb()
    long = np.ones(1 << 20)  # 8 MB, touched
    assert _resident_mb() > before + 6.0
    del long
    assert _resident_mb() < before + 2.0
