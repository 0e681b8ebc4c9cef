"""/imu/data carrying instantaneous rates (what most drivers publish) instead of averages.

The strapdown and the estimators integrate increments: an instantaneous sample stream is
turned into interval averages by the trapezoid of the samples at each interval's ends
(`estimation.imu_bridge.IntervalAverage`), second-order accurate. On a spin decaying linearly
(3600 → 1800 °/s in 10 s, a perfect IMU but for its 600 ppm roll-gyro SF error) the
trapezoid of a linear rate is exact, so the raw lane's roll error is the SF error times the
angle swept with either kind, and the paper lane's K is the same.
"""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.flight.offline import OfflineRun, simulate_offline
from rollsf_ros.run_config import load_config

FLIGHT = ['imu_simulator.profile=spin_decay', 'imu_simulator.spin_rate_end_dps=1800.0',
          'imu_simulator.duration_s=10.0', 'imu_simulator.imu_model=perfect',
          'sf_corrector.period_s=2.0', 'rollsf.lanes=[raw, paper]']


def run(kind: str) -> OfflineRun:
    kinds = [f'{node}.imu_sample_kind={kind}'
             for node in ('imu_simulator', 'sf_corrector', 'sins_integrator')]
    return simulate_offline(load_config(sets=[*FLIGHT, *kinds]))


def test_instantaneous_samples_integrate_like_averages() -> None:
    average, instantaneous = run('average'), run('instantaneous')
    truth = average.vehicle.truth
    swept = truth.roll[-1] - truth.roll[0]
    for r in (average, instantaneous):
        raw = r.lanes['raw'].navigation.roll
        # 600 ppm of the angle swept (1e-9 rad: the trapezoid on a linear rate is exact,
        # the first sample stands for its own interval, and the rate is constant over it)
        assert raw[-1] - truth.roll[-1] == pytest.approx(600e-6 * swept, rel=1e-4)
    k_avg = [e.correction for e in average.lanes['paper'].estimates]
    k_inst = [e.correction for e in instantaneous.lanes['paper'].estimates]
    assert np.max(np.abs(np.subtract(k_avg, k_inst))) < 1e-7
    # what /imu/data carries differs: the rate at the stamp, not the interval's average
    pub_avg = average.streams.imu[:, 0]
    pub_inst = instantaneous.streams.imu[:, 0]
    assert np.max(np.abs(pub_inst - pub_avg)) > 1e-4
