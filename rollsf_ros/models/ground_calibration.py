"""The gimbal board's ground calibration: its MEMS gyro's SF error from a swing at rest.

Before launch, with the body at rest on the launcher, the rate loop swings the platform
through a square wave (the swing is the gimbal's to fly, on its own loop:
:class:`~rollsf_ros.models.gimbal.Gimbal`, ``GimbalConfig.ground_calibration_s``); the
encoder is the reference, and the least-squares fit of ∫reading − encoder angle on that
angle gives ŝ_g and, from the scatter of the per-period fits, its 1σ
(:func:`estimate_sf_error`). Theory: docs/aiding.md,
"Ground calibration: the platform gyro's SF on the launcher".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = [
    'GROUND_PERIODS',
    'GroundCalibration',
    'estimate_sf_error',
]

FloatArray = NDArray[np.float64]

GROUND_PERIODS = 3
"""Fewest whole swing periods in a ground calibration: its 1σ is their scatter."""


@dataclass(frozen=True)
class GroundCalibration:
    """The board's pre-launch estimate of its MEMS gyro's scale-factor error.

    Attributes:
        sf_error: Estimated SF error ŝ_g (fraction).
        sigma: Its 1σ, from the scatter of the per-period estimates (fraction).
        periods: Whole swing periods that scatter is taken over.
    """

    sf_error: float
    sigma: float
    periods: int


def estimate_sf_error(reading: FloatArray, encoder_angle: FloatArray, dt: float,
                      period_samples: int) -> GroundCalibration:
    """The platform gyro's SF error from a swing with the body at rest (encoder = reference).

    Least squares of ∫reading − encoder angle on that angle, with a bias (the Earth rate's
    roll component included), an offset and the encoder's first two harmonics: over the whole
    swing for ŝ_g, and over each whole period for the scatter that gives its 1σ.

    Args:
        reading: MEMS readings, interval averages over each dt, rad/s, shape (n,).
        encoder_angle: Encoder angles at the n + 1 interval ends, rad.
        dt: Sample interval, s.
        period_samples: Samples per swing period.

    Returns:
        The estimate and its 1σ.

    Raises:
        ValueError: If the shapes disagree or fewer than three periods were swung.
    """
    n = reading.shape[0]
    periods = n // period_samples if period_samples > 0 else 0
    if encoder_angle.shape != (n + 1,) or periods < GROUND_PERIODS:
        msg = (
            f'estimate_sf_error needs n readings, n + 1 encoder angles and at least '
            f'{GROUND_PERIODS} periods, got {n}, {encoder_angle.shape[0]} and {periods}'
        )
        raise ValueError(msg)
    integral = np.concatenate(([0.0], np.cumsum(reading) * dt))

    def fit(lo: int, hi: int) -> float:
        theta = encoder_angle[lo:hi]
        angle = theta - theta[0]
        t = np.arange(hi - lo) * dt
        design = np.column_stack([angle, t, np.ones(hi - lo), np.sin(theta), np.cos(theta),
                                  np.sin(2.0 * theta), np.cos(2.0 * theta)])
        rhs = integral[lo:hi] - integral[lo] - angle
        solution, *_ = np.linalg.lstsq(design, rhs, rcond=None)
        return float(solution[0])

    parts = np.array([fit(i * period_samples, (i + 1) * period_samples + 1)
                      for i in range(periods)])
    sigma = float(np.std(parts, ddof=1) / math.sqrt(periods))
    return GroundCalibration(sf_error=fit(0, n + 1), sigma=sigma, periods=periods)
