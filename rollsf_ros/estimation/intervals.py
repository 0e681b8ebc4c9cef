"""Interval bookkeeping shared by the estimators' numba kernels.

The paper's rule for cutting a sample stream into correction intervals: t0, the checks of
each sample's stamp, stamp gaps, the boundary rule, the encoder unwrap and closing an
interval, with the reason bits an interval is rejected for. Both kernels
(:mod:`rollsf_ros.estimation.estimators`, :mod:`rollsf_ros.estimation.filter_kernel`) keep this
state in the first ``S_SIZE`` slots of their state vector and their own slots after it.
Conventions: docs/models.md, "The paper's estimator".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba
import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

GAP_FACTOR = 1.5
"""A stamp step above this many sample periods is a gap (samples missing)."""

# Reason bits, in the order they are reported (the first that applies is the reason).
BACKWARDS = 1
GAP = 2
NONFINITE = 4
GIMBAL_SAT = 8
IMU_SAT = 16
LOW_RATE = 32
REASONS: tuple[tuple[int, str], ...] = (
    (BACKWARDS, 'stamp_backwards'),
    (GAP, 'gap'),
    (NONFINITE, 'nonfinite'),
    (GIMBAL_SAT, 'gimbal_saturation'),
    (IMU_SAT, 'imu_saturation'),
    (LOW_RATE, 'low_rate'),
)
"""Rejection reasons, most basic first: an interval reports the first one that applies."""

def sample_arrays(
    t: ArrayLike,
    roll_rate: ArrayLike,
    residual_rate: ArrayLike,
    encoder_angle: ArrayLike,
    flags: ArrayLike | None,
    imu_flags: ArrayLike | None,
    *,
    residual_rate_limit: float | None,
    roll_rate_limit: float | None,
    gaps: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
           NDArray[np.float64], NDArray[np.int64]]:
    """The inputs every estimator's ``update`` takes, checked, with the saturation bits.

    Args:
        t: Stamps, s, (n,).
        roll_rate: Raw SINS roll-gyro rate, rad/s, (n,).
        residual_rate: Platform MEMS gyro rate, rad/s, (n,).
        encoder_angle: Platform angle relative to the body, rad, (n,).
        flags: Gimbal MEMS saturation flags, bool (n,), or None.
        imu_flags: IMU roll-gyro saturation flags, bool (n,), or None.
        residual_rate_limit: |residual_rate| at or above it is a gimbal saturation (None: off).
        roll_rate_limit: |roll_rate| at or above it is an IMU saturation (None: off).
        gaps: Samples inside a gap too long to bridge, bool (n,), or None.

    Returns:
        t, roll rate, residual rate, encoder angle as contiguous float64, and per-sample
        reason bits (gimbal and IMU saturation).

    Raises:
        ValueError: The arrays are not 1-D of one length.
    """
    ts = np.ascontiguousarray(t, dtype=np.float64)
    arrays = []
    for name, a in (('roll_rate', roll_rate), ('residual_rate', residual_rate),
                    ('encoder_angle', encoder_angle)):
        arr = np.ascontiguousarray(a, dtype=np.float64)
        if ts.ndim != 1 or arr.shape != ts.shape:
            msg = f'{name} must be 1-D with the length of t {ts.shape}, got {arr.shape}'
            raise ValueError(msg)
        arrays.append(arr)
    rate, residual, enc = arrays
    n = ts.shape[0]
    bits = np.zeros(n, dtype=np.int64)
    for given, limit, values, bit, name in (
        (flags, residual_rate_limit, residual, GIMBAL_SAT, 'flags'),
        (imu_flags, roll_rate_limit, rate, IMU_SAT, 'imu_flags'),
        (gaps, None, rate, GAP, 'gaps'),
    ):
        hit = np.zeros(n, dtype=bool)
        if given is not None:
            g = np.asarray(given, dtype=bool)
            if g.shape != ts.shape:
                msg = f'{name} must be 1-D with the length of t {ts.shape}, got {g.shape}'
                raise ValueError(msg)
            hit |= g
        if limit is not None:
            with np.errstate(invalid='ignore'):
                hit |= np.abs(values) >= limit
        bits[hit] |= bit
    return ts, rate, residual, enc, bits


def sample_period(t: ArrayLike) -> float:
    """The median step between increasing finite stamps, s: a record's dt when not given.

    Raises:
        ValueError: t has fewer than 2 increasing finite stamps.
    """
    steps = np.diff(np.asarray(t, dtype=np.float64))
    steps = steps[np.isfinite(steps) & (steps > 0.0)]
    if steps.size == 0:
        msg = 'dt cannot be inferred: t needs at least 2 increasing finite stamps'
        raise ValueError(msg)
    return float(np.median(steps))


# State slots (float64; integer fields are exact below 2**53). A kernel's own slots follow
# from S_SIZE on.
(
    S_STARTED,  # 1 once t0 is set
    S_T0,  # t0, s
    S_TPREV,  # stamp of the last sample taken, s
    S_TSTART,  # stamp closing the previous interval, s
    S_CUR,  # index of the open interval
    S_N,  # samples in the open interval
    S_REASONS,  # reason bits of the open interval
    S_SINS,  # Σ ω_x dt over the open interval, rad
    S_GSRES,  # Σ ω_n dt over the open interval, rad
    S_ENCPREV,  # last finite encoder reading, rad
    S_ENCOFF,  # whole turns added by the unwrap, rad
    S_ENCLAST,  # last unwrapped reading, rad
    S_ENCSTART,  # unwrapped reading at the open interval's start, rad
    S_ENCBAD,  # 1 after a non-finite reading until the next finite one
    S_BACKWARDS,  # samples skipped: stamp not advancing
    S_NONFINITE_T,  # samples skipped: stamp (or, before t0, encoder) not finite
    S_GAPS,  # stamp gaps
) = range(17)
S_SIZE = 17


def skip_counters(s: NDArray[np.float64]) -> dict[str, int]:
    """The samples an estimator with state ``s`` skipped, and the stamp gaps it saw."""
    return {'stamp_backwards': int(s[S_BACKWARDS]),
            'skipped_nonfinite': int(s[S_NONFINITE_T]), 'gaps': int(s[S_GAPS])}


@numba.njit(cache=True, inline='always')
def start(s: NDArray[np.float64], tk: float, enc_k: float) -> bool:  # pragma: no cover
    """Set t0 on this sample if its stamp and encoder reading are finite; else count it.

    Returns:
        Whether t0 was set.
    """
    if math.isfinite(tk) and math.isfinite(enc_k):
        s[S_STARTED] = 1.0
        s[S_T0] = tk
        s[S_TPREV] = tk
        s[S_TSTART] = tk
        s[S_ENCPREV] = enc_k
        s[S_ENCSTART] = enc_k
        s[S_ENCLAST] = enc_k
        s[S_CUR] = 1.0
        return True
    s[S_NONFINITE_T] += 1.0
    return False


@numba.njit(cache=True, inline='always')
def admit(s: NDArray[np.float64], tk: float) -> bool:  # pragma: no cover
    """Whether a sample after t0 is taken: its stamp finite and advancing.

    A sample that is not is skipped, counted, and rejects the open interval (the node must
    survive a misordered stream).
    """
    if not math.isfinite(tk):
        s[S_NONFINITE_T] += 1.0
        s[S_REASONS] = float(int(s[S_REASONS]) | NONFINITE)
        return False
    if tk <= s[S_TPREV]:
        s[S_BACKWARDS] += 1.0
        s[S_REASONS] = float(int(s[S_REASONS]) | BACKWARDS)
        return False
    return True


@numba.njit(cache=True, inline='always')
def locate(
    s: NDArray[np.float64], tk: float, dt: float, period: float
) -> tuple[bool, float, int]:  # pragma: no cover
    """A taken sample's gap, interval and the open interval's reasons with it.

    Interval i holds stamps in ``(t_{i-1} + dt/2, t_i + dt/2]``. An index above the open
    one means the open interval's boundary sample never came: the caller closes it at the
    last sample (``S_TPREV``) before calling :func:`take`.

    Returns:
        Whether the stamp step is a gap (counted), the sample's interval index, and the
        open interval's reason bits (with the gap's).
    """
    gap = tk - s[S_TPREV] > GAP_FACTOR * dt
    if gap:
        s[S_GAPS] += 1.0
    j = max(math.ceil((tk - s[S_T0] - 0.5 * dt) / period), s[S_CUR])
    reasons = int(s[S_REASONS])
    if gap:
        reasons |= GAP
    return gap, j, reasons


@numba.njit(cache=True, inline='always')
def take(
    s: NDArray[np.float64], tk: float, rate_k: float, residual_k: float, dt: float
) -> int:  # pragma: no cover
    """Count the sample into the open interval and add its finite rates to the sums.

    Returns:
        ``NONFINITE`` if a rate is not finite, else 0.
    """
    s[S_N] += 1.0
    s[S_TPREV] = tk
    bad = 0
    if math.isfinite(rate_k):
        s[S_SINS] += rate_k * dt
    else:
        bad = NONFINITE
    if math.isfinite(residual_k):
        s[S_GSRES] += residual_k * dt
    else:
        bad = NONFINITE
    return bad


@numba.njit(cache=True, inline='always')
def unwrap_encoder(s: NDArray[np.float64], enc_k: float) -> int:  # pragma: no cover
    """Unwrap a reading by whole turns into ``S_ENCLAST``.

    The unwrap is the identity for a continuous reading moving less than π per sample, so
    an interval's encoder increment is then exactly enc(t_end) − enc(t_start).

    Returns:
        ``NONFINITE`` for a non-finite reading or the first finite one after it (that step
        spans a lost reading, maybe across a boundary), else 0.
    """
    if math.isfinite(enc_k):
        two_pi = 2.0 * math.pi
        d = enc_k - s[S_ENCPREV]
        s[S_ENCOFF] -= two_pi * math.floor(d / two_pi + 0.5)
        s[S_ENCPREV] = enc_k
        s[S_ENCLAST] = enc_k + s[S_ENCOFF]
        if s[S_ENCBAD] != 0.0:
            s[S_ENCBAD] = 0.0
            return NONFINITE
        return 0
    s[S_ENCBAD] = 1.0
    return NONFINITE


@numba.njit(cache=True)
def boundary(s: NDArray[np.float64], dt: float, period: float) -> float:  # pragma: no cover
    """Stamp at or past which a sample closes the open interval (within dt/2 of t_i), s."""
    return float(s[S_T0] + s[S_CUR] * period - 0.5 * dt)


@numba.njit(cache=True, inline='always')
def close(
    s: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    m: int,
    t_end: float,
    reasons: int,
    next_index: float,
) -> int:  # pragma: no cover
    """Write the open interval, ending at t_end, to row m; open interval next_index.

    out_f columns 0-3: t_start, t_end, SINS and GS increments; out_i columns 0-2: index,
    samples, reason bits. The open interval's reasons are the caller's to reset.

    Returns:
        The next free row.
    """
    out_f[m, 0] = s[S_TSTART]
    out_f[m, 1] = t_end
    out_f[m, 2] = s[S_SINS]
    out_f[m, 3] = s[S_GSRES] - (s[S_ENCLAST] - s[S_ENCSTART])
    out_i[m, 0] = int(s[S_CUR])
    out_i[m, 1] = int(s[S_N])
    out_i[m, 2] = reasons
    s[S_CUR] = next_index
    s[S_TSTART] = t_end
    s[S_N] = 0.0
    s[S_SINS] = 0.0
    s[S_GSRES] = 0.0
    s[S_ENCSTART] = s[S_ENCLAST]
    return m + 1
