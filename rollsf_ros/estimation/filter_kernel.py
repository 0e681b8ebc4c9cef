"""The Kalman roll filter's numba kernel: propagation, updates and the per-sample loop.

One call filters a run of samples with all state in arrays (the interval bookkeeping's
slots of :mod:`~rollsf_ros.estimation.intervals`, then this kernel's), so feeding the samples
in chunks gives bit for bit the result of one call. The model it implements:
docs/models.md, "The Kalman filter".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np

from rollsf_ros.estimation import intervals as iv
from rollsf_ros.estimation.filter_config import (
    X_BIAS,
    X_DRIFT,
    X_ENC,
    X_GS,
    X_GS_BIAS,
    X_GS_SF,
    X_OFFSET,
    X_ROLL,
    X_SF,
    X_TIME,
)
from rollsf_ros.estimation.intervals import GAP, GIMBAL_SAT, IMU_SAT
from rollsf_ros.models.units import DEG

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.estimation.filter_config import RollFilterConfig

TIMING_RATE_TAU_S = 0.5
"""Time constant of each of the two exponential averages of the timing states' rate, s."""
TIMING_RATE_DELAY_S = 0.05
"""Age of the newest roll rate in the timing states' rate, s (extrapolated to now)."""
JUMP_FRACTION = 0.1
"""σ of a lost angle, as a fraction of the angle predicted from the last rate."""
JUMP_FLOOR = 1e-4
"""Smallest σ of a lost angle, rad (20″: a fraction of the encoder count)."""

# The kernel's own state slots, after the interval bookkeeping's (float64; integer fields
# are exact below 2**53).
(
    _S_NRATE,  # samples of the open interval with a finite roll rate
    _S_SKIPPED,  # samples of the open interval whose measurement was not used
    _S_GB,  # raw SINS roll since t0, rad
    _S_GR,  # Σ ω_n dt since t0, rad
    _S_LASTRATE,  # last finite roll rate over (1 + Δ̂1), rad/s
    _S_LASTRES,  # last finite platform gyro rate, rad/s
    S_UPDATES,  # measurement updates made
    _S_NIS,  # Σ NIS over the open interval
    _S_NISN,  # NIS terms in it
    _S_GSLOST,  # σ of the GS angle lost since its last good sample, rad
    _S_SINSLOST,  # σ of the SINS angle lost since its last good sample, rad
    _S_ENC0,  # first encoder reading, rad
    _S_WSET,  # 1 once the timing states' reference rate is set
    _S_W0,  # that rate, rad/s
    _S_ANCHOR,  # 1 while the GS waits to be re-anchored
    _S_WE1,  # the timing rate's first exponential average, rad/s
    _S_WE2,  # its second (the average of the first), rad/s
    _S_WNEXT,  # next slot of the delay line
) = range(iv.S_SIZE, iv.S_SIZE + 18)
S_SIZE = iv.S_SIZE + 18
"""Slots before the delay line of the timing rate (its length: :func:`delay_samples`)."""
# Parameters of the kernel (:func:`parameters`).
(
    _P_HALF_Q,
    P_R,
    _P_QR,
    _P_QG,
    _P_QB,
    _P_QBG,
    _P_NH,
    P_IMU_RANGE,
    _P_GS_RANGE,
    _P_JITTER,
    _P_WGAIN,
    _P_WLEAD,
) = range(12)


@numba.njit(cache=True)
def _propagate(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    u: float,
    dtr: float,
    dtg: float,
    mdt: float,
    dt: float,
    prm: NDArray[np.float64],
) -> None:  # pragma: no cover
    """Time update x ← F x, P ← F P Fᵀ + Q of one sample (F: docs/models.md).

    u: swept angle (SF regressor); dtr, dtg: time the SINS / GS integrated (0 for a lost
    sample); mdt: ∫ω_n dt of the sample (s_g regressor); dt: elapsed time (bias walks).
    """
    n = x.shape[0]
    x[X_ROLL] += u * x[X_SF] + dtr * x[X_BIAS]
    x[X_GS] += dtg * x[X_GS_BIAS] + mdt * x[X_GS_SF]
    # F P: rows ε and g; then (F P) Fᵀ: columns ε and g. Exact for this sparse F.
    for j in range(n):
        p[X_ROLL, j] += u * p[X_SF, j] + dtr * p[X_BIAS, j]
        p[X_GS, j] += dtg * p[X_GS_BIAS, j] + mdt * p[X_GS_SF, j]
    for i in range(n):
        p[i, X_ROLL] += u * p[i, X_SF] + dtr * p[i, X_BIAS]
        p[i, X_GS] += dtg * p[i, X_GS_BIAS] + mdt * p[i, X_GS_SF]
    p[X_ROLL, X_ROLL] += prm[_P_QR] * dtr
    p[X_GS, X_GS] += prm[_P_QG] * dtg
    p[X_BIAS, X_BIAS] += prm[_P_QB] * dt
    p[X_GS_BIAS, X_GS_BIAS] += prm[_P_QBG] * dt


