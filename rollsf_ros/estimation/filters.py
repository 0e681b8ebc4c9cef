"""The Kalman roll estimator: the filter kernel fed as a stream, its intervals as estimates.

:class:`KalmanRollEstimator` runs :mod:`~rollsf_ros.estimation.filter_kernel` over the samples
it is fed, turns each closed interval's state and covariance into K, bias and roll
correction (:class:`FilterEstimate`) and gates them. The model and its behaviour:
docs/models.md, "The Kalman filter".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from rollsf_ros.estimation import filter_kernel as fk
from rollsf_ros.estimation import intervals as iv
from rollsf_ros.estimation.estimators import IntervalEstimate
from rollsf_ros.estimation.filter_config import (
    X_BIAS,
    X_DRIFT,
    X_ENC,
    X_ROLL,
    X_SF,
    X_TIME,
    state_names,
)
from rollsf_ros.estimation.filter_estimate import (
    SEPARABLE_CORRELATION,
    EffectiveSf,
    FilterEstimate,
    clock_states,
    effective_sf,
)
from rollsf_ros.estimation.intervals import LOW_RATE, NONFINITE, REASONS, sample_arrays
from rollsf_ros.models.units import DEG, PPM

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from rollsf_ros.estimation.alignment import AlignedSamples
    from rollsf_ros.estimation.filter_config import RollFilterConfig

BATCH_INTERVALS = 64
"""Intervals filtered in one kernel call at most (:meth:`KalmanRollEstimator._run_batch`)."""
MAX_INFLATION = 100.0
"""Largest inflation decided at one interval's end."""

_UNCERTAIN = 64
FILTER_REASONS: tuple[tuple[int, str], ...] = (*REASONS, (_UNCERTAIN, 'uncertain'))
"""The paper's rejection reasons plus 'uncertain' (covariance above the gates)."""


_Row = tuple['NDArray[np.float64]', 'NDArray[np.int64]', 'NDArray[np.float64]',
             'NDArray[np.float64]']
"""A closed interval as the kernel writes it: its out_f, out_i, out_x, out_p rows."""


class _Segment(NamedTuple):
    """The samples of one :meth:`KalmanRollEstimator._run` call, as the kernel takes them."""

    ts: NDArray[np.float64]
    rate: NDArray[np.float64]
    residual: NDArray[np.float64]
    enc: NDArray[np.float64]
    bits: NDArray[np.int64]


def _joined(parts: list[_Segment]) -> _Segment:
    """The segments one after the other, as one."""
    return _Segment(np.concatenate([p.ts for p in parts]),
                    np.concatenate([p.rate for p in parts]),
                    np.concatenate([p.residual for p in parts]),
                    np.concatenate([p.enc for p in parts]),
                    np.concatenate([p.bits for p in parts]))


def _first_at_or_past(ts: NDArray[np.float64], start: int, boundary: float) -> int | None:
    """The first index from ``start`` whose stamp is at or past ``boundary`` (None: none).

    Searched in growing windows, not over every later sample (the stamps need not be
    sorted: a backward one stays in the stream for the kernel to skip).
    """
    n = int(ts.shape[0])
    width = 256
    while start < n:
        past = np.flatnonzero(ts[start:start + width] >= boundary)
        if past.size:
            return start + int(past[0])
        start += width
        width *= 2
    return None


def _mean_nis(row: _Row) -> float:
    """The mean NIS of a closed interval's row (NaN without an update)."""
    count = int(row[1][5])
    return float(row[0][4]) / count if count else math.nan


