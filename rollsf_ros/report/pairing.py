"""Two streams compared by stamp: the IMU's sample intervals, and other streams on them.

Every figure that compares two streams is computed on the intervals of `/imu/data` (the
flight's grid), with the other stream interpolated onto their ends: the sensors are
separate electronics, with their own rates, latencies, jitter and lost samples, so equal
stamps or equal counts are never assumed. A figure covers only the intervals that every
stream it uses covers; the callers say over which span that was.

An `/imu/data` sample is the average rate over the interval that ends at its stamp and
began at the previous sample; after a gap (a step above ``GAP_FACTOR`` periods) it still
averages one period only, so the samples lost in the gap are left out, not bridged
(:func:`imu_intervals`: against the truth, which has no gap, that loses nothing).

SINS − GS is different: the GS reference's own errors (the encoder's ±20′ periodic error,
its counts, the gimbal's stamp jitter) are errors of an *angle*, which cancel in a sum of
increments only if the increments join up. Leaving out the increment over a hole keeps
the reference's error at the hole's one end and drops it at the other: a 50 ms hole at
3600 °/s is half a turn, up to 2·20′ = 0.67° added to the difference. So there the IMU
holes are bridged as the lanes bridge them (:func:`bridged_intervals`, the estimator's
:class:`~rollsf_ros.estimation.imu_bridge.ImuBridge`), and the gimbal streams' holes as the
estimator bridges them (:func:`gs_reference`, the rules of
:class:`~rollsf_ros.estimation.alignment.GsAligner`): only what cannot be bridged (a
saturated platform gyro, a hole longer than the estimator's ``max_gap_s``) is left out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag.spill import SPILL_BYTES, mapped_copy, mapped_empty, release_mapped
from rollsf_ros.estimation.gimbal_readings import (
    TWO_PI,
    encoder_turns,
    gyro_sample_interval,
    platform_angle_at,
    platform_angle_steps,
    sins_roll_at,
)
from rollsf_ros.estimation.imu_bridge import ImuBridge, lost_samples
from rollsf_ros.estimation.intervals import GAP_FACTOR
from rollsf_ros.estimation.timebase import BLOCK, steps_above

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import DTypeLike, NDArray

    from rollsf_ros.bag import TopicData


__all__ = [
    'BLOCK',
    'GsReference',
    'Intervals',
    'at',
    'block_maxima',
    'blockwise',
    'bridged_intervals',
    'by_span',
    'covered',
    'cumulative',
    'finite',
    'gs_reference',
    'imu_intervals',
    'long_empty',
    'long_zeros',
    'overlapping',
    'running_sum',
    'true_angle',
    'true_increments',
]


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
        return blockwise(_seconds, self.start_ns)

    @property
    def end(self) -> NDArray[np.float64]:
        """Interval ends, s."""
        return blockwise(_seconds, self.end_ns)

    @property
    def dt(self) -> NDArray[np.float64]:
        """Interval lengths, s."""
        # as the stamps' own difference in s
        return blockwise(lambda a, b: _seconds(b) - _seconds(a), self.start_ns, self.end_ns)

    def __len__(self) -> int:
        return int(self.end_ns.shape[0])

    def select(self, keep: NDArray[np.bool_]) -> Intervals:
        """The intervals where ``keep`` is True (views where they are one run)."""
        where = np.flatnonzero(keep)
        if not len(where) or where[-1] - where[0] + 1 == len(where):
            run = slice(int(where[0]), int(where[-1]) + 1) if len(where) else slice(0, 0)
            return Intervals(self.start_ns[run], self.end_ns[run], self.rate[run],
                             self.after_gap[run], self.missing[run])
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
    release_mapped()
    period = max(int(np.median(steps, overwrite_input=True)), 1)  # ≥ 1 ns: no division by 0
    del steps
    limit = GAP_FACTOR * period * (1.0 - 1e-9)
    # the few steps that can be gaps (the first interval's own step is the period)
    before = steps_above(ns, limit)
    release_mapped()
    where, own = before + 1, ns[before + 1] - ns[before]
    if period > limit:
        where, own = np.concatenate(([0], where)), np.concatenate(([period], own))
    missing = long_zeros(len(ns), np.int64)
    # lost_samples itself on them (its rounding, not a copy of it)
    missing[where] = [lost_samples(s, period) for s in own.tolist()]
    gap = blockwise(lambda m: m > 0, missing, dtype=np.bool_)
    # a sample after a gap averages one period; any other, the step since the one before
    start = long_empty(len(ns), np.int64)
    start[0] = ns[0] - period
    blockwise(lambda t, before, g: np.where(g, t - period, before), ns[1:], ns[:-1], gap[1:],
              out=start[1:])
    return Intervals(start, ns, contiguous(imu['angular_velocity'][:, 0]), gap, missing)


def true_angle(truth: TopicData) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """True roll angle swept since its first sample, (stamps ns, rad), from `/truth/imu`.

    The truth gives instantaneous rates: the angle is their trapezoid integral.
    """
    ns = np.asarray(truth['stamp_ns'], dtype=np.int64)
    w = truth['angular_velocity'][:, 0]
    steps = blockwise(lambda a, b, wa, wb: 0.5 * (_seconds(b) - _seconds(a)) * (wb + wa),
                      ns[:-1], ns[1:], w[:-1], w[1:])
    return ns, running_sum(steps)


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
    (wall-clock) stamps does not move them. Only the knots around ``when_ns`` are read
    (the same pair brackets each stamp, so the same value): a block of stamps costs its
    own span of the stream, not the whole stream (:func:`by_span` for stamps far apart).
    """
    lo, hi = 0, len(stamps_ns)
    if len(when_ns):
        lo = max(int(np.searchsorted(stamps_ns, when_ns.min(), side='right')) - 1, 0)
        hi = min(int(np.searchsorted(stamps_ns, when_ns.max(), side='left')) + 1, hi)
    origin = stamps_ns[0]
    x = (stamps_ns[lo:hi] - origin).astype(np.float64)
    return np.asarray(
        np.interp((when_ns - origin).astype(np.float64), x, values[lo:hi]), dtype=np.float64
    )


