"""The Kalman roll filter on synthetic data drawn from its own model, with known answers.

Synthetic flight: true roll Γ(t) in closed form (constant, ramped or varying spin); the
SINS roll gyro reads (1 + Δ1)·ω + b_x + white noise, b_x a random walk; the platform turns
at a small residual rate ω_n(t), its MEMS gyro reads (1 + s_g)·ω_n + b_g + noise; the
encoder reads the platform angle relative to the body α = α0 + ∫ω_n − Γ through an
angle-periodic error given as harmonics of the reading, and ×4 counts. Every constant is
drawn from the filter's own prior, so the filter's covariance can be checked: errors
within 3σ, and the normalised estimation error squared (NEES) of a Monte Carlo within its
chi-square bounds.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from rollsf_ros.estimation.estimators import PaperEstimator
from rollsf_ros.estimation.filter_config import (
    X_BIAS,
    X_DRIFT,
    X_ENC,
    X_GS,
    X_GS_BIAS,
    X_GS_SF,
    X_OFFSET,
    X_ROLL,
    X_SF,
    X_TIME,
    RollFilterConfig,
    state_names,
)
from rollsf_ros.estimation.filter_estimate import SEPARABLE_CORRELATION, FilterEstimate
from rollsf_ros.estimation.filters import MAX_INFLATION, KalmanRollEstimator, kalman_estimates
from rollsf_ros.models.units import DEG, PPM

DT = 1e-3
CONFIG = RollFilterConfig()


@dataclasses.dataclass
class Flight:
    t: np.ndarray
    roll_rate: np.ndarray
    residual_rate: np.ndarray
    encoder_angle: np.ndarray
    truth: np.ndarray  # the state vector at every sample, (N+1, n)
    gamma: np.ndarray  # true roll swept, rad


def flight(
    rng: np.random.Generator,
    *,
    duration: float = 10.0,
    rate_dps: float = 3600.0,
    rate_end_dps: float | None = None,
    residual_dps: float = 5.0,
    config: RollFilterConfig = CONFIG,
    hold_s: float = 0.0,
) -> Flight:
    """A flight from the filter's model, its constants and walks drawn from the prior.

    The encoder is read at the true instant t − δτ − r·t of its IMU stamp t (δτ and r drawn
    from the time-offset and clock-drift priors); the spin is held for ``hold_s``, then
    ramped linearly to ``rate_end_dps``.
    """
    n = round(duration / DT)
    t = np.arange(n + 1) * DT
    w0 = rate_dps * DEG
    w1 = w0 if rate_end_dps is None else rate_end_dps * DEG

    def swept(tt: np.ndarray) -> np.ndarray:
        ramp = np.maximum(tt - hold_s, 0.0)
        out: np.ndarray = w0 * tt + 0.5 * (w1 - w0) / (duration - hold_s) * ramp * ramp
        return out

    gamma = swept(t)
    p0, qd = config.initial_covariance(), config.process_noise()
    x = rng.standard_normal(config.size) * np.sqrt(np.diag(p0))
    walk = [
        np.concatenate(([0.0], np.cumsum(rng.standard_normal(n) * math.sqrt(q * DT)))) for q in qd
    ]
    bias = x[X_BIAS] + walk[2]
    gs_bias = x[X_GS_BIAS] + walk[3]
    # Rates are averages over (t[k-1], t[k]]; the slow biases are held over a sample.
    rate = np.zeros(n + 1)
    rate[1:] = (
        (1 + x[X_SF]) * np.diff(gamma) / DT
        + bias[:-1]
        + rng.standard_normal(n) * math.sqrt(qd[0] / DT)
    )
    def platform(tt: np.ndarray) -> np.ndarray:  # ∫ω_n, ω_n = A·sin 0.7t
        out: np.ndarray = residual_dps * DEG / 0.7 * (1.0 - np.cos(0.7 * tt))
        return out

    wn_angle = platform(t)
    residual = np.zeros(n + 1)
    residual[1:] = (
        (1 + x[X_GS_SF]) * np.diff(wn_angle) / DT
        + gs_bias[:-1]
        + rng.standard_normal(n) * math.sqrt(qd[1] / DT)
    )
    alpha = 0.3 + wn_angle - gamma
    late = t - x[X_TIME] - x[X_DRIFT] * t  # the true instant of each encoder reading
    alpha_read = 0.3 + platform(late) - swept(late)
    # The error is a Fourier series in the (unquantised) reading θ = α + e(θ): solve it.
    theta = alpha_read.copy()
    for _ in range(6):  # contraction factor |de/dθ| < 0.02: 1e-10 rad after 6
        e = np.zeros_like(alpha)
        for h in range(config.encoder_harmonics):
            a, b = x[X_ENC + 2 * h], x[X_ENC + 2 * h + 1]
            e += a * np.sin((h + 1) * theta) + b * np.cos((h + 1) * theta)
        theta = alpha_read + e
    q = config.count_step
    enc = np.floor(theta / q) * q
    truth = np.tile(x, (n + 1, 1))
    truth[:, X_ROLL] = np.cumsum(rate * DT) - gamma
    truth[:, X_GS] = np.cumsum(residual * DT) - wn_angle
    truth[:, X_BIAS] = bias
    truth[:, X_GS_BIAS] = gs_bias
    # o is the first reading's own error: its time offset is in (ω − ω0)·δτ, not here
    truth[:, X_OFFSET] = alpha[0] - enc[0] + w0 * x[X_TIME]
    return Flight(t, rate, residual, enc, truth, gamma)


def run(
    f: Flight,
    config: RollFilterConfig = CONFIG,
    flags: np.ndarray | None = None,
    imu_flags: np.ndarray | None = None,
) -> list[FilterEstimate]:
    est = kalman_estimates(
        f.t,
        f.roll_rate,
        f.residual_rate,
        f.encoder_angle,
        config,
        flags,
        imu_flags=imu_flags,
        dt=DT,
    )
    out = [e for e in est if isinstance(e, FilterEstimate)]
    assert len(out) == len(est)
    return out


def estimated(e: FilterEstimate) -> np.ndarray:
    """The states the filter estimates (a prior of 0 pins a state: not estimated)."""
    out: np.ndarray = np.diag(np.array(e.covariance)) > 0.0
    return out


def normalised_error(f: Flight, e: FilterEstimate) -> np.ndarray:
    """(x̂ − x)/σ per estimated state at the interval's end."""
    x = f.truth[round(e.t_end / DT)]
    use = estimated(e)
    z: np.ndarray = ((np.array(e.state) - x) / np.sqrt(np.diag(np.array(e.covariance))))[use]
    return z


