"""The gyrostabilizer's roll reference on the SINS IMU's stamps.

:class:`GsAligner` evaluates the gyrostabilizer's roll reference at the IMU's stamps: the
platform gyro's integrated rate from its own samples, and the encoder reading by
interpolation between its samples guided by the SINS (module notes in ``docs/timing.md``).
Stamps of the gimbal are taken minus the calibrated gimbal time offset. The IMU samples
go through an :class:`~rollsf_ros.estimation.imu_bridge.ImuBridge` first; the rules by
which the streams are read between their stamps are in
:mod:`rollsf_ros.estimation.gimbal_readings`. Streaming: fed in batches of any size it
gives the same samples as one call over the whole record.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.estimation.gimbal_readings import (
    GYRO_PERIOD_STEPS,
    TWO_PI,
    encoder_line_fit,
    encoder_turns,
    gyro_sample_interval,
    platform_angle_at,
    platform_angle_steps,
    sins_roll_at,
)
from rollsf_ros.estimation.imu_bridge import ImuBridge, IntervalAverage, advancing
from rollsf_ros.estimation.intervals import GAP, GIMBAL_SAT

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class _Readings:
    """A stream's readings not yet placed: added one by one or as arrays, taken as arrays."""

    def __init__(self) -> None:
        self._parts: list[tuple[IntArray, FloatArray]] = []
        self._t: list[int] = []
        self._v: list[float] = []

    def __bool__(self) -> bool:
        return bool(self._t) or any(p[0].size for p in self._parts)

    def add(self, stamp_ns: int, value: float) -> None:
        """One reading (a message)."""
        self._t.append(stamp_ns)
        self._v.append(value)

    def extend(self, stamp_ns: IntArray, value: FloatArray) -> None:
        """Readings after the ones held."""
        self._hold()
        self._parts.append((stamp_ns, value))

    def _hold(self) -> None:
        if self._t:
            self._parts.append((np.asarray(self._t, dtype=np.int64),
                                np.asarray(self._v, dtype=np.float64)))
            self._t, self._v = [], []

    def arrays(self) -> tuple[IntArray, FloatArray]:
        """Every reading held, in order: stamps and values."""
        self._hold()
        if len(self._parts) != 1:
            self._parts = [(np.concatenate([p[0] for p in self._parts] or [np.zeros(0, np.int64)]),
                            np.concatenate([p[1] for p in self._parts] or [np.zeros(0)]))]
        return self._parts[0]

    def drop(self, n: int) -> None:
        """Forget the first ``n`` readings (placed)."""
        t, v = self.arrays()
        self._parts = [(t[n:], v[n:])] if n < t.size else []


@dataclass(frozen=True)
class AlignedSamples:
    """The estimator's inputs on the IMU's stamps.

    The first row is t0, one IMU interval before the first IMU sample.

    Attributes:
        stamp_ns: IMU stamps, ns.
        roll_rate: Raw SINS roll rate, rad/s (0 at t0).
        residual_rate: Platform inertial angle swept since the previous stamp over the IMU
            sample interval, rad/s (the platform gyro's rate as the IMU's sample sees it).
        encoder_angle: Encoder reading at the stamp, rad, continuous.
        flags: Reason bits (``intervals.GAP``: no GS reference here;
            ``intervals.GIMBAL_SAT``: a platform-gyro sample it overlaps was saturated).
    """

    stamp_ns: IntArray
    roll_rate: FloatArray
    residual_rate: FloatArray
    encoder_angle: FloatArray
    flags: IntArray

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def rows(self, start: int, stop: int) -> AlignedSamples:
        """Rows ``start`` to ``stop`` (exclusive): views, not copies."""
        part = slice(start, stop)
        return AlignedSamples(stamp_ns=self.stamp_ns[part], roll_rate=self.roll_rate[part],
                              residual_rate=self.residual_rate[part],
                              encoder_angle=self.encoder_angle[part], flags=self.flags[part])

    def seconds_since(self, t0_ns: int) -> FloatArray:
        """The stamps in s from ``t0_ns``.

        From t0, not the epoch: a float cannot hold an epoch stamp (≈1.7e9 s) to better than
        ≈0.2 µs, which is 240 ppm of a 1 ms sample interval.
        """
        seconds: FloatArray = ((self.stamp_ns - t0_ns) * 1e-9).astype(np.float64, copy=False)
        return seconds

    @property
    def saturated(self) -> NDArray[np.bool_]:
        """Samples overlapping a saturated platform-gyro sample."""
        return self.flags & GIMBAL_SAT > 0

    @property
    def in_gap(self) -> NDArray[np.bool_]:
        """Samples in a gimbal gap too long to bridge (no GS reference)."""
        return self.flags & GAP > 0


