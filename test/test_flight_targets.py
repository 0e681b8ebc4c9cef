"""The issue's targets as statistics over a fixed seed list, on the offline chain.

The graph gives the offline chain's rolls and K bit for bit (`test_graph_estimators.py`), so
the targets are checked here, on the offline chain, over the 20 flights of
``rollsf montecarlo --seeds 1..20 --sf-mode fixed`` (flight s: IMU seed s, gimbal seed
s + 1; seed 1 is `rollsf run`'s default flight): one draw is one draw, a target is a
statistic. Targets of the best lane (`kalman_aided`): roll error ≤ 0.5° after the first
correction in ≥ 18 of 20 flights, and a p90 over the flights of the effective roll-rate
error ((K·measured − bias) against the true rate over the last interval) ≤ 10 ppm. 60 s
flights (half the issue's 120 s).

Consistency: at each accepted interval's end the aided lane's true roll error against the
filter's own 1σ (`montecarlo.metrics.roll_consistency`). The interval ends of one flight are
strongly correlated (the GS drift is one slow walk per flight), so the statistics have
about 20 independent draws: the NEES of 20 χ²₁ draws has σ = √(2/20) = 0.32, bounds
1 ± 2σ = [0.37, 1.63]; the 2σ coverage (95.4 % if honest) has σ ≈ 4.7 %, bound ≥ 85 %.

Sensors unlike the datasheet the filter assumes (`sf_corrector.*` keeps the datasheet):
the simulated gyros' bias, bias instability and ARW (`*_simulator.gyro_noise_scale`) and
the encoder error (`gimbal_simulator.encoder_error_arcmin`) 2× and 0.5×. The roll's 1σ
rests on the platform gyro's bias, which no innovation checks (SINS − GS measures ε − g):
the filter assumes it `sf_corrector.gimbal_bias_margin` (2) × its datasheet figures, so
that it is honest up to 2× and conservative below (NEES ≈ 1/4 at the datasheet).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.flight.checks import check_flight
from rollsf_ros.flight.prelaunch import (
    aligned_initial_state,
    alignment_values,
    gimbal_prelaunch_parameters,
    initial_state_parameters,
    prelaunch_budget,
)
from rollsf_ros.flight.simulators import imu_config
from rollsf_ros.models.imu import ImuModel
from rollsf_ros.models.units import DEG, G0
from rollsf_ros.montecarlo.result import MonteCarloResult
from rollsf_ros.montecarlo.runners import run_montecarlo
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.run_config import load_config

ROOT = Path(__file__).resolve().parents[1]
SEEDS = tuple(range(1, 21))
LANES = 'rollsf.lanes=[raw, kalman_aided]'

CASES = {
    '3600 deg/s': (),
    '900 deg/s': ('imu_simulator.spin_rate_dps=900.0',),
    '1800 deg/s': ('imu_simulator.spin_rate_dps=1800.0',),  # 5 Hz, the envelope's low end
    '5400 deg/s': ('imu_simulator.spin_rate_dps=5400.0',),
    'spin decay 3600 -> 1800 deg/s': (
        'imu_simulator.profile=spin_decay',
        'imu_simulator.spin_rate_end_dps=1800.0',
    ),
}


def sensors(scale: float) -> tuple[str, ...]:
    """Both gyros' bias, bias instability and ARW and the encoder error × ``scale``."""
    return (
        f'imu_simulator.gyro_noise_scale={scale}',
        f'gimbal_simulator.gyro_noise_scale={scale}',
        f'gimbal_simulator.encoder_error_arcmin={20.0 * scale}',
    )


NO_MARGIN = ('sf_corrector.gimbal_bias_margin=1.0',)  # the GS bias at its datasheet figures
PERFECT = ('imu_simulator.alignment=perfect',)
"""A perfect start: the GS floor alone (uncalibrated platform gyro), where the margin's tests
were measured; the alignment adds a roll error the gyro scales do not touch."""
TWO_POSITION = ('imu_simulator.alignment=two_position',)


@functools.cache
def statistics(sets: tuple[str, ...]) -> MonteCarloResult:
    """The 20 flights of the seed list for these overrides (cached for the module)."""
    config = load_config(sets=[*sets, LANES])
    return run_montecarlo(config, runs=len(SEEDS), seeds=SEEDS, sf_mode='fixed', workers=2)