@numba.njit(cache=True, inline='always')
def _measurement_row(  # pragma: no cover - compiled
    h: NDArray[np.float64],
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h_time: float,
    h_drift: float,
) -> None:
    """The measurement row H of one sample (docs/models.md) into h."""
    h[:] = 0.0
    h[X_ROLL] = 1.0
    h[X_GS] = -1.0
    h[X_OFFSET] = 1.0
    h[X_TIME] = h_time
    h[X_DRIFT] = h_drift
    # sin hα, cos hα by the angle-addition recursion
    s, c = sa, ca
    for k in range(int(prm[_P_NH])):
        h[X_ENC + 2 * k] = s
        h[X_ENC + 2 * k + 1] = c
        s, c = s * ca + c * sa, c * ca - s * sa


@numba.njit(cache=True, inline='always')
def _predicted(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    r: float,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """The predicted measurement h·x̂ and its variance h·P·h + r; P·h into ph."""
    n = x.shape[0]
    pred = 0.0
    for i in range(n):
        pred += h[i] * x[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            if h[j] != 0.0:
                acc += p[i, j] * h[j]
        ph[i] = acc
    sv = r
    for i in range(n):
        sv += h[i] * ph[i]
    return pred, sv


@numba.njit(cache=True)
def _update(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    z: float,
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    h_time: float,
    h_drift: float,
    r_extra: float,
) -> float:  # pragma: no cover
    """Scalar measurement update; returns the normalised innovation squared.

    h_time, h_drift: the regressors of the time offset (ω − ω0) and of the clock drift
    (ω·(t − t0)); r_extra: variance added to the encoder's (the stamp jitter's ω²σ²).
    """
    n = x.shape[0]
    _measurement_row(h, sa, ca, prm, h_time, h_drift)
    pred, sv = _predicted(x, p, h, ph, prm[P_R] + r_extra)
    nu = z - pred
    inv = 1.0 / sv
    for i in range(n):
        x[i] += ph[i] * inv * nu
    for i in range(n):
        ki = ph[i] * inv
        for j in range(n):
            p[i, j] -= ki * ph[j]
    return float(nu * nu * inv)


@numba.njit(cache=True)
def _reanchor(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    z: float,
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    h_time: float,
    h_drift: float,
    r_extra: float,
) -> None:  # pragma: no cover
    """Re-anchor the GS reference on this sample after it lost its inertial angle.

    A saturated platform gyro misses an unknown angle L of the platform's motion, so the
    GS drift g jumps by L. With L diffuse (no prior), the first good measurement tells
    only L: ĝ ← Σ_{i≠g} h_i x̂_i − z, so that the innovation is zero and no other state
    moves; the error of the new ĝ is Σ_{i≠g} h_i e_i + v, which gives its row of P. The
    roll error ε, SF error and bias are then what the SINS carried across the span.
    """
    n = x.shape[0]
    _measurement_row(h, sa, ca, prm, h_time, h_drift)
    h[X_GS] = 0.0
    pred, var = _predicted(x, p, h, ph, prm[P_R] + r_extra)
    x[X_GS] = pred - z
    for j in range(n):
        p[X_GS, j] = ph[j]
        p[j, X_GS] = ph[j]
    p[X_GS, X_GS] = var



def delay_samples(dt: float) -> int:
    """Length of the timing rate's delay line: ``TIMING_RATE_DELAY_S`` in samples of dt."""
    return max(round(TIMING_RATE_DELAY_S / dt), 1)


def parameters(config: RollFilterConfig, dt: float) -> NDArray[np.float64]:
    """The kernel's parameter vector (the ``P_*`` slots) for a configuration and dt."""
    q = config.count_step
    gain = min(dt / TIMING_RATE_TAU_S, 0.5)
    # an average's lag on a ramp is (1 − gain)/gain samples: the lead over the delay line
    lead = delay_samples(dt) * gain / (1.0 - gain)
    qd = config.process_noise()
    return np.array(
        [
            0.5 * q,
            q * q / 12.0,
            qd[0],
            qd[1],
            qd[2],
            qd[3],
            float(config.encoder_harmonics),
            config.roll_gyro_range_dps * DEG
            if math.isfinite(config.roll_gyro_range_dps)
            else 0.0,
            config.gimbal_gyro_range_dps * DEG,
            config.stamp_jitter_s,
            gain,
            lead,
        ]
    )


@numba.njit(cache=True, inline='always')
def _timing_rate(s: NDArray[np.float64], rate: float, prm: NDArray[np.float64]
                 ) -> float:  # pragma: no cover - compiled
    """The roll rate that regresses the timing states, with ``rate`` the newest sample's.

    The rates of the last ``delay_samples`` go through a delay line (the slots after
    ``S_SIZE``), then two exponential averages; their zero-lag combination, extrapolated
    over the delay on their slope, is the rate now without the newest samples' noise.
    """
    if s[_S_WSET] == 0.0:
        s[_S_WSET] = 1.0
        s[_S_W0] = rate
        s[_S_WE1] = rate
        s[_S_WE2] = rate
        s[S_SIZE:] = rate
    slot = S_SIZE + int(s[_S_WNEXT])
    oldest = s[slot]
    s[slot] = rate
    s[_S_WNEXT] = float((int(s[_S_WNEXT]) + 1) % (s.shape[0] - S_SIZE))
    s[_S_WE1] += prm[_P_WGAIN] * (oldest - s[_S_WE1])
    s[_S_WE2] += prm[_P_WGAIN] * (s[_S_WE1] - s[_S_WE2])
    lead = prm[_P_WLEAD]
    return float((2.0 + lead) * s[_S_WE1] - (1.0 + lead) * s[_S_WE2])


@numba.njit(cache=True, inline='always')
def _close_interval(  # pragma: no cover - compiled
    s: NDArray[np.float64],
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    out_x: NDArray[np.float64],
    out_p: NDArray[np.float64],
    m: int,
    t_end: float,
    reasons: int,
    next_index: float,
) -> int:
    """Write the open interval (ending at t_end) to row m, open interval next_index there.

    The interval's columns (:func:`~rollsf_ros.estimation.intervals.close`), then the
    filter's: out_f column 4 the NIS sum, out_i columns 3-5 the skipped, finite-rate and
    NIS samples, x and P at t_end.

    Returns:
        The next free row.
    """
    out_f[m, 4] = s[_S_NIS]
    out_i[m, 3] = int(s[_S_SKIPPED])
    out_i[m, 4] = int(s[_S_NRATE])
    out_i[m, 5] = int(s[_S_NISN])
    out_x[m, :] = x
    out_p[m, :, :] = p
    s[_S_NRATE] = 0.0
    s[_S_SKIPPED] = 0.0
    s[_S_NIS] = 0.0
    s[_S_NISN] = 0.0
    return iv.close(s, out_f, out_i, m, t_end, reasons, next_index)


@numba.njit(cache=True, inline='always')
def _angle_lost(  # pragma: no cover - compiled
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    s: NDArray[np.float64],
    state: int,
    lost_slot: int,
    last_rate: float,
    missing: float,
    dt: float,
    reading_ok: bool,
    used: bool,
    sensor_range: float,
) -> None:
    """One channel's (SINS or GS) angle lost at this sample: a jump of its state with a σ.

    The angle predicted from the last rate is taken off the state; its σ (a fraction of it
    plus a floor, and up to a range per sample for a clipped reading) adds to that of the
    jumps since the channel was last used, linearly, since consecutive losses have one sign.
    """
    lost = last_rate * missing
    if not reading_ok:
        lost += last_rate * dt
    if missing > 0.0 or not used:
        x[state] -= lost
        sig = JUMP_FRACTION * abs(lost) + JUMP_FLOOR
        if not used and reading_ok:
            sig += sensor_range * dt
        old = s[lost_slot]
        s[lost_slot] = old + sig
        p[state, state] += s[lost_slot] ** 2 - old * old
    else:
        s[lost_slot] = 0.0




@numba.njit(cache=True)
def filter_samples(
    t: NDArray[np.float64],
    rate: NDArray[np.float64],
    residual: NDArray[np.float64],
    enc: NDArray[np.float64],
    bits: NDArray[np.int64],
    dt: float,
    period: float,
    prm: NDArray[np.float64],
    s: NDArray[np.float64],
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    out_x: NDArray[np.float64],
    out_p: NDArray[np.float64],
) -> int:  # pragma: no cover
    """Filter the samples; write each closed interval (with x and P at its end) to out.

    The interval bookkeeping is :mod:`~rollsf_ros.estimation.intervals`', as in the paper's
    kernel, so the intervals and their reasons are the same. out_f rows: t_start, t_end,
    sins, gs, nis sum; out_i rows: index, samples, reason bits, skipped, finite-rate
    samples, nis count. Returns the number of rows written.
    """
    n = x.shape[0]
    h = np.zeros(n)
    ph = np.zeros(n)
    w = 0.0  # the timing states' rate: set at every finite rate, which an update needs
    m = 0
    for k in range(t.shape[0]):
        tk = t[k]
        if s[iv.S_STARTED] == 0.0:
            if iv.start(s, tk, enc[k]):
                s[_S_ENC0] = enc[k]
                # t0: z = 0 − (0 − α_enc,0) − α_enc,0 (+ q/2) = o + e(α0) + v0
                mid = enc[k] + prm[_P_HALF_Q]
                s[_S_NIS] += _update(
                    x, p, prm[_P_HALF_Q], math.sin(mid), math.cos(mid), prm, h, ph, 0.0, 0.0,
                    0.0)
                s[_S_NISN] += 1.0
            continue
        if not iv.admit(s, tk):
            continue
        step = tk - s[iv.S_TPREV]
        gap, j, reasons = iv.locate(s, tk, dt, period)
        if j > s[iv.S_CUR]:
            m = _close_interval(s, x, p, out_f, out_i, out_x, out_p, m, s[iv.S_TPREV], reasons,
                                float(j))
            reasons = GAP if gap else 0
        flags = bits[k]
        # --- what this sample lost: missing time (gap), SINS and GS readings
        missing = step - dt if gap else 0.0
        rate_ok = math.isfinite(rate[k])
        res_ok = math.isfinite(residual[k])
        gs_ok = res_ok and (flags & GIMBAL_SAT) == 0
        sins_ok = rate_ok and (flags & IMU_SAT) == 0
        reasons |= iv.take(s, tk, rate[k], residual[k], dt)
        one_plus = 1.0 + x[X_SF]
        u = 0.0
        dtr = 0.0
        if rate_ok:
            s[_S_GB] += rate[k] * dt
            s[_S_NRATE] += 1.0
            u = rate[k] * dt / one_plus
            dtr = dt
        mdt = 0.0
        dtg = 0.0
        if res_ok:
            s[_S_GR] += residual[k] * dt
            mdt = residual[k] * dt
            dtg = dt
        _propagate(x, p, u, dtr, dtg, mdt, step, prm)
        # angles lost over a gap, at a non-finite reading, or clipped (saturation): SINS, GS
        _angle_lost(x, p, s, X_ROLL, _S_SINSLOST, s[_S_LASTRATE], missing, dt, rate_ok,
                    sins_ok, prm[P_IMU_RANGE])
        # a clipped platform gyro: the GS is re-anchored on its next good sample (no σ
        # guessed for the missed angle, which can exceed the range per sample)
        gs_sat = res_ok and not gs_ok
        if gs_sat:
            s[_S_ANCHOR] = 1.0
        _angle_lost(x, p, s, X_GS, _S_GSLOST, s[_S_LASTRES], missing, dt, res_ok,
                    gs_ok or gs_sat, prm[_P_GS_RANGE])
        if rate_ok:
            s[_S_LASTRATE] = rate[k] / one_plus
            # not the sample's rate: its noise is in ε's latest increments, and the offset
            # would fit it (docs/models.md, "The timing states' rate")
            w = _timing_rate(s, s[_S_LASTRATE], prm)
        if res_ok:
            s[_S_LASTRES] = residual[k]
        enc_ok = math.isfinite(enc[k])
        reasons |= iv.unwrap_encoder(s, enc[k])
        reasons |= flags
        if sins_ok and gs_ok and enc_ok:
            z = s[_S_GB] - (s[_S_GR] - s[iv.S_ENCLAST]) - s[_S_ENC0] + prm[_P_HALF_Q]
            # the harmonics' argument: the middle of the count (the reading's mean)
            mid = enc[k] + prm[_P_HALF_Q]
            jit = w * prm[_P_JITTER]
            if s[_S_ANCHOR] != 0.0:
                s[_S_ANCHOR] = 0.0
                _reanchor(x, p, z, math.sin(mid), math.cos(mid), prm, h, ph, w - s[_S_W0],
                          w * (tk - s[iv.S_T0]), jit * jit)
            else:
                s[_S_NIS] += _update(x, p, z, math.sin(mid), math.cos(mid), prm, h, ph,
                                     w - s[_S_W0], w * (tk - s[iv.S_T0]), jit * jit)
                s[_S_NISN] += 1.0
            s[S_UPDATES] += 1.0
        else:
            s[_S_SKIPPED] += 1.0
        s[iv.S_REASONS] = float(reasons)
        if tk >= iv.boundary(s, dt, period):
            m = _close_interval(s, x, p, out_f, out_i, out_x, out_p, m, tk, reasons,
                                s[iv.S_CUR] + 1.0)
            s[iv.S_REASONS] = 0.0
    return m
