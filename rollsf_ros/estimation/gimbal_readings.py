"""The gimbal's readings and the SINS roll between their samples, one rule set.

The rules by which the GS aligner (:mod:`rollsf_ros.estimation.alignment`) and the report
(:mod:`rollsf_ros.report.pairing`) read the streams between their stamps: the platform
gyro's inertial angle Φ (its sample interval, the angle swept over each step, Φ between
samples), the raw SINS roll Γ between its samples, and the encoder's reading unwrapped
against the SINS and fitted with a straight line around a stamp.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
TWO_PI = 2.0 * math.pi
GYRO_PERIOD_STEPS = 9
"""Stamp steps of the platform gyro whose median is taken as its sample interval."""


def gyro_sample_interval(stamp_ns: IntArray) -> int:
    """The platform gyro's sample interval h: the median of its first stamp steps, ns."""
    return int(np.median(np.diff(stamp_ns[:GYRO_PERIOD_STEPS + 1])))


def platform_angle_steps(
    step_ns: IntArray, rate_before: FloatArray, rate: FloatArray, h_ns: int
) -> tuple[FloatArray, IntArray]:
    """The platform's inertial angle Φ swept over each stamp step of its gyro, rad.

    A sample is the average rate over its own window ``(t − h, t]``; the rest of a longer
    step (lost samples) is bridged with the mean of the rates either side.

    Args:
        step_ns: Stamp steps, ns.
        rate_before: The rate of the sample that opens each step, rad/s.
        rate: The rate of the sample that closes it, rad/s.
        h_ns: The gyro's sample interval (:func:`gyro_sample_interval`), ns.

    Returns:
        Φ's increment over each step, and the part of the step the closing sample covers.
    """
    cover = np.minimum(step_ns, h_ns)
    mean = 0.5 * (rate_before + rate)
    inc: FloatArray = rate * (cover * 1e-9) + mean * ((step_ns - cover) * 1e-9)
    return inc, cover


def platform_angle_at(
    stamp_ns: IntArray, rate: FloatArray, phi: FloatArray, cover: IntArray, t: IntArray
) -> FloatArray:
    """Φ(t) between the gyro's samples (:func:`platform_angle_steps`), extrapolated past them.

    Args:
        stamp_ns: Gyro stamps, ns.
        rate: Its rates, rad/s.
        phi: Φ at the stamps, rad.
        cover: The part of the step before each stamp its sample covers, ns.
        t: Where Φ is wanted, ns.
    """
    j = np.searchsorted(stamp_ns, t, side='left')
    out = np.empty(t.size)
    before = j == 0
    after = j >= stamp_ns.size
    inside = ~(before | after)
    if np.any(before):
        r1 = rate[1] if rate.size > 1 else 0.0
        out[before] = phi[0] - r1 * ((stamp_ns[0] - t[before]) * 1e-9)
    if np.any(after):
        out[after] = phi[-1] + rate[-1] * ((t[after] - stamp_ns[-1]) * 1e-9)
    ji = j[inside]
    ti = t[inside]
    start = stamp_ns[ji] - cover[ji]
    in_window = ti >= start
    mean = 0.5 * (rate[ji - 1] + rate[ji])
    out[inside] = np.where(
        in_window, phi[ji] - rate[ji] * ((stamp_ns[ji] - ti) * 1e-9),
        phi[ji - 1] + mean * ((ti - stamp_ns[ji - 1]) * 1e-9))
    return out


def sins_roll_at(
    stamp_ns: IntArray, roll: FloatArray, rate: FloatArray, t: IntArray
) -> FloatArray:
    """Γ(t), the raw SINS roll between its samples: linear in each (its average rate).

    Past either end, extrapolated with the first (last) interval's rate.

    Args:
        stamp_ns: Interval ends, ns (the first: the start of the first interval).
        roll: Γ there, rad.
        rate: The rate of the interval ending at each stamp, rad/s (the first unused).
        t: Where Γ is wanted, ns.
    """
    i = np.clip(np.searchsorted(stamp_ns, t, side='left'), 1, stamp_ns.size - 1)
    i[t > stamp_ns[-1]] = stamp_ns.size - 1
    out: FloatArray = roll[i] - rate[i] * ((stamp_ns[i] - t) * 1e-9)
    return out


def encoder_turns(d_raw: FloatArray, d_gamma: FloatArray, turns0: float = 0.0) -> FloatArray:
    """Whole turns to take off each encoder reading, unwrapped against the SINS.

    The platform is still, so the encoder angle changes as −dγ_B: each step's turn count
    is the whole turns by which the reading's change misses that (never the nearest turn
    of the reading alone: a 50 ms hole at 3600 °/s is half a turn).

    Args:
        d_raw: Change of the raw (wrapped or not) reading over each step, rad.
        d_gamma: Change of the raw SINS roll γ_B over the same steps, rad.
        turns0: Turns before the first step.

    Returns:
        The turns at the end of each step.
    """
    out: FloatArray = turns0 + np.cumsum(np.floor((d_raw + d_gamma) / TWO_PI + 0.5))
    return out


def encoder_line_fit(
    stamp_ns: IntArray, d: FloatArray, t: IntArray, half_ns: int, d_pair: FloatArray
) -> FloatArray:
    """d(t) from a straight line fitted to the encoder's readings within ± the half-window.

    Averages the stamp jitter of the readings (ω·σ_t each: 0.072° for 20 µs at 3600 °/s)
    over the window; where fewer than 3 readings fall in it, the two-point value stays.

    Args:
        stamp_ns: The readings' stamps (gimbal offset taken off), ns.
        d: The reading plus the SINS roll there, d = θ + γ_B, rad.
        t: Where d is wanted, ns.
        half_ns: Half the fit window, ns.
        d_pair: d at ``t`` from the two readings either side (kept where no line is fitted).
    """
    et, ed = stamp_ns, d
    lo = np.searchsorted(et, t - half_ns, side='left')
    hi = np.searchsorted(et, t + half_ns, side='right')
    width = int(np.max(hi - lo)) if t.size else 0
    if width < 3:
        return d_pair
    idx = lo[:, None] + np.arange(width)[None, :]
    use = idx < hi[:, None]
    idx = np.minimum(idx, et.size - 1)
    x = np.where(use, (et[idx] - t[:, None]) * 1e-9, 0.0)
    ref = ed[np.minimum(lo, et.size - 1)][:, None]
    y = np.where(use, ed[idx] - ref, 0.0)
    n = use.sum(axis=1).astype(np.float64)
    sx, sy = x.sum(axis=1), y.sum(axis=1)
    sxx, sxy = (x * x).sum(axis=1), (x * y).sum(axis=1)
    det = n * sxx - sx * sx
    ok = (n >= 3) & (det > 0)
    # the line's value at x = 0 (the stamp itself)
    a = np.where(ok, (sy * sxx - sx * sxy) / np.where(ok, det, 1.0), 0.0)
    return np.where(ok, ref[:, 0] + a, d_pair)
