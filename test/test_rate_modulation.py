"""Rate modulation through a platform that cannot hold: statistics over seeds 1..20.

`config/high_g.yaml` at friction 2.3 drags the platform at 237 °/s all flight; at constant
spin its gyro's SF error s_g and the roll gyro's Δ1 are then one regressor. The gimbal's
square-wave rate setpoint (295 °/s, 2.5 s) swings the platform between 237 and 295 °/s,
which makes s_g observable. Figures and commands: docs/aiding.md, "Rate modulation".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rollsf_ros.estimation.filter_config import X_GS_SF
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.params import load_config

SEEDS = range(1, 21)
HIGH_G = Path(__file__).resolve().parents[1] / 'config' / 'high_g.yaml'
MODULATED = [
    'gimbal_simulator.friction_scale=2.3',
    'gimbal_simulator.rate_modulation_dps=295.0',
    'gimbal_simulator.rate_modulation_period_s=2.5',
    # the in-flight calibration alone: no ground calibration, the datasheet's s_g prior
    'gimbal_simulator.ground_calibration_s=0.0',
    'sf_corrector.gimbal_sf_error_ppm=280.0',
]


def _figures(seed: int) -> dict[str, Any]:
    config = load_config(HIGH_G, sets=[f'imu_simulator.seed={seed}',
                                       f'gimbal_simulator.seed={seed + 1}',
                                       'rollsf.lanes=[kalman_aided]', *MODULATED])
    run = simulate_offline(config)
    lane = run.lanes['kalman_aided']
    err = lane.navigation.roll - run.vehicle.truth.roll
    first, _ = lane.aids[0]
    last = [e for e in lane.estimates if e.accepted][-1]
    weave = (run.vehicle.truth.t < 20.0) | (run.vehicle.truth.t > 31.0)
    return {
        'max_after_first': float(np.abs(err[first:]).max()),
        'sg_error': float(last.state[X_GS_SF] - run.gimbal.mems_scale_factor_error),
        'sg_sigma': float(np.sqrt(last.covariance[X_GS_SF][X_GS_SF])),
        'peak_reading': float(np.abs(run.gimbal.residual_rate[weave]).max()),
    }


@pytest.fixture(scope='module')
def flights() -> list[dict[str, Any]]:
    return [_figures(seed) for seed in SEEDS]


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


def test_the_aided_lane_through_the_dragged_platform(flights: list[dict[str, Any]]) -> None:
    # Measured 1.31 / 3.49 / 3.56° (median / p95 / worst); unmodulated 5.05 / 15.4 / 17.4°.
    # Issue 10's target (p95 ≤ 1°) is not met: the data allow σ(s_g) ≈ 49 ppm, the target
    # needs s_g known to ≈ 1.5 ppm (docs/aiding.md).
    worst = np.array([f['max_after_first'] for f in flights]) / DEG
    assert np.median(worst) <= 1.5
    assert np.percentile(worst, 95) <= 4.0