def nees(f: Flight, e: FilterEstimate) -> float:
    use = estimated(e)
    err = (np.array(e.state) - f.truth[round(e.t_end / DT)])[use]
    return float(err @ np.linalg.solve(np.array(e.covariance)[np.ix_(use, use)], err))


# --- accuracy and consistency ---------------------------------------------------------------


@pytest.mark.parametrize(('rate', 'rate_end'), [(3456.7, None), (900.0, None), (3600.0, 2000.0)])
def test_every_state_within_its_3_sigma(rate: float, rate_end: float | None) -> None:
    f = flight(np.random.default_rng(7), rate_dps=rate, rate_end_dps=rate_end)
    est = run(f)
    assert len(est) == 2
    assert all(e.accepted for e in est)
    for e in est:
        # 3σ: each of 11 states; a consistent filter exceeds it with probability 0.27 %
        z = normalised_error(f, e)
        names = [n for n, u in zip(state_names(2), estimated(e), strict=True) if u]
        assert np.all(np.abs(z) < 3.0), dict(zip(names, np.round(z, 2), strict=True))
        # what the lane applies: the effective rate error at the interval's mean rate
        x = f.truth[round(e.t_end / DT)]
        eff = x[X_SF] + x[X_BIAS] / e.mean_rate
        assert abs(e.effective_sf_error - eff) < 3.0 * e.effective_sf_sigma
        assert e.nis == pytest.approx(1.0, abs=0.1)  # white innovations of variance S


