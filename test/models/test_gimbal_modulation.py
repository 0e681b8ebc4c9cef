"""Tests of the gimbal's rate modulation: a square-wave platform rate setpoint ±a."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rollsf_ros.models.bearing_friction import steady_residual_rate
from rollsf_ros.models.gimbal import Gimbal, GimbalOutput, simulate_gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.units import DEG

DT = 1e-3
SPIN = 3600.0 * DEG
AMPLITUDE_DPS = 295.0
PERIOD = 2.5


def _run(friction: float, duration: float = 10.0, seed: int = 2) -> tuple[GimbalOutput, float]:
    n = round(duration / DT) + 1
    config = GimbalConfig(friction_scale=friction, rate_modulation_dps=AMPLITUDE_DPS,
                          rate_modulation_period_s=PERIOD)
    out = simulate_gimbal(np.full(n, SPIN), np.zeros(n), DT, config, np.random.default_rng(seed))
    return out, steady_residual_rate(config, SPIN, 0.0)


def _settled_halves(out: GimbalOutput, settle: float) -> tuple[np.ndarray, np.ndarray]:
    """True platform rate in the high and low halves, each from ``settle`` s after its start."""
    t = np.arange(out.residual_rate_true.size) * DT - DT / 2  # the middle of each interval
    phase = np.mod(t, PERIOD)
    w = out.residual_rate_true
    high = (phase > settle) & (phase < PERIOD / 2)
    low = (phase > PERIOD / 2 + settle) & (phase < PERIOD)
    return w[1:][high[1:]], w[1:][low[1:]]


def test_a_held_platform_tracks_the_square_wave_without_overshoot() -> None:
    out, floor = _run(1.0)
    assert floor == 0.0  # nominal friction: the motor holds the platform
    high, low = _settled_halves(out, 0.2)
    a = AMPLITUDE_DPS * DEG
    assert np.abs(high - a).max() < 0.5 * DEG
    assert np.abs(low + a).max() < 0.5 * DEG
    # I-P form: the 590 °/s steps do not overshoot into the ±300 °/s range
    assert np.abs(out.residual_rate_true).max() < a + 0.5 * DEG
    assert not out.saturated.any()
    # Near zero mean over whole periods: the platform's inertial angle swings and does not
    # run away (measured 0.56 °/s: the braking edge, torque-limited, lags the other).
    angle = np.cumsum(out.residual_rate_true) * DT
    period = round(PERIOD / DT)
    assert abs(angle[4 * period] - angle[2 * period]) / (2.0 * PERIOD) < 0.005 * a


def test_a_dragged_platform_swings_between_its_dragged_rate_and_the_setpoint() -> None:
    out, floor = _run(2.3)
    assert 236.0 * DEG < floor < 238.0 * DEG  # the motor cannot hold it: dragged at 237 °/s
    high, low = _settled_halves(out, 0.2)
    a = AMPLITUDE_DPS * DEG
    assert np.abs(high - a).max() < 0.5 * DEG  # held at +a: less torque than the limit
    # the low half cannot go below the dragged rate; the motor at its limit decays to it
    # with the bearing's time constant J/(scale·c_v) = 0.22 s
    assert low.min() > floor - 0.5 * DEG
    assert low[-100:].max() < floor + 5.0 * DEG
    assert np.abs(out.residual_rate).max() < a + 1.0 * DEG  # within the MEMS range
    assert not out.saturated.any()
    assert np.abs(out.motor_torque[1:]).max() <= GimbalConfig().torque_limit


def test_off_is_the_unmodulated_loop_and_chunks_equal_one_shot() -> None:
    n = 3001
    rate, acc = np.full(n, SPIN), np.zeros(n)
    config = GimbalConfig(friction_scale=2.3, rate_modulation_dps=AMPLITUDE_DPS,
                          rate_modulation_period_s=0.5)
    whole = simulate_gimbal(rate, acc, DT, config, np.random.default_rng(3))
    gimbal = Gimbal(config, DT, np.random.default_rng(3), SPIN)
    parts = [gimbal.initial_output()]
    for lo, hi in [(1, 7), (7, 1249), (1249, 1250), (1250, n)]:  # across half-period edges
        parts.append(gimbal.step(rate[lo:hi], acc[lo:hi]))
    chunked = parts[0]
    for part in parts[1:]:
        chunked = chunked.then(part)
    for field in dataclasses.fields(GimbalOutput):
        assert np.array_equal(getattr(chunked, field.name), getattr(whole, field.name))
    off = dataclasses.replace(config, rate_modulation_dps=0.0)
    plain = GimbalConfig(friction_scale=2.3)
    a = simulate_gimbal(rate, acc, DT, off, np.random.default_rng(3))
    b = simulate_gimbal(rate, acc, DT, plain, np.random.default_rng(3))
    assert np.array_equal(a.residual_rate, b.residual_rate)
    assert not np.array_equal(a.residual_rate, whole.residual_rate)


@pytest.mark.parametrize(
    ('kwargs', 'name'),
    [
        ({'rate_modulation_dps': -1.0}, 'rate_modulation_dps'),
        ({'rate_modulation_dps': 300.0}, 'rate_modulation_dps'),  # the MEMS range
        ({'rate_modulation_period_s': 0.0}, 'rate_modulation_period_s'),
    ],
)
def test_bad_modulation_raises_naming_the_parameter(kwargs: dict[str, float], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        GimbalConfig(**kwargs)


def test_a_period_shorter_than_two_substeps_raises() -> None:
    config = GimbalConfig(rate_modulation_dps=100.0, rate_modulation_period_s=1e-4)
    with pytest.raises(ValueError, match='rate_modulation_period_s'):
        Gimbal(config, DT, np.random.default_rng(0), SPIN)
