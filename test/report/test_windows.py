"""Windows found by binary search select what the whole-stream mask selects, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.bag import TopicData
from rollsf_ros.report.windows import RateWindows, StampIndex

_RNG = np.random.default_rng(7)


def _mask(t: np.ndarray, start: float, end: float) -> np.ndarray:
    return (t > start + 1e-9) & (t <= end + 1e-9)


@pytest.mark.parametrize('ordered', [True, False])
def test_within_is_the_mask(ordered: bool) -> None:
    t = np.cumsum(_RNG.uniform(0.5e-3, 1.5e-3, 5000)) + 100.0
    if not ordered:  # backward and repeated stamps, as real drivers give them
        t[::97] -= 0.01
        t[1::89] = t[::89][: len(t[1::89])]
    index = StampIndex.of(t)
    assert (index.order is None) == ordered
    values = _RNG.normal(size=len(t))
    for start, end in [(100.5, 101.0), (99.0, 100.002), (101.3, 101.3), (102.0, 101.0),
                       (-math.inf, math.inf), (float(t[10]), float(t[400]))]:
        got = values[index.within(start + 1e-9, end + 1e-9)]
        want = values[_mask(t, start, end)]
        np.testing.assert_array_equal(got, want)


def _imu(t: np.ndarray, rate: np.ndarray) -> TopicData:
    ns = np.round(t * 1e9).astype(np.int64)
    w = np.zeros((len(t), 3))
    w[:, 0] = rate
    return TopicData('/imu/data', 'sensor_msgs/msg/Imu', ns,
                     {'stamp': ns * 1e-9, 'stamp_ns': ns, 'angular_velocity': w})


def test_window_mean_and_limit_equal_the_masked_figures() -> None:
    t = 50.0 + np.arange(4000) * 1e-3
    rate = _RNG.normal(5.0, 2.0, len(t))
    rate[1200:1210] = np.nan  # non-finite samples are left out of the mean
    td = _imu(t, rate)
    windows = RateWindows(td)
    stamp = td['stamp']
    step = float(np.median(np.diff(stamp)))
    for start, end in [(50.1, 50.6), (51.15, 51.25), (50.0, 53.999), (52.5, 52.5)]:
        w = rate[_mask(stamp, start, end)]
        w = w[np.isfinite(w)]
        want = float(np.mean(np.abs(w))) if w.size else math.nan
        got = windows.mean(start, end, absolute=True)
        assert got == want or (math.isnan(got) and math.isnan(want))
        hits = np.count_nonzero(np.abs(rate[_mask(stamp, start, end)]) >= 6.0)
        assert windows.time_at_limit(start, end, 6.0) == float(hits) * step
    # a window the stream does not cover (it starts 1 s late) has no mean
    assert math.isnan(windows.mean(49.0, 50.5))
    assert math.isnan(RateWindows(None).mean(0.0, 1.0))

