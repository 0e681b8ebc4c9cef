"""Mapped arrays: the values stay, the resident pages go; freed long temporaries too."""

from __future__ import annotations

import mmap
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.bag import spill

SMAPS = Path('/proc/self/smaps')
STATM = Path('/proc/self/statm')


def _resident_kb(array: np.ndarray) -> int:
    """Rss of the mapping an array's memory starts in, kB (from /proc/self/smaps)."""
    address = array.ctypes.data
    inside = False
    for line in SMAPS.read_text().splitlines():
        head = line.split()[0]
        if '-' in head and not head.endswith(':'):
            start, end = (int(x, 16) for x in head.split('-'))
            inside = start <= address < end
        elif inside and head == 'Rss:':
            return int(line.split()[1])
    msg = 'no mapping holds the array'
    raise AssertionError(msg)


@pytest.mark.skipif(not SMAPS.exists() or not hasattr(mmap, 'MADV_DONTNEED'),
                    reason='needs Linux /proc/self/smaps and MADV_DONTNEED')
def test_release_mapped_drops_every_mapped_arrays_pages_and_keeps_the_values() -> None:
    a = spill.mapped_empty((1 << 18,), np.float64)
    b = spill.mapped_copy(np.arange(1 << 18, dtype=np.int64))
    a[:] = 2.5
    assert _resident_kb(a) >= a.nbytes // 1024  # written: resident
    _ = int(b.sum())
    spill.release_mapped()
    assert _resident_kb(a) == 0
    assert _resident_kb(b) == 0
    assert float(a.sum()) == 2.5 * len(a)  # read back from the file
    np.testing.assert_array_equal(b, np.arange(1 << 18))


def test_a_short_array_is_not_mapped() -> None:
    short = np.ones(16)
    assert spill.mapped_copy(short) is short


def test_release_after_releases_once_enough_was_read(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    monkeypatch.setattr(spill, 'release_mapped', lambda: calls.append(1))
    monkeypatch.setattr(spill, '_READ', [0])
    spill.release_after(spill.SPILL_BYTES)
    assert not calls
    spill.release_after(spill.SPILL_BYTES)
    assert calls == [1]
    spill.release_after(1)
    assert calls == [1]


_PROBE = """
import sys
import numpy as np
from rollsf_ros.bag import spill


def resident_mb():
    with open('/proc/self/statm') as statm:
        return int(statm.read().split()[1]) * 4096 / 2**20


if sys.argv[1] == 'give-back':
    spill.give_back_freed()
longer = np.ones(3 << 20)  # 24 MB: glibc raises its threshold to it when it is freed
del longer
before = resident_mb()
long = np.ones(1 << 20)  # 8 MB, touched
grown = resident_mb()
del long
print(grown - before, resident_mb() - before)
"""


GLIBC = pytest.mark.skipif(not STATM.exists() or platform.libc_ver()[0] != 'glibc',
                           reason='glibc on Linux')


def _grown_and_left(mode: str) -> tuple[float, float]:
    """MB resident after the 8 MB temporary is touched, and after it is freed, in a fresh
    process: the threshold is process-wide, and a heap that earlier code left with large
    resident holes serves the temporary from them (the full suite's process did)."""
    done = subprocess.run([sys.executable, '-c', _PROBE, mode], capture_output=True,
                          text=True, check=True, timeout=60)
    grown, left = (float(x) for x in done.stdout.split())
    return grown, left


@GLIBC
def test_a_long_temporary_freed_after_a_longer_one_is_given_back() -> None:
    grown, left = _grown_and_left('give-back')
    assert grown > 6.0
    assert left < 2.0


@GLIBC
def test_without_it_glibc_keeps_the_freed_temporary_resident() -> None:
    """The probe shows the mechanism: glibc alone takes the second from its heap (its
    threshold raised by the first freed) and keeps its pages resident once freed."""
    grown, left = _grown_and_left('glibc-alone')
    assert grown > 6.0
    assert left > 6.0