def test_nees_of_a_monte_carlo_is_within_its_chi_square_bounds() -> None:
    # 50 flights of 5 s, spin ramped 3600 → 3000 °/s (a varying rate keeps the encoder
    # quantisation white); all 11 states at the end. Mean NEES of a consistent filter lies
    # in the chi-square 95 % interval of 50·11 degrees of freedom, divided by 50.
    runs = 50
    values = []
    for i in range(runs):
        f = flight(np.random.default_rng(1000 + i), duration=5.0, rate_end_dps=3000.0)
        last = run(f)[-1]
        values.append(nees(f, last))
    n = int(np.count_nonzero(estimated(last)))
    assert n == CONFIG.size - 2  # all but the two timing states (priors 0: not estimated)
    low, high = stats.chi2.ppf([0.025, 0.975], runs * n) / runs
    assert low < np.mean(values) < high


def test_constant_spin_only_the_sum_of_sf_and_bias_is_observable() -> None:
    f = flight(np.random.default_rng(3), duration=20.0, rate_dps=3600.0)
    est = run(f)
    last = est[-1]
    # Γ ∝ t: Δ1 and b_x collinear, the filter says so through their correlation
    assert last.sf_bias_correlation < -0.98
    assert not last.separable
    # Δ1 alone is then known only to the prior bias over ω (185 °/h / 3600 °/s = 14 ppm)…
    prior_bias = math.sqrt(CONFIG.initial_covariance()[X_BIAS, X_BIAS])
    assert last.sf_sigma > 0.9 * prior_bias / (3600 * DEG)
    # …while their sum at this rate is known to a few ppm (SINS ARW over 20 s)
    assert last.effective_sf_sigma < 3 * PPM


def test_a_strong_spin_decay_separates_sf_and_bias() -> None:
    f = flight(np.random.default_rng(4), duration=30.0, rate_dps=3600.0, rate_end_dps=900.0)
    last = run(f)[-1]
    assert last.separable
    assert abs(last.sf_bias_correlation) < SEPARABLE_CORRELATION
    x = f.truth[round(last.t_end / DT)]
    # both within 3σ of the truth, and each far better than its prior
    assert abs(last.sf_error - x[X_SF]) < 3 * last.sf_sigma
    assert abs(last.bias_estimate - x[X_BIAS]) < 3 * last.bias_sigma
    assert last.sf_sigma < 0.05 * CONFIG.sf_error_ppm * PPM
    assert last.bias_sigma < 0.5 * math.sqrt(CONFIG.initial_covariance()[X_BIAS, X_BIAS])


def test_encoder_harmonics_are_recovered() -> None:
    f = flight(np.random.default_rng(5), duration=10.0)
    last = run(f)[-1]
    x = f.truth[round(last.t_end / DT)]
    sigma = np.sqrt(np.diag(np.array(last.covariance)))
    for i in range(X_ENC, CONFIG.size):
        assert abs(last.state[i] - x[i]) < 3 * sigma[i]
        # a 20′ prior becomes a fraction of an arc second: 1e3 samples a turn
        assert sigma[i] < 1e-5
    amplitude = math.hypot(x[X_ENC], x[X_ENC + 1])
    assert last.encoder_amplitude[0] == pytest.approx(amplitude, abs=3 * float(sigma[X_ENC]))


def test_without_harmonics_the_encoder_error_is_left_in_the_innovations() -> None:
    f = flight(np.random.default_rng(5), duration=10.0)
    bare = dataclasses.replace(CONFIG, encoder_harmonics=0, nis_gate=0.0)  # no inflation
    g = dataclasses.replace(f, truth=f.truth[:, :X_ENC])
    last = run(g, bare)[-1]
    # a ~20′ periodic error against a 37″ count noise: NIS ≫ 1 flags the model error
    assert last.nis > 10.0
    assert last.nis_inflation == 1.0


def _unmodelled_encoder_error() -> tuple[Flight, RollFilterConfig]:
    """A sensor worse than the filter assumes: a 20′ encoder error it has no state for."""
    f = flight(np.random.default_rng(5), duration=20.0)
    return dataclasses.replace(f, truth=f.truth[:, :X_ENC]), dataclasses.replace(
        CONFIG, encoder_harmonics=0)