def lane_values(result: MonteCarloResult, lane: str, key: str) -> np.ndarray:
    return np.array([f['lanes'][lane][key] for f in result.flights], dtype=np.float64)


def roll_target_met(result: MonteCarloResult) -> bool:
    """≥ 18 of 20 flights within 0.5° of roll after the first correction."""
    roll = lane_values(result, 'kalman_aided', 'max_roll_error_after_first_deg')
    return bool(np.all(np.isfinite(roll)) and int(np.sum(roll <= 0.5)) >= 18)


def rate_target_met(result: MonteCarloResult) -> bool:
    """p90 over the flights of |rate error| ≤ 10 ppm."""
    rate = np.abs(lane_values(result, 'kalman_aided', 'sf_residual_ppm'))
    return bool(np.all(np.isfinite(rate)) and np.percentile(rate, 90) <= 10.0)


def assert_targets(result: MonteCarloResult) -> None:
    assert roll_target_met(result), result.summary['kalman_aided']
    assert rate_target_met(result), result.summary['kalman_aided']


def assert_no_divergence(result: MonteCarloResult, *, uncertain_first: int = 0) -> None:
    """Every interval accepted, every 1σ and error finite, the roll bounded.

    Args:
        result: The flights.
        uncertain_first: Intervals at the start of each flight expected 'uncertain' instead.
    """
    c = result.summary['kalman_aided']['consistency']
    assert c['nonfinite'] == 0
    # every aided interval (60 s at aiding_period_s = 0.1 s), the last one's reset after the
    # flight
    assert c['n'] == len(SEEDS) * (round(60.0 / 0.1) - 1 - uncertain_first)
    roll = lane_values(result, 'kalman_aided', 'max_roll_error_after_first_deg')
    assert roll.max() < 2.0


MISSES: dict[tuple[str, str], str] = {}
"""Targets missed, with their measured figures (strict xfail); none at present."""
TARGETS = {'roll': roll_target_met, 'rate': rate_target_met}


@pytest.mark.parametrize(
    ('case', 'target'),
    [
        pytest.param(c, t, marks=pytest.mark.xfail(strict=True, reason=MISSES[(c, t)]))
        if (c, t) in MISSES else (c, t)
        for c in CASES for t in TARGETS
    ],
)
def test_best_lane_meets_the_targets_over_20_seeds(case: str, target: str) -> None:
    result = statistics(CASES[case])
    assert [f['listed_seed'] for f in result.flights] == list(SEEDS)
    # the raw lane carries the whole SF error, for contrast
    assert np.all(np.abs(lane_values(result, 'raw', 'sf_residual_ppm')) > 500.0)
    assert TARGETS[target](result), result.summary['kalman_aided']


MAX_Z = 4.0
"""Bound on max |e|/σ over a case's interval ends: an honest filter's |z| > 4 has probability
6e-5 per independent draw (about 20 here, the ends of one flight being correlated)."""
RESONANT = {
    '900 deg/s': 'count resonance: 0.9° per 1 ms sample is 25 whole counts, the count error '
    'walks slowly (0.1 s means 1.15-1.59× white) and repeats every turn, which the first turn '
    '(0.4 s) cannot average: filter NEES 2.9 at intervals 3-4, max 4.2σ; 4.3σ in the lane '
    '(docs/results.md)',
}
"""Cases whose max |e|/σ exceeds ``MAX_Z``, with the measured cause (strict xfail)."""


@pytest.mark.parametrize(
    'case',
    [pytest.param(c, marks=pytest.mark.xfail(strict=True, reason=RESONANT[c]))
     if c in RESONANT else c for c in CASES],
)
def test_no_interval_end_beyond_4_sigma_over_20_seeds(case: str) -> None:
    # at a perfect start: the alignment's roll 1σ, common to every interval end, would widen
    # each σ and hide a miss of the filter's own (900 °/s: 4.3σ, under 4 with leveling)
    result = statistics((*PERFECT, *CASES[case]))
    c = result.summary['kalman_aided']['consistency']
    assert c['max_abs_z'] <= MAX_Z, c
    # z credits the error the filter expects to be left (`roll_error_left`): a lane that
    # ignores its K, the filter knowing it, is left ever more, and z stays small. So the
    # lane's own error too, uncredited: within MAX_Z × the budget's roll 1σ at the end.
    assert_roll_within_the_budget(result, (*PERFECT, *CASES[case]))


