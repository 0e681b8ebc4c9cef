"""Two streams compared by stamp: the IMU's sample intervals, and other streams on them.

Every figure that compares two streams is computed on the intervals of `/imu/data` (the
flight's grid), with the other stream interpolated onto their ends: the sensors are
separate electronics, with their own rates, latencies, jitter and lost samples, so equal
stamps or equal counts are never assumed. A figure covers only the intervals that every
stream it uses covers; the callers say over which span that was.

An `/imu/data` sample is the average rate over the interval that ends at its stamp and
began at the previous sample; after a gap (a step above ``GAP_FACTOR`` periods) it still
averages one period only, so the samples lost in the gap are left out, not bridged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.models.estimators import GAP_FACTOR

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData


@dataclass(frozen=True)
class Intervals:
    """The sample intervals ``(start, end]`` of an interval-average stream (`/imu/data`).

    Attributes:
        start_ns: Start of each sample's interval, ns.
        end_ns: End (the sample's stamp), ns.
        rate: The sample's roll rate ω_x, rad/s.
        after_gap: Whether a gap (samples lost) precedes the sample.
        missing: Samples lost in the gap before each sample.
    """

    start_ns: NDArray[np.int64]
    end_ns: NDArray[np.int64]
    rate: NDArray[np.float64]
    after_gap: NDArray[np.bool_]
    missing: NDArray[np.int64]

    @property
    def start(self) -> NDArray[np.float64]:
        """Interval starts, s (the same float a stamp of that ns would be)."""
        return np.asarray(self.start_ns * 1e-9, dtype=np.float64)

    @property
    def end(self) -> NDArray[np.float64]:
        """Interval ends, s."""
        return np.asarray(self.end_ns * 1e-9, dtype=np.float64)

    @property
    def dt(self) -> NDArray[np.float64]:
        """Interval lengths, s."""
        return self.end - self.start  # as the stamps' own difference in s

    def __len__(self) -> int:
        return int(self.end_ns.shape[0])

    def select(self, keep: NDArray[np.bool_]) -> Intervals:
        """The intervals where ``keep`` is True."""
        return Intervals(
            self.start_ns[keep],
            self.end_ns[keep],
            self.rate[keep],
            self.after_gap[keep],
            self.missing[keep],
        )


def imu_intervals(imu: TopicData) -> Intervals:
    """The sample intervals of `/imu/data` (the first one a median period long).

    Raises:
        ValueError: Fewer than two samples (no period can be known).
    """
    ns = np.asarray(imu['stamp_ns'], dtype=np.int64)
    if len(ns) < 2:
        msg = f'{imu.topic}: {len(ns)} sample(s), no sample period'
        raise ValueError(msg)
    steps = np.diff(ns)
    period = int(np.median(steps))
    own = np.concatenate(([period], steps))
    gap = own > GAP_FACTOR * period
    missing = np.where(gap, np.rint(own / period).astype(np.int64) - 1, 0)
    length = np.where(gap, period, own)
    return Intervals(ns - length, ns, imu['angular_velocity'][:, 0], gap, missing)


def true_angle(truth: TopicData) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """True roll angle swept since its first sample, (stamps ns, rad), from `/truth/imu`.

    The truth gives instantaneous rates: the angle is their trapezoid integral.
    """
    ns = np.asarray(truth['stamp_ns'], dtype=np.int64)
    t, w = ns * 1e-9, truth['angular_velocity'][:, 0]
    return ns, np.concatenate(([0.0], np.cumsum(0.5 * np.diff(t) * (w[1:] + w[:-1]))))


def covered(iv: Intervals, stamps_ns: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Intervals lying within the span of another stream's stamps (to be interpolated)."""
    if not len(stamps_ns):
        return np.zeros(len(iv), dtype=bool)
    return np.asarray((iv.start_ns >= stamps_ns[0]) & (iv.end_ns <= stamps_ns[-1]))


def at(
    stamps_ns: NDArray[np.int64], values: NDArray[np.float64], when_ns: NDArray[np.int64]
) -> NDArray[np.float64]:
    """A stream's values interpolated at other stamps (inside its span; see :func:`covered`).

    Times are taken relative to the stream's first stamp, so that float rounding of large
    (wall-clock) stamps does not move them.
    """
    origin = stamps_ns[0]
    x = (stamps_ns - origin).astype(np.float64)
    return np.asarray(
        np.interp((when_ns - origin).astype(np.float64), x, values), dtype=np.float64
    )


def true_increments(iv: Intervals, truth: TopicData) -> tuple[Intervals, NDArray[np.float64]]:
    """The intervals the truth covers, and the true angle swept in each, rad.

    Where an interval runs between two consecutive truth stamps (the same grid) its
    increment is that trapezoid step exactly; otherwise the difference of the truth's
    integrated angle interpolated at its ends (a long cumulative sum rounds, ≈1e-13).
    """
    ns, angle = true_angle(truth)
    inside = iv.select(covered(iv, ns))
    out = at(ns, angle, inside.end_ns) - at(ns, angle, inside.start_ns)
    j = np.minimum(np.searchsorted(ns, inside.start_ns), len(ns) - 2)
    step = (ns[j] == inside.start_ns) & (ns[j + 1] == inside.end_ns)
    t, w = ns * 1e-9, truth['angular_velocity'][:, 0]
    js = j[step]
    out[step] = (t[js + 1] - t[js]) * (w[js + 1] + w[js]) / 2.0
    return inside, out


def overlapping(
    iv: Intervals, start_ns: NDArray[np.int64], end_ns: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """Intervals that overlap any of the spans ``(start_ns[j], end_ns[j]]`` (sorted)."""
    if not len(start_ns):
        return np.zeros(len(iv), dtype=bool)
    # The last span starting before each interval's end, and whether it reaches past its start.
    j = np.searchsorted(start_ns, iv.end_ns, side='left') - 1
    ok = j >= 0
    hit = np.zeros(len(iv), dtype=bool)
    hit[ok] = end_ns[j[ok]] > iv.start_ns[ok]
    return hit