def test_an_inconsistent_filter_inflates_its_covariance_and_says_so() -> None:
    g, bare = _unmodelled_encoder_error()
    off = run(g, dataclasses.replace(bare, nis_gate=0.0))
    on = run(g, bare)
    first = on[0]
    # the first interval's NIS is the uninflated filter's: far above the gate
    assert first.nis == off[0].nis > bare.nis_gate
    assert first.nis_inflation == min(first.nis, MAX_INFLATION)
    # the interval is filtered again from its start with R inflated: another estimate
    assert first.roll_error != off[0].roll_error
    # with R matched, the later intervals' NIS comes down towards 1; the factor is carried
    assert all(e.nis < 0.2 * first.nis for e in on[2:])
    assert [e.nis_inflation for e in on] == sorted(e.nis_inflation for e in on)
    # and the inflated filter is honest about the roll where the uninflated one is not
    def worst_z(estimates: list[FilterEstimate]) -> float:
        ends = _end_indices(g, estimates)
        return max(abs(e.roll_error - g.truth[i, X_ROLL]) / e.roll_sigma
                   for e, i in zip(estimates, ends, strict=True))

    assert worst_z(on) < 3.0 < worst_z(off)


def _end_indices(f: Flight, estimates: list[FilterEstimate]) -> list[int]:
    return [int(np.searchsorted(f.t, e.t_end)) for e in estimates]


# --- interface: chunks, intervals, rejections ----------------------------------------------


def test_chunks_of_any_size_give_the_same_estimates() -> None:
    f = flight(np.random.default_rng(6), duration=10.0)
    whole = run(f)
    est = KalmanRollEstimator(CONFIG, dt=DT)
    parts = []
    cuts = np.sort(np.random.default_rng(0).choice(len(f.t), 40, replace=False))
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(f.t)], strict=True):
        parts += est.update_arrays(f.t[a:b], f.roll_rate[a:b], f.residual_rate[a:b],
                                   f.encoder_angle[a:b])
    assert [dataclasses.astuple(e) for e in parts] == [dataclasses.astuple(e) for e in whole]
    assert est.correction == whole[-1].correction
    assert est.bias == whole[-1].bias


def test_chunks_give_the_same_estimates_when_the_covariance_is_inflated() -> None:
    # the inflation acts at an interval's closing sample, wherever the chunks are cut
    g, bare = _unmodelled_encoder_error()
    whole = run(g, bare)
    assert whole[0].nis_inflation > 1.0
    est = KalmanRollEstimator(bare, dt=DT)
    parts = []
    cuts = np.sort(np.random.default_rng(1).choice(len(g.t), 60, replace=False))
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(g.t)], strict=True):
        parts += est.update_arrays(g.t[a:b], g.roll_rate[a:b], g.residual_rate[a:b],
                            g.encoder_angle[a:b])
    assert [dataclasses.astuple(e) for e in parts] == [dataclasses.astuple(e) for e in whole]


def damaged(f: Flight) -> Flight:
    """Drop 30 samples at 7.5 s (a gap), a NaN rate at 3.3 s, a NaN encoder at 12.1 s."""
    keep = np.ones(len(f.t), dtype=bool)
    keep[7500:7530] = False
    g = dataclasses.replace(
        f,
        t=f.t[keep],
        roll_rate=f.roll_rate[keep].copy(),
        residual_rate=f.residual_rate[keep],
        encoder_angle=f.encoder_angle[keep].copy(),
        truth=f.truth[keep],
        gamma=f.gamma[keep],
    )
    g.roll_rate[3300] = math.nan
    g.encoder_angle[12070] = math.nan
    return g


def test_intervals_are_those_of_the_papers_estimator() -> None:
    f = damaged(flight(np.random.default_rng(8), duration=15.0))
    ours = run(f)
    paper = PaperEstimator(5.0, dt=DT).update_arrays(f.t, f.roll_rate, f.residual_rate,
                                                     f.encoder_angle)
    fields = ('index', 't_start', 't_end', 'samples', 'sins_increment', 'gs_increment', 'reason')
    for a, b in zip(ours, paper, strict=True):
        assert [getattr(a, k) for k in fields] == [getattr(b, k) for k in fields]
    assert [e.reason for e in ours] == ['nonfinite', 'gap', 'nonfinite']


