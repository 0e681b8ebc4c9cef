"""The offline chain against the issue's targets at the other spin rates and on the decay.

The graph gives the offline chain's rolls and K bit for bit (`test_graph_estimators.py`), so
the best lane's targets at the other spin rates and on the spin decay are checked here, on
the offline chain, at the default seeds: roll error ≤ 0.5° after the first correction and
effective roll-rate error ((K·measured − bias) against the true rate over the last
interval) ≤ 10 ppm. 60 s flights (half the issue's 120 s, whose figures the README lists).
"""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.montecarlo import sf_residual
from rollsf_ros.params import load_config
from rollsf_ros.scenario import simulate_offline

CASES = {
    '900 deg/s': ['imu_simulator.spin_rate_dps=900.0'],
    '5400 deg/s': ['imu_simulator.spin_rate_dps=5400.0'],
    'spin decay 3600 -> 1800 deg/s': [
        'imu_simulator.profile=spin_decay',
        'imu_simulator.spin_rate_end_dps=1800.0',
    ],
}


@pytest.mark.parametrize('sets', CASES.values(), ids=CASES.keys())
def test_best_lane_meets_the_targets(sets: list[str]) -> None:
    config = load_config(sets=[*sets, 'rollsf.lanes=[raw, kalman_aided]'])
    run = simulate_offline(config)
    truth = run.vehicle.truth
    best = run.lanes['kalman_aided']
    first = next(e.t_end for e in best.estimates if e.accepted)
    after = truth.t > first + 1e-9
    roll_error = (best.navigation.roll - truth.roll) / DEG
    assert np.abs(roll_error[after]).max() <= 0.5
    period = config.nodes['sf_corrector']['period_s']
    assert abs(sf_residual(run, best, period) / PPM) <= 10.0
    # and the raw lane carries the whole SF error, for contrast
    raw = run.lanes['raw']
    assert abs(sf_residual(run, raw, period) / PPM) > 500.0
