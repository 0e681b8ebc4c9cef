"""The gyrostabilizer (GS) roll reference and the paper's scale-factor estimator.

Theory, conventions and references: docs/models.md, "The paper's estimator".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numba
import numpy as np

from rollsf_ros.estimation import intervals as iv
from rollsf_ros.estimation.intervals import GAP, LOW_RATE, NONFINITE, REASONS, sample_arrays

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike, NDArray

    from rollsf_ros.estimation.alignment import AlignedSamples

Method = Literal['paper', 'paper_exact']
METHODS: tuple[Method, ...] = ('paper', 'paper_exact')
"""Correction formulas of the paper's estimator: K = 1 − Δ1 (eq. 3) or 1/(1 + Δ1)."""

DEFAULT_MIN_SWEPT_ANGLE = 10.0 * 2.0 * math.pi
"""Smallest |∫ω_x dt| over an interval that is estimated from, rad (10 turns).

Why ten: docs/models.md, "The paper's estimator".
"""


def gs_roll(
    residual_rate: ArrayLike, encoder_angle: ArrayLike, dt: float, *, unwrap: bool = True
) -> NDArray[np.float64]:
    """Body roll angle measured by the gyrostabilizer (paper's Fig. 2).

    ``γ_GS[k] = Σ_{j≤k} residual_rate[j]·dt − encoder_angle[k]``: the platform's inertial
    angle (integrated null-gyro residual rate) minus the platform angle relative to the
    body. Row 0 of ``residual_rate`` is the empty interval (zero by the sample convention),
    so ``γ_GS[0] = −encoder_angle[0]``.

    Args:
        residual_rate: Platform MEMS gyro rate about the roll axis, rad/s, (N+1,); row k is
            the average over ``(t[k-1], t[k]]``.
        encoder_angle: Platform angle relative to the body, rad, (N+1,), sampled at t[k].
        dt: Sample period, s.
        unwrap: Unwrap a wrapped (modulo 2π) encoder reading first. Harmless for an already
            continuous reading as long as it moves less than π per sample (5.4° per sample
            at 5400 °/s and 1 kHz).

    Returns:
        γ_GS, rad, (N+1,), continuous. A NaN reading makes the rest NaN when unwrapping
        (the streaming estimator instead rejects the intervals around it).

    Raises:
        ValueError: Shapes differ or dt is not a positive finite number.
    """
    rate = np.asarray(residual_rate, dtype=np.float64)
    enc = np.asarray(encoder_angle, dtype=np.float64)
    if rate.ndim != 1 or rate.shape != enc.shape:
        msg = f'residual_rate and encoder_angle must be 1-D of equal length, got {rate.shape}'
        msg += f' and {enc.shape}'
        raise ValueError(msg)
    _check_dt(dt)
    if unwrap:
        enc = _unwrap(enc)
    return np.cumsum(rate * dt) - enc


@dataclass(frozen=True)
class IntervalEstimate:
    """One correction interval ``(t_start, t_end]`` of the paper's method.

    Angles in rad. ``correction`` is the K in force for the samples after ``t_end`` (the
    previous K when the interval is rejected; 1 before any accepted estimate).

    Attributes:
        index: Interval number i (1 for the first; a gap may skip numbers).
        t_start: Stamp of the last sample of the previous interval, s.
        t_end: Stamp of the interval's last sample, s.
        samples: Samples accumulated in the interval.
        sins_increment: Raw SINS roll increment ∫ω_x dt, rad.
        gs_increment: GS roll increment γ_GS(t_end) − γ_GS(t_start), rad.
        roll_difference: Δγ_i = sins_increment − gs_increment, rad (eq. 1 on increments).
        sf_error: Δ1,i (eq. 2; the two methods: docs/models.md). Computed for
            rejected intervals too, for diagnostics (NaN when its denominator is 0).
        correction: K in force from t_end on.
        accepted: Whether this interval's estimate set K.
        reason: Why it was rejected ('' when accepted): one of ``REASONS``.
        bias: Roll-gyro bias in force from t_end on, rad/s, subtracted after scaling
            (the lane integrates ``K·ω_x − bias``); 0 for the paper's method.
        roll_correction: Roll angle an aided lane adds after its sample at t_end, rad
            (:meth:`~rollsf_ros.models.strapdown.Strapdown.aid_roll`); 0 when not aiding.
    """

    index: int
    t_start: float
    t_end: float
    samples: int
    sins_increment: float
    gs_increment: float
    roll_difference: float
    sf_error: float
    correction: float
    accepted: bool
    reason: str
    bias: float = 0.0
    roll_correction: float = 0.0