def assert_roll_within_the_budget(result: MonteCarloResult, sets: tuple[str, ...]) -> None:
    """Every flight's largest |lane roll − true roll| after its first correction (nothing
    credited) ≤ ``MAX_Z`` × the budget's roll 1σ at 60 s.

    The budget's roll 1σ (`prelaunch_budget`: the GS drift at its datasheet figures, with
    the alignment's) grows with time, so its value at the end bounds every sample's; the
    largest |e| of a walk over the flight exceeds ``MAX_Z`` × its final 1σ with at most
    twice the probability of its end (the reflection principle), 1.3e-4 per flight.
    """
    config = load_config(sets=[*sets, LANES])
    budget = prelaunch_budget(config.imu_simulator, config.gimbal_simulator, (60.0,))
    sigma = budget.row('roll').sigma[0]
    worst = lane_values(result, 'kalman_aided', 'max_roll_error_after_first_deg')
    assert np.all(np.isfinite(worst)), worst
    assert worst.max() <= MAX_Z * sigma, (worst.max(), sigma)


def test_off_the_count_resonance_at_910_deg_s_no_interval_end_beyond_4_sigma() -> None:
    # 0.91° per sample is 25.28 counts: the count error walks through the count and the
    # white model holds (measured max 1.87σ), as it does with 2× the encoder error at 900 °/s
    # (its e(α) dithers the count: max 2.34σ)
    dithered = ('imu_simulator.spin_rate_dps=900.0', 'gimbal_simulator.encoder_error_arcmin=40.0')
    for sets in (('imu_simulator.spin_rate_dps=910.0',), dithered):
        c = statistics((*PERFECT, *sets)).summary['kalman_aided']['consistency']
        assert c['max_abs_z'] <= MAX_Z, (sets, c)


def assert_honest(result: MonteCarloResult) -> None:
    """The roll NEES and 2σ coverage within the bounds of an honest filter's."""
    c = result.summary['kalman_aided']['consistency']
    assert c['nees'] <= 1.63, c
    assert c['coverage_pct'] >= 85.0, c


def test_with_datasheet_sensors_the_filter_is_honest_and_conservative_by_its_gs_margin() -> None:
    result = statistics(PERFECT)
    assert_honest(result)
    c = result.summary['kalman_aided']['consistency']
    # the GS floor's 1σ is 2× the drawn one's: NEES ≈ 1/2² (measured 0.28)
    assert c['nees'] <= 0.5
    assert c['flights_inflated'] == 0  # consistent: NIS never above its gate
    assert_no_divergence(result)
    # Without the margin the model itself is consistent: the margin is all the conservatism.
    bare = statistics((*PERFECT, *NO_MARGIN)).summary['kalman_aided']['consistency']
    assert 0.37 <= bare['nees'] <= 1.63
    assert bare['coverage_pct'] >= 85.0


def test_sensors_half_as_bad_the_filter_is_conservative_and_meets_the_targets() -> None:
    result = statistics((*PERFECT, *sensors(0.5)))
    c = result.summary['kalman_aided']['consistency']
    # the GS drift (the roll's floor) is a quarter of the assumed: NEES ≈ 0.25² (measured 0.066)
    assert c['nees'] <= 0.5
    assert c['coverage_pct'] >= 95.4
    assert_no_divergence(result)
    assert_targets(result)