def test_an_imu_gap_is_recovered_from_the_gs() -> None:
    # The SINS misses the angle swept in a 30-sample gap (1.08 turns at 3600 °/s); the
    # encoder is absolute, so the filter re-anchors the SINS roll error on the GS.
    f = damaged(flight(np.random.default_rng(8), duration=15.0))
    est = run(f)
    lost = 29 * 3600 * DEG * DT  # the samples of (7.500, 7.530) s before the one at 7.530
    for e in est:
        i = int(np.searchsorted(f.t, e.t_end - 1e-9))
        truth = np.sum(f.roll_rate[: i + 1][np.isfinite(f.roll_rate[: i + 1])] * DT) - (
            f.gamma[i] - f.gamma[0]
        )
        assert abs(e.roll_error - truth) < 3 * e.roll_sigma
    assert est[1].roll_error < est[0].roll_error - 0.9 * lost  # the jump is in the estimate
    assert est[2].skipped == 1  # the NaN encoder reading only


@pytest.mark.parametrize('how', ['flags', 'range'])
def test_saturated_platform_gyro_rejects_the_interval_and_the_filter_recovers(how: str) -> None:
    f = flight(np.random.default_rng(9), duration=20.0)
    residual = f.residual_rate.copy()
    flags = None
    span = slice(6000, 6800)  # 0.8 s inside interval 2
    if how == 'range':
        residual[span] = 300.0 * DEG  # clipped at the GYPRO4300's range
    else:
        flags = np.zeros(len(f.t), dtype=bool)
        flags[span] = True
        residual[span] += 40.0 * DEG  # a wrong reading, said so by the flags
    g = dataclasses.replace(f, residual_rate=residual)
    est = run(g, flags=flags)
    assert [e.accepted for e in est] == [True, False, True, True]
    assert est[1].reason == 'gimbal_saturation'
    assert est[1].skipped == 800
    # K and bias held over the rejected interval, no roll correction
    assert est[1].correction == est[0].correction
    assert est[1].bias == est[0].bias
    assert est[1].roll_correction == 0.0
    # the filter used the good samples only: still within 3σ after the outage
    for e in est[2:]:
        x = f.truth[round(e.t_end / DT)]
        assert abs(e.effective_sf_error - (x[X_SF] + x[X_BIAS] / e.mean_rate)) < (
            3 * e.effective_sf_sigma
        )
        assert abs(e.roll_error - x[X_ROLL]) < 3 * e.roll_sigma


def test_imu_saturation_is_rejected_too() -> None:
    f = flight(np.random.default_rng(10), duration=10.0)
    flags = np.zeros(len(f.t), dtype=bool)
    flags[2000:2010] = True
    est = run(f, imu_flags=flags)
    assert (est[0].accepted, est[0].reason) == (False, 'imu_saturation')
    assert est[1].accepted


def test_an_estimate_above_the_gates_is_rejected_as_uncertain() -> None:
    # At 36 °/s (0.1 Hz) 1 ppm of SF is 0.13 °/h of rate: the ARW-limited drift rate the
    # filter sees (≈ 30 °/h in 5 s) is ≈ 200 ppm of the rate, above the 100 ppm gate.
    f = flight(np.random.default_rng(12), duration=10.0, rate_dps=36.0)
    est = run(f)
    assert [(e.accepted, e.reason) for e in est] == [(False, 'uncertain')] * 2
    assert all(e.effective_sf_sigma > 100 * PPM for e in est)
    assert all(e.correction == 1.0 and e.bias == 0.0 for e in est)


# --- roll aiding ----------------------------------------------------------------------------


def test_aided_lane_roll_follows_the_corrections() -> None:
    # Apply K, bias and the roll corrections to the raw rate as the lane does; its roll
    # error at each interval end (before the correction) is what the estimator predicted,
    # and after it only the filter's roll error is left.
    cfg = dataclasses.replace(CONFIG, aid_roll=True)
    f = flight(np.random.default_rng(11), duration=20.0)
    est = run(f, cfg)
    k = np.ones(len(f.t))
    b = np.zeros(len(f.t))
    for e in est:
        later = f.t > e.t_end + 1e-9
        k[later], b[later] = e.correction, e.bias
    lane = np.cumsum((k * f.roll_rate - b) * DT)
    lane[0] = 0.0
    applied = 0.0
    for e in est:
        i = round(e.t_end / DT)
        lane_error = lane[i] + applied - f.gamma[i]
        assert e.lane_roll_error == pytest.approx(lane_error, abs=3 * e.roll_sigma)
        applied += e.roll_correction
        assert abs(lane_error + e.roll_correction) < 3 * e.roll_sigma
    # the first correction removes the first interval's drift (600 ppm-class · 5 s)
    assert abs(est[0].roll_correction) > 100 * est[0].roll_sigma


