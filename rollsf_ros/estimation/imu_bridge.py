"""The SINS IMU's stream on a grid without holes, its samples as interval averages.

Both streaming (fed in batches of any size they give the same samples as one call over
the whole record):

- :class:`ImuBridge` fills lost IMU samples on the IMU's own grid, interpolating every
  channel linearly between the samples either side, so that an integrator keeps the angle
  swept while samples were missing (a lost sample at 3600 °/s and 1 kHz is 3.6° of roll).
- :class:`IntervalAverage` turns instantaneous samples into averages over their intervals.

The stamp rules (:func:`lost_samples`, :func:`advancing`) are shared with the GS aligner
(:mod:`rollsf_ros.estimation.alignment`) and the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.estimation.intervals import GAP_FACTOR

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def lost_samples(step_ns: int, dt_ns: int) -> int:
    """Samples lost in a stamp step of a stream sampled every ``dt_ns``.

    A step longer than ``GAP_FACTOR`` intervals holds ``round(step/dt) − 1`` lost samples
    (at least one); a shorter one none (stamp jitter).
    """
    return max(round(step_ns / dt_ns) - 1, 1) if step_ns > GAP_FACTOR * dt_ns else 0

def advancing(stamp_ns: IntArray, floor: int | None) -> NDArray[np.bool_]:
    """Which stamps advance past ``floor`` and every stamp before them (the rest: dropped)."""
    t = np.asarray(stamp_ns, dtype=np.int64)
    if t.size == 0:
        return np.zeros(0, dtype=np.bool_)
    low = np.iinfo(np.int64).min if floor is None else floor
    before = np.maximum.accumulate(np.concatenate(([low], t[:-1])))
    return np.asarray(t > before)


@dataclass(frozen=True)
class BridgedImu:
    """IMU samples on a grid without holes.

    Attributes:
        stamp_ns: Stamps, ns (received and reconstructed).
        samples: Rates and specific forces, (n, 6): ω_x, ω_y, ω_z, f_x, f_y, f_z.
        bridged: Whether a sample was reconstructed.
        long_gap: Whether it lies in a gap longer than the bridge limit.
    """

    stamp_ns: IntArray
    samples: FloatArray
    bridged: NDArray[np.bool_]
    long_gap: NDArray[np.bool_]


class ImuBridge:
    """Fills lost IMU samples by interpolation on the IMU's sample interval.

    The sample interval is the stamp step between the first two samples. A step longer
    than ``GAP_FACTOR`` intervals holds ``round(step/dt) − 1`` lost samples; each is
    stamped evenly across the step and given the roll rate interpolated linearly between
    the samples either side, so that the roll swept over the gap is the trapezoid of the
    two measured rates (exact for a rate that changes linearly). For six channels (rates
    and specific forces) the transverse pairs (y, z) are interpolated in the frame that
    rolls with the body: each neighbour's vector is turned by the roll swept to the lost
    instant, then the two are blended, so a vector fixed in space while the body spins
    (gravity at 3600 °/s turns 3.6° per sample) is bridged exactly, not along its chord.

    Args:
        max_bridge_s: Longest gap whose reconstructed samples are trusted for estimation,
            s (longer ones are still bridged, and flagged ``long_gap``).
    """

    def __init__(self, max_bridge_s: float) -> None:
        self.max_bridge_ns = round(max_bridge_s * 1e9) if math.isfinite(max_bridge_s) else 2**62
        self.dt_ns: int | None = None
        self._last: tuple[int, FloatArray | tuple[float, ...]] | None = None
        self.gaps = 0
        self.bridged = 0
        self.long_gaps = 0
        self.backwards = 0

    def follow(self, stamp_ns: int, sample: tuple[float, ...]) -> None:
        """Take a sample known to follow the last one on the grid (no hole: nothing to fill).

        What :meth:`push` does for such a sample, without its arrays: for a caller's fast
        path (one sample a message).
        """
        self._last = (stamp_ns, sample)  # made an array only if a gap follows

    def push(self, stamp_ns: IntArray, samples: FloatArray) -> BridgedImu:
        """Feed samples in stamp order; return them with the holes filled.

        Args:
            stamp_ns: Stamps, ns; one that does not advance is dropped (and counted).
            samples: One row per stamp, any number of channels.
        """
        rows = np.asarray(samples, dtype=np.float64)
        width = rows.shape[1] if rows.ndim == 2 else 1
        rows = rows.reshape(-1, width)
        stamps = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        if stamps.size != rows.shape[0]:
            msg = f'{stamps.size} stamps for {rows.shape[0]} samples'
            raise ValueError(msg)
        # whole arrays: a stamp that does not pass every earlier one is dropped
        last = self._last
        keep = advancing(stamps, None if last is None else last[0])
        self.backwards += int(keep.size - np.count_nonzero(keep))
        t, rows = stamps[keep], rows[keep]
        empty = np.zeros(0, dtype=np.bool_)
        if t.size == 0:
            return BridgedImu(t, rows, empty, empty)
        prev = np.concatenate(([last[0]], t[:-1])) if last is not None else t[:-1]
        steps = t[-prev.size:] - prev if prev.size else np.zeros(0, dtype=np.int64)
        first = t.size - steps.size  # 1 when no sample came before: the first has no step
        if self.dt_ns is None and steps.size:
            self.dt_ns = int(steps[0])
            steps = steps[1:]
            first += 1
        self._last = (int(t[-1]), rows[-1])
        dt = self.dt_ns
        gaps = (np.flatnonzero(steps > GAP_FACTOR * dt) if dt is not None and steps.size
                else np.zeros(0, dtype=np.int64))
        if gaps.size == 0:
            no = np.zeros(t.size, dtype=np.bool_)
            return BridgedImu(t, rows, no, no.copy())
        return self._bridge(t, rows, gaps + first, last)

    def _bridge(self, t: IntArray, rows: FloatArray, gaps: IntArray,
                last: tuple[int, FloatArray | tuple[float, ...]] | None) -> BridgedImu:
        """The samples with the lost ones before each sample ``gaps`` indexes filled in."""
        dt = self.dt_ns or 1
        long_kept = np.zeros(t.size, dtype=np.bool_)  # a sample that closes a long gap
        fills: list[tuple[int, IntArray, FloatArray, bool]] = []
        for k in gaps.tolist():
            if k == 0:  # the first sample closes a gap after the last one of a batch before
                assert last is not None  # k = 0 has a step only after an earlier batch
                before = (last[0], np.asarray(last[1], dtype=np.float64))
            else:
                before = (int(t[k - 1]), rows[k - 1])
            step = int(t[k]) - before[0]
            lost = lost_samples(step, dt)
            long = step - dt > self.max_bridge_ns
            self.gaps += 1
            self.bridged += lost
            self.long_gaps += int(long)
            long_kept[k] = long
            w = [i / (lost + 1) for i in range(1, lost + 1)]
            fills.append((k, np.asarray([before[0] + round(step * wi) for wi in w],
                                        dtype=np.int64),
                          np.asarray([_bridged_row(before[1], rows[k], wi, step * 1e-9)
                                      for wi in w]).reshape(lost, rows.shape[1]), long))
        out_t: list[IntArray] = []
        out_s: list[FloatArray] = []
        out_b: list[NDArray[np.bool_]] = []
        out_l: list[NDArray[np.bool_]] = []
        done = 0
        for k, ft, fs, long in fills:
            out_t += [t[done:k], ft]
            out_s += [rows[done:k], fs]
            out_b += [np.zeros(k - done, dtype=np.bool_), np.ones(ft.size, dtype=np.bool_)]
            out_l += [long_kept[done:k], np.full(ft.size, long)]
            done = k
        out_t.append(t[done:])
        out_s.append(rows[done:])
        out_b.append(np.zeros(t.size - done, dtype=np.bool_))
        out_l.append(long_kept[done:])
        return BridgedImu(stamp_ns=np.concatenate(out_t), samples=np.concatenate(out_s),
                          bridged=np.concatenate(out_b), long_gap=np.concatenate(out_l))


class IntervalAverage:
    """Instantaneous IMU samples on a grid without holes, as averages over their intervals.

    A driver's /imu/data often carries the filtered rate at the stamp, not the average
    over the sample interval (pyins's ``rate`` sensors against ``increment`` ones). The
    strapdown and the estimators integrate increments: the trapezoid of the two samples
    that bound each interval, ``(x_{k−1} + x_k)/2``, second-order accurate (the first
    sample, with nothing before it, stands for its own interval).
    """

    def __init__(self) -> None:
        self._last: FloatArray | None = None

    def push(self, samples: FloatArray) -> FloatArray:
        """Averages of the intervals ending at these samples (rows in stamp order)."""
        rows = np.asarray(samples, dtype=np.float64)
        if rows.shape[0] == 0:
            return rows.copy()
        before = np.concatenate(((rows[:1] if self._last is None else self._last[None]),
                                 rows[:-1]))
        self._last = rows[-1].copy()
        out: FloatArray = 0.5 * (before + rows)
        return out


def _bridged_row(before: FloatArray, after: FloatArray, w: float, step_s: float) -> FloatArray:
    """A lost sample at fraction w of a step between two samples (see :class:`ImuBridge`)."""
    row = before + (after - before) * w
    if row.size == 6:
        rate = 0.5 * (before[0] + after[0])
        for y in (1, 4):
            z = y + 1
            for src, angle, weight in ((before, rate * step_s * w, 1.0 - w),
                                       (after, -rate * step_s * (1.0 - w), w)):
                c, s = math.cos(angle), math.sin(angle)
                if src is before:
                    row[y] = row[z] = 0.0
                row[y] += weight * (c * src[y] + s * src[z])
                row[z] += weight * (-s * src[y] + c * src[z])
    return row
