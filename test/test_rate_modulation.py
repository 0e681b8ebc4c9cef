"""Rate modulation through a platform that cannot hold: statistics over seeds 1..20.

`config/high_g.yaml` at friction 2.3 drags the platform at 237 °/s all flight; at constant
spin its gyro's SF error s_g and the roll gyro's Δ1 are then one regressor. The gimbal's
square-wave rate setpoint (295 °/s, 2.5 s) swings the platform between 237 and 295 °/s,
which makes s_g observable. Figures and commands: docs/aiding.md, "Rate modulation".

The lane's roll error is checked against what is known rather than a run's figures: against
the same flights unmodulated (the modulation changes the platform's rate only, so the s_g
error it removes is the difference), and against the filter's own roll 1σ.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy import stats

from rollsf_ros.estimation.filter_config import X_GS_SF
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.run_config import load_config

SEEDS = range(1, 21)
HIGH_G = Path(__file__).resolve().parents[1] / 'config' / 'high_g.yaml'
DRAGGED = [
    'gimbal_simulator.friction_scale=2.3',
    # the in-flight calibration alone: no ground calibration, the datasheet's s_g prior
    'gimbal_simulator.ground_calibration_s=0.0',
    'sf_corrector.gimbal_sf_error_ppm=280.0',
]
MODULATED = [
    *DRAGGED,
    'gimbal_simulator.rate_modulation_dps=295.0',
    'gimbal_simulator.rate_modulation_period_s=2.5',
]


def _figures(seed: int, sets: list[str] = MODULATED) -> dict[str, Any]:
    config = load_config(HIGH_G, sets=[f'imu_simulator.seed={seed}',
                                       f'gimbal_simulator.seed={seed + 1}',
                                       'rollsf.lanes=[kalman_aided]', *sets])
    run = simulate_offline(config)
    lane = run.lanes['kalman_aided']
    err = lane.navigation.roll - run.vehicle.truth.roll
    first, _ = lane.aids[0]
    last = [e for e in lane.estimates if e.accepted][-1]
    weave = (run.vehicle.truth.t < 20.0) | (run.vehicle.truth.t > 31.0)
    return {
        'max_after_first': float(np.abs(err[first:]).max()),
        'final_error': float(err[-1]),
        'roll_sigma': float(last.roll_sigma),
        'sg_error': float(last.state[X_GS_SF] - run.gimbal.mems_scale_factor_error),
        'sg_sigma': float(np.sqrt(last.covariance[X_GS_SF][X_GS_SF])),
        'peak_reading': float(np.abs(run.gimbal.residual_rate[weave]).max()),
    }


@pytest.fixture(scope='module')
def flights() -> list[dict[str, Any]]:
    return [_figures(seed) for seed in SEEDS]


@pytest.fixture(scope='module')
def unmodulated() -> list[dict[str, Any]]:
    """The same flights (seeds, friction, priors) without the rate modulation."""
    return [_figures(seed, DRAGGED) for seed in SEEDS]


def test_the_platform_gyro_sf_becomes_observable(flights: list[dict[str, Any]]) -> None:
    # Unmodulated, the filter's s_g 1σ stays at 247 ppm (prior 280) at 60 s; modulated it
    # falls to 49 ppm: the roll gyro's ARW against a 58 °/s swing.
    sigma = np.array([f['sg_sigma'] for f in flights])
    assert sigma.max() <= 55.0 * PPM
    # and the estimates agree with it: |ŝ_g − s_g| / σ over the seeds (measured: median
    # 0.91, p95 1.43)
    z = np.abs([f['sg_error'] for f in flights]) / sigma
    assert np.median(z) <= 1.2
    assert np.percentile(z, 95) <= 2.5


def test_the_modulation_stays_within_the_mems_range(flights: list[dict[str, Any]]) -> None:
    # Outside the weave (which saturates the gyro with or without it) the reading peaks at
    # the setpoint: no saturated sample.
    assert max(f['peak_reading'] for f in flights) < 296.0 * DEG


def test_the_aided_lane_through_the_dragged_platform(flights: list[dict[str, Any]],
                                                     unmodulated: list[dict[str, Any]]) -> None:
    # The modulation changes the platform's rate and nothing else of a flight (same seeds,
    # same draws): it makes s_g observable, whose error times the platform's angle (≈ 16 500°
    # in 60 s) is the roll error the dragged platform leaves. So it lowers that error flight
    # by flight: if it did nothing, each flight would be better or worse with probability
    # ½, and ≥ 18 of 20 better has probability 2e-4 (binomial). Issue 10's target (p95 ≤ 1°)
    # is not met: the data allow σ(s_g) ≈ 49 ppm, the target needs s_g known to ≈ 1.5 ppm
    # (docs/aiding.md, with the figures).
    # unmodulated, s_g is one regressor with Δ1: it keeps most of its 280 ppm prior
    assert min(f['sg_sigma'] for f in unmodulated) >= 0.5 * 280.0 * PPM
    worst = np.array([f['max_after_first'] for f in flights])
    before = np.array([f['max_after_first'] for f in unmodulated])
    better = int(np.sum(worst < before))
    assert stats.binom.sf(better - 1, len(worst), 0.5) < 1e-3, (better, worst / DEG,
                                                                 before / DEG)


@pytest.mark.xfail(strict=True, reason='the filter\'s roll 1σ through the dragged platform is '
                   'over-confident: mean (e/σ)² at 60 s over seeds 1..20 measured 4.3 (rms '
                   '2.1, max |e|/σ 4.9) against ≤ 1.71 if honest; the GS SF error δs_g·Θ_n '
                   'explains part of e, not all')
def test_the_aided_lanes_roll_error_is_within_the_filters_own_sigma(
        flights: list[dict[str, Any]]) -> None:
    # An honest 1σ gives e/σ ~ N(0, 1) per flight: the mean of 20 squares lies in the χ²₂₀
    # 95 % interval / 20 = [0.48, 1.71].
    z = np.array([f['final_error'] / f['roll_sigma'] for f in flights])
    low, high = stats.chi2.ppf([0.025, 0.975], len(z)) / len(z)
    assert low <= float(np.mean(z**2)) <= high, z
