"""The platform gyro's bias calibrated at rest: its stated 1σ against the draws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.models.bias_calibration import (
    BLOCK_S,
    RestGyro,
    calibrate_at_rest,
    calibration_sigma,
    rest_readings,
)
from rollsf_ros.models.launcher import earth_rate_along_axis
from rollsf_ros.models.platform_gyro import MemsGyroConfig
from rollsf_ros.models.units import DEG_PER_HOUR

GYRO = MemsGyroConfig().rest_gyro  # GYPRO4300: 10 °/h, 7 °/h GM over 100 s, 0.15 °/√h
SHIFT = 3.0 * DEG_PER_HOUR
EARTH = earth_rate_along_axis(50.45, 0.0, 0.0)


def test_the_stated_sigma_falls_with_the_rest_to_the_in_run_floor() -> None:
    at = {s: calibration_sigma(GYRO.at_rest(SHIFT), s) / DEG_PER_HOUR
          for s in (5.0, 30.0, 120.0, 3600.0)}
    assert at[5.0] > at[30.0] > at[120.0] > at[3600.0]
    # the floor: tracking a 7 °/h, 100 s Gauss–Markov bias through 0.15 °/√h of noise
    assert 2.7 < at[3600.0] < 2.9
    assert at[120.0] == pytest.approx(2.88, abs=0.01)


def test_over_draws_the_error_at_launch_matches_its_stated_sigma() -> None:
    """300 units: the calibration's error at launch over its own 1σ has unit rms."""
    z = []
    for seed in range(300):
        rng = np.random.default_rng(seed)
        bias, gm0 = rng.standard_normal(2) * (GYRO.repeatability, GYRO.instability)
        cal = calibrate_at_rest(GYRO, 120.0, earth_rate=EARTH, launch_shift_sigma=0.0,
                                flight_bias=float(bias), gm_at_launch=float(gm0),
                                scale_factor_error=0.0, rng=rng)
        z.append((bias + gm0 - cal.bias) / cal.sigma)
    rms = math.sqrt(float(np.mean(np.square(z))))
    assert 0.85 < rms < 1.15  # 300 draws: σ of the rms ≈ 0.04


def test_the_state_at_launch_beats_a_window_mean() -> None:
    """A 300 s mean is worse than a 60 s one; the filter's estimate is better than both."""
    errors: dict[str, list[float]] = {'mean 60 s': [], 'mean 300 s': [], 'filter 300 s': []}
    blocks = round(300.0 / BLOCK_S)
    for seed in range(200):
        rng = np.random.default_rng(seed)
        bias, gm0 = rng.standard_normal(2) * (GYRO.repeatability, GYRO.instability)
        reading = rest_readings(GYRO, 300.0, constant=float(bias), gm_at_launch=float(gm0),
                                earth_rate=EARTH, scale_factor_error=0.0,
                                rng=np.random.default_rng(seed + 1000))
        assert reading.shape == (blocks,)
        truth = bias + gm0
        errors['mean 60 s'].append(float(np.mean(reading[-600:])) - EARTH - truth)
        errors['mean 300 s'].append(float(np.mean(reading)) - EARTH - truth)
        cal = calibrate_at_rest(GYRO, 300.0, earth_rate=EARTH, launch_shift_sigma=0.0,
                                flight_bias=float(bias), gm_at_launch=float(gm0),
                                scale_factor_error=0.0, rng=np.random.default_rng(seed + 1000))
        errors['filter 300 s'].append(cal.bias - truth)
    rms = {k: math.sqrt(float(np.mean(np.square(v)))) / DEG_PER_HOUR for k, v in errors.items()}
    assert rms['mean 300 s'] > rms['mean 60 s'] > rms['filter 300 s'], rms


def test_a_rest_gyro_with_a_bad_figure_is_refused() -> None:
    with pytest.raises(ValueError, match='correlation_time_s'):
        RestGyro(repeatability=1.0, instability=1.0, correlation_time_s=0.0, noise_density=1.0)
