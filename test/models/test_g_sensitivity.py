"""g-sensitivity: where each gyro model takes it, and that a zero figure changes nothing."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.g_sensitivity import g_sensitive_rate, rate_per_specific_force
from rollsf_ros.models.gimbal import Gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.platform_gyro import MemsGyroConfig
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0


def test_one_dph_per_g_in_si() -> None:
    assert rate_per_specific_force(1.0) * G0 == pytest.approx(DEG_PER_HOUR, rel=1e-15)
    assert g_sensitive_rate([1.0, 2.0], [3.0]).tolist() == [[3.0, 6.0]]


def test_the_sins_gyros_take_the_axial_load_only() -> None:
    base = imu_model.perfect(1000.0)
    k = rate_per_specific_force(1.0)
    cfg = imu_model.ImuConfig(gyro=base.gyro, accel=base.accel, rate_hz=1000.0,
                              gyro_g_sensitivity=k)
    n, dt = 1000, 1e-3
    dth = np.zeros((n + 1, 3))
    dv = np.zeros((n + 1, 3))
    dv[1:, 0] = -4.0 * G0 * dt  # 4 g of drag along x
    dv[1:, 1] = 50.0 * G0 * dt  # lateral: left out (it turns with the spin)
    model = imu_model.ImuModel(cfg, np.random.default_rng(3))
    out = model.measure(dth, dv)
    rate = out.delta_theta[1:].sum(axis=0) / (n * dt)
    np.testing.assert_allclose(rate, -4.0 * G0 * model.gyro_g_sensitivity, rtol=1e-12)
    # the other draws do not move with the figure
    plain = imu_model.ImuModel(base, np.random.default_rng(3))
    assert np.array_equal(plain.gyro_drawn.turn_on_bias, model.gyro_drawn.turn_on_bias)


def test_the_platform_gyro_takes_the_change_of_lateral_load_since_t0() -> None:
    def platform(g_sens: float, load_g: float) -> tuple[Gimbal, float]:
        mems = MemsGyroConfig(bias_repeatability_dph=0.0, bias_instability_dph=0.0,
                              scale_factor_error_ppm=0.0, angle_random_walk_deg_rt_h=0.0,
                              g_sensitivity_dph_per_g=g_sens)
        gimbal = Gimbal(GimbalConfig(mems=mems), 1e-3, np.random.default_rng(5),
                        3600.0 * DEG, initial_lateral_accel=G0)
        out = gimbal.step(np.full(3000, 3600.0 * DEG), np.full(3000, load_g * G0))
        return gimbal, float(np.mean(out.residual_rate_true[-1000:]))

    assert platform(1.0, 1.0)[1] == platform(0.0, 1.0)[1]  # the load of t0: nothing
    gimbal, rate = platform(1.0, 41.0)
    _, still = platform(0.0, 41.0)
    # the loop nulls the reading, so the platform turns at −k·(40 g) in inertial space
    assert abs(gimbal.g_sensitivity) > 0.0
    assert rate - still == pytest.approx(-gimbal.g_sensitivity * 40.0 * G0, rel=1e-3)