def long_empty(n: int | tuple[int, ...], dtype: DTypeLike = np.float64) -> NDArray[Any]:
    """An uninitialised array of n elements (or that shape): mapped when long.

    Mapped from an unlinked temporary file (:mod:`rollsf_ros.bag.spill`).
    """
    shape = (n,) if isinstance(n, int) else n
    kind = np.dtype(dtype)
    if math.prod(shape) * kind.itemsize < SPILL_BYTES:
        return np.empty(shape, kind)
    return mapped_empty(shape, kind)


def long_zeros(n: int, dtype: DTypeLike = np.float64) -> NDArray[Any]:
    """An array of n zeros: mapped when long (a new mapped file reads as zeros)."""
    kind = np.dtype(dtype)
    if n * kind.itemsize < SPILL_BYTES:
        return np.zeros(n, kind)
    return mapped_empty((n,), kind)


def blockwise(
    read: Callable[..., NDArray[Any]], *arrays: NDArray[Any], dtype: DTypeLike = np.float64,
    out: NDArray[Any] | None = None,
) -> NDArray[Any]:
    """``read(*arrays)`` of a reading that is elementwise in its arrays, a block at a time.

    The same values as one call (each value depends on its own elements only); what is
    held meanwhile is a block's temporaries, not a dozen of the flight's length. A long
    result is mapped (:func:`long_empty`), and every mapped array's pages are released
    after each block: what stays resident is one block of each, not the flight.

    Args:
        read: The reading, on equal-length slices of ``arrays``.
        arrays: Its arguments, of one length (rows of 2-D ones: a block holds fewer).
        dtype: The result's element type.
        out: Where to write it instead (of that length).
    """
    n = len(arrays[0])
    result = long_empty(n, dtype) if out is None else out
    # rows of several values (an (n, 4) quaternion): fewer of them, the same bytes a block
    step = max(BLOCK // max(math.prod(a.shape[1:]) for a in (*arrays, result)), 1)
    for a in range(0, n, step):
        result[a : a + step] = read(*(s[a : a + step] for s in arrays))
        release_mapped()
    return result


def block_maxima(values: NDArray[np.float64],
                 reading: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None
                 ) -> NDArray[np.float64]:
    """Each block's largest value (of ``reading`` of the block, if given), NaN ignored.

    Their ``np.nanmax`` is the stream's (NaN: a stream of NaN only), without the
    whole-array copy it makes, nor the whole reading's (``np.abs``: the largest magnitude).
    """
    return np.array([np.fmax.reduce(values[a : a + BLOCK] if reading is None
                                    else reading(values[a : a + BLOCK]))
                     for a in range(0, len(values), BLOCK)] or [np.nan])


def runs(hit: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """The first and the last index of each run of True.

    A run starts at a hit after none and ends at a hit before none: boolean shifts, no
    integer copy of the flags.
    """
    starts = np.flatnonzero(hit & ~np.concatenate(([False], hit[:-1])))
    ends = np.flatnonzero(hit & ~np.concatenate((hit[1:], [False])))
    return starts, ends


def by_span(read: Callable[[NDArray[Any]], NDArray[np.float64]],
            knots_ns: NDArray[Any], when_ns: NDArray[Any]) -> NDArray[np.float64]:
    """``read(when_ns)`` of a reading of a stream, elementwise in the stamps, by parts of it.

    For stamps sparser than the stream's knots (a lane's 100 Hz outputs on the 1 kHz IMU
    intervals): a block of them reaches most of the stream, whose pages it all reads.
    Each part here holds the stamps within ``BLOCK`` knots (in order, the usual case; any
    order gives the same values), and every mapped array is released after it.
    """
    out = long_empty(len(when_ns))
    edges = np.searchsorted(when_ns, knots_ns[BLOCK::BLOCK], side='left')
    start = 0
    for stop in (*edges.tolist(), len(when_ns)):
        if stop > start:
            out[start:stop] = read(when_ns[start:stop])
            release_mapped()
        start = max(start, stop)
    return out


def contiguous(values: NDArray[Any]) -> NDArray[Any]:
    """A copy of a strided column (an (n, 3) field's x): reading it reads only its own pages."""
    return blockwise(lambda v: v, values, dtype=values.dtype)


def cumulative(steps: NDArray[np.float64], *, out: NDArray[np.float64] | None = None
               ) -> NDArray[np.float64]:
    """``np.cumsum(steps)`` a block at a time, to the last bit (a sum is carried in order)."""
    result = long_empty(len(steps)) if out is None else out
    carry = None
    for a in range(0, len(steps), BLOCK):
        block = np.array(steps[a : a + BLOCK], dtype=np.float64)
        if carry is not None:
            block[0] = carry + block[0]
        np.cumsum(block, out=result[a : a + BLOCK])
        carry = result[a + len(block) - 1]
        release_mapped()
    return result


def running_sum(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 and the cumulative sums of ``steps``."""
    out = long_empty(len(steps) + 1)
    out[0] = 0.0
    cumulative(steps, out=out[1:])
    return out


def _seconds(ns: NDArray[np.int64]) -> NDArray[np.float64]:
    """Stamps in s (the same float a stamp of that ns is everywhere)."""
    return np.asarray(ns * 1e-9, dtype=np.float64)


def true_increments(iv: Intervals, truth: TopicData) -> tuple[Intervals, NDArray[np.float64]]:
    """The intervals the truth covers, and the true angle swept in each, rad.

    Where an interval runs between two consecutive truth stamps (the same grid) its
    increment is that trapezoid step exactly; otherwise the difference of the truth's
    integrated angle interpolated at its ends (a long cumulative sum rounds, ≈1e-13).
    """
    ns, angle = true_angle(truth)
    inside = iv.select(covered(iv, ns))
    w = truth['angular_velocity'][:, 0]

    def swept(start_ns: NDArray[np.int64], end_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        out = at(ns, angle, end_ns) - at(ns, angle, start_ns)
        j = np.minimum(np.searchsorted(ns, start_ns), len(ns) - 2)
        step = (ns[j] == start_ns) & (ns[j + 1] == end_ns)
        js = j[step]
        out[step] = (_seconds(ns[js + 1]) - _seconds(ns[js])) * (w[js + 1] + w[js]) / 2.0
        return out

    return inside, blockwise(swept, inside.start_ns, inside.end_ns)


def overlapping(
    start: NDArray[np.int64], end: NDArray[np.int64],
    start_ns: NDArray[np.int64], end_ns: NDArray[np.int64],
) -> NDArray[np.bool_]:
    """Intervals ``(start, end]`` overlapping any span ``(start_ns[j], end_ns[j]]`` (sorted)."""
    if not len(start_ns):
        return np.zeros(len(start), dtype=bool)
    # The last span starting before each interval's end, and whether it reaches past its start.
    j = np.searchsorted(start_ns, end, side='left') - 1
    ok = j >= 0
    hit = np.zeros(len(start), dtype=bool)
    hit[ok] = end_ns[j[ok]] > start[ok]
    return hit


def bridged_intervals(imu: TopicData, max_gap_s: float) -> tuple[Intervals, NDArray[np.bool_]]:
    """The sample intervals of `/imu/data` with its lost samples bridged as the lanes do.

    The samples go through the estimator's :class:`~rollsf_ros.estimation.imu_bridge.ImuBridge`
    (a non-finite rate counts as a lost sample), so the SINS angle summed here is the one
    the lanes integrate, on a grid without holes: each interval starts where the previous
    one ended (the first one a median period long).

    Args:
        imu: `/imu/data`.
        max_gap_s: Longest gap whose bridged samples are trusted (the estimator's).

    Returns:
        The intervals (``after_gap``: in a gap longer than ``max_gap_s``, whose
        reconstructed rates are a guess; ``missing`` all 0), and which were bridged.

    Raises:
        ValueError: Fewer than two finite samples (no period can be known).
    """
    ns = np.asarray(imu['stamp_ns'], dtype=np.int64)
    rate = imu['angular_velocity'][:, 0]
    bridge = ImuBridge(max_gap_s)
    kept, parts = long_empty(len(ns), np.int64), []
    n = 0
    for a in range(0, len(ns), BLOCK):  # the bridge carries its state from block to block
        block = np.asarray(rate[a : a + BLOCK], dtype=np.float64)
        finite = np.isfinite(block)
        stamps = ns[a : a + BLOCK][finite]
        kept[n : n + len(stamps)] = stamps
        n += len(stamps)
        part = bridge.push(stamps, block[finite].reshape(-1, 1))
        # held mapped until joined: the parts are the flight's length together
        parts.append((mapped_copy(part.stamp_ns), mapped_copy(part.samples[:, 0]),
                      part.long_gap, part.bridged))
        release_mapped()
    if n < 2:
        msg = f'{imu.topic}: {n} finite sample(s), no sample period'
        raise ValueError(msg)
    period = int(np.median(np.diff(kept[:n]), overwrite_input=True))
    del kept
    release_mapped()
    end = _joined([p[0] for p in parts], np.int64)
    start = long_empty(len(end), np.int64)
    start[0] = end[0] - period
    start[1:] = end[:-1]
    out = Intervals(start, end, _joined([p[1] for p in parts], np.float64),
                    _joined([p[2] for p in parts], np.bool_), long_zeros(len(end), np.int64))
    return out, _joined([p[3] for p in parts], np.bool_)


def _joined(parts: list[NDArray[Any]], dtype: DTypeLike) -> NDArray[Any]:
    """Blocks of a stream as one array (:func:`long_empty`), each block's pages released."""
    out = long_empty(sum(len(p) for p in parts), dtype)
    n = 0
    for p in parts:
        out[n : n + len(p)] = p
        n += len(p)
        release_mapped()
    return out


@dataclass(frozen=True)
class GsReference:
    """The GS roll reference γ_GS = Φ − θ (METHOD.md Fig. 2), readable at any stamp.

    Built on each gimbal stream's own stamps, read between them as the estimator's
    :class:`~rollsf_ros.estimation.alignment.GsAligner` reads them: Φ, the platform's inertial
    angle, on the platform gyro's
    (:func:`~rollsf_ros.estimation.gimbal_readings.platform_angle_at`);
    d = θ + γ_B, the encoder reading plus the raw SINS roll (which changes slowly: the
    platform is still), on the encoder's, linear between readings, so that the SINS
    carries the encoder angle's fast change and the encoder its level.

    Attributes:
        gyro_ns: Platform gyro stamps, ns.
        gyro_rate: Its rates, rad/s.
        phi: Φ at them, rad.
        gyro_cover: The part of the step before each stamp its sample covers, ns.
        gyro_bad: Per gyro step ``(gyro_ns[j], gyro_ns[j + 1]]``: Φ not known there (a
            saturated sample, or a bridged part longer than ``max_gap_s``).
        enc_ns: Encoder stamps (finite readings), ns.
        level: d = θ + γ_B at them, rad (θ unwrapped against the SINS).
        enc_bad: Per encoder step: a gap longer than ``max_gap_s``.
        sins_ns: Knots of the raw SINS roll γ_B (the interval ends, after the first start).
        sins: γ_B there, rad (0 at the first).
        sins_rate: The SINS rate of the interval ending at each knot, rad/s.
    """

    gyro_ns: NDArray[np.int64]
    gyro_rate: NDArray[np.float64]
    phi: NDArray[np.float64]
    gyro_cover: NDArray[np.int64]
    gyro_bad: NDArray[np.bool_]
    enc_ns: NDArray[np.int64]
    level: NDArray[np.float64]
    enc_bad: NDArray[np.bool_]
    sins_ns: NDArray[np.int64]
    sins: NDArray[np.float64]
    sins_rate: NDArray[np.float64]

    def sins_roll(self, when_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        """γ_B, the raw SINS roll: linear in each interval, extrapolated past its ends.

        A gimbal reading just outside the IMU's span is still placed right (a clamped γ_B
        would put its d up to a sample's 3.6° off and spoil the first interval's GS).
        """
        return sins_roll_at(self.sins_ns, self.sins, self.sins_rate, when_ns)

    def __call__(self, when_ns: NDArray[np.int64]) -> NDArray[np.float64]:
        """γ_GS at the stamps (within both gimbal streams' spans), rad."""
        theta = at(self.enc_ns, self.level, when_ns) - self.sins_roll(when_ns)
        phi = platform_angle_at(self.gyro_ns, self.gyro_rate, self.phi, self.gyro_cover, when_ns)
        return phi - theta

    def valid(self, iv: Intervals) -> NDArray[np.bool_]:
        """Intervals over which the reference is known: inside both spans, no bad step."""
        g_ns, e_ns = self.gyro_ns, self.enc_ns
        bad_gyro = g_ns[:-1][self.gyro_bad], g_ns[1:][self.gyro_bad]
        bad_enc = e_ns[:-1][self.enc_bad], e_ns[1:][self.enc_bad]

        def known(start: NDArray[np.int64], end: NDArray[np.int64]) -> NDArray[np.bool_]:
            ok: NDArray[np.bool_] = ((start >= g_ns[0]) & (end <= g_ns[-1])
                                     & (start >= e_ns[0]) & (end <= e_ns[-1]))
            ok &= ~overlapping(start, end, *bad_gyro)
            ok &= ~overlapping(start, end, *bad_enc)
            return ok

        inside: NDArray[np.bool_] = blockwise(known, iv.start_ns, iv.end_ns, dtype=np.bool_)
        return inside


def gs_reference(
    gyro: TopicData, joint: TopicData, iv: Intervals, limit: float, max_gap_s: float
) -> GsReference | None:
    """The GS reference from `/gimbal/imu` and `/gimbal/joint_states`, guided by the SINS.

    As :class:`~rollsf_ros.estimation.alignment.GsAligner` builds it, with its rules (without
    its calibrated time offset, which a bag does not record): the platform gyro's lost
    samples bridged (:func:`~rollsf_ros.estimation.gimbal_readings.platform_angle_steps`,
    its sample interval :func:`~rollsf_ros.estimation.gimbal_readings.gyro_sample_interval`),
    the encoder
    unwrapped by whole turns against the SINS-predicted change
    (:func:`~rollsf_ros.estimation.gimbal_readings.encoder_turns`). Non-finite readings count as
    lost. What cannot be bridged is marked: a step whose bridged part is longer than
    ``max_gap_s`` (the estimator rejects those too), and a gyro step whose rate is at or
    above the range ``limit`` (the clipped rate misses the platform's motion).

    Args:
        gyro: `/gimbal/imu`.
        joint: `/gimbal/joint_states`.
        iv: The SINS intervals (:func:`bridged_intervals`), which guide the unwrap.
        limit: Platform gyro range, rad/s.
        max_gap_s: Longest gap bridged, s.

    Returns:
        The reference; None with fewer than two finite readings on either stream.
    """
    max_gap_ns = max_gap_s * 1e9
    rate, g_ns = finite(gyro['angular_velocity'][:, 0], gyro['stamp_ns'])
    raw, j_ns = finite(joint['position'], joint['stamp_ns'])
    if len(g_ns) < 2 or len(j_ns) < 2 or not len(iv):
        return None
    h = gyro_sample_interval(g_ns)

    def bad(a: NDArray[np.int64], b: NDArray[np.int64], rate_a: NDArray[np.float64],
            rate_b: NDArray[np.float64]) -> NDArray[np.bool_]:
        step = b - a
        cover = platform_angle_steps(step, rate_a, rate_b, h)[1]
        # a bridged step uses the rate before it too
        return ((np.abs(rate_b) >= limit) | ((step > cover) & (np.abs(rate_a) >= limit))
                | (step - cover > max_gap_ns))

    steps = g_ns[:-1], g_ns[1:], rate[:-1], rate[1:]
    g_bad = blockwise(bad, *steps, dtype=np.bool_)
    phi = running_sum(blockwise(lambda a, b, ra, rb: platform_angle_steps(b - a, ra, rb, h)[0],
                                *steps))
    cover = long_empty(len(g_ns), np.int64)
    cover[0] = 0
    blockwise(lambda a, b, ra, rb: platform_angle_steps(b - a, ra, rb, h)[1], *steps,
              out=cover[1:])
    sins_ns = long_empty(len(iv) + 1, np.int64)
    sins_ns[0], sins_ns[1:] = iv.start_ns[0], iv.end_ns
    sins = running_sum(blockwise(lambda r, a, b: r * (_seconds(b) - _seconds(a)),
                                 iv.rate, iv.start_ns, iv.end_ns))
    sins_rate = long_empty(len(iv) + 1)
    sins_rate[0], sins_rate[1:] = iv.rate[0], iv.rate
    gamma = blockwise(lambda t: sins_roll_at(sins_ns, sins, sins_rate, t), j_ns)
    turns = long_empty(len(j_ns))
    turns[0] = 0.0
    carry = 0.0
    for a in range(0, len(j_ns) - 1, BLOCK):  # whole turns: their sums are exact
        s = slice(a, a + BLOCK + 1)
        block = encoder_turns(np.diff(raw[s]), np.diff(gamma[s]), carry)
        turns[a + 1 : a + 1 + len(block)] = block
        carry = float(block[-1])
        release_mapped()
    level = blockwise(lambda r, n, g: (r - TWO_PI * n) + g, raw, turns, gamma)
    del turns, gamma
    enc_bad = blockwise(lambda a, b: b - a > max_gap_ns, j_ns[:-1], j_ns[1:], dtype=np.bool_)
    return GsReference(g_ns, rate, phi, cover, g_bad, j_ns, level, enc_bad, sins_ns, sins,
                       sins_rate)


def finite(values: NDArray[np.float64], *alongside: NDArray[Any]
           ) -> tuple[NDArray[Any], ...]:
    """A stream's finite values, and the entries of ``alongside`` at them, in order.

    Gathered a block at a time into mapped arrays (a reading lost is NaN): no mask or
    copy the stream's length.

    Returns:
        The finite values, then each of ``alongside`` where they are finite.
    """
    outs = [long_empty(len(values)), *(long_empty(len(v), v.dtype) for v in alongside)]
    n = 0
    for a in range(0, len(values), BLOCK):
        block = np.asarray(values[a : a + BLOCK], dtype=np.float64)
        keep = np.isfinite(block)
        m = int(np.count_nonzero(keep))
        outs[0][n : n + m] = block[keep]
        for out, v in zip(outs[1:], alongside, strict=True):
            out[n : n + m] = v[a : a + BLOCK][keep]
        n += m
        release_mapped()
    return tuple(out[:n] for out in outs)