class RollScaleEstimator(Protocol):
    """What a lane needs from an estimator: :class:`PaperEstimator`, the Kalman filters.

    A least-squares fit over every sample of the interval or a Kalman filter over roll
    error, SF error, GS bias and encoder harmonics fits the same shape: fed the aligned
    samples in stamp order in batches of any size, it returns the intervals it has closed
    and holds the K in force. An interval's ``bias`` and ``roll_correction`` (0 for the
    paper's method) go with its K (:mod:`rollsf_ros.estimation.filters`).
    """

    @property
    def correction(self) -> float:
        """K in force for the next sample."""
        ...

    def update(self, samples: AlignedSamples, t0_ns: int) -> list[IntervalEstimate]:
        """Feed samples on the IMU's stamps (the aligner's); return the intervals they close.

        Args:
            samples: The next aligned samples, in stamp order.
            t0_ns: The stamp the estimator's times count from (the flight's first
                aligned sample's).
        """
        ...


@numba.njit(cache=True)
def _interval_kernel(
    t: NDArray[np.float64],
    rate: NDArray[np.float64],
    residual: NDArray[np.float64],
    enc: NDArray[np.float64],
    bits: NDArray[np.int64],
    dt: float,
    period: float,
    state: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
) -> int:  # pragma: no cover - compiled
    """Accumulate samples into intervals; write each closed one to out; return the count.

    Sequential over samples with all state in ``state`` (the
    :mod:`~rollsf_ros.estimation.intervals` slots), so feeding the data in chunks gives
    bit-for-bit the same sums as one call. out_f rows:
    t_start, t_end, sins, gs; out_i rows: index, samples, reason bits.
    """
    m = 0
    for k in range(t.shape[0]):
        tk = t[k]
        if state[iv.S_STARTED] == 0.0:
            iv.start(state, tk, enc[k])
            continue
        if not iv.admit(state, tk):
            continue
        gap, j, reasons = iv.locate(state, tk, dt, period)
        if j > state[iv.S_CUR]:
            m = iv.close(state, out_f, out_i, m, state[iv.S_TPREV], reasons, j)
            reasons = GAP if gap else 0
        reasons |= iv.take(state, tk, rate[k], residual[k], dt)
        reasons |= iv.unwrap_encoder(state, enc[k])
        reasons |= bits[k]
        state[iv.S_REASONS] = float(reasons)
        if tk >= iv.boundary(state, dt, period):
            m = iv.close(state, out_f, out_i, m, tk, reasons, state[iv.S_CUR] + 1.0)
            state[iv.S_REASONS] = 0.0
    return m