def test_sensors_twice_as_bad_no_divergence_and_the_gs_margin_keeps_the_roll_honest() -> None:
    result = statistics((*PERFECT, *sensors(2.0)))
    assert_no_divergence(result)
    c = result.summary['kalman_aided']['consistency']
    # The roll error's floor is the GS drift, which only the truth sees: SINS − GS measures
    # ε − g, and b_x − b_g drives it, so a platform gyro 2× its datasheet moves the floor
    # 2× and leaves the innovations alone (no inflation). The margin covers it (measured
    # NEES 1.09, 94.4 % within 2σ).
    assert c['flights_inflated'] == 0
    assert_honest(result)
    # Without the margin the filter's roll 1σ is 2× too small: NEES ≈ 2² (measured 4.18).
    bare = statistics((*PERFECT, *sensors(2.0), *NO_MARGIN))
    b = bare.summary['kalman_aided']['consistency']
    assert b['flights_inflated'] == 0
    assert 2.5 <= b['nees'] <= 6.5
    assert 55.0 <= b['coverage_pct'] < 85.0
    # the estimates themselves barely move: an unobservable state's prior scales its 1σ
    a = lane_values(result, 'kalman_aided', 'max_roll_error_after_first_deg')
    z = lane_values(bare, 'kalman_aided', 'max_roll_error_after_first_deg')
    assert np.max(np.abs(a - z)) < 0.05


def test_imu_gyro_twice_as_bad_keeps_the_roll_consistent() -> None:
    # the roll gyro's own bias wander and ARW are observable (through ε − g): the filter
    # tracks them, and the roll's 1σ, dominated by the GS floor, stays what it is with
    # datasheet sensors
    result = statistics((*PERFECT, 'imu_simulator.gyro_noise_scale=2.0'))
    assert_honest(result)
    nees = result.summary['kalman_aided']['consistency']['nees']
    datasheet = statistics(PERFECT).summary['kalman_aided']['consistency']['nees']
    assert abs(nees - datasheet) <= 0.2 * datasheet
    assert_no_divergence(result)


JITTER = ('gimbal_simulator.stamp_jitter_s=5e-05',)


@pytest.mark.parametrize('margin', [(), NO_MARGIN], ids=['gs_margin', 'no_margin'])
def test_an_unmodelled_stamp_jitter_is_seen_by_the_nis_and_the_filter_inflates(
    margin: tuple[str, ...],
) -> None:
    # 50 µs of gimbal stamp jitter the filter does not assume (sf_corrector's 0): ω·σ =
    # 3.1 mrad of measurement noise against the 0.18 mrad count noise it assumes. The NIS
    # sees it (≈ 250 in the first interval), which is filtered again with R inflated (×100
    # at most per interval; the rest in the next), R stays inflated, and the roll's 1σ
    # stays honest. The first 0.1 s does not pin the SF error with that noise (1σ ≈
    # 180 ppm > max_sf_sigma_ppm): each flight's first interval is 'uncertain', K held.
    result = statistics((*PERFECT, *JITTER, *margin))
    c = result.summary['kalman_aided']['consistency']
    assert c['flights_inflated'] == len(SEEDS)
    assert c['max_inflation'] > 100.0
    assert_honest(result)
    if margin:  # the model's own 1σ (measured NEES 1.10; 0.33 with the GS margin)
        assert c['nees'] >= 0.37
    assert_no_divergence(result, uncertain_first=1)
    assert_targets(result)


# ---------------------------------------------------------------------------------------
# From the launcher on (issue 18): the default alignment (leveling, the platform gyro's bias
# calibrated at rest) and the two-position one; figures over seeds 1..100 in docs/results.md.


def p95(values: np.ndarray) -> float:
    return float(np.percentile(np.abs(values), 95))


def test_from_the_launcher_the_aided_roll_at_60_s_meets_its_targets() -> None:
    """Median ≤ 0.15°, p95 ≤ 0.35° with leveling's 0.115° and the calibrated GS floor."""
    roll = np.abs(lane_values(statistics(()), 'kalman_aided', 'roll_error_deg'))
    assert float(np.median(roll)) <= 0.15, roll
    assert p95(roll) <= 0.35, roll
    # the alignment is on: a perfect start's roll is another set of values
    perfect = np.abs(lane_values(statistics(PERFECT), 'kalman_aided', 'roll_error_deg'))
    assert not np.allclose(roll, perfect)


def test_with_a_two_position_alignment_roll_and_cross_track_meet_their_targets() -> None:
    result = statistics(TWO_POSITION)
    assert p95(lane_values(result, 'kalman_aided', 'roll_error_deg')) <= 0.25
    assert p95(lane_values(result, 'kalman_aided', 'lateral_error_m')) <= 45.0