class KalmanRollEstimator:
    """The per-sample Kalman filter (docs/models.md), fed samples as they come.

    Satisfies :class:`~rollsf_ros.estimation.estimators.RollScaleEstimator`: ``update``
    returns the intervals the samples close (as :class:`FilterEstimate`), ``correction``
    and ``bias`` are what the lane applies from then on. Feeding the samples in chunks of
    any size gives exactly the same estimates as one call.

    Args:
        config: Sensor model, gates, aiding.
        dt: Sample period, s.

    Raises:
        ValueError: A bad dt, or a period shorter than two samples.
    """

    def __init__(self, config: RollFilterConfig, *, dt: float) -> None:
        config.validate()
        if not (math.isfinite(dt) and dt > 0.0):
            msg = f'dt must be a finite number > 0, got {dt}'
            raise ValueError(msg)
        if config.period_s < 2.0 * dt:
            msg = f'period_s must be at least 2 samples (2·dt = {2.0 * dt}), got {config.period_s}'
            raise ValueError(msg)
        self.config = config
        self.dt = float(dt)
        self._prm = fk.parameters(config, self.dt)
        self._s = np.zeros(fk.S_SIZE + fk.delay_samples(self.dt))
        self._x = np.zeros(config.size)
        self._p = config.initial_covariance()
        self._k = 1.0
        self._bias = 0.0
        self._offset = 0.0  # the lane's roll minus the raw SINS roll, rad
        self._aided = False  # a roll correction has been made (the next ones are limited)
        self._received = 0
        self._intervals = 0
        self._rejected = 0
        self._nis_inflation = 1.0  # product of the R inflations so far (`_inflation`)
        # the open interval's start (kernel state, x, P) and its samples since: an interval
        # found inconsistent at its end is filtered again from there (`_run`)
        self._start = (self._s.copy(), self._x.copy(), self._p.copy())
        self._pending: list[_Segment] = []
        self.names = state_names(config.encoder_harmonics)

    @property
    def correction(self) -> float:
        """K in force for the next sample (1 before the first accepted interval)."""
        return self._k

    @property
    def bias(self) -> float:
        """Bias the lane subtracts after scaling, rad/s (0 before the first interval)."""
        return self._bias

    @property
    def state(self) -> NDArray[np.float64]:
        """The current state vector (a copy; ``names`` gives the entries)."""
        return self._x.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """The current covariance (a copy)."""
        return self._p.copy()

    @property
    def counters(self) -> dict[str, int]:
        """Samples received, skipped (backwards, non-finite stamp), gaps, updates, intervals."""
        s = self._s
        return {
            'samples': self._received,
            **iv.skip_counters(s),
            'updates': int(s[fk.S_UPDATES]),
            'intervals': self._intervals,
            'rejected': self._rejected,
        }

    def measure_clock_drift(self, drift: float, variance: float) -> None:
        """A direct measurement of the gimbal clock's drift state (its rate against the IMU's).

        A scalar Kalman update of ``clock_drift`` (fraction) with the measurement's variance,
        applied between samples. The drift is a constant of the model, so the update holds
        for the open interval from its start as well: the state an inflated R restarts
        that interval from (:meth:`_run`) gets it too.

        Args:
            drift: The measured drift, fraction (d gimbal stamp / d IMU stamp − 1).
            variance: Its variance (positive).

        Raises:
            ValueError: A variance that is not positive and finite, or a drift not finite.
        """
        if not (math.isfinite(drift) and math.isfinite(variance) and variance > 0.0):
            msg = (f'a clock-drift measurement needs a finite drift and a variance > 0, got '
                   f'{drift}, {variance}')
            raise ValueError(msg)
        _scalar_update(self._x, self._p, X_DRIFT, drift, variance)
        if self._pending:
            _scalar_update(self._start[1], self._start[2], X_DRIFT, drift, variance)
        else:
            self._start = (self._s.copy(), self._x.copy(), self._p.copy())

    def update(self, samples: AlignedSamples, t0_ns: int) -> list[IntervalEstimate]:
        """Feed samples on the IMU's stamps: :meth:`RollScaleEstimator.update`."""
        return self.update_arrays(samples.seconds_since(t0_ns), samples.roll_rate,
                                  samples.residual_rate, samples.encoder_angle,
                                  samples.saturated, gaps=samples.in_gap)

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
            roll_rate: Raw SINS roll-gyro rate, rad/s, (n,) (average over the sample).
            residual_rate: Platform MEMS gyro rate, rad/s, (n,).
            encoder_angle: Platform angle relative to the body, rad, (n,).
            flags: Platform gyro saturation flags, bool (n,), or None.
            imu_flags: Roll-gyro saturation flags, bool (n,), or None.
            gaps: Samples in a gap too long to bridge (no GS reference), bool (n,), or None.

        Returns:
            The intervals closed by these samples, in order (:class:`FilterEstimate`).

        Raises:
            ValueError: The arrays are not 1-D of one length.
        """
        imu_range = self._prm[fk.P_IMU_RANGE]
        ts, rate, residual, enc, bits = sample_arrays(
            t, roll_rate, residual_rate, encoder_angle, flags, imu_flags,
            residual_rate_limit=self.config.gimbal_gyro_range_dps * DEG,
            roll_rate_limit=imu_range if imu_range > 0.0 else None, gaps=gaps)
        n = ts.shape[0]
        closed: list[IntervalEstimate] = []
        start = 0
        split_until = 0  # one run per interval up to here (a batch did not hold)
        while start < n:
            if start >= split_until:
                batch = self._run_batch(_Segment(ts, rate, residual, enc, bits), start)
                if isinstance(batch, tuple):
                    closed += batch[0]
                    start = batch[1]
                    continue
                split_until = batch
            # Run the kernel up to the sample that can close the open interval, so that an
            # inflation decided at its end acts on that whole interval (`_run`): the split
            # follows from the stream alone, so any chunking gives the same result.
            stop = self._next_stop(ts, start)
            closed += self._run(ts[start:stop], rate[start:stop], residual[start:stop],
                                enc[start:stop], bits[start:stop])
            start = stop
        self._received += n
        return closed

    def _run_batch(self, seg: _Segment, start: int) -> tuple[list[IntervalEstimate], int] | int:
        """Up to ``BATCH_INTERVALS`` intervals in one kernel call, where that is exact.

        One :meth:`_run` per interval gives the same as one kernel call over them (the
        kernel carries its state) when each closes at the sample predicted from the period
        and none is inflated: the batch is kept only then (each of its intervals closed at
        its predicted sample, the interval index advanced by one each, no NIS above the
        gate); else the state is put back and the caller runs them one by one.

        Returns:
            The intervals closed and where the next run starts; or, when not kept, the
            sample up to which to run one interval at a time.
        """
        s, ts = self._s, seg.ts
        if s[iv.S_STARTED] == 0.0 or self._pending:
            return start
        period, dt = self.config.period_s, self.dt
        cur0, t0 = float(s[iv.S_CUR]), float(s[iv.S_T0])
        stops: list[int] = []
        pos = start
        while len(stops) < BATCH_INTERVALS:
            # iv.boundary of the interval opened after each close
            stop = _first_at_or_past(ts, pos, t0 + (cur0 + len(stops)) * period - 0.5 * dt)
            if stop is None:
                break
            stops.append(stop + 1)
            pos = stop + 1
        if len(stops) < 2:
            return start
        end = stops[-1]
        before = (s.copy(), self._x.copy(), self._p.copy())
        rows = self._kernel(ts[start:end], seg.rate[start:end], seg.residual[start:end],
                            seg.enc[start:end], seg.bits[start:end])
        ends = [float(row[0][1]) for row in rows]  # t_end: the closing sample's stamp
        if (len(rows) != len(stops) or float(s[iv.S_CUR]) != cur0 + len(stops)
                or ends != [float(ts[stop - 1]) for stop in stops]
                or any(self._inflation(_mean_nis(row)) != 1.0 for row in rows)):
            self._s[:], self._x[:], self._p[:] = before
            return end
        closed: list[IntervalEstimate] = [self._close(*row, nis=_mean_nis(row)) for row in rows]
        self._start = (s.copy(), self._x.copy(), self._p.copy())
        return closed, end

    def _next_stop(self, ts: NDArray[np.float64], start: int) -> int:
        """End (exclusive) of the next kernel run.

        Through the first sample at or past the open interval's boundary (the kernel's
        closing rule), else every sample left.
        """
        s = self._s
        if s[iv.S_STARTED] == 0.0:
            return start + 1  # t0 is the first good sample: the boundaries follow from it
        past = _first_at_or_past(ts, start, iv.boundary(s, self.dt, self.config.period_s))
        return int(ts.shape[0]) if past is None else past + 1

    def _run(
        self,
        ts: NDArray[np.float64],
        rate: NDArray[np.float64],
        residual: NDArray[np.float64],
        enc: NDArray[np.float64],
        bits: NDArray[np.int64],
    ) -> list[IntervalEstimate]:
        """Filter these samples; the intervals they close, each filtered with R matched.

        A run that closes the open interval with a mean NIS above the gate is filtered
        again from the interval's start with R inflated (:meth:`_inflation`), until its NIS
        is below the gate or the interval's inflation reaches ``MAX_INFLATION``: its state
        and covariance are then the inflated R's, and nothing learnt under the too small R
        is left in the live P. R stays inflated from then on.
        """
        segment = _Segment(ts, rate, residual, enc, bits)
        rows = self._kernel(*segment)
        if not rows:
            self._pending.append(_joined([segment]))  # a copy: the caller's arrays move on
            return []
        detected = _mean_nis(rows[0])
        factor = self._inflation(detected)
        here = 1.0  # this interval's inflation
        if factor != 1.0:
            whole = _joined([*self._pending, segment])
            r0 = self._prm[fk.P_R]
            while factor != 1.0 and here < MAX_INFLATION:
                here = min(here * factor, MAX_INFLATION)
                self._s[:], self._x[:], self._p[:] = self._start
                self._prm[fk.P_R] = r0 * here
                rows = self._kernel(*whole)
                factor = self._inflation(_mean_nis(rows[0]))
        self._nis_inflation *= here
        # a later row of the run (after a gap) holds its one last sample: its NIS is its own
        closed: list[IntervalEstimate] = [
            self._close(*row, nis=detected if r == 0 else _mean_nis(row))
            for r, row in enumerate(rows)]
        self._pending = []
        self._start = (self._s.copy(), self._x.copy(), self._p.copy())
        return closed

    def _kernel(
        self,
        ts: NDArray[np.float64],
        rate: NDArray[np.float64],
        residual: NDArray[np.float64],
        enc: NDArray[np.float64],
        bits: NDArray[np.int64],
    ) -> list[_Row]:
        """One kernel call over these samples; the rows of the intervals it closes."""
        n = ts.shape[0]
        size = self._x.shape[0]
        rows = 2 * n
        out_f = np.empty((rows, 5))
        out_i = np.empty((rows, 6), dtype=np.int64)
        out_x = np.empty((rows, size))
        out_p = np.empty((rows, size, size))
        m = fk.filter_samples(
            ts,
            rate,
            residual,
            enc,
            bits,
            self.dt,
            self.config.period_s,
            self._prm,
            self._s,
            self._x,
            self._p,
            out_f,
            out_i,
            out_x,
            out_p,
        )
        return [(out_f[r], out_i[r], out_x[r], out_p[r]) for r in range(m)]

    def _inflation(self, nis: float) -> float:
        """The factor on R for an interval of mean NIS ``nis`` (1: consistent).

        The factor is the NIS when it is above ``nis_gate`` (and 1); :meth:`_run` inflates R
        by it from the interval's start, the interval's inflation at most ``MAX_INFLATION``,
        and the live P only through R (why: docs/models.md, "The Kalman filter").
        """
        gate = self.config.nis_gate
        # never below 1: a gate under 1 must not shrink R (that would claim confidence)
        if gate <= 0.0 or not math.isfinite(nis) or nis <= max(gate, 1.0):
            return 1.0
        return nis

    def _close(
        self,
        f: NDArray[np.float64],
        i: NDArray[np.int64],
        x: NDArray[np.float64],
        p: NDArray[np.float64],
        *,
        nis: float,
    ) -> FilterEstimate:
        """Turn a closed interval's filter state into K, bias and a roll correction.

        ``nis`` is the interval's mean NIS as first filtered (before its own inflation).
        """
        cfg = self.config
        # plain floats and ints once (tolist): the scalar arithmetic below is then Python's
        t_start, t_end, sins, gs, _ = f.tolist()
        index, samples, reasons, skipped, n_rate, _ = i.tolist()
        xs, ps = x.tolist(), p.tolist()
        # The lane's offset from the raw SINS at t_end: the K and bias of this interval
        # were the ones in force (published at its start).
        offset = self._offset + (self._k - 1.0) * sins - self._bias * n_rate * self.dt
        sf, bias = xs[X_SF], xs[X_BIAS]
        var_sf, var_b = ps[X_SF][X_SF], ps[X_BIAS][X_BIAS]
        eff = effective_sf(xs, ps, sins, n_rate, self.dt)
        roll_sigma = math.sqrt(max(ps[X_ROLL][X_ROLL], 0.0))
        finite = bool(np.isfinite(x).all() and np.isfinite(p).all())
        reasons |= self._gates(finite, eff, roll_sigma)
        accepted = reasons == 0
        lane_roll_error = offset + xs[X_ROLL]
        roll_correction = self._apply(accepted, sf, bias, lane_roll_error)
        self._offset = offset + roll_correction
        self._intervals += 1
        reason = next((name for bit, name in FILTER_REASONS if reasons & bit), '')
        nh = cfg.encoder_harmonics
        amps = tuple(math.hypot(xs[X_ENC + 2 * h], xs[X_ENC + 2 * h + 1]) for h in range(nh))
        clock = clock_states(cfg, xs, ps, eff)
        return FilterEstimate(
            index=index,
            t_start=t_start,
            t_end=t_end,
            samples=samples,
            sins_increment=sins,
            gs_increment=gs,
            roll_difference=sins - gs,
            sf_error=sf,
            correction=self._k,
            accepted=accepted,
            reason=reason,
            bias=self._bias,
            roll_correction=roll_correction,
            sf_sigma=math.sqrt(max(var_sf, 0.0)),
            bias_estimate=bias,
            bias_sigma=math.sqrt(max(var_b, 0.0)),
            mean_rate=eff.mean_rate,
            effective_sf_error=eff.error,
            effective_sf_sigma=eff.sigma,
            sf_bias_correlation=eff.sf_bias_correlation,
            separable=abs(eff.sf_bias_correlation) < SEPARABLE_CORRELATION,
            roll_error=xs[X_ROLL],
            roll_sigma=roll_sigma,
            lane_roll_error=lane_roll_error,
            encoder_amplitude=amps,
            skipped=skipped,
            nis=nis,
            nis_inflation=self._nis_inflation,
            time_offset=xs[X_TIME],
            time_offset_sigma=clock.time_offset_sigma,
            time_offset_observed=clock.time_offset_observed,
            clock_drift=xs[X_DRIFT],
            clock_drift_sigma=clock.drift_sigma,
            drift_sf_correlation=clock.drift_sf_correlation,
            drift_observed=clock.drift_observed,
            state=tuple(xs),
            covariance=tuple(map(tuple, ps)),
        )

    def _gates(self, finite: bool, eff: EffectiveSf, roll_sigma: float) -> int:
        """The reason bits an interval's state fails the gates with (0: it passes).

        Args:
            finite: Whether the state and covariance are finite.
            eff: The interval's effective SF error
                (:func:`~rollsf_ros.estimation.filter_estimate.effective_sf`).
            roll_sigma: The roll error's 1σ, rad.
        """
        cfg = self.config
        if not finite:
            return NONFINITE
        if not math.isfinite(eff.mean_rate) or eff.mean_rate == 0.0:
            return LOW_RATE
        if eff.sigma > cfg.max_sf_sigma_ppm * PPM or (
            cfg.aid_roll and roll_sigma > cfg.max_roll_sigma_deg * DEG
        ):
            return _UNCERTAIN
        return 0

    def _apply(self, accepted: bool, sf: float, bias: float, lane_roll_error: float) -> float:
        """Take an accepted interval's K and bias for the next; the roll correction, rad.

        A rejected interval is counted and changes nothing (the correction is 0).

        Args:
            accepted: Whether the interval passed the gates.
            sf: The SF error estimate.
            bias: The roll gyro bias estimate, rad/s.
            lane_roll_error: The lane's roll error at the interval's end, rad.
        """
        cfg = self.config
        roll_correction = 0.0
        if accepted:
            self._k = 1.0 / (1.0 + sf)
            self._bias = self._k * bias  # K·ω_x − K·b̂ = K·(ω_x − b̂)
            if cfg.aid_roll:
                roll_correction = -lane_roll_error
                if self._aided:
                    # a bounded jump in the published roll; the rest comes next interval
                    step = cfg.max_roll_step_deg * DEG
                    roll_correction = min(max(roll_correction, -step), step)
                self._aided = True
        else:
            self._rejected += 1
        return roll_correction


def _scalar_update(x: NDArray[np.float64], p: NDArray[np.float64], index: int, z: float,
                   variance: float) -> None:
    """Kalman update in place of ``x``, ``p`` by a direct measurement z of state ``index``.

    Joseph form, so P stays symmetric and positive semi-definite whatever the gain.
    """
    ph = p[:, index].copy()
    s = float(ph[index]) + variance
    if not ph[index] > 0.0:
        return  # a state held at zero (not estimated): nothing to learn
    gain = ph / s
    x += gain * (z - float(x[index]))
    ikh = np.eye(p.shape[0])
    ikh[:, index] -= gain
    p[:] = ikh @ p @ ikh.T + variance * np.outer(gain, gain)


def kalman_estimates(
    t: ArrayLike,
    roll_rate: ArrayLike,
    residual_rate: ArrayLike,
    encoder_angle: ArrayLike,
    config: RollFilterConfig,
    flags: ArrayLike | None = None,
    *,
    imu_flags: ArrayLike | None = None,
    dt: float | None = None,
) -> list[IntervalEstimate]:
    """The filter over a whole record: ``KalmanRollEstimator`` + one ``update``.

    Args:
        t: Stamps, s, (N+1,).
        roll_rate: Raw SINS roll-gyro rate, rad/s, (N+1,).
        residual_rate: Platform MEMS gyro rate, rad/s, (N+1,).
        encoder_angle: Platform angle relative to the body, rad, (N+1,).
        config: The filter configuration.
        flags: Platform gyro saturation flags, bool (N+1,), or None.
        imu_flags: Roll-gyro saturation flags, bool (N+1,), or None.
        dt: Sample period, s; None: the median stamp step.

    Returns:
        Every completed interval, in order.

    Raises:
        ValueError: Bad shapes or parameters.
    """
    if dt is None:
        dt = iv.sample_period(t)
    est = KalmanRollEstimator(config, dt=dt)
    return est.update_arrays(t, roll_rate, residual_rate, encoder_angle, flags, imu_flags)