class PaperEstimator:
    """The paper's periodic SF estimator (Fig. 1, eqs. 1-3), fed samples as they come.

    Interval boundaries are ``t_i = t_0 + i·period_s`` from the first sample's stamp t_0;
    interval i holds the samples in ``(t_{i-1}, t_i]`` (a sample within dt/2 of t_i closes
    it). An interval is rejected, and K held at its previous value, when any of its samples
    is flagged (gimbal MEMS or IMU gyro saturation, given or detected from the range
    limits), a stamp step exceeds 1.5 dt ('gap'), a value or stamp is NaN/Inf
    ('nonfinite'), a stamp does not advance ('stamp_backwards': the sample is skipped and
    counted, as the node must survive a misordered stream), or its swept angle
    |∫ω_x dt| is below ``min_swept_angle`` ('low_rate'). An incomplete last interval
    produces nothing.

    Feeding the samples in chunks of any size gives exactly the same estimates as one call.

    Args:
        period_s: Correction period Δt, s.
        method: ``'paper'`` (K = 1 − Δ1,i, Δ1,i = Δγ/∫ω_x dt, faithful) or ``'paper_exact'``
            (Δ1,i = Δγ/ΔGS, K = 1/(1 + Δ1,i)); see docs/models.md.
        dt: Sample period of the rate samples, s: ``rate[k]·dt`` is an increment.
        min_swept_angle: See ``DEFAULT_MIN_SWEPT_ANGLE``, rad.
        roll_rate_limit: Roll-gyro range, rad/s: |roll_rate| at or above it is an IMU
            saturation (None: only the given imu_flags count).
        residual_rate_limit: Platform MEMS range, rad/s (300 °/s for the GYPRO4300):
            |residual_rate| at or above it is a gimbal saturation (None: only given flags).

    Raises:
        ValueError: A parameter out of range.
    """

    def __init__(
        self,
        period_s: float,
        method: Method = 'paper',
        *,
        dt: float,
        min_swept_angle: float = DEFAULT_MIN_SWEPT_ANGLE,
        roll_rate_limit: float | None = None,
        residual_rate_limit: float | None = None,
    ) -> None:
        if not (math.isfinite(period_s) and period_s > 0.0):
            msg = f'period_s must be a finite number > 0, got {period_s}'
            raise ValueError(msg)
        if method not in METHODS:
            msg = f'method must be one of {METHODS}, got {method!r}'
            raise ValueError(msg)
        _check_dt(dt)
        if period_s < 2.0 * dt:
            msg = f'period_s must be at least 2 samples (2·dt = {2.0 * dt}), got {period_s}'
            raise ValueError(msg)
        if not (math.isfinite(min_swept_angle) and min_swept_angle >= 0.0):
            msg = f'min_swept_angle must be a finite number >= 0, got {min_swept_angle}'
            raise ValueError(msg)
        for name, limit in (
            ('roll_rate_limit', roll_rate_limit),
            ('residual_rate_limit', residual_rate_limit),
        ):
            if limit is not None and not (math.isfinite(limit) and limit > 0.0):
                msg = f'{name} must be None or a finite number > 0, got {limit}'
                raise ValueError(msg)
        self.period_s = float(period_s)
        self.method: Method = method
        self.dt = float(dt)
        self.min_swept_angle = float(min_swept_angle)
        self.roll_rate_limit = roll_rate_limit
        self.residual_rate_limit = residual_rate_limit
        self._state = np.zeros(iv.S_SIZE)
        self._k = 1.0
        self._received = 0
        self._intervals = 0
        self._rejected = 0

    def update(self, samples: AlignedSamples, t0_ns: int) -> list[IntervalEstimate]:
        """Feed samples on the IMU's stamps: :meth:`RollScaleEstimator.update`."""
        return self.update_arrays(samples.seconds_since(t0_ns), samples.roll_rate,
                                  samples.residual_rate, samples.encoder_angle,
                                  samples.saturated, gaps=samples.in_gap)

    @property
    def correction(self) -> float:
        """K in force for the next sample (1 before the first accepted estimate)."""
        return self._k

    @property
    def counters(self) -> dict[str, int]:
        """What the estimator has seen, for diagnostics.

        Samples received; skipped because the stamp did not advance, or because the stamp
        (or, for the very first sample, the encoder reading) was not finite; stamp gaps;
        intervals closed and rejected.
        """
        s = self._state
        return {
            'samples': self._received,
            **iv.skip_counters(s),
            'intervals': self._intervals,
            'rejected': self._rejected,
        }

    def update_arrays(
        self,
        t: ArrayLike,
        roll_rate: ArrayLike,
        residual_rate: ArrayLike,
        encoder_angle: ArrayLike,
        flags: ArrayLike | None = None,
        imu_flags: ArrayLike | None = None,
        *,
        gaps: ArrayLike | None = None,
    ) -> list[IntervalEstimate]:
        """Feed samples in stamp order; return the intervals they complete.

        Args:
            t: Stamps, s, (n,).
            roll_rate: Raw SINS roll-gyro rate, rad/s, (n,), average over the sample period
                ending at t.
            residual_rate: Platform MEMS gyro rate, rad/s, (n,), same convention.
            encoder_angle: Platform angle relative to the body at t, rad, (n,); continuous
                or wrapped modulo 2π.
            flags: Gimbal MEMS saturation flags, bool (n,), or None.
            imu_flags: IMU roll-gyro saturation flags, bool (n,), or None.
            gaps: Samples in a gap too long to bridge (no GS reference), bool (n,), or None.

        Returns:
            The intervals closed by these samples, in order.

        Raises:
            ValueError: The arrays are not 1-D of one length.
        """
        ts, rate, residual, enc, bits = sample_arrays(
            t, roll_rate, residual_rate, encoder_angle, flags, imu_flags,
            residual_rate_limit=self.residual_rate_limit, roll_rate_limit=self.roll_rate_limit,
            gaps=gaps)
        n = ts.shape[0]
        out_f = np.empty((2 * n, 4))
        out_i = np.empty((2 * n, 3), dtype=np.int64)
        m = _interval_kernel(
            ts, rate, residual, enc, bits, self.dt, self.period_s, self._state, out_f, out_i
        )
        self._received += n
        return [self._close(out_f[r], out_i[r]) for r in range(m)]

    def _close(self, f: NDArray[np.float64], i: NDArray[np.int64]) -> IntervalEstimate:
        """Turn a closed interval's sums into an estimate and update K (eqs. 1-3)."""
        t_start, t_end, sins, gs = (float(v) for v in f)
        reasons = int(i[2])
        roll_difference = sins - gs  # eq. (1), on the interval's increments
        ref = sins if self.method == 'paper' else gs
        sf_error = roll_difference / ref if ref != 0.0 else math.nan  # eq. (2)
        if not (abs(sins) >= self.min_swept_angle):
            reasons |= LOW_RATE
        elif not math.isfinite(sf_error):
            reasons |= NONFINITE
        accepted = reasons == 0
        if accepted:
            # eq. (3): K for the next interval's samples.
            self._k = 1.0 - sf_error if self.method == 'paper' else 1.0 / (1.0 + sf_error)
        else:
            self._rejected += 1
        self._intervals += 1
        reason = next((name for bit, name in REASONS if reasons & bit), '')
        return IntervalEstimate(
            index=int(i[0]),
            t_start=t_start,
            t_end=t_end,
            samples=int(i[1]),
            sins_increment=sins,
            gs_increment=gs,
            roll_difference=roll_difference,
            sf_error=sf_error,
            correction=self._k,
            accepted=accepted,
            reason=reason,
        )


