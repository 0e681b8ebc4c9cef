"""Navigation-against-truth figures over arrays, shared by the run report and Monte Carlo.

Both the report (from a bag) and :mod:`rollsf_ros.montecarlo` (from the offline chain)
compute the same three figures; they are defined once here, so the two cannot disagree:

- the effective roll-gyro SF error ``Σ measured Δθx / Σ true Δθx − 1`` over the same
  intervals (it holds the bias and misalignment contributions at the flight's spin);
- the effective roll-rate error a lane leaves, ``Σ(K·Δθx,meas − b·dt) / Σ Δθx,true − 1``;
- the cross-track position error: the horizontal error along the unit vector left of the
  true horizontal track, the track being the true horizontal velocity (the displacement
  since the start where the vehicle does not move horizontally, north failing that).

Pure numpy; the callers pair their samples (same intervals) before calling.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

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
