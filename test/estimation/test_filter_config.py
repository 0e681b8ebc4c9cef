"""The Kalman roll filter's configuration: its checks and the state layout it gives."""

from __future__ import annotations

import math

import pytest

from rollsf_ros.estimation.filter_config import X_ENC, X_GS_BIAS, RollFilterConfig, state_names


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('period_s', 0.0),
        ('encoder_cpr', 0),
        ('encoder_harmonics', -1),
        ('encoder_harmonics', 17),
        ('sf_error_ppm', math.nan),
        ('angle_random_walk_deg_rt_h', 0.0),
        ('bias_dph', -1.0),
        ('gimbal_gyro_range_dps', 0.0),
        ('roll_gyro_range_dps', math.nan),
        ('aid_roll', 1),
        ('bias_dph', True),
        ('nis_gate', math.inf),
        ('max_roll_step_deg', 0.0),
        ('gimbal_bias_margin', 0.99),  # below the datasheet: a confidence it lacks
    ],
)
def test_bad_configuration_is_rejected_by_name(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        RollFilterConfig(**{field: value})  # type: ignore[arg-type]


def test_state_layout_follows_the_harmonics() -> None:
    config = RollFilterConfig(encoder_harmonics=3)
    assert config.size == X_ENC + 6
    assert state_names(3)[X_ENC:] == ('A1', 'B1', 'A2', 'B2', 'A3', 'B3')
    assert config.initial_covariance().shape == (config.size, config.size)


def test_infinite_ranges_mean_none() -> None:
    config = RollFilterConfig(roll_gyro_range_dps=math.inf, max_roll_step_deg=math.inf)
    assert config.roll_gyro_range_dps == math.inf
    with pytest.raises(ValueError, match='max_roll_step_deg'):
        RollFilterConfig(max_roll_step_deg=-math.inf)


def test_the_gs_bias_margin_scales_both_platform_bias_figures_and_nothing_else() -> None:
    bare, wide = RollFilterConfig(gimbal_bias_margin=1.0), RollFilterConfig()
    assert wide.gimbal_bias_margin == 2.0
    p0, p1 = bare.initial_covariance(), wide.initial_covariance()
    assert p1[X_GS_BIAS, X_GS_BIAS] == pytest.approx(4.0 * p0[X_GS_BIAS, X_GS_BIAS], rel=1e-12)
    p1[X_GS_BIAS, X_GS_BIAS] = p0[X_GS_BIAS, X_GS_BIAS]
    assert (p1 == p0).all()
    q0, q1 = bare.process_noise(), wide.process_noise()
    assert q1[3] == pytest.approx(4.0 * q0[3], rel=1e-12)  # the GS bias walk
    assert (q1[:3] == q0[:3]).all()
