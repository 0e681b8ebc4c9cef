"""A stream's samples in a window ``(start, end]`` found by binary search, not by a mask.

The report computes figures over every correction interval of every lane (ten a second
for an aided lane): a mask over the whole stream for each one costs the flight's samples
per interval, so the report grows with the square of the flight. A stream indexed once
(:class:`StampIndex`) gives each window's samples for the cost of the samples in it. The
samples are those the mask ``(t > start) & (t <= end)`` selects, in the stream's order
(stamps that go backwards included), so every figure is the mask's to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.bag.spill import release_after, release_mapped
from rollsf_ros.estimation.timebase import ascending
from rollsf_ros.report.pairing import BLOCK, contiguous, finite
from rollsf_ros.report.streams import EARLY_PERIODS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData

__all__ = ['WINDOW_SLACK_S', 'RateWindows', 'StampIndex']

WINDOW_SLACK_S = 1e-9
"""A stamp this close past a window's bound is inside it (float stamps of integer ns)."""


@dataclass(frozen=True)
class StampIndex:
    """Sorted stamps of a stream, to find the samples in a window by binary search.

    Attributes:
        keys: The stamps, sorted (stable), s.
        order: Stream index of each sorted stamp (None: the stream is in order already).
    """

    keys: NDArray[np.float64]
    order: NDArray[np.intp] | None

    @classmethod
    def of(cls, stamps: NDArray[np.float64]) -> StampIndex:
        """The index of a stream's stamps (in any order)."""
        t = np.asarray(stamps, dtype=np.float64)
        if ascending(t):
            return cls(t, None)
        order = np.argsort(t, kind='stable')
        return cls(t[order], order)

    def within(self, start: float, end: float) -> slice | NDArray[np.intp]:
        """The samples stamped in ``(start, end]``, in stream order.

        Returns:
            A slice where the stream is in order, else their indices (ascending).
        """
        i0 = int(np.searchsorted(self.keys, start, side='right'))
        i1 = max(int(np.searchsorted(self.keys, end, side='right')), i0)
        if self.order is None:
            return slice(i0, i1)
        return np.sort(self.order[i0:i1])


class RateWindows:
    """A stream's ``angular_velocity.x`` over windows: its mean, its time at a limit.

    The stream's stamps are indexed once; its median step, which both figures use, is
    computed once.
    """

    def __init__(self, td: TopicData | None) -> None:
        """Index a stream (`/imu/data`, `/gimbal/imu`); None or < 2 samples gives NaN."""
        self._usable = td is not None and len(td) >= 2
        if td is None or not self._usable:
            return
        self._t = np.asarray(td['stamp'], dtype=np.float64)
        self._rate = contiguous(td['angular_velocity'][:, 0])
        self._step = float(np.median(np.diff(self._t), overwrite_input=True))
        self._index = StampIndex.of(self._t)

    def mean(self, start: float, end: float, *, absolute: bool = False) -> float:
        """Mean rate (of |rate| if absolute) over the samples stamped in (start, end].

        NaN where the stream does not cover a finite window to within ``EARLY_PERIODS``
        of its own periods at either end (it started late or stopped in it): a mean over
        part of the window would be given as the window's.
        """
        if not self._usable:
            return math.nan
        t = self._t
        if math.isfinite(start) and math.isfinite(end):
            slack = (EARLY_PERIODS + 1.0) * self._step
            if t[0] > start + slack or t[-1] < end - slack:
                return math.nan
        w = self._rate[self._index.within(start + WINDOW_SLACK_S, end + WINDOW_SLACK_S)]
        release_after(16 * len(w))
        (w,) = finite(w) if len(w) > BLOCK else (w[np.isfinite(w)],)  # the flight's: by blocks
        if absolute:
            w = np.abs(w, out=w)
        if not w.size:
            return math.nan
        mean = float(np.mean(w))
        if w.size > BLOCK:
            release_mapped()
        return mean

    def time_at_limit(self, start: float, end: float, limit: float) -> float:
        """Time the rate spent at or above ``limit`` within (start, end], s (NaN: no stream)."""
        if not self._usable:
            return math.nan
        rate = self._rate[self._index.within(start + WINDOW_SLACK_S, end + WINDOW_SLACK_S)]
        release_after(16 * len(rate))
        at_limit = 0
        for a in range(0, len(rate), BLOCK):  # the flight's: no copy of its length
            at_limit += int(np.count_nonzero(np.abs(rate[a : a + BLOCK]) >= limit))
            if len(rate) > BLOCK:
                release_mapped()
        return float(at_limit) * self._step
