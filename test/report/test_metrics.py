"""Figures over a bag's arrays, on streams made to show one case each."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.bag import TopicData
from rollsf_ros.report.metrics import saturation


def test_saturation_spans_run_from_the_first_hit_to_the_last_of_each_run() -> None:
    rate = np.zeros((12, 3))
    rate[[0, 1, 5, 6, 7, 11], 0] = [3.0, -3.0, 4.0, 3.0, -5.0, 3.0]  # runs at both ends too
    rate[9, 0] = np.nan
    ns = np.arange(12, dtype=np.int64) * 10**9
    gimu = TopicData('/gimbal/imu', 'sensor_msgs/msg/Imu', ns,
                     {'stamp': ns * 1e-9, 'stamp_ns': ns, 'angular_velocity': rate})
    sat = saturation({'/gimbal/imu': gimu}, 0.0, 3.0)
    assert [(s['t_start_s'], s['t_end_s']) for s in sat['spans']] == [(0, 1), (5, 7), (11, 11)]
    assert sat['samples'] == 6
    assert sat['span_count'] == 3
    assert sat['max_abs_rate_dps'] == pytest.approx(5.0 / np.pi * 180.0)
