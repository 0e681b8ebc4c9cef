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

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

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

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData


__all__ = [
    'BLOCK',
    'GsReference',
    'Intervals',
    'at',
    'blockwise',
    'bridged_intervals',
    'covered',
    'gs_reference',
    'imu_intervals',
    'overlapping',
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
    period = max(int(np.median(steps)), 1)  # ≥ 1 ns: mostly repeated stamps, no division by 0
    own = np.concatenate(([period], steps))
    missing = np.zeros(len(own), dtype=np.int64)
    # lost_samples itself on the few steps that can be gaps (its rounding, not a copy of it)
    where = np.flatnonzero(own > GAP_FACTOR * period * (1.0 - 1e-9))
    missing[where] = [lost_samples(s, period) for s in own[where].tolist()]
    gap = missing > 0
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


BLOCK = 1 << 18
"""Stamps read at once by :func:`blockwise`: 2 MB per temporary, however long the flight."""


def blockwise(
    read: Callable[..., NDArray[np.float64]], *stamps_ns: NDArray[np.int64]
) -> NDArray[np.float64]:
    """``read(*stamps_ns)`` of a reading that is elementwise in the stamps, a block at a time.

    The same values as one call (each value depends on its own stamps only); what is held
    meanwhile is a block's temporaries, not a dozen of the flight's length.
    """
    n = len(stamps_ns[0])
    out = np.empty(n)
    for a in range(0, n, BLOCK):
        out[a : a + BLOCK] = read(*(s[a : a + BLOCK] for s in stamps_ns))
    return out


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
    rate = np.asarray(imu['angular_velocity'][:, 0], dtype=np.float64)
    finite = np.isfinite(rate)
    if np.count_nonzero(finite) < 2:
        msg = f'{imu.topic}: {np.count_nonzero(finite)} finite sample(s), no sample period'
        raise ValueError(msg)
    out = ImuBridge(max_gap_s).push(ns[finite], rate[finite].reshape(-1, 1))
    end = out.stamp_ns
    period = int(np.median(np.diff(ns[finite])))
    start = np.concatenate(([end[0] - period], end[:-1]))
    none = np.zeros(len(end), dtype=np.int64)
    return Intervals(start, end, out.samples[:, 0], out.long_gap, none), out.bridged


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
        ok = covered(iv, self.gyro_ns) & covered(iv, self.enc_ns)
        ok &= ~overlapping(iv, self.gyro_ns[:-1][self.gyro_bad], self.gyro_ns[1:][self.gyro_bad])
        ok &= ~overlapping(iv, self.enc_ns[:-1][self.enc_bad], self.enc_ns[1:][self.enc_bad])
        return np.asarray(ok)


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
    rate = np.asarray(gyro['angular_velocity'][:, 0], dtype=np.float64)
    keep = np.isfinite(rate)
    g_ns, rate = np.asarray(gyro['stamp_ns'], dtype=np.int64)[keep], rate[keep]
    position = np.asarray(joint['position'], dtype=np.float64)
    keep = np.isfinite(position)
    j_ns, raw = np.asarray(joint['stamp_ns'], dtype=np.int64)[keep], position[keep]
    if len(g_ns) < 2 or len(j_ns) < 2 or not len(iv):
        return None
    g_step = np.diff(g_ns)
    inc, cover = platform_angle_steps(g_step, rate[:-1], rate[1:], gyro_sample_interval(g_ns))
    saturated = np.abs(rate) >= limit
    # a bridged step uses the rate before it too
    g_bad = saturated[1:] | ((g_step > cover) & saturated[:-1]) | (g_step - cover > max_gap_ns)
    sins_ns = np.concatenate((iv.start_ns[:1], iv.end_ns))
    sins = _running_sum(iv.rate * iv.dt)
    sins_rate = np.concatenate((iv.rate[:1], iv.rate))
    gamma = blockwise(lambda t: sins_roll_at(sins_ns, sins, sins_rate, t), j_ns)
    turns = np.concatenate(([0.0], encoder_turns(np.diff(raw), np.diff(gamma))))
    level = raw - TWO_PI * turns
    level += gamma
    return GsReference(
        g_ns, rate, _running_sum(inc), np.concatenate(([0], cover)),
        g_bad, j_ns, level, np.diff(j_ns) > max_gap_ns, sins_ns, sins,
        sins_rate,
    )


def _running_sum(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """0 and the cumulative sums of ``steps`` (one array, no copy of them)."""
    out = np.empty(len(steps) + 1)
    out[0] = 0.0
    np.cumsum(steps, out=out[1:])
    return out
