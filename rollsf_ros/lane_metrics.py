"""The figures of a lane against the truth, defined once for the report and Monte Carlo.

The report (from a bag: :mod:`rollsf_ros.report`), Monte Carlo (from the offline chain:
:mod:`rollsf_ros.montecarlo`) and the figure scripts (``tools/*_figures.py``) pair their
samples and call these, so that no two of them can define a figure differently:

- the effective roll-gyro SF error ``Σ measured Δθx / Σ true Δθx − 1`` over the same
  intervals (it holds the bias and misalignment contributions at the flight's spin);
- the effective roll-rate error a lane leaves, ``Σ(K·Δθx,meas − b·dt) / Σ Δθx,true − 1``,
  over the flight's last correction interval, the same span for every lane;
- the cross-track position error: the horizontal error along the unit vector left of the
  true horizontal track, the track being the true horizontal velocity (the displacement
  since the start where the vehicle does not move horizontally, north failing that);
- a lane's largest roll error after its first accepted correction (every sample of an
  *uncorrected* lane: one without a corrector, whose bag has no ``/<lane>/sf/correction``
  topic, whatever its name), and the share of the reference drift it removes, the
  reference being the uncorrected lane's largest roll error over the flight.

Pure numpy; nothing here imports rclpy or another module of the package.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from collections.abc import Iterable

    from numpy.typing import ArrayLike, NDArray

__all__ = [
    'AFTER_SLACK_S',
    'STILL_MPS',
    'after_first_correction',
    'applied_rate_error',
    'cross_track',
    'drift_left_pct',
    'drift_removed_pct',
    'effective_sf_error',
    'rate_window_s',
    'reference_lane',
    'track_direction',
    'worst_roll_error',
]

STILL_MPS = 1e-9
"""Horizontal speed (or displacement, m) below which it gives no track direction."""


def effective_sf_error(measured: ArrayLike, true: ArrayLike) -> float:
    """Effective SF error ``Σ measured / Σ true − 1`` of angle increments over the same intervals.

    Args:
        measured: Measured roll angle increments, rad.
        true: True roll angle increments over the same intervals, rad.

    Returns:
        The SF error (fraction); NaN where the true angle swept is 0.
    """
    swept_true = float(np.sum(np.asarray(true, dtype=np.float64)))
    swept_meas = float(np.sum(np.asarray(measured, dtype=np.float64)))
    return swept_meas / swept_true - 1.0 if swept_true != 0.0 else math.nan


def applied_rate_error(
    correction: ArrayLike,
    measured: ArrayLike,
    bias: ArrayLike,
    dt: ArrayLike,
    true: ArrayLike,
) -> float:
    """Effective roll-rate error of a lane: ``Σ(K·Δθx,meas − b·dt) / Σ Δθx,true − 1``.

    Args:
        correction: K applied to each measured increment (scalar or per increment).
        measured: Measured roll angle increments, rad.
        bias: Roll-gyro bias subtracted after scaling, rad/s (scalar or per increment).
        dt: Length of each increment's interval, s (scalar or per increment).
        true: True roll angle increments over the same intervals, rad.

    Returns:
        The rate error (fraction); NaN where the true angle swept is 0.
    """
    k = np.asarray(correction, dtype=np.float64)
    m = np.asarray(measured, dtype=np.float64)
    b = np.asarray(bias, dtype=np.float64)
    h = np.asarray(dt, dtype=np.float64)
    applied = float(np.sum(np.broadcast_to(k * m - b * h, np.broadcast_shapes(m.shape, h.shape))))
    swept_true = float(np.sum(np.asarray(true, dtype=np.float64)))
    return applied / swept_true - 1.0 if swept_true != 0.0 else math.nan


def rate_window_s(last_intervals_s: Iterable[float]) -> float:
    """The span of every lane's rate error: the longest last correction interval of any lane.

    One span for every lane of a flight, so that a lane correcting every 0.1 s is judged
    beside a 5 s one over the same 5 s, not over 0.1 s of angle random walk.

    Args:
        last_intervals_s: Each lane's last correction interval (or its period), s.

    Returns:
        The span, s (0 without any).
    """
    return max(last_intervals_s, default=0.0)


def track_direction(
    velocity: ArrayLike, displacement: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Unit horizontal direction of the true track, (N, 2) east/north.

    Args:
        velocity: True ENU velocity, (N, ≥2) or (≥2,), m/s.
        displacement: True ENU displacement since the start, same shape, m: the direction
            where the vehicle does not move horizontally (None: north there).

    Returns:
        Unit vectors (N, 2).
    """
    v = np.atleast_2d(np.asarray(velocity, dtype=np.float64))[:, :2]
    north = np.broadcast_to(np.array([0.0, 1.0]), v.shape)
    d = north if displacement is None else np.atleast_2d(np.asarray(displacement))[:, :2]
    speed = np.hypot(v[:, 0], v[:, 1])[:, None]
    dist = np.hypot(d[:, 0], d[:, 1])[:, None]
    fallback = np.where(dist > STILL_MPS, d / np.where(dist > STILL_MPS, dist, 1.0), north)
    out = np.where(speed > STILL_MPS, v / np.where(speed > STILL_MPS, speed, 1.0), fallback)
    return np.asarray(out, dtype=np.float64)


