"""The platform gyro's bias calibrated at rest on the launcher, against the known Earth rate.

Theory and figures: docs/models.md, "The pre-launch phase".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.models.checks import check_range

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = [
    'BLOCK_S',
    'BiasCalibration',
    'RestGyro',
    'calibrate_at_rest',
    'calibrate_bias',
    'calibration_sigma',
    'rest_readings',
]

BLOCK_S = 0.1
"""Readings are averaged over blocks of this length before the filter (the in-run bias
moves by 0.1 % of its correlation time over a block: it is constant within one)."""


@dataclass(frozen=True, kw_only=True)
class RestGyro:
    """What the calibration assumes of the platform gyro (SI).

    Args:
        repeatability: Turn-on bias 1σ (with the launch shift's), rad/s.
        instability: Stationary 1σ of the Gauss–Markov in-run bias, rad/s.
        correlation_time_s: Its correlation time, s.
        noise_density: Angle random walk, rad/√s.
    """

    repeatability: float
    instability: float
    correlation_time_s: float
    noise_density: float

    def __post_init__(self) -> None:
        check_range('repeatability', self.repeatability, 0.0)
        check_range('instability', self.instability, 0.0)
        check_range('correlation_time_s', self.correlation_time_s, 0.0, lo_open=True)
        check_range('noise_density', self.noise_density, 0.0)

    def at_rest(self, launch_shift_sigma: float) -> RestGyro:
        """The figures at rest: the constant bias's prior widened by the launch shift's."""
        return replace(self, repeatability=math.hypot(self.repeatability, launch_shift_sigma))


@dataclass(frozen=True)
class BiasCalibration:
    """The board's estimate of its gyro's bias at the end of the rest (at launch).

    Attributes:
        bias: Estimated bias b̂ = constant + Gauss–Markov state at launch, rad/s.
        sigma: Its 1σ from the filter's covariance, rad/s.
        duration_s: Time at rest it was taken over, s.
    """

    bias: float
    sigma: float
    duration_s: float


def _blocks(duration_s: float) -> int:
    return max(round(duration_s / BLOCK_S), 1)


def calibrate_bias(reading: NDArray[np.float64], earth_rate: float, gyro: RestGyro,
                   duration_s: float) -> BiasCalibration:
    """The bias at launch from block-averaged readings at rest.

    A two-state Kalman filter (constant c, Gauss–Markov g; measurement c + g + white noise,
    the known Earth rate along the axis taken off) run forward over the rest: its state at
    the last block is the bias at launch, not a window mean, which the in-run part makes
    worse as the window grows beyond its correlation time.

    Args:
        reading: Mean reading of each block of ``BLOCK_S``, rad/s, (n,).
        earth_rate: The Earth rate along the gyro's axis, rad/s (``Launcher.earth_rate``).
        gyro: The assumed figures.
        duration_s: The rest, s (n blocks).
    """
    gains, phi, variance = _gains(gyro, int(reading.shape[0]))
    c = g = 0.0
    for (kc, kg), y in zip(gains, (reading - earth_rate).tolist(), strict=True):
        g *= phi
        innovation = y - c - g
        c += kc * innovation
        g += kg * innovation
    return BiasCalibration(bias=c + g, sigma=math.sqrt(variance), duration_s=duration_s)


def calibration_sigma(gyro: RestGyro, duration_s: float) -> float:
    """The calibration's stated 1σ after ``duration_s`` at rest, rad/s (no data needed)."""
    return math.sqrt(_gains(gyro, _blocks(duration_s))[2])


@lru_cache(maxsize=64)
def _gains(gyro: RestGyro, n: int) -> tuple[tuple[tuple[float, float], ...], float, float]:
    """The filter's gains per block, the GM transition and the variance of c + g at the end.

    The covariance does not depend on the data, so the gains are the same for every unit.
    """
    phi = math.exp(-BLOCK_S / gyro.correlation_time_s)
    q = gyro.instability**2 * (1.0 - phi * phi)
    r = gyro.noise_density**2 / BLOCK_S
    pcc, pcg, pgg = gyro.repeatability**2, 0.0, gyro.instability**2 / (phi * phi)
    gains: list[tuple[float, float]] = []
    for _ in range(n):
        # predict (the first block's prediction undoes the 1/φ² above), then update
        pcg *= phi
        pgg = phi * phi * pgg + q if gains else phi * phi * pgg
        s = pcc + 2.0 * pcg + pgg + r
        hc, hg = pcc + pcg, pcg + pgg
        kc, kg = (hc / s, hg / s) if s > 0.0 else (0.0, 0.0)
        pcc, pcg, pgg = pcc - kc * hc, pcg - kc * hg, pgg - kg * hg
        gains.append((kc, kg))
    return tuple(gains), phi, pcc + 2.0 * pcg + pgg


def rest_readings(gyro: RestGyro, duration_s: float, *, constant: float, gm_at_launch: float,
                  earth_rate: float, scale_factor_error: float,
                  rng: np.random.Generator) -> NDArray[np.float64]:
    """Block-averaged readings of the gyro at rest over the ``duration_s`` before launch.

    The Gauss–Markov bias is drawn backwards from its value at launch (a stationary
    first-order Gauss–Markov process is the same process reversed in time), so the rest
    joins the flight's own draw at t0.

    Args:
        gyro: The gyro's true figures.
        duration_s: The rest, s.
        constant: Its constant bias at rest, rad/s.
        gm_at_launch: Its Gauss–Markov bias at launch, rad/s.
        earth_rate: The Earth rate along its axis, rad/s.
        scale_factor_error: Its SF error (on the Earth rate).
        rng: Generator of the rest's own draws.

    Returns:
        The mean reading of each block, oldest first, rad/s.
    """
    n = _blocks(duration_s)
    phi = math.exp(-BLOCK_S / gyro.correlation_time_s)
    drive = gyro.instability * math.sqrt(1.0 - phi * phi)
    w = rng.standard_normal((2, n))
    gm = np.empty(n)
    gm[-1] = gm_at_launch
    for k in range(n - 2, -1, -1):
        gm[k] = phi * gm[k + 1] + drive * w[0, k]
    noise = gyro.noise_density / math.sqrt(BLOCK_S) * w[1]
    out: NDArray[np.float64] = ((1.0 + scale_factor_error) * earth_rate + constant + gm
                                + noise)
    return out


def calibrate_at_rest(gyro: RestGyro, duration_s: float, *, earth_rate: float,
                      launch_shift_sigma: float, flight_bias: float, gm_at_launch: float,
                      scale_factor_error: float, rng: np.random.Generator) -> BiasCalibration:
    """The rest before launch and the board's calibration of it, for one unit.

    The unit's flight bias at t0 is ``flight_bias + gm_at_launch``; at rest its constant
    part was the flight's less a launch shift drawn from ``rng`` (1σ
    ``launch_shift_sigma``), so the flight's draws are those of no calibration and the
    error left at t0 is the shift plus the calibration's own error.

    Args:
        gyro: The unit's figures (true and assumed: the datasheet's).
        duration_s: The rest, s.
        earth_rate: The Earth rate along its axis, rad/s.
        launch_shift_sigma: 1σ of the bias's shift at launch, rad/s.
        flight_bias: The unit's constant bias in flight, rad/s.
        gm_at_launch: Its Gauss–Markov bias at t0, rad/s.
        scale_factor_error: Its SF error.
        rng: The rest's own generator.
    """
    shift = launch_shift_sigma * float(rng.standard_normal())
    reading = rest_readings(gyro, duration_s, constant=flight_bias - shift,
                            gm_at_launch=gm_at_launch, earth_rate=earth_rate,
                            scale_factor_error=scale_factor_error, rng=rng)
    return calibrate_bias(reading, earth_rate, gyro.at_rest(launch_shift_sigma), duration_s)
