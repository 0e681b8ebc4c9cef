"""Tests of the roll-isolated gimbal (GS) model: loop, friction, MEMS, encoder, kinematics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from rollsf_ros.models.bearing_friction import friction_scale_for_residual, steady_residual_rate
from rollsf_ros.models.encoder import EncoderConfig, encoder_reading
from rollsf_ros.models.gimbal import Gimbal, GimbalOutput, simulate_gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.platform_gyro import MemsGyroConfig
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, G0

DT = 1e-3
IDEAL_MEMS = MemsGyroConfig(
    bias_repeatability_dph=0.0,
    bias_instability_dph=0.0,
    scale_factor_error_ppm=0.0,
    angle_random_walk_deg_rt_h=0.0,
)
IDEAL_ENCODER = EncoderConfig(encoder_cpr=2**30, encoder_error_arcmin=0.0)


def _time(duration: float) -> np.ndarray:
    return np.arange(round(duration / DT) + 1) * DT


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def _concat(parts: list[GimbalOutput]) -> dict[str, np.ndarray]:
    return {
        f.name: np.concatenate([getattr(p, f.name) for p in parts])
        for f in dataclasses.fields(GimbalOutput)
        if not f.name.startswith('mems_')
    }


def test_nominal_residual_rms_below_01_dps_at_3600_dps() -> None:
    t = _time(10.0)
    rate = np.full_like(t, 3600.0 * DEG)
    out = simulate_gimbal(rate, np.full_like(t, G0), DT, GimbalConfig(), np.random.default_rng(1))
    # 0.1 °/s: the brief's spec for a nominal GS (MEMS near its null); the measured RMS is
    # dominated by the assumed ARW (0.15 °/√h → 0.079 °/s at 1 kHz), the true one by the loop.
    assert _rms(out.residual_rate_true[1:]) < 0.1 * DEG
    assert _rms(out.residual_rate[1:]) < 0.1 * DEG
    assert not out.saturated.any()


def test_gs_roll_identity_integral_minus_encoder_equals_body_roll_over_60s() -> None:
    t = _time(60.0)
    # Spin decay with a roll-rate wobble and a varying lateral load: nothing constant.
    rate = 2.0 * math.pi * (15.0 - 10.0 * t / 60.0) + 2.0 * np.sin(2.0 * math.pi * 3.0 * t)
    accel = G0 * (5.0 + 20.0 * np.abs(np.sin(2.0 * math.pi * 0.2 * t)))
    config = GimbalConfig(mems=IDEAL_MEMS, encoder=IDEAL_ENCODER)
    out = simulate_gimbal(rate, accel, DT, config, np.random.default_rng(5))
    gs_roll = np.concatenate([[0.0], np.cumsum(out.residual_rate[1:] * DT)]) - out.encoder_angle
    body_roll = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * DT)])
    # One encoder count (1.5e-9 rad at CPR 2**30) + 1e-9 rad: float64 rounding of a ~4e3 rad
    # accumulator over 6e5 sub-steps (observed 6e-11). Roll is ~3770 rad over the flight.
    assert np.abs(gs_roll - body_roll).max() <= IDEAL_ENCODER.count_step + 1e-9


def test_raised_friction_drags_platform_at_50g_and_saturates_mems() -> None:
    spin, load = 3600.0 * DEG, 50.0 * G0
    nominal = GimbalConfig()
    scale = friction_scale_for_residual(nominal, spin, load, 0.1 * spin)
    dragged = dataclasses.replace(nominal, friction_scale=scale)
    assert steady_residual_rate(dragged, spin, load) == pytest.approx(0.1 * spin, rel=1e-9)
    # The nominal gimbal holds 3600 °/s at 50 g (torque margin): no drag.
    assert steady_residual_rate(nominal, spin, load) == 0.0

    t = _time(5.0)
    rate = np.full_like(t, spin)
    heavy = np.full_like(t, load)
    base = simulate_gimbal(rate, heavy, DT, nominal, np.random.default_rng(2))
    out = simulate_gimbal(rate, heavy, DT, dragged, np.random.default_rng(2))
    true = out.residual_rate_true[1:]
    # Settled drag within 0.5 % of the analytic equilibrium (≈10 % of the roll rate, Sandia).
    assert np.abs(true / (0.1 * spin) - 1.0).max() < 5e-3
    # Residual RMS grows from < 0.1 °/s to ≈360 °/s: a factor of at least 1000.
    assert _rms(true) > 1000.0 * _rms(base.residual_rate_true[1:])
    beyond = np.abs(true) > nominal.mems.range
    assert beyond.all()
    assert out.saturated[1:][beyond].all()
    # Saturated over the whole interval: the output is the range itself, not a rounding of it.
    assert (out.residual_rate[1:][beyond] == nominal.mems.range).all()

    # The same raised friction at 1 g is held: the drag is the g-load growth of dry friction.
    light = simulate_gimbal(rate, np.full_like(t, G0), DT, dragged, np.random.default_rng(2))
    assert _rms(light.residual_rate_true[1:]) < 0.1 * DEG  # nominal spec, as above
    assert not light.saturated.any()


@pytest.mark.parametrize('cpr', [1250, 2500])
def test_encoder_error_within_amplitude_plus_one_count(cpr: int) -> None:
    encoder = EncoderConfig(encoder_cpr=cpr)
    config = GimbalConfig(encoder=encoder)
    t = _time(2.0)
    out = simulate_gimbal(
        np.full_like(t, 3600.0 * DEG), np.full_like(t, G0), DT, config, np.random.default_rng(3)
    )
    step = 2.0 * math.pi / (4 * cpr)
    assert encoder.count_step == step
    # Reading is an exact multiple of one ×4 count.
    assert (out.encoder_angle == out.encoder_count * step).all()
    diff = out.encoder_angle - out.relative_angle_true
    amp = 20.0 * ARCMIN
    # Periodic error in [-A, A] minus the floor's [0, 1 count): bound A + one count.
    assert np.abs(diff).max() <= amp + step
    assert diff.max() <= amp + 1e-12
    # The error is first-harmonic in the relative angle with amplitude 20′ (to one count).
    alpha = out.relative_angle_true
    basis = np.c_[np.sin(alpha), np.cos(alpha), np.ones_like(alpha)]
    coef = np.linalg.lstsq(basis, diff, rcond=None)[0]
    assert math.hypot(coef[0], coef[1]) == pytest.approx(amp, abs=step)


@pytest.mark.parametrize('cpr', [1250, 2500])
def test_encoder_quantisation_step_is_one_count(cpr: int) -> None:
    encoder = EncoderConfig(encoder_cpr=cpr, encoder_error_arcmin=0.0)
    alpha = np.linspace(-0.05, 0.05, 20001)  # 5e-6 rad spacing, far below one count
    angle, count, err = encoder_reading(encoder, alpha, np.zeros(1))
    step = 2.0 * math.pi / (4 * cpr)
    assert (err == 0.0).all()
    assert set(np.unique(np.diff(count))) == {0, 1}
    jumps = np.diff(angle)[np.diff(count) == 1]
    # float64 difference of two multiples of the step: exact to a few ulp of 0.05 rad.
    assert np.abs(jumps - step).max() < 1e-15
    assert ((angle <= alpha) & (alpha - angle < step)).all()


def test_encoder_harmonics_sum_to_the_stated_amplitude() -> None:
    encoder = EncoderConfig(
        encoder_cpr=2**30,
        encoder_error_harmonics=(1.0, 0.5, 0.25),
        encoder_error_phases_rad=(0.3, 1.0, 2.0),
    )
    alpha = np.linspace(0.0, 2.0 * math.pi, 100001)
    _, _, err = encoder_reading(encoder, alpha, np.array([0.3, 1.0, 2.0]))
    amps = encoder.harmonic_amplitudes
    assert amps.sum() == pytest.approx(20.0 * ARCMIN, rel=1e-12)
    assert amps[0] / amps[1] == pytest.approx(2.0)
    assert np.abs(err).max() <= 20.0 * ARCMIN


def test_mems_affine_model_exact_on_dragged_platform() -> None:
    # Motor torque ~0: the dry friction drags the platform with the body, ±250 °/s.
    mems = dataclasses.replace(
        IDEAL_MEMS, bias_repeatability_dph=10.0, scale_factor_error_ppm=280.0
    )
    config = GimbalConfig(torque_limit=1e-9, mems=mems)
    t = _time(10.0)
    rate = 250.0 * DEG * np.sin(2.0 * math.pi * 0.5 * t)
    out = simulate_gimbal(rate, np.full_like(t, G0), DT, config, np.random.default_rng(11))
    assert abs(out.mems_bias) > 0.0
    assert abs(out.mems_scale_factor_error) > 0.0
    true, meas = out.residual_rate_true[1:], out.residual_rate[1:]
    assert np.abs(true).max() > 200.0 * DEG  # a wide span of the range, unsaturated
    assert not out.saturated.any()
    # Noise-free: measured = (1 + SF)·true + bias to float64 rounding (1e-13 rad/s at 4 rad/s).
    pred = (1.0 + out.mems_scale_factor_error) * true + out.mems_bias
    assert np.abs(meas - pred).max() < 1e-13


def test_mems_bias_and_scale_factor_by_least_squares_with_noise() -> None:
    mems = MemsGyroConfig(bias_instability_dph=0.0)  # constant bias: the LS model is exact
    config = GimbalConfig(torque_limit=1e-9, mems=mems)
    t = _time(30.0)
    rate = 250.0 * DEG * np.sin(2.0 * math.pi * 0.5 * t)
    out = simulate_gimbal(rate, np.full_like(t, G0), DT, config, np.random.default_rng(12))
    true, meas = out.residual_rate_true[1:], out.residual_rate[1:]
    basis = np.c_[true, np.ones_like(true)]
    coef, *_ = np.linalg.lstsq(basis, meas, rcond=None)
    resid = meas - basis @ coef
    # White noise of the interval average: ARW/sqrt(dt), within 2 % (n = 3e4, 5σ = 2 %).
    assert np.std(resid) == pytest.approx(mems.noise_density / math.sqrt(DT), rel=0.02)
    cov = np.linalg.inv(basis.T @ basis) * np.var(resid)
    sigma_sf, sigma_bias = np.sqrt(np.diag(cov))
    # Within 5σ of the least-squares standard error (σ_SF ≈ 2 ppm, σ_bias ≈ 1.6 °/h).
    assert abs(coef[0] - 1.0 - out.mems_scale_factor_error) < 5.0 * sigma_sf
    assert abs(coef[1] - out.mems_bias) < 5.0 * sigma_bias
    assert sigma_sf < 10e-6  # resolves the 280 ppm SF to better than 10 ppm


def test_mems_saturation_clip_exact_at_300_dps() -> None:
    config = GimbalConfig(torque_limit=1e-9, mems=MemsGyroConfig())
    t = _time(4.0)
    rate = 400.0 * DEG * np.sin(2.0 * math.pi * 0.5 * t)
    out = simulate_gimbal(rate, np.full_like(t, G0), DT, config, np.random.default_rng(13))
    limit = 300.0 * DEG
    true, meas, sat = out.residual_rate_true[1:], out.residual_rate[1:], out.saturated[1:]
    assert np.abs(meas).max() == limit
    # 1 °/s beyond the range: every sub-step clipped (noise 0.25 °/s/sub-step, rate change
    # within one sample ≤ 1.3 °/s), so the output is ±300 °/s exactly and flagged.
    deep = np.abs(true) > limit + 2.0 * DEG
    assert deep.sum() > 500
    assert (np.abs(meas[deep]) == limit).all()
    assert sat[deep].all()
    assert sat[np.abs(true) > limit].all()
    # Well inside the range (5σ of the sub-step noise plus the in-sample change): no flag.
    assert not sat[np.abs(true) < limit - 3.0 * DEG].any()


def test_mems_in_run_bias_is_gauss_markov_with_stated_sigma() -> None:
    mems = dataclasses.replace(IDEAL_MEMS, bias_instability_dph=7.0, bias_correlation_time_s=0.1)
    # Body still, motor torque ~0: the platform sticks (creeps < 1e-7 rad/s), and the output
    # minus the true rate is the in-run bias alone (no SF, no noise).
    config = GimbalConfig(torque_limit=1e-9, mems=mems)
    t = _time(60.0)
    out = simulate_gimbal(
        np.zeros_like(t), np.full_like(t, G0), DT, config, np.random.default_rng(14)
    )
    assert np.abs(out.residual_rate_true).max() < 1e-7
    bias = out.residual_rate[1:] - out.residual_rate_true[1:]
    # 60 s / 0.1 s: ~300 independent values, std known to ≈4 %; allow 15 % (≈3.5σ).
    assert np.std(bias) == pytest.approx(7.0 * DEG_PER_HOUR, rel=0.15)
    lag = 100  # one correlation time: autocorrelation e^-1 = 0.37
    rho = np.corrcoef(bias[:-lag], bias[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.1)  # 0.1: sampling error of ρ, ~2σ


def test_chunked_step_equals_one_shot_and_seed_reproducible() -> None:
    t = _time(3.0)
    rate = 2.0 * math.pi * (12.0 - 2.0 * t) + np.sin(40.0 * t)
    accel = G0 * (1.0 + 10.0 * t)
    config = GimbalConfig()

    one = Gimbal(config, DT, np.random.default_rng(7), rate[0], initial_lateral_accel=accel[0])
    whole = one.step(rate[1:], accel[1:])

    rng = np.random.default_rng(7)
    chunked = Gimbal(config, DT, rng, rate[0], initial_lateral_accel=accel[0])
    rng.standard_normal(5)  # the caller's own use of rng must not disturb the gimbal
    sizes = np.random.default_rng(0).integers(0, 8, 2000)
    parts, k = [], 1
    for n in sizes:
        parts.append(chunked.step(rate[k : k + n], accel[k : k + n]))
        k += int(n)
    parts.append(chunked.step(rate[k:], accel[k:]))
    got = _concat(parts)
    for name, value in _concat([whole]).items():
        assert np.array_equal(got[name], value), name  # exactly equal, bit for bit
    assert chunked.mems_bias == one.mems_bias

    again = simulate_gimbal(rate, accel, DT, config, np.random.default_rng(7))
    twice = simulate_gimbal(rate, accel, DT, config, np.random.default_rng(7))
    other = simulate_gimbal(rate, accel, DT, config, np.random.default_rng(8))
    assert np.array_equal(again.residual_rate, twice.residual_rate)
    assert np.array_equal(again.encoder_angle, twice.encoder_angle)
    assert np.array_equal(again.residual_rate[1:], whole.residual_rate)
    assert not np.array_equal(again.residual_rate, other.residual_rate)


def test_row0_is_initial_state() -> None:
    t = _time(0.1)
    config = GimbalConfig()
    out = simulate_gimbal(
        np.full_like(t, 10.0), np.full_like(t, G0), DT, config, np.random.default_rng(4)
    )
    assert len(out.encoder_angle) == len(t)
    step = config.encoder.count_step
    gimbal = Gimbal(config, DT, np.random.default_rng(4), 10.0, initial_lateral_accel=G0)
    e0 = config.encoder.harmonic_amplitudes[0] * math.sin(gimbal.encoder_error_phases[0])
    assert out.encoder_angle[0] == math.floor(e0 / step) * step
    assert out.residual_rate[0] == 0.0
    assert out.residual_rate_true[0] == 0.0
    assert not out.saturated[0]
    assert out.relative_angle_true[0] == 0.0


def test_spin_decay_15_to_5_hz_loop_tracks() -> None:
    t = _time(10.0)
    spin_accel = -2.0 * math.pi * 10.0 / 10.0  # 15 → 5 Hz in 10 s, rad/s²
    rate = 2.0 * math.pi * 15.0 + spin_accel * t
    accel = np.full_like(t, 20.0 * G0)
    ideal = GimbalConfig(mems=IDEAL_MEMS)
    out = simulate_gimbal(rate, accel, DT, ideal, np.random.default_rng(6))
    # Type-1 loop against a viscous friction ramp: omega_n = c_v·(dω_b/dt)/Ki (-0.081 °/s).
    expected = ideal.viscous_friction * spin_accel / ideal.integral_gain
    settled = out.residual_rate_true[200:]  # after 0.2 s ≈ 9 PI-zero time constants
    # 1e-3: the discretised loop's steady state is the analytic one; the ramp-onset transient
    # has decayed by exp(-0.2 s · 2π · 7.5 Hz) ≈ 1e-4.
    assert np.abs(settled / expected - 1.0).max() < 1e-3
    real = simulate_gimbal(rate, accel, DT, GimbalConfig(), np.random.default_rng(6))
    # State bound 0.3 °/s: ramp residual 0.08 °/s + bias null offset + 5σ of the noise-driven
    # true residual (σ ≈ 0.03 °/s).
    assert np.abs(real.residual_rate_true).max() < 0.3 * DEG
    assert not real.saturated.any()
    assert np.abs(real.motor_torque).max() < ideal.torque_limit


def test_stiff_friction_is_stable_and_converged_in_substeps() -> None:
    t = _time(2.0)
    rate = 2.0 * math.pi * (15.0 - 5.0 * t)
    accel = np.full_like(t, 50.0 * G0)
    # friction_scale 100: tanh stiffness s·tau_c'/(eps·J) = 3e5 /s, h = 1e-4 s (hλ = 30).
    stiff = GimbalConfig(mems=IDEAL_MEMS, friction_scale=100.0)
    out = simulate_gimbal(rate, accel, DT, stiff, np.random.default_rng(9))
    slip = out.residual_rate_true[1:] - 0.5 * (rate[1:] + rate[:-1])
    # Locked to the body (stick): slip within the smoothing rate, no oscillation.
    assert np.isfinite(slip).all()
    assert np.abs(slip).max() < stiff.coulomb_smoothing_rate
    # A dragged platform that the loop recaptures as the spin decays (fastest transient):
    # 10 sub-steps within 0.2 % of the peak residual of an 80 sub-step reference, and the
    # error first order in h (expected ratio e10/e20 = (1/10 - 1/80)/(1/20 - 1/80) = 2.33).
    scale = friction_scale_for_residual(GimbalConfig(), rate[0], 50.0 * G0, 0.1 * rate[0])
    runs = [
        simulate_gimbal(
            rate,
            accel,
            DT,
            GimbalConfig(mems=IDEAL_MEMS, friction_scale=scale, substeps=n),
            np.random.default_rng(9),
        ).residual_rate_true[1:]
        for n in (10, 20, 80)
    ]
    ref = runs[2]
    assert np.abs(ref).max() > 500.0 * DEG  # really dragged at the start (≈540 °/s)
    assert np.abs(ref[-100:]).max() < 1.0 * DEG  # and recaptured at 5 Hz
    e10, e20 = (float(np.abs(r - ref).max()) for r in runs[:2])
    assert e10 < 2e-3 * np.abs(ref).max()
    assert 1.8 < e10 / e20 < 3.0


def test_kernel_is_compiled_not_interpreted() -> None:
    """Speed lives in benchmarks/bench_models.py; here only that numba compiled the loop."""
    from rollsf_ros.models import gimbal_loop

    t = _time(0.01)
    simulate_gimbal(np.full_like(t, 3600.0 * DEG), np.full_like(t, G0), DT, GimbalConfig(),
                    np.random.default_rng(0))
    assert gimbal_loop.step_loop.signatures  # a numba dispatcher with a compiled loop


@pytest.mark.parametrize(
    ('factory', 'kwargs', 'name'),
    [
        (GimbalConfig, {'platform_inertia': -1e-5}, 'platform_inertia'),
        (GimbalConfig, {'platform_inertia': 0.0}, 'platform_inertia'),
        (GimbalConfig, {'viscous_friction': math.nan}, 'viscous_friction'),
        (GimbalConfig, {'coulomb_friction': -1e-3}, 'coulomb_friction'),
        (GimbalConfig, {'coulomb_g_gain': -0.1}, 'coulomb_g_gain'),
        (GimbalConfig, {'friction_scale': math.inf}, 'friction_scale'),
        (GimbalConfig, {'coulomb_smoothing_rate': 0.0}, 'coulomb_smoothing_rate'),
        (GimbalConfig, {'torque_limit': 0.0}, 'torque_limit'),
        (GimbalConfig, {'loop_bandwidth_hz': -30.0}, 'loop_bandwidth_hz'),
        (GimbalConfig, {'integral_zero_hz': math.nan}, 'integral_zero_hz'),
        (GimbalConfig, {'integral_zero_hz': 0.0}, 'integral_zero_hz'),
        (GimbalConfig, {'mems': None}, 'mems'),
        (GimbalConfig, {'substeps': 0}, 'substeps'),
        (GimbalConfig, {'substeps': 2.5}, 'substeps'),
        (MemsGyroConfig, {'range_dps': 0.0}, 'range_dps'),
        (MemsGyroConfig, {'bias_repeatability_dph': -1.0}, 'bias_repeatability_dph'),
        (MemsGyroConfig, {'bias_instability_dph': math.nan}, 'bias_instability_dph'),
        (MemsGyroConfig, {'bias_correlation_time_s': 0.0}, 'bias_correlation_time_s'),
        (MemsGyroConfig, {'scale_factor_error_ppm': -280.0}, 'scale_factor_error_ppm'),
        (MemsGyroConfig, {'angle_random_walk_deg_rt_h': -0.1}, 'angle_random_walk_deg_rt_h'),
        (EncoderConfig, {'encoder_cpr': 0}, 'encoder_cpr'),
        (EncoderConfig, {'encoder_cpr': 2500.0}, 'encoder_cpr'),
        (EncoderConfig, {'encoder_cpr': True}, 'encoder_cpr'),
        (EncoderConfig, {'encoder_error_arcmin': -20.0}, 'encoder_error_arcmin'),
        (EncoderConfig, {'encoder_error_arcmin': math.nan}, 'encoder_error_arcmin'),
        (EncoderConfig, {'encoder_error_harmonics': ()}, 'encoder_error_harmonics'),
        (EncoderConfig, {'encoder_error_harmonics': (1.0, -0.5)}, 'encoder_error_harmonics'),
        (EncoderConfig, {'encoder_error_phases_rad': (0.0, 1.0)}, 'encoder_error_phases_rad'),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(
    factory: type, kwargs: dict[str, object], name: str
) -> None:
    with pytest.raises(ValueError, match=name):
        factory(**kwargs)


def test_bad_runtime_inputs_raise() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match='dt'):
        Gimbal(GimbalConfig(), -1e-3, rng, 0.0)
    with pytest.raises(ValueError, match='substeps'):
        Gimbal(GimbalConfig(substeps=1), 1e-2, rng, 0.0)  # 30 Hz loop, 10 ms sub-step
    with pytest.raises(ValueError, match='initial_roll_rate'):
        Gimbal(GimbalConfig(), 1e-3, rng, math.nan)
    gimbal = Gimbal(GimbalConfig(), 1e-3, rng, 0.0)
    with pytest.raises(ValueError, match='lateral_accel'):
        gimbal.step(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match='finite'):
        gimbal.step(np.array([math.nan]), np.zeros(1))
    with pytest.raises(ValueError, match='roll_rate'):
        simulate_gimbal(np.zeros(0), np.zeros(0), DT, GimbalConfig(), rng)