def cross_track(error: ArrayLike, direction: ArrayLike) -> NDArray[np.float64]:
    """Cross-track position error, positive left of the track, m.

    Args:
        error: ENU position error (navigation − truth), (N, ≥2) or (≥2,), m.
        direction: Unit horizontal track direction (east, north), (N, 2) or (2,).

    Returns:
        (N,) cross-track errors (ẑ × u component).
    """
    e = np.atleast_2d(np.asarray(error, dtype=np.float64))
    u = np.atleast_2d(np.asarray(direction, dtype=np.float64))
    return np.asarray(-e[:, 0] * u[:, 1] + e[:, 1] * u[:, 0], dtype=np.float64)


AFTER_SLACK_S = 1e-9
"""A sample at a correction's end, to rounding, is not after it, s."""


def after_first_correction(
    t: NDArray[np.float64], first_correction: float | None, *, corrected: bool
) -> NDArray[np.bool_]:
    """The samples after a lane's first accepted correction.

    Args:
        t: Sample times, s, on the corrector's clock (its t0 the flight's).
        first_correction: End of the lane's first accepted interval, s (None: none).
        corrected: Whether the lane has a corrector (a bag's ``/<lane>/sf/correction``
            topic, recorded even when empty).

    Returns:
        Every sample of an uncorrected lane; none of a corrected one that accepted no
        interval.
    """
    if not corrected:
        return np.ones(t.shape, dtype=bool)
    if first_correction is None:
        return np.zeros(t.shape, dtype=bool)
    return np.asarray(t > first_correction + AFTER_SLACK_S)


def worst_roll_error(error: NDArray[np.float64], after: NDArray[np.bool_]) -> float:
    """The largest |roll error| over the samples ``after`` (NaN where there are none).

    Args:
        error: Roll error (lane − truth) per sample, any unit.
        after: The samples to judge (:func:`after_first_correction`).

    Returns:
        The largest magnitude, in the unit of ``error``; NaN where a sample's is NaN.
    """
    return float(np.max(np.abs(error[after]))) if after.any() else math.nan


def reference_lane(corrected: Iterable[tuple[str, bool]]) -> str | None:
    """The lane whose drift the others are judged against: the first uncorrected one.

    Args:
        corrected: (lane, whether it has a corrector), in the lanes' order.

    Returns:
        Its name; None when every lane is corrected.
    """
    return next((name for name, has in corrected if not has), None)


def drift_left_pct(worst: float, reference_worst: float) -> float:
    """``100·worst / reference_worst``: the share of the reference drift a lane leaves, %.

    Args:
        worst: The lane's :func:`worst_roll_error` after its first correction.
        reference_worst: The :func:`reference_lane`'s over the flight.

    Returns:
        The share; NaN (``math.nan``) without a lane figure or a finite, non-zero
        reference.
    """
    if math.isnan(worst) or not (math.isfinite(reference_worst) and reference_worst != 0.0):
        return math.nan
    return 100.0 * worst / reference_worst


def drift_removed_pct(worst: float, reference_worst: float) -> float:
    """``100·(1 − |worst| / |reference_worst|)``: what :func:`drift_left_pct` leaves, %.

    Args:
        worst: The lane's :func:`worst_roll_error` after its first correction.
        reference_worst: The :func:`reference_lane`'s over the flight.

    Returns:
        The share removed; NaN (``math.nan``) without a lane figure or a finite, non-zero
        reference.
    """
    if math.isnan(worst) or not (math.isfinite(reference_worst) and reference_worst != 0.0):
        return math.nan
    return 100.0 * (1.0 - abs(worst) / abs(reference_worst))