def paper_estimates(
    t: ArrayLike,
    roll_rate: ArrayLike,
    residual_rate: ArrayLike,
    encoder_angle: ArrayLike,
    period_s: float,
    method: Method = 'paper',
    flags: ArrayLike | None = None,
    *,
    imu_flags: ArrayLike | None = None,
    dt: float | None = None,
    min_swept_angle: float = DEFAULT_MIN_SWEPT_ANGLE,
    roll_rate_limit: float | None = None,
    residual_rate_limit: float | None = None,
) -> list[IntervalEstimate]:
    """The paper's estimates over a whole record: ``PaperEstimator`` + one ``update``.

    Args:
        t: Stamps, s, (N+1,).
        roll_rate: Raw SINS roll-gyro rate, rad/s, (N+1,).
        residual_rate: Platform MEMS gyro rate, rad/s, (N+1,).
        encoder_angle: Platform angle relative to the body, rad, (N+1,).
        period_s: Correction period Δt, s.
        method: ``'paper'`` or ``'paper_exact'``.
        flags: Gimbal MEMS saturation flags, bool (N+1,), or None.
        imu_flags: IMU roll-gyro saturation flags, bool (N+1,), or None.
        dt: Sample period, s; None: the median stamp step.
        min_swept_angle: Smallest |∫ω_x dt| estimated from, rad.
        roll_rate_limit: Roll-gyro range for saturation detection, rad/s, or None.
        residual_rate_limit: Platform MEMS range for saturation detection, rad/s, or None.

    Returns:
        Every completed interval, in order.

    Raises:
        ValueError: Bad shapes or parameters, or dt None with fewer than 2 finite stamps.
    """
    if dt is None:
        dt = iv.sample_period(t)
    est = PaperEstimator(
        period_s,
        method,
        dt=dt,
        min_swept_angle=min_swept_angle,
        roll_rate_limit=roll_rate_limit,
        residual_rate_limit=residual_rate_limit,
    )
    return est.update_arrays(t, roll_rate, residual_rate, encoder_angle, flags, imu_flags)


def correction_schedule(
    t: ArrayLike, estimates: Sequence[IntervalEstimate]
) -> NDArray[np.float64]:
    """K in force at each sample, for a strapdown's per-sample roll scale (eq. 3).

    K = 1 up to and including the end of the first interval; a sample stamped in
    ``(t_end_i, t_end_{i+1}]`` gets interval i's ``correction`` (which for a rejected
    interval is the K held from before).

    Args:
        t: Sample stamps, s, (n,).
        estimates: Closed intervals in order, e.g. from ``paper_estimates``.

    Returns:
        K per sample, (n,).
    """
    ts = np.asarray(t, dtype=np.float64)
    ends = np.array([e.t_end for e in estimates], dtype=np.float64)
    ks = np.concatenate(([1.0], [e.correction for e in estimates]))
    return ks[np.searchsorted(ends, ts, side='left')]


def _check_dt(dt: float) -> None:
    if not (math.isfinite(dt) and dt > 0.0):
        msg = f'dt must be a finite number > 0, got {dt}'
        raise ValueError(msg)


def _unwrap(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """Continuous angle from a reading wrapped modulo 2π (same rule as the kernel)."""
    if angle.size < 2:
        return angle.copy()
    turns = np.floor(np.diff(angle) / (2.0 * np.pi) + 0.5)
    return angle - 2.0 * np.pi * np.concatenate(([0.0], np.cumsum(turns)))
