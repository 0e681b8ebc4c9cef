"""IMU error model: each term against its definition, exactly where it can be exact."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from rollsf_ros.models.allan import (
    FLICKER_FLOOR_FACTOR,
    GM_PEAK_TAU_RATIO,
    AllanDeviation,
    allan_deviation,
    fit_noise_terms,
    gauss_markov_allan_deviation,
)
from rollsf_ros.models.imu import ImuConfig, ImuModel, perfect, siimu02, simulate_imu
from rollsf_ros.models.sensor_errors import SensorErrors
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0, MILLI_G, PPM, SQRT_HOUR

Array = np.ndarray[tuple[int, ...], np.dtype[np.float64]]

NO_ACCEL = SensorErrors(kind='accel')
NO_GYRO = SensorErrors(kind='gyro')


def _truth(
    n: int, dt: float, seed: int, rate_dps: float = 500.0, force: float = 50.0
) -> tuple[Array, Array]:
    """Piecewise-constant random rates and specific forces (0.1 s blocks), row 0 zeros."""
    rng = np.random.default_rng(seed)
    blocks = -(-n // max(int(0.1 / dt), 1))
    rep = max(int(0.1 / dt), 1)
    w = np.repeat(rng.uniform(-1, 1, (blocks, 3)), rep, axis=0)[:n] * rate_dps * DEG
    f = np.repeat(rng.uniform(-1, 1, (blocks, 3)), rep, axis=0)[:n] * force
    dth = np.vstack([np.zeros(3), w * dt])
    dv = np.vstack([np.zeros(3), f * dt])
    return dth, dv


def _config(
    gyro: SensorErrors = NO_GYRO, accel: SensorErrors = NO_ACCEL, rate_hz: float = 100.0
) -> ImuConfig:
    return ImuConfig(gyro=gyro, accel=accel, rate_hz=rate_hz)


# ---------------------------------------------------------------- perfect / reproducibility


def test_perfect_output_is_the_input() -> None:
    dt = 1e-3
    dth, dv = _truth(20_000, dt, seed=1, rate_dps=5400.0, force=500.0)
    m = simulate_imu(dth, dv, dt, perfect(1000.0), np.random.default_rng(0))
    np.testing.assert_array_equal(m.delta_theta, dth)
    np.testing.assert_array_equal(m.delta_v, dv)
    assert not m.gyro_saturated.any()
    assert not m.accel_saturated.any()


def test_same_seed_same_output_different_seed_different() -> None:
    dt = 1e-3
    dth, dv = _truth(5_000, dt, seed=2, rate_dps=3600.0)
    cfg = siimu02()
    a = simulate_imu(dth, dv, dt, cfg, np.random.default_rng(7))
    b = simulate_imu(dth, dv, dt, cfg, np.random.default_rng(7))
    c = simulate_imu(dth, dv, dt, cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.delta_theta, b.delta_theta)
    np.testing.assert_array_equal(a.delta_v, b.delta_v)
    # Different seeds: the noise is ~5-7 LSB per sample, so two runs land on the same count
    # in ≈ 5 % of samples; the run's turn-on biases differ outright.
    assert np.mean(a.delta_theta[1:] != c.delta_theta[1:]) > 0.8
    assert np.mean(a.delta_v[1:] != c.delta_v[1:]) > 0.8
    m7 = ImuModel(cfg, np.random.default_rng(7))
    m8 = ImuModel(cfg, np.random.default_rng(8))
    assert np.all(m7.gyro_drawn.turn_on_bias != m8.gyro_drawn.turn_on_bias)


def test_chunked_measure_equals_one_shot() -> None:
    dt = 1e-3
    n = 12_000
    dth, dv = _truth(n, dt, seed=3, rate_dps=9500.0, force=1200.0)  # some saturation too
    cfg = siimu02()
    whole = simulate_imu(dth, dv, dt, cfg, np.random.default_rng(5))
    assert whole.gyro_saturated.any()
    assert whole.accel_saturated.any()
    model = ImuModel(cfg, np.random.default_rng(5), dt)
    edges = [0, 1, 2, 2, 3, 10, 999, 1000, 5003, n, n + 1]  # incl. empty and 1-row chunks
    parts = [model.measure(dth[a:b], dv[a:b]) for a, b in itertools.pairwise(edges)]
    assert model.samples_processed == n + 1
    for field in ('delta_theta', 'delta_v', 'gyro_saturated', 'accel_saturated'):
        chunked = np.concatenate([getattr(p, field) for p in parts])
        np.testing.assert_array_equal(chunked, getattr(whole, field), err_msg=field)


# ---------------------------------------------------------------- deterministic terms


def test_turn_on_bias_sf_and_misalignment_recovered_by_least_squares() -> None:
    """Regress each output axis on the three true inputs and dt over a rotating record."""
    rate_hz, dt, n = 100.0, 0.01, 100_000  # 1000 s
    mis = np.array([[0.0, 1.0e-3, -0.5e-3], [0.8e-3, 0.0, 0.3e-3], [-1.2e-3, 0.6e-3, 0.0]])
    arw = 0.5  # °/√h
    vrw = 0.05  # m/s/√h
    gyro = SensorErrors.gyro(
        bias_dph=(100.0, -50.0, 30.0),
        sf_error_ppm=(600.0, -300.0, 150.0),
        misalignment_rad=mis,
        arw_deg_per_sqrth=arw,
    )
    accel = SensorErrors.accel(  # random figures: compared with what the model drew
        bias_sigma_mg=2.0,
        sf_error_sigma_ppm=300.0,
        misalignment_sigma_rad=1e-3,
        vrw_mps_per_sqrth=vrw,
    )
    cfg = _config(gyro, accel, rate_hz)
    dth, dv = _truth(n, dt, seed=4)
    model = ImuModel(cfg, np.random.default_rng(9), dt)
    meas = model.measure(dth, dv)
    for x, y, noise, drawn, unit in (
        (dth, meas.delta_theta, arw * DEG / SQRT_HOUR, model.gyro_drawn, DEG_PER_HOUR),
        (dv, meas.delta_v, vrw / SQRT_HOUR, model.accel_drawn, MILLI_G),
    ):
        a = np.column_stack([x[1:], np.full(n, dt)])
        sigma_e = noise * math.sqrt(dt)  # white increment noise per sample
        # LS covariance σ_e²(AᵀA)⁻¹; for the bias this is σ_e/(dt·√n) = N/√T.
        std = sigma_e * np.sqrt(np.diag(np.linalg.inv(a.T @ a)))
        expected_c = np.eye(3) + np.diag(drawn.scale_factor_error) + drawn.misalignment
        for i in range(3):
            coef = np.linalg.lstsq(a, y[1:, i], rcond=None)[0]
            expected = np.append(expected_c[i], drawn.turn_on_bias[i])
            # 5σ of the LS estimate: a false failure has probability ~1e-6 per coefficient.
            assert np.all(np.abs(coef - expected) < 5.0 * std), (i, coef - expected, std)
        assert std[3] == pytest.approx(noise / math.sqrt(n * dt), rel=0.05)
        assert std[3] / unit < 2.0  # the test can see a bias error of a few °/h or µg
    # The gyro figures were fixed: the drawn values are the configured ones exactly.
    np.testing.assert_allclose(model.gyro_drawn.turn_on_bias / DEG_PER_HOUR, [100, -50, 30])
    np.testing.assert_allclose(model.gyro_drawn.scale_factor_error / PPM, [600, -300, 150])
    np.testing.assert_allclose(model.gyro_drawn.misalignment, mis)


def test_random_figures_are_drawn_with_their_sigma() -> None:
    gyro = SensorErrors.gyro(
        bias_sigma_dph=150.0, sf_error_sigma_ppm=600.0, misalignment_sigma_rad=1e-4
    )
    cfg = _config(gyro)
    rng = np.random.default_rng(21)
    draws = [ImuModel(cfg, rng).gyro_drawn for _ in range(600)]
    bias = np.array([d.turn_on_bias for d in draws]) / DEG_PER_HOUR
    sf = np.array([d.scale_factor_error for d in draws]) / PPM
    mis = np.array([d.misalignment for d in draws])
    # 1800 draws each: the sample std is within 4·σ/√(2·1800) ≈ 6.7 % of σ.
    tol = 4.0 / math.sqrt(2.0 * bias.size)
    assert bias.std() == pytest.approx(150.0, rel=tol)
    assert sf.std() == pytest.approx(600.0, rel=tol)
    off = mis[:, ~np.eye(3, dtype=bool)]
    assert off.std() == pytest.approx(1e-4, rel=4.0 / math.sqrt(2.0 * off.size))
    assert np.all(mis[:, np.eye(3, dtype=bool)] == 0.0)
    assert abs(bias.mean()) < 4.0 * 150.0 / math.sqrt(bias.size)


def test_misalignment_convention_row_is_sensor_column_is_input() -> None:
    mis = np.zeros((3, 3))
    mis[1, 0] = 2e-3  # true x rate leaks into the y gyro
    cfg = _config(SensorErrors.gyro(misalignment_rad=mis))
    dt = 0.01
    dth = np.zeros((101, 3))
    dth[1:, 0] = 1.0
    m = simulate_imu(dth, np.zeros((101, 3)), dt, cfg, np.random.default_rng(0))
    np.testing.assert_array_equal(m.delta_theta[1:, 0], 1.0)
    np.testing.assert_allclose(m.delta_theta[1:, 1], 2e-3, rtol=1e-15)
    np.testing.assert_array_equal(m.delta_theta[1:, 2], 0.0)


def test_roll_gyro_sf_override_is_exact() -> None:
    cfg = siimu02(roll_gyro_sf_error_ppm=250.0)
    model = ImuModel(cfg, np.random.default_rng(3))
    assert model.gyro_drawn.scale_factor_error[0] == 250.0 * PPM
    cfg2 = cfg.with_roll_gyro_sf_error_ppm(-123.0)
    assert ImuModel(cfg2, np.random.default_rng(3)).gyro_drawn.scale_factor_error[0] == (
        -123.0 * PPM
    )
    assert cfg2.gyro.scale_factor_error_sigma[1:] == cfg.gyro.scale_factor_error_sigma[1:]
    # A pure spin through an otherwise perfect IMU gives exactly (1 + SF)·ω·dt on x.
    spin = perfect(1000.0).with_roll_gyro_sf_error_ppm(600.0)
    dth = np.zeros((1001, 3))
    dth[1:, 0] = 3600.0 * DEG * 1e-3
    m = simulate_imu(dth, np.zeros((1001, 3)), 1e-3, spin, np.random.default_rng(0))
    np.testing.assert_allclose(m.delta_theta[1:, 0], (1 + 600e-6) * dth[1:, 0], rtol=1e-15)


def test_siimu02_figures() -> None:
    cfg = siimu02()
    assert cfg.rate_hz == 1000.0
    assert cfg.gyro.measurement_range == (9000.0 * DEG,) * 3
    np.testing.assert_allclose(np.array(cfg.gyro.bias_instability) / DEG_PER_HOUR, 100.0)
    assert cfg.gyro.scale_factor_error[0] == 600.0 * PPM
    assert cfg.gyro.scale_factor_error_sigma[0] == 0.0
    cfg.check_measurement_range(
        max_rate=(5400.0 * DEG, 100.0 * DEG, 100.0 * DEG), max_specific_force=30.0 * G0
    )
    text = ImuModel(cfg, np.random.default_rng(0)).describe()
    assert 'gyro' in text
    assert '600.0' in text


# ---------------------------------------------------------------- noise terms (Allan)


def _static_allan(gyro: SensorErrors, seconds: float, seed: int) -> AllanDeviation:
    rate_hz = 100.0
    n = int(seconds * rate_hz)
    z = np.zeros((n + 1, 3))
    m = simulate_imu(
        z, z, 1.0 / rate_hz, _config(gyro, rate_hz=rate_hz), np.random.default_rng(seed)
    )
    return allan_deviation(m.delta_theta[1:], 1.0 / rate_hz, kind='increment')


def _slope(curve: AllanDeviation, lo: float, hi: float) -> float:
    sel = (curve.tau >= lo) & (curve.tau <= hi)
    return float(np.polyfit(np.log(curve.tau[sel]), np.log(curve.adev[sel]), 1)[0])


def test_angle_random_walk_allan() -> None:
    arw = 0.5  # °/√h
    curve = _static_allan(SensorErrors.gyro(arw_deg_per_sqrth=arw), 3600.0, seed=31)
    for axis in range(3):
        c = curve.column(axis)
        # White noise, 1 h: slope −½ within ±0.03 over 0.1–100 s.
        assert abs(_slope(c, 0.1, 100.0) + 0.5) < 0.03
        n_fit = fit_noise_terms(c).random_walk / (DEG / SQRT_HOUR)
        assert n_fit == pytest.approx(arw, rel=0.10)  # brief: N at τ = 1 s within 10 %


def test_rate_random_walk_allan() -> None:
    rrw = 10.0  # °/h/√h
    curve = _static_allan(SensorErrors.gyro(rrw_dph_per_sqrth=rrw), 3600.0, seed=32)
    for axis in range(3):
        c = curve.column(axis)
        # Random walk scatters more: slope +½ within ±0.05 over 0.1–30 s (≥ 120 clusters).
        assert abs(_slope(c, 0.1, 30.0) - 0.5) < 0.05
        k_fit = fit_noise_terms(c).rate_random_walk / (DEG_PER_HOUR / SQRT_HOUR)
        assert k_fit == pytest.approx(rrw, rel=0.15)  # brief: K at τ = 3 s within 15 %


def test_bias_instability_allan_floor() -> None:
    b, tc = 100.0, 5.0  # °/h, s
    gyro = SensorErrors.gyro(bias_instability_dph=b, bias_correlation_time_s=tc)
    curve = _static_allan(gyro, 3600.0, seed=33)
    sigma = gyro.bias_instability_sigma[0]
    for axis in range(3):
        c = curve.column(axis)
        fit = fit_noise_terms(c)
        # Documented relation: the GM peak is the flicker floor 0.664·B (within 25 %).
        assert fit.floor / DEG_PER_HOUR == pytest.approx(FLICKER_FLOOR_FACTOR * b, rel=0.25)
        assert fit.bias_instability / DEG_PER_HOUR == pytest.approx(b, rel=0.25)
        # The flat top is centred on the GM peak at 1.89 T_c (within a factor 1.6).
        centre = math.sqrt(fit.floor_taus[0] * fit.floor_taus[1])
        assert 1.0 / 1.6 < centre / (GM_PEAK_TAU_RATIO * tc) < 1.6
        sel = (c.tau >= 0.2 * tc) & (c.tau <= 20.0 * tc) & (c.clusters >= 100)
        expected = gauss_markov_allan_deviation(c.tau[sel], sigma, tc)
        # ≥ 100 clusters: the curve is within 25 % of the closed form over 0.2–7 T_c.
        assert np.all(np.abs(c.adev[sel] / expected - 1.0) < 0.25)


# ---------------------------------------------------------------- saturation, quantisation


def test_saturation_clips_exactly_and_flags() -> None:
    dt = 1e-3
    gyro = SensorErrors.gyro(range_dps=(2000.0, 2000.0, 2000.0))
    accel = SensorErrors.accel(range_g=(50.0, 50.0, 50.0))
    cfg = _config(gyro, accel, 1000.0)
    dth = np.zeros((11, 3))
    dth[1:] = np.array([3000.0, -3000.0, 1999.0]) * DEG * dt
    dv = np.zeros((11, 3))
    dv[1:] = np.array([-60.0, 49.9, 70.0]) * G0 * dt
    m = simulate_imu(dth, dv, dt, cfg, np.random.default_rng(0))
    lim_g = cfg.gyro.measurement_range[0] * dt
    lim_a = cfg.accel.measurement_range[0] * dt
    np.testing.assert_array_equal(m.delta_theta[1:, 0], lim_g)
    np.testing.assert_array_equal(m.delta_theta[1:, 1], -lim_g)
    np.testing.assert_array_equal(m.delta_theta[1:, 2], dth[1:, 2])
    np.testing.assert_array_equal(m.delta_v[1:], np.tile([-lim_a, dv[1, 1], lim_a], (10, 1)))
    np.testing.assert_array_equal(m.gyro_saturated[1:], np.tile([True, True, False], (10, 1)))
    np.testing.assert_array_equal(m.accel_saturated[1:], np.tile([True, False, True], (10, 1)))
    assert not m.gyro_saturated[0].any()


@pytest.mark.parametrize('lsb', [2.0**-20, 1e-6, 3.7e-5])
def test_quantisation_with_carry(lsb: float) -> None:
    dt = 1e-3
    n = 60_000
    cfg = _config(SensorErrors.gyro(quantization_rad=lsb), rate_hz=1000.0)
    dth, _ = _truth(n, dt, seed=41, rate_dps=3600.0)
    dth[1:, 2] = 0.3 * lsb  # a rate below one LSB per sample: naive rounding would give 0
    model = ImuModel(cfg, np.random.default_rng(0), dt)
    out = np.concatenate(
        [
            model.measure(dth[:20_001], np.zeros((20_001, 3))).delta_theta,
            model.measure(dth[20_001:], np.zeros((n - 20_000, 3))).delta_theta,
        ]
    )
    counts = np.round(out / lsb)
    np.testing.assert_allclose(counts * lsb, out, rtol=1e-12, atol=0.0)
    true_sum = np.cumsum(dth, axis=0)
    ulp = np.spacing(np.abs(true_sum).max())
    # In whole LSBs (exact integer sums): the quantised running sum is within LSB/2 of the
    # true one at every sample, to a few ulp of the sum (the model's own S/q rounding).
    err_counts = np.abs(np.cumsum(counts, axis=0) * lsb - true_sum)
    assert err_counts.max() <= 0.5 * lsb + 4 * ulp
    # Summing the float outputs adds only the summation rounding, ≤ n·u·Σ|out| (Higham).
    err = np.abs(np.cumsum(out, axis=0) - true_sum)
    bound = n * np.finfo(float).eps / 2 * np.abs(out).sum(axis=0)
    assert np.all(err <= 0.5 * lsb + bound)
    assert np.all(bound < 0.05 * lsb)  # so the float check is still ~LSB/2 tight
    assert np.count_nonzero(out[:, 2]) > 0.25 * n  # the slow axis does move


def test_saturated_output_is_still_quantised_exactly() -> None:
    dt = 1e-3
    lsb = 2.0**-20
    cfg = _config(SensorErrors.gyro(range_dps=1000.0, quantization_rad=lsb), rate_hz=1000.0)
    dth = np.zeros((1001, 3))
    dth[1:] = 1500.0 * DEG * dt
    m = simulate_imu(dth, dth * 0.0, dt, cfg, np.random.default_rng(0))
    assert m.gyro_saturated[1:].all()
    limit = 1000.0 * DEG * dt
    err = np.cumsum(m.delta_theta[1:], axis=0) - limit * np.arange(1, 1001)[:, None]
    assert np.abs(err).max() <= 0.5 * lsb * (1.0 + 1e-9)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ('build', 'word'),
    [
        (lambda: SensorErrors.gyro(arw_deg_per_sqrth=-0.1), 'arw_deg_per_sqrth'),
        (lambda: SensorErrors.gyro(bias_dph=math.nan), 'bias_dph'),
        (lambda: SensorErrors.gyro(bias_sigma_dph=-1.0), 'bias_sigma_dph'),
        (
            lambda: SensorErrors.gyro(bias_instability_dph=(1.0, math.nan, 1.0)),
            'bias_instability_dph',
        ),
        (lambda: SensorErrors.gyro(bias_correlation_time_s=0.0), 'bias_correlation_time_s'),
        (lambda: SensorErrors.gyro(range_dps=0.0), 'range_dps'),
        (lambda: SensorErrors.gyro(range_dps=-9000.0), 'range_dps'),
        (lambda: SensorErrors.gyro(quantization_rad=-1e-6), 'quantization_rad'),
        (lambda: SensorErrors.gyro(sf_error_ppm=2e5), 'sf_error_ppm'),
        (lambda: SensorErrors.gyro(rrw_dph_per_sqrth=(1.0, 2.0)), 'rrw_dph_per_sqrth'),
        (lambda: SensorErrors.gyro(misalignment_rad=np.eye(3) * 1e-3), 'misalignment_rad'),
        (lambda: SensorErrors.gyro(misalignment_sigma_rad=math.inf), 'misalignment_sigma_rad'),
        (lambda: SensorErrors.accel(vrw_mps_per_sqrth=math.nan), 'vrw_mps_per_sqrth'),
        (lambda: SensorErrors.accel(range_g=0.0), 'range_g'),
        (lambda: SensorErrors.accel(bias_mg=math.inf), 'bias_mg'),
        (lambda: SensorErrors(kind='gyro', random_walk=(math.nan, 0.0, 0.0)), 'random_walk'),
        (lambda: SensorErrors(kind='accel', quantization=(-1.0, 0.0, 0.0)), 'quantization'),
        (lambda: SensorErrors(kind='magnetometer'), 'kind'),  # type: ignore[arg-type]
        (lambda: ImuConfig(gyro=NO_GYRO, accel=NO_ACCEL, rate_hz=0.0), 'rate_hz'),
        (lambda: ImuConfig(gyro=NO_GYRO, accel=NO_ACCEL, rate_hz=math.nan), 'rate_hz'),
        (lambda: ImuConfig(gyro=NO_ACCEL, accel=NO_ACCEL, rate_hz=100.0), 'gyro'),
        (lambda: siimu02(roll_gyro_sf_error_ppm=math.nan), 'roll_gyro_sf_error_ppm'),
        (lambda: perfect(1000.0).with_roll_gyro_sf_error_ppm(1e6), 'roll_gyro_sf_error_ppm'),
        (lambda: ImuModel(perfect(1000.0), np.random.default_rng(0), 0.01), 'dt'),
    ],
)
def test_bad_parameters_raise_naming_them(build: Callable[[], object], word: str) -> None:
    with pytest.raises(ValueError, match=word):
        build()


def test_range_check_says_what_to_set() -> None:
    cfg = _config(SensorErrors.gyro(range_dps=2000.0), SensorErrors.accel(range_g=20.0))
    with pytest.raises(ValueError, match=r'gyro range_dps 2000 .*spin rate 3600 °/s.*>= 3600'):
        cfg.check_measurement_range(max_rate=3600.0 * DEG)
    with pytest.raises(ValueError, match=r'accel range_g 20 on the z axis .*>= 30'):
        cfg.check_measurement_range(max_specific_force=(0.0, 0.0, 30.0 * G0))
    cfg.check_measurement_range(max_rate=1999.0 * DEG, max_specific_force=19.0 * G0)
    dth = np.zeros((11, 3))
    dth[1:, 0] = 3600.0 * DEG * 0.01
    with pytest.raises(ValueError, match='range_dps'):
        cfg.check_truth(dth, np.zeros((11, 3)), 0.01)


def test_measure_rejects_bad_arrays() -> None:
    model = ImuModel(perfect(100.0), np.random.default_rng(0))
    z = np.zeros((5, 3))
    bad = z.copy()
    bad[2, 1] = math.nan
    with pytest.raises(ValueError, match='delta_theta_true'):
        model.measure(bad, z)
    with pytest.raises(ValueError, match='delta_v_true'):
        model.measure(z, np.zeros((5, 2)))
    with pytest.raises(ValueError, match='same rows'):
        model.measure(z, np.zeros((4, 3)))
    row0 = z.copy()
    row0[0, 0] = 1e-3
    with pytest.raises(ValueError, match='row 0'):
        model.measure(row0, z)