def test_a_lane_without_aiding_gets_no_roll_correction() -> None:
    f = flight(np.random.default_rng(11), duration=10.0)
    assert all(e.roll_correction == 0.0 for e in run(f))


# --- configuration ---------------------------------------------------------------------------


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match='dt'):
        KalmanRollEstimator(CONFIG, dt=0.0)
    with pytest.raises(ValueError, match='period_s'):
        KalmanRollEstimator(dataclasses.replace(CONFIG, period_s=1e-3), dt=1e-3)
    est = KalmanRollEstimator(CONFIG, dt=DT)
    with pytest.raises(ValueError, match='residual_rate'):
        est.update_arrays(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match='flags'):
        est.update_arrays(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2, bool))


# --- the gimbal's time offset and clock drift ---------------------------------------------

TIMED = dataclasses.replace(CONFIG, time_offset_sigma_s=100e-6)


def test_time_offset_is_consistent_where_a_ramp_makes_it_observable() -> None:
    # 50 flights of 6 s: 2 s held at 3600 °/s, then ramped to 2400 °/s (the hold-then-ramp
    # that separates the offset from the encoder's zero offset). The offset (drawn from its
    # 100 µs prior) is estimated, consistently: the mean NEES of all states, and that of
    # the offset alone, lie in their chi-square 95 % intervals.
    runs = 50
    every, alone, sigmas = [], [], []
    for i in range(runs):
        f = flight(np.random.default_rng(2000 + i), duration=6.0, rate_end_dps=2400.0,
                   hold_s=2.0, config=TIMED)
        last = run(f, TIMED)[-1]
        assert last.time_offset_observed
        every.append(nees(f, last))
        err = last.time_offset - f.truth[-1, X_TIME]
        alone.append(err**2 / last.time_offset_sigma**2)
        sigmas.append(last.time_offset_sigma)
    n = int(np.count_nonzero(estimated(last)))
    assert n == TIMED.size - 1  # the drift is not estimated
    low, high = stats.chi2.ppf([0.025, 0.975], runs * n) / runs
    assert low < np.mean(every) < high
    low1, high1 = stats.chi2.ppf([0.025, 0.975], runs) / runs
    assert low1 < np.mean(alone) < high1
    assert np.median(sigmas) < 0.5 * TIMED.time_offset_sigma_s


def test_on_a_linear_decay_the_time_offset_does_not_fit_the_roll_gyro_noise() -> None:
    # 20 flights of 60 s, 3600 → 1800 °/s (the spin decay's): there the offset has the
    # shape of a bias, so the prior decides it, and its regressor must not carry the roll
    # gyro's noise, which is also ε's latest increment. With the sample's own rate the
    # filter fitted that noise: (τ̂ − τ)/σ averaged +1.14 (mean square 2.21) on these
    # flights; measured now −0.30 (0.85).
    runs = 20
    z = []
    for i in range(runs):
        f = flight(np.random.default_rng(3000 + i), duration=60.0, rate_end_dps=1800.0,
                   config=TIMED)
        last = run(f, TIMED)[-1]
        z.append((last.time_offset - f.truth[-1, X_TIME]) / last.time_offset_sigma)
    assert abs(np.mean(z)) < 3.0 / math.sqrt(runs)
    low, high = stats.chi2.ppf([0.025, 0.975], runs) / runs
    assert low < np.mean(np.square(z)) < high


def test_at_constant_spin_the_time_offset_is_not_observable_and_keeps_its_prior() -> None:
    # (ω − ω0)·δτ is 0 at constant spin: the offset is a constant roll offset, merged with
    # the encoder's zero offset, harmless to the SF. The filter says so and keeps its prior.
    f = flight(np.random.default_rng(5), config=TIMED)
    est = run(f, TIMED)
    assert all(e.accepted for e in est)
    last = est[-1]
    assert not last.time_offset_observed
    assert last.time_offset_sigma == pytest.approx(TIMED.time_offset_sigma_s, rel=0.05)
    z = normalised_error(f, last)
    assert np.all(np.abs(z) < 3.0)