@pytest.mark.parametrize('sets', [(), TWO_POSITION], ids=['leveling', 'two_position'])
def test_with_alignment_errors_the_filter_stays_honest(sets: tuple[str, ...]) -> None:
    """The filter carries the alignment's roll 1σ (P0 on ε and g, seen by no measurement)."""
    result = statistics(sets)
    assert_honest(result)
    assert_no_divergence(result)
    assert_targets(result)


def test_the_cross_track_at_60_s_is_on_its_budget() -> None:
    """rms over seeds 1..20 within ±30 % of the budget's 1σ (its p95 over 1..100: docs)."""
    config = load_config(sets=[LANES])
    budget = prelaunch_budget(config.imu_simulator, config.gimbal_simulator, (60.0,))
    sigma = budget.row('cross_track').sigma[0]
    lateral = lane_values(statistics(()), 'kalman_aided', 'lateral_error_m')
    rms = float(np.sqrt(np.mean(lateral**2)))
    assert 0.7 * sigma <= rms <= 1.3 * sigma, (rms, sigma)


def test_a_perfect_start_is_the_truth_and_tells_the_lanes_nothing() -> None:
    imu = load_config(sets=PERFECT).imu_simulator
    assert aligned_initial_state(imu) == initial_state_parameters(imu)
    assert gimbal_prelaunch_parameters(imu) == {}
    assert alignment_values(imu) == {}


def test_leveling_takes_the_units_own_accelerometer_biases() -> None:
    """Roll ≈ b_y/g + M_yz of the IMU's draw for the seed (no draw of its own), 5 seeds."""
    for seed in range(1, 6):
        imu = load_config().imu_simulator.with_values({'seed': seed})
        drawn = ImuModel(imu_config(imu), np.random.default_rng(seed)).accel_drawn
        b_y = drawn.turn_on_bias[1] + drawn.initial_gm_bias[1]
        coupled = drawn.misalignment[1, 2]  # the true z (1 g) read on y
        roll = alignment_values(imu)['roll_error_deg'] * DEG
        assert roll == pytest.approx(b_y / G0 + coupled, rel=0.002), seed


def test_the_launchers_azimuth_error_has_its_stated_sigma() -> None:
    imu = load_config().imu_simulator
    heading = [alignment_values(imu.with_values({'seed': seed}))['heading_error_deg']
               for seed in range(200)]
    assert float(np.std(heading)) == pytest.approx(imu.launcher_azimuth_sigma_deg, rel=0.15)


@pytest.mark.parametrize(('sets', 'match'), [
    (('imu_simulator.prelaunch_s=5.0',), 'too short'),
    (('gimbal_simulator.bias_calibration_sigma_dph=2.0',), 'below what any pre-launch'),
])
def test_a_pre_launch_too_short_for_the_calibrations_sigma_is_one_line(
        sets: tuple[str, ...], match: str) -> None:
    with pytest.raises(ParameterError, match=match) as err:
        check_flight(load_config(sets=sets))
    assert '\n' not in str(err.value)
    check_flight(load_config(sets=('imu_simulator.prelaunch_s=20.0',)))


HIGH_G = ROOT / 'config' / 'high_g.yaml'


def test_high_g_with_friction_2_3_and_g_sensitivity_keeps_the_roll_within_1_deg() -> None:
    """config/high_g.yaml from its launcher (leveling at 50° elevation), friction ×2.3, the
    gyros' g-sensitivity on: p95 of the largest roll error after the first correction ≤ 1°,
    and the filter honest."""
    config = load_config(HIGH_G, sets=['gimbal_simulator.friction_scale=2.3', LANES])
    assert config.get('gimbal_simulator', 'g_sensitivity_dph_per_g') > 0.0
    assert config.get('imu_simulator', 'gyro_g_sensitivity_dph_per_g') > 0.0
    result = run_montecarlo(config, runs=len(SEEDS), seeds=SEEDS, sf_mode='fixed',
                            workers=2)
    roll = lane_values(result, 'kalman_aided', 'max_roll_error_after_first_deg')
    assert p95(roll) <= 1.0, roll
    assert_honest(result)
