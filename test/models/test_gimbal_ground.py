"""Tests of the gimbal board's pre-launch calibration of its platform gyro's SF error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rollsf_ros.models.gimbal import Gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.ground_calibration import estimate_sf_error
from rollsf_ros.models.units import DEG, G0, PPM

DT = 1e-3
SPIN = 3600.0 * DEG
SEEDS = range(2, 22)  # the gimbal seeds of the flights' seed list 1..20


def _flight(config: GimbalConfig) -> Gimbal:
    return Gimbal(config, DT, np.random.default_rng(2), SPIN)


def test_the_estimate_and_its_sigma_over_the_seeds() -> None:
    # 30 s at rest: measured |ŝ_g − s_g| 1.40 / 2.99 / 5.70 ppm (median / p95 / worst), the
    # board's 1σ 1.59 ppm median, |error|/σ median 0.83, p95 2.07 (docs/aiding.md).
    errors, sigmas = [], []
    for seed in SEEDS:
        gimbal = Gimbal(GimbalConfig(ground_calibration_s=30.0), DT,
                        np.random.default_rng(seed), 0.0)
        cal = gimbal.ground_calibration
        assert cal is not None
        assert cal.periods == 12
        errors.append(abs(cal.sf_error - gimbal.mems_scale_factor_error))
        sigmas.append(cal.sigma)
    error, sigma = np.array(errors), np.array(sigmas)
    assert np.percentile(error, 95) <= 3.5 * PPM  # against a 280 ppm 1σ draw
    assert np.median(sigma) <= 2.0 * PPM
    z = error / sigma
    assert np.median(z) <= 1.2
    assert np.percentile(z, 95) <= 2.5


def test_the_flight_is_the_uncalibrated_one_with_the_reading_rescaled() -> None:
    # The calibration draws from its own generator after the flight's: every draw, the
    # platform's motion and the encoder are those of no calibration; only the reported rate
    # is divided by 1 + ŝ_g, and a full-scale reading stays full scale.
    off = GimbalConfig(friction_scale=2.3)
    on = dataclasses.replace(off, ground_calibration_s=10.0)
    a, b = _flight(off), _flight(on)
    assert a.ground_calibration is None
    cal = b.ground_calibration
    assert cal is not None
    n = 3000
    load = np.concatenate([np.zeros(n // 2), np.full(n - n // 2, 60.0 * G0)])
    out_a, out_b = a.step(np.full(n, SPIN), load), b.step(np.full(n, SPIN), load)
    for name in ('encoder_angle', 'residual_rate_true', 'saturated', 'motor_torque'):
        assert np.array_equal(getattr(out_a, name), getattr(out_b, name)), name
    assert out_a.mems_scale_factor_error == out_b.mems_scale_factor_error
    assert out_a.mems_sf_calibration == 0.0
    assert out_b.mems_sf_calibration == cal.sf_error
    limit = off.mems.range
    full = np.abs(out_a.residual_rate) >= limit
    # dragged at 237 °/s, then saturated at 60 g
    assert full.any()
    assert (~full).any()
    assert np.array_equal(out_b.residual_rate[full], out_a.residual_rate[full])
    scaled = np.clip(out_a.residual_rate[~full] / (1.0 + cal.sf_error), -limit, limit)
    assert np.array_equal(out_b.residual_rate[~full], scaled)
    assert out_b.reported_sf_error == pytest.approx(
        (1.0 + out_b.mems_scale_factor_error) / (1.0 + cal.sf_error) - 1.0)


def test_an_ideal_gyro_is_calibrated_to_its_sf_error() -> None:
    # Without noise and drift what is left is the encoder's quantisation (0.036° a count).
    mems = dataclasses.replace(GimbalConfig().mems, bias_instability_dph=0.0,
                               angle_random_walk_deg_rt_h=0.0)
    gimbal = Gimbal(GimbalConfig(ground_calibration_s=30.0, mems=mems), DT,
                    np.random.default_rng(5), 0.0)
    cal = gimbal.ground_calibration
    assert cal is not None
    assert abs(cal.sf_error - gimbal.mems_scale_factor_error) <= 1.0 * PPM
    assert abs(gimbal.mems_scale_factor_error) > 100.0 * PPM


@pytest.mark.parametrize(
    ('kwargs', 'name'),
    [
        ({'ground_calibration_s': -1.0}, 'ground_calibration_s'),
        ({'ground_calibration_s': 7.0}, 'ground_calibration_s'),  # under 3 periods
        ({'ground_swing_dps': 300.0}, 'ground_swing_dps'),  # the MEMS range
        ({'ground_swing_dps': 0.0}, 'ground_swing_dps'),
        ({'ground_swing_period_s': 0.0}, 'ground_swing_period_s'),
    ],
)
def test_bad_calibration_raises_naming_the_parameter(kwargs: dict[str, float],
                                                     name: str) -> None:
    with pytest.raises(ValueError, match=name):
        GimbalConfig(**kwargs)


def test_the_estimator_wants_three_periods_and_matching_shapes() -> None:
    with pytest.raises(ValueError, match='at least 3 periods'):
        estimate_sf_error(np.zeros(5000), np.zeros(5001), DT, 2500)
    with pytest.raises(ValueError, match='n \\+ 1 encoder angles'):
        estimate_sf_error(np.zeros(7500), np.zeros(7500), DT, 2500)