@dataclass
class AlignerCounters:
    """What the aligner saw (for /diagnostics and the report).

    Attributes:
        gimbal_gaps: Gimbal gaps longer than the limit (the IMU samples in them have no GS).
        timeouts: IMU samples given up on because the gimbal streams were silent.
        missing: IMU samples emitted without a GS reference.
        silent_since_ns: Last gimbal stamp when the streams went silent (None: never).
        encoder_backwards: Encoder samples dropped for a stamp that did not advance.
        gyro_backwards: Gyro samples dropped likewise.
        nonfinite: Gimbal readings dropped for a non-finite value (bridged as lost).
    """

    gimbal_gaps: int = 0
    timeouts: int = 0
    missing: int = 0
    silent_since_ns: int | None = None
    encoder_backwards: int = 0
    gyro_backwards: int = 0
    nonfinite: int = 0


class GsAligner:
    """The gyrostabilizer's roll reference on the IMU's stamps.

    Platform gyro: sample j is the average rate over ``(t_j − h, t_j]`` (h its sample
    interval, the median of its first stamp steps); time between two samples' windows
    (a lost sample) is bridged with the mean of their rates; the platform's inertial angle
    Φ(t) is then piecewise linear and is read at every IMU stamp.

    Encoder: between two readings the encoder angle moves with the body (≈ −ω·t, 3.6° per
    ms at 3600 °/s); what changes slowly is the reading plus the SINS roll, d = θ + γ_B.
    d is interpolated linearly between readings and θ(t_k) = d(t_k) − γ_B(t_k), so the SINS
    carries the shape of the angle between readings and the encoder its level; its unwrap
    across a gap uses the SINS increment too (a burst of any length keeps its turns).

    An IMU stamp between two gimbal readings more than ``max_gap_s`` apart gets no GS
    reference (``GAP``), as does one the gimbal has not covered once ``timeout_s`` of IMU
    samples have come in without a gimbal reading (a dead gimbal).

    The SINS samples go through an :class:`ImuBridge` first (``bridge``); an interval of a
    gap longer than ``max_gap_s`` is flagged ``GAP``.

    Args:
        time_offset_s: Calibrated gimbal stamp offset (gimbal stamp − IMU time), s.
        max_gap_s: Longest gap bridged (any stream), s.
        timeout_s: IMU time received while the gimbal sends nothing after which the
            stamps it has not covered are given up on, s.
        gyro_range: Platform gyro range, rad/s (|rate| at or above it: saturated).
        encoder_fit_window_s: Window of the straight-line fit of d around each stamp, s
            (0: the two readings either side).
        sample_kind: ``'average'`` or ``'instantaneous'`` roll rates (:class:`IntervalAverage`).
    """

    def __init__(self, *, time_offset_s: float, max_gap_s: float, timeout_s: float,
                 gyro_range: float, encoder_fit_window_s: float = 0.0,
                 sample_kind: str = 'average') -> None:
        self.offset_ns = round(time_offset_s * 1e9)
        self.fit_half_ns = round(encoder_fit_window_s * 0.5e9)
        self.max_gap_ns = round(max_gap_s * 1e9)
        self.timeout_ns = round(timeout_s * 1e9)
        self.gyro_range = float(gyro_range)
        self.counters = AlignerCounters()
        self._imu_run_ns = 0
        self._average = IntervalAverage() if sample_kind == 'instantaneous' else None
        self.bridge = ImuBridge(max_gap_s)
        self.dt_ns: int | None = None
        # the IMU period each sample is integrated over (None: its own stamp step); set by
        # the caller from its time base (estimation.timebase) before each add_imu
        self.period_ns: float | None = None
        # SINS history: stamps (ns), raw roll angle Γ at each, rate over the interval
        # ending there; the first row is t0 (one interval before the first sample).
        self._ht = np.zeros(0, dtype=np.int64)
        self._hg = np.zeros(0)
        self._hr = np.zeros(0)
        self._emit = 0  # index in the history of the next stamp to emit
        self._hf = np.zeros(0, dtype=np.int64)
        self._first_imu: tuple[int, float, int] | None = None
        # Encoder readings not yet placed (their stamp is past the SINS history).
        self._enc_raw = _Readings()
        self._enc_prev: tuple[float, float, float] | None = None  # raw, turns, γ_B
        self._et = np.zeros(0, dtype=np.int64)  # placed: corrected stamp, ns
        self._eth = np.zeros(0)  # continuous reading
        self._ed = np.zeros(0)  # reading + SINS roll
        # Platform gyro: corrected stamp, rate, Φ at the stamp, covered part of the step,
        # saturated; the gyro's sample interval once known.
        self._gyro_raw = _Readings()
        self._gt = np.zeros(0, dtype=np.int64)
        self._gr = np.zeros(0)
        self._gphi = np.zeros(0)
        self._gcover = np.zeros(0, dtype=np.int64)
        self._gsat = np.zeros(0, dtype=np.bool_)
        self._gyro_h: int | None = None
        self._prev_out: tuple[int, float] | None = None  # last emitted stamp and Φ

    # -- inputs ------------------------------------------------------------------------

    def add_imu(self, stamp_ns: IntArray, roll_rate: FloatArray) -> None:
        """Raw SINS roll-gyro samples in stamp order (holes are bridged here)."""
        if self.period_ns is not None:
            self.bridge.dt_ns = round(self.period_ns)
        bridged = self.bridge.push(np.asarray(stamp_ns, dtype=np.int64),
                                   np.asarray(roll_rate, dtype=np.float64).reshape(-1, 1))
        # received IMU time since the gimbal last sent anything (bridged time not counted:
        # after a gap on every stream the IMU may resume a moment before the gimbal)
        self._imu_run_ns += int(np.count_nonzero(~bridged.bridged)) * (self.bridge.dt_ns or 0)
        t = bridged.stamp_ns
        r = bridged.samples[:, 0]
        if self._average is not None:
            r = self._average.push(r[:, None])[:, 0]
        f = np.where(bridged.long_gap, GAP, 0).astype(np.int64)
        if t.size == 0:
            return
        if self._ht.size == 0:
            if self._first_imu is None:
                self._first_imu = (int(t[0]), float(r[0]), int(f[0]))
                t, r, f = t[1:], r[1:], f[1:]
                if t.size == 0:
                    return
            t1, r1, f1 = self._first_imu
            dt_ns = int(t[0]) - t1 if self.period_ns is None else round(self.period_ns)
            self.dt_ns = dt_ns
            t = np.concatenate((np.array([t1 - dt_ns, t1], dtype=np.int64), t))
            r = np.concatenate(([r1, r1], r))
            f = np.concatenate(([0, f1], f))
            g = np.concatenate(([0.0], np.cumsum(r[1:] * self._steps_s(t[:1], t[1:]))))
        else:
            steps = self._steps_s(self._ht[-1:], t)
            g = np.cumsum(np.concatenate(([self._hg[-1]], r * steps)))[1:]
        self._ht = np.concatenate((self._ht, t))
        self._hg = np.concatenate((self._hg, g))
        self._hr = np.concatenate((self._hr, r))
        self._hf = np.concatenate((self._hf, f))

    def _steps_s(self, before: IntArray, t: IntArray) -> FloatArray:
        """The interval each sample stamped t is integrated over, s (fitted or own step)."""
        if self.period_ns is None:
            steps: FloatArray = np.diff(np.concatenate((before, t))).astype(np.float64) * 1e-9
            return steps
        return np.full(t.size, self.period_ns * 1e-9)

    def add_encoder(self, stamp_ns: int, angle: float) -> None:
        """One encoder reading (stamp as received, angle in rad, wrapped or not)."""
        self._imu_run_ns = 0
        if not math.isfinite(angle):
            self.counters.nonfinite += 1  # a lost reading: bridged
            return
        self._enc_raw.add(int(stamp_ns) - self.offset_ns, float(angle))

    def add_encoders(self, stamp_ns: IntArray, angle: FloatArray) -> None:
        """Encoder readings in the order received: :meth:`add_encoder` on each, at once."""
        if len(stamp_ns):
            self._imu_run_ns = 0
        self._extend(self._enc_raw, stamp_ns, angle)

    def add_gyro(self, stamp_ns: int, rate: float) -> None:
        """One platform gyro reading (stamp as received, rate in rad/s)."""
        self._imu_run_ns = 0
        if not math.isfinite(rate):
            self.counters.nonfinite += 1
            return
        self._gyro_raw.add(int(stamp_ns) - self.offset_ns, float(rate))

    def add_gyros(self, stamp_ns: IntArray, rate: FloatArray) -> None:
        """Platform gyro readings in the order received: :meth:`add_gyro` on each, at once."""
        if len(stamp_ns):
            self._imu_run_ns = 0
        self._extend(self._gyro_raw, stamp_ns, rate)

    def _extend(self, pending: _Readings, stamp_ns: IntArray, value: FloatArray) -> None:
        """Readings added to ``pending`` (offset taken off; non-finite ones counted)."""
        v = np.asarray(value, dtype=np.float64)
        ok = np.isfinite(v)
        self.counters.nonfinite += int(ok.size - np.count_nonzero(ok))
        pending.extend(np.asarray(stamp_ns, dtype=np.int64)[ok] - self.offset_ns, v[ok])

    # -- the SINS roll between its samples ---------------------------------------------

    def _sins_roll(self, t: IntArray) -> FloatArray:
        """Γ(t): the raw SINS roll, linear within each IMU sample (its average rate)."""
        return sins_roll_at(self._ht, self._hg, self._hr, t)

    # -- placing gimbal readings -------------------------------------------------------

    def _place_encoder(self, final: bool) -> None:
        if not self._enc_raw or self._ht.size == 0:
            return
        stamps, values = self._enc_raw.arrays()
        # the readings up to the first past the SINS history (the rest wait for it)
        past = np.flatnonzero(stamps > int(self._ht[-1]))
        n = int(past[0]) if past.size and not final else stamps.size
        self._enc_raw.drop(n)
        keep = advancing(stamps[:n], int(self._et[-1]) if self._et.size else None)
        t, raw = stamps[:n][keep], values[:n][keep]
        self.counters.encoder_backwards += n - t.size
        if t.size == 0:
            return
        gamma = self._sins_roll(t)
        raw_prev, turns_prev, gamma_prev = self._enc_prev or (raw[0], 0.0, gamma[0])
        # unwrap by whole turns against the SINS-predicted change (the platform is still:
        # dθ ≈ −dγ_B), so that a gap of any length keeps its turns
        d_raw = np.diff(np.concatenate(([raw_prev], raw)))
        d_gamma = np.diff(np.concatenate(([gamma_prev], gamma)))
        turns = encoder_turns(d_raw, d_gamma, turns_prev)
        th = raw - TWO_PI * turns
        self._enc_prev = (float(raw[-1]), float(turns[-1]), float(gamma[-1]))
        self._et = np.concatenate((self._et, t))
        self._eth = np.concatenate((self._eth, th))
        self._ed = np.concatenate((self._ed, th + gamma))

    def _place_gyro(self, final: bool) -> None:
        if self._gyro_raw:
            stamps, values = self._gyro_raw.arrays()
            self._gyro_raw.drop(stamps.size)
            keep = advancing(stamps, int(self._gt[-1]) if self._gt.size else None)
            t, r = stamps[keep], values[keep]
            self.counters.gyro_backwards += stamps.size - t.size
            self._gt = np.concatenate((self._gt, t))
            self._gr = np.concatenate((self._gr, r))
            self._gsat = np.concatenate((self._gsat, np.abs(r) >= self.gyro_range))
        if self._gyro_h is None:
            if self._gt.size <= GYRO_PERIOD_STEPS and not (final and self._gt.size > 1):
                return
            self._gyro_h = gyro_sample_interval(self._gt)
        # Φ at the stamps not yet integrated
        done = self._gphi.size
        if done == 0:
            self._gphi = np.zeros(1)
            self._gcover = np.zeros(1, dtype=np.int64)
            done = 1
        if done >= self._gt.size:
            return
        inc, cover = platform_angle_steps(
            np.diff(self._gt[done - 1:]), self._gr[done - 1:-1], self._gr[done:], self._gyro_h)
        phi = np.cumsum(np.concatenate(([self._gphi[-1]], inc)))[1:]
        self._gphi = np.concatenate((self._gphi, phi))
        self._gcover = np.concatenate((self._gcover, cover))

    # -- the reference at the IMU stamps -----------------------------------------------

    def pop(self, *, final: bool = False) -> AlignedSamples:
        """Every IMU stamp whose GS reference is now known (or given up on).

        Args:
            final: The streams have ended: extrapolate to the last stamps (within
                ``max_gap_s`` of a reading) and give up on the rest.
        """
        empty = AlignedSamples(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0),
                               np.zeros(0), np.zeros(0, dtype=np.int64))
        if self._ht.size == 0:
            return empty
        self._place_encoder(final)
        self._place_gyro(final)
        ht = self._ht
        todo = ht[self._emit:]
        if todo.size == 0 or (self._gyro_h is None and not final):
            return empty
        enc_end = int(self._et[-1]) if self._et.size else None
        gyro_end = int(self._gt[-1]) if self._gt.size else None
        if final:
            n = todo.size
        else:
            covered = min(enc_end - self.fit_half_ns if enc_end is not None else -2**62,
                          gyro_end if gyro_end is not None else -2**62)
            n = int(np.searchsorted(todo, covered, side='right'))
            if self._imu_run_ns >= self.timeout_ns:
                # the gimbal has sent nothing while the IMU ran on: its stamps are given up
                n = todo.size
        if n == 0:
            return empty
        t = todo[:n]
        missing = np.zeros(n, dtype=np.bool_)
        theta = np.full(n, np.nan)
        phi = np.full(n, np.nan)
        if self._et.size:
            theta, gap_e = self._theta(t)
            missing |= gap_e
        else:
            missing[:] = True
        if self._gt.size > 1 and self._gyro_h is not None:
            phi = platform_angle_at(self._gt, self._gr, self._gphi, self._gcover, t)
            missing |= self._gyro_gap(t)
        else:
            missing[:] = True
        if enc_end is None or gyro_end is None:
            late = np.ones(n, dtype=np.bool_)
        else:
            late = t > min(enc_end, gyro_end) + (self.max_gap_ns if final else 0)
        if late.any():
            if not final:
                self.counters.timeouts += int(np.count_nonzero(late))
            if self.counters.silent_since_ns is None:
                ends = [e for e in (enc_end, gyro_end) if e is not None]
                self.counters.silent_since_ns = min(ends) if ends else int(t[0])
        missing |= late
        flags = np.where(missing, GAP, 0).astype(np.int64) | self._hf[self._emit:self._emit + n]
        flags |= np.where(self._saturated(t), GIMBAL_SAT, 0).astype(np.int64)
        rate = self._hr[self._emit:self._emit + n].copy()
        residual = self._residual(t, phi)
        if self._emit == 0:
            rate[0] = 0.0
            residual[0] = 0.0
        theta = np.where(missing, np.nan, theta)
        residual = np.where(missing, np.nan, residual)
        self.counters.missing += int(np.count_nonzero(missing))
        self._emit += n
        self._trim()
        return AlignedSamples(t.copy(), rate, residual, theta, flags)

    def _theta(self, t: IntArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Encoder reading at the stamps, and whether each is in a gap too long to bridge."""
        et, eth, ed = self._et, self._eth, self._ed
        b = np.searchsorted(et, t, side='left')
        exact = (b < et.size) & (et[np.minimum(b, et.size - 1)] == t)
        bi = np.minimum(b, et.size - 1)
        ai = np.maximum(b - 1, 0)
        gamma = self._sins_roll(t)
        ta, tb = et[ai], et[bi]
        span = (tb - ta).astype(np.float64)
        w = np.where(span > 0, (t - ta) / np.where(span > 0, span, 1.0), 0.0)
        d = ed[ai] + (ed[bi] - ed[ai]) * w
        if self.fit_half_ns > 0:
            d = encoder_line_fit(self._et, self._ed, t, self.fit_half_ns, d)
        theta = np.where(exact & (self.fit_half_ns == 0), eth[bi], d - gamma)
        edge = (b == 0) | (b >= et.size)
        gap = np.where(edge, np.abs(t - np.where(b == 0, et[0], et[-1])) > self.max_gap_ns,
                       (tb - ta) > self.max_gap_ns)
        self.counters.gimbal_gaps += int(np.count_nonzero(gap & ~edge))
        return theta, gap

    def _gyro_gap(self, t: IntArray) -> NDArray[np.bool_]:
        gt = self._gt
        j = np.searchsorted(gt, t, side='left')
        edge = (j == 0) | (j >= gt.size)
        jc = np.clip(j, 1, gt.size - 1)
        step = gt[jc] - gt[jc - 1]
        h = self._gyro_h or 0
        far = np.where(j == 0, gt[0] - t, t - gt[-1])
        return np.where(edge, far > self.max_gap_ns, step - h > self.max_gap_ns)

    def _saturated(self, t: IntArray) -> NDArray[np.bool_]:
        """Whether a gyro window overlapping each IMU sample interval was saturated."""
        if self._gt.size == 0 or self.dt_ns is None:
            return np.zeros(t.size, dtype=np.bool_)
        gt, sat = self._gt, self._gsat
        cum = np.concatenate(([0], np.cumsum(sat)))
        lo = np.searchsorted(gt, t - self.dt_ns, side='right')  # windows ending after t−dt
        hi = np.searchsorted(gt, t, side='left')  # the first ending at or after t
        hi_c = np.minimum(hi, gt.size - 1)
        start = gt[hi_c] - self._gcover_at(hi_c)
        hi = np.where((hi < gt.size) & (start < t), hi + 1, hi)
        return (cum[np.maximum(hi, lo)] - cum[lo]) > 0

    def _gcover_at(self, j: IntArray) -> IntArray:
        cover = self._gcover
        jc = np.minimum(j, cover.size - 1)
        return np.where(j < cover.size, cover[jc], self._gyro_h or 0)

    def _residual(self, t: IntArray, phi: FloatArray) -> FloatArray:
        """Φ's change over each IMU sample interval, as a rate over the IMU's interval."""
        dt = float(self.dt_ns or 1) * 1e-9
        if self._prev_out is None:
            prev_t = int(t[0]) - (self.dt_ns or 0)
            prev_phi = float(phi[0])
        else:
            prev_t, prev_phi = self._prev_out
        phis = np.concatenate(([prev_phi], phi))
        out = np.diff(phis) / dt
        # an IMU interval that is exactly one gyro window: the gyro's own reading
        gt = self._gt
        if gt.size > 1 and self._gyro_h is not None:
            starts = np.concatenate(([prev_t], t[:-1]))
            j = np.searchsorted(gt, t, side='left')
            jc = np.clip(j, 1, gt.size - 1)
            same = ((j < gt.size) & (gt[np.minimum(j, gt.size - 1)] == t)
                    & (gt[jc - 1] == starts) & (self._gcover[np.minimum(jc, self._gcover.size - 1)]
                                                == t - starts))
            out = np.where(same, self._gr[np.minimum(j, gt.size - 1)], out)
        self._prev_out = (int(t[-1]), float(phi[-1]))
        return out

    def _trim(self) -> None:
        """Forget what no later stamp needs (keeps the buffers bounded)."""
        keep = self._emit - 2
        if keep > 4096:
            self._ht, self._hg = self._ht[keep:], self._hg[keep:]
            self._hr, self._hf = self._hr[keep:], self._hf[keep:]
            self._emit -= keep
        oldest = int(self._ht[0]) if self._ht.size else 0
        # the readings a later stamp may still use: its neighbours and its fit window
        cut = int(np.searchsorted(self._et, oldest - self.fit_half_ns, side='left')) - 2
        if cut > 4096:
            self._et, self._eth, self._ed = self._et[cut:], self._eth[cut:], self._ed[cut:]
        cut = int(np.searchsorted(self._gt, oldest, side='left')) - 2
        if cut > 4096:
            self._gt, self._gr, self._gphi = self._gt[cut:], self._gr[cut:], self._gphi[cut:]
            self._gcover, self._gsat = self._gcover[cut:], self._gsat[cut:]