def test_at_constant_spin_a_clock_drift_is_an_sf_error() -> None:
    # r·ω·t has the shape of Δ1·Γ: the filter cannot tell them apart, says so, and its
    # effective SF estimate carries the drift (what the lane then applies).
    cfg = dataclasses.replace(CONFIG, clock_drift_sigma_ppm=50.0)
    f = flight(np.random.default_rng(6), config=cfg)
    last = run(f, cfg)[-1]
    assert not last.drift_observed
    assert abs(last.drift_sf_correlation) > SEPARABLE_CORRELATION
    z = normalised_error(f, last)
    assert np.all(np.abs(z) < 3.0)
    # The data see s = Δ1 + b/ω + r (the GS reads ω(1 − r)), and the filter splits ŝ between
    # Δ̂1 + b̂/ω and r̂ by their priors: r̂ takes about σ_r²/(σ_Δ1² + σ_r²) of it (0.7 % at
    # 600 and 50 ppm). So the effective SF error the lane applies is the true one plus the
    # drift, within 3σ of ŝ (from P) and r̂'s prior share.
    x = f.truth[round(last.t_end / DT)]
    drift = x[X_DRIFT]
    assert abs(drift) > 10.0 * PPM  # this draw's drift (14.5 ppm) is there to be carried
    carried = x[X_SF] + x[X_BIAS] / last.mean_rate + drift
    a = np.zeros(cfg.size)
    a[X_SF], a[X_BIAS], a[X_DRIFT] = 1.0, 1.0 / last.mean_rate, 1.0
    sigma_s = math.sqrt(float(a @ np.array(last.covariance) @ a))
    p0 = np.diag(cfg.initial_covariance())
    share = p0[X_DRIFT] / (p0[X_SF] + p0[X_DRIFT])
    bound = 3.0 * sigma_s + share * abs(carried)
    assert abs(last.effective_sf_error - carried) <= bound, (last.effective_sf_error, carried)
    # ... and without the drift it would miss (measured: 10.8 ppm off with it, 39.8 without,
    # bound 18.2)
    assert abs(last.effective_sf_error - (carried - drift)) > bound


@pytest.mark.parametrize(('timing', 'sets'), [
    # gimbal losses and a burst (gaps: intervals closed off their predicted sample)
    (True, ['imu_simulator.duration_s=12.0', 'gimbal_simulator.burst_start_s=4.0']),
    # an unmodelled stamp jitter: the NIS gate inflates R
    (False, ['imu_simulator.duration_s=10.0', 'gimbal_simulator.stamp_jitter_s=5e-05']),
])
def test_intervals_batched_in_one_kernel_call_equal_one_call_each(
    timing: bool, sets: list[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    from pathlib import Path

    from rollsf_ros.estimation import filters
    from rollsf_ros.flight.lane import make_estimator
    from rollsf_ros.flight.offline import align_streams, sensor_streams
    from rollsf_ros.flight.vehicle import simulate_vehicle
    from rollsf_ros.run_config import load_config

    config = load_config(Path(__file__).parents[2] / 'config' / 'real_timing.yaml'
                         if timing else None, sets)
    vehicle = simulate_vehicle(config.imu_simulator)
    _, streams = sensor_streams(config, vehicle)
    corrector = config.corrector('kalman_aided').with_values(
        {'imu_sample_kind': config.imu_simulator.imu_sample_kind})
    aligner = align_streams(corrector, streams)
    got = aligner.pop(final=True)

    def estimates() -> list[object]:
        est = make_estimator(corrector, (aligner.dt_ns or 0) * 1e-9)
        return list(est.update(got, int(got.stamp_ns[0])))

    batched = estimates()
    monkeypatch.setattr(filters, 'BATCH_INTERVALS', 1)  # one kernel call per interval
    single = estimates()
    assert len(batched) == len(single) > 50
    assert [dataclasses.astuple(e) for e in batched] == [dataclasses.astuple(e) for e in single]
    if not timing:
        assert single[-1].nis_inflation > 1.0  # the inflation path was taken
