"""Leveling from accelerometers at rest, and the two-position variant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.models.leveling import (
    level,
    leveling_sigma,
    measured_at_rest,
    specific_force_at_rest,
    turned_about_x,
    two_position_level,
)
from rollsf_ros.models.rotation import quat_from_rpy
from rollsf_ros.models.sensor_triad import DrawnErrors
from rollsf_ros.models.units import DEG, G0

MG = 1e-3 * G0


def drawn(bias: tuple[float, float, float]) -> DrawnErrors:
    return DrawnErrors(turn_on_bias=np.asarray(bias, dtype=np.float64),
                       scale_factor_error=np.zeros(3), misalignment=np.zeros((3, 3)),
                       initial_gm_bias=np.zeros(3))


@pytest.mark.parametrize(('roll', 'pitch'), [(0.0, 0.0), (37.0, -50.0), (-120.0, 20.0)])
def test_ideal_accelerometers_give_the_attitude_back(roll: float, pitch: float) -> None:
    q = quat_from_rpy(roll * DEG, pitch * DEG, 1.3)
    got = level(specific_force_at_rest(q, G0))
    assert got == pytest.approx((roll * DEG, pitch * DEG), abs=1e-14)


def test_a_lateral_bias_tilts_the_roll_by_b_over_g_cos_elevation() -> None:
    elevation = 50.0
    q = quat_from_rpy(0.0, -elevation * DEG, 0.4)  # ROS pitch is nose-down positive
    f = measured_at_rest(specific_force_at_rest(q, G0), drawn((0.0, 2.0 * MG, 0.0)))
    roll, _ = level(f)
    want = 2.0 * MG / (G0 * math.cos(elevation * DEG))
    assert roll == pytest.approx(want, rel=1e-5)
    assert leveling_sigma(2.0 * MG, G0, elevation)[0] == pytest.approx(want, rel=1e-12)
    # the SIIMU02's 2 mg level: 0.1146°
    assert leveling_sigma(2.0 * MG, G0, 0.0)[0] / DEG == pytest.approx(0.11459, abs=1e-5)


def test_two_positions_cancel_the_lateral_biases_and_keep_half_the_index_error() -> None:
    q = quat_from_rpy(0.3, -0.2, 1.0)
    errors = drawn((1.5 * MG, 2.0 * MG, -3.0 * MG))
    second = measured_at_rest(specific_force_at_rest(q, G0), errors)
    for index in (0.0, 0.02 * DEG):
        first = measured_at_rest(
            specific_force_at_rest(turned_about_x(q, -(math.pi + index)), G0), errors)
        roll, pitch = two_position_level(first, second)
        assert roll - 0.3 == pytest.approx(-0.5 * index, abs=1e-9)
        # pitch keeps the x bias: b_x/g to first order (the turn is about x)
        assert abs(pitch + 0.2) == pytest.approx(abs(level(second)[1] + 0.2), rel=0.3)
    # a single position at the same unit: the lateral bias tilts the roll by ≈ 0.2°
    assert abs(level(second)[0] - 0.3) > 0.1 * DEG
