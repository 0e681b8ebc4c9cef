"""The time base: robust line fits, the IMU's sample period from its stamps."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.estimation import timebase
from rollsf_ros.estimation.timebase import (
    MIN_FIT_SAMPLES,
    ImuTimeBase,
    ascending,
    fit_line,
    fit_period,
    increasing,
)

EPOCH_NS = 1_432_235_498_025_043_042  # a ROS 1 bag's wall-clock stamps


def _driver_stamps(seed: int, n: int = 12000, period_ns: float = 1e7 * (1 + 50e-6),
                   jitter_ns: float = 589e3, lost: float = 0.01) -> tuple[np.ndarray, int]:
    """Host stamps of a 100 Hz IMU whose clock is 50 ppm slow: jitter, lost samples."""
    rng = np.random.default_rng(seed)
    keep = rng.random(n) > lost
    keep[[0, -1]] = True
    t = EPOCH_NS + np.rint(np.arange(n) * period_ns + rng.normal(0.0, jitter_ns, n)).astype(
        np.int64)
    return t[keep], int(n - keep.sum())


def test_line_through_exact_points() -> None:
    x = np.arange(10.0)
    fit = fit_line(x, 3.0 + 2.5 * x)
    assert fit.slope == pytest.approx(2.5, rel=1e-15)
    assert fit.intercept == pytest.approx(3.0, rel=1e-15)
    assert fit.sigma == 0.0


def test_centre_line_rejects_outliers() -> None:
    rng = np.random.default_rng(3)
    x = np.arange(2000.0)
    y = 1.0 + 0.5 * x + rng.normal(0.0, 0.1, x.size)
    bad = rng.choice(x.size, 200, replace=False)  # 10 %, all far off to one side
    y[bad] += rng.uniform(50.0, 500.0, bad.size)
    fit = fit_line(x, y)
    plain = fit_line(x, y, robust=False)
    assert abs(fit.slope - 0.5) < 4 * fit.slope_sigma
    assert abs(plain.intercept - 1.0) > 10.0  # least squares is pulled off by them
    assert fit.used < x.size - 150


def test_lower_envelope_of_latencies() -> None:
    """The clock issue's use: receive − stamp = offset + rate·t + latency ≥ 0."""
    rng = np.random.default_rng(5)
    t = np.sort(rng.uniform(0.0, 60.0, 6000))
    offset, rate = 2e-3, 20e-6
    y = offset + rate * t + rng.exponential(0.4e-3, t.size)
    y[3000:3050] += 0.03  # a stall: held messages, all late
    low = fit_line(t, y, quantile=0.01)
    assert low.slope == pytest.approx(rate, abs=0.5e-6)
    assert low.intercept - (offset + rate * t[0]) == pytest.approx(0.0, abs=20e-6)
    centre = fit_line(t, y)
    assert centre.intercept - (offset + rate * t[0]) > 0.2e-3  # the centre line is late


def test_exact_grid_with_holes_is_its_step_to_the_bit() -> None:
    steps = np.where(np.random.default_rng(1).random(5000) < 0.01, 3, 1)
    t = EPOCH_NS + 1_000_000 * np.concatenate(([0], np.cumsum(steps))).astype(np.int64)
    fit = fit_period(t)
    assert fit.period_ns == 1_000_000.0
    assert fit.regular
    assert fit.lost == int(np.sum(steps - 1))
    assert fit.holes == int(np.sum(steps > 1))


@pytest.mark.parametrize('seed', range(1, 11))
def test_jittery_host_stamps(seed: int) -> None:
    """589 µs of jitter on 10 ms: the period within its stated 1σ·4, every hole counted."""
    t, lost = _driver_stamps(seed)
    fit = fit_period(t)
    assert fit.regular
    assert fit.lost == lost
    assert abs(fit.period_ns - 1e7 * (1 + 50e-6)) < 4 * fit.period_sigma_ns
    assert fit.period_sigma_ns < 2.0  # ns: 0.2 ppm over 120 s
    assert fit.sigma_ns == pytest.approx(589e3, rel=0.1)


def test_first_step_short_and_outliers() -> None:
    t, _ = _driver_stamps(7)
    t[1] = t[0] + 9_000_000  # the first step 10 % short
    t[500:505] += 4_000_000  # five stamps 4 ms late (a stall in the driver)
    fit = fit_period(t)
    assert abs(fit.period_ns / (1e7 * (1 + 50e-6)) - 1) < 1e-6


def test_irregular_stream_counts_no_holes() -> None:
    """Bursts (steps 0.06 ms … 238 ms): each sample one mean period, no loss count."""
    rng = np.random.default_rng(2)
    steps = np.where(rng.random(20000) < 0.3, 60_000, rng.integers(2_000_000, 9_000_000, 20000))
    steps[::500] = 238_000_000
    t = EPOCH_NS + np.concatenate(([0], np.cumsum(steps)))
    fit = fit_period(t)
    assert not fit.regular
    assert fit.lost == 0
    assert fit.period_ns == pytest.approx((t[-1] - t[0]) / (t.size - 1), rel=1e-3)


def test_increasing_flags_repeats_and_backward_steps() -> None:
    t = np.array([10, 20, 20, 30, 25, 40, 30, 50])
    assert increasing(t).tolist() == [True, True, False, True, False, True, False, True]
    with pytest.raises(ValueError, match='strictly increasing'):
        fit_period(t)


@pytest.mark.parametrize('block', [3, 1 << 18])
def test_steps_above_are_the_whole_diffs(monkeypatch: pytest.MonkeyPatch, block: int) -> None:
    monkeypatch.setattr(timebase, 'BLOCK', block)  # 3: steps across every block's edge
    t = np.cumsum(np.random.default_rng(4).integers(1, 30, size=200)).astype(np.int64)
    assert np.array_equal(timebase.steps_above(t, 20), np.flatnonzero(np.diff(t) > 20))
    assert timebase.steps_above(t[:1], 0).size == 0
    assert timebase.steps_above(np.array([0, 5, 6, 12]), 5.5).tolist() == [2]


def test_online_time_base_follows_a_clock_that_wanders() -> None:
    """The sliding window follows a period change; early periods use no later stamp."""
    period = np.where(np.arange(30000) < 15000, 1e7, 1e7 * (1 + 100e-6))
    t = EPOCH_NS + np.rint(np.concatenate(([0.0], np.cumsum(period[1:])))).astype(np.int64)
    base = ImuTimeBase(window_s=20.0)
    periods = []
    for ns in t.tolist():
        base.push(ns)
        periods.append(base.period_ns)
    assert np.isnan(periods[MIN_FIT_SAMPLES - 2])
    assert periods[MIN_FIT_SAMPLES - 1] == pytest.approx(1e7, rel=1e-12)
    assert periods[14000] == pytest.approx(1e7, rel=1e-9)
    assert periods[-1] == pytest.approx(1e7 * (1 + 100e-6), rel=1e-9)
    again = ImuTimeBase(window_s=20.0)
    for ns in t[:14001].tolist():
        again.push(ns)
    assert again.period_ns == periods[14000]


def test_online_time_base_holds_its_window_only() -> None:
    """Every fit is the one over the last window_s of stamps; the buffer stays its size."""
    t, _ = _driver_stamps(5, n=30000)
    base = ImuTimeBase(window_s=20.0, refit=97)
    window: list[int] = []
    for ns in t.tolist():
        window.append(ns)
        while window[-1] - window[0] > base.window_ns and len(window) > MIN_FIT_SAMPLES:
            window.pop(0)
        if base.push(ns):
            want = fit_period(np.array(window, dtype=np.int64))
            assert base.fit is not None
            assert base.period_ns == want.period_ns  # to the bit
            assert np.array_equal(base.fit.count, want.count)
    # 20 s at 100 Hz is ≈ 2000 stamps: the buffer doubled past it, not to the 30 000 pushed
    assert base._buf.size <= 4 * 2000


def test_ascending_is_the_whole_comparison_a_block_at_a_time(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks of 7: a step back or a repeat at a block's edge is seen as in one pass."""
    monkeypatch.setattr(timebase, 'BLOCK', 7)
    rng = np.random.default_rng(3)
    for n in (0, 1, 2, 7, 8, 15, 50):
        t = np.cumsum(rng.integers(1, 3, n)).astype(np.int64)
        cases = [t]
        for i in range(1, n):
            for d in (0, -1):  # a repeat, a step back, at every place
                u = t.copy()
                u[i] = u[i - 1] + d
                cases.append(u)
        for u in cases:
            assert ascending(u) == bool(np.all(u[1:] >= u[:-1]))
            assert ascending(u, strict=True) == bool(increasing(u).all())


@pytest.mark.parametrize('seed', [1, 2])
def test_fits_a_block_at_a_time_equal_one_block(seed: int, monkeypatch: pytest.MonkeyPatch
                                               ) -> None:
    """The fits' blockwise products and checks give the values of one pass, to the bit."""
    t, _ = _driver_stamps(seed)
    rng = np.random.default_rng(seed)
    grid = np.cumsum(rng.choice([10_000, 10_000, 20_000], 5000)).astype(np.int64)
    irregular = np.cumsum(rng.integers(1, 10_000, 5000)).astype(np.int64)
    x = rng.uniform(0.0, 50.0, 3000)
    y = 2.0 + 0.3 * x + rng.standard_cauchy(3000)
    whole = ([fit_period(s) for s in (t, grid, irregular)],
             [fit_line(x, y), fit_line(x, y, quantile=0.05), fit_line(x, y, robust=False)])
    monkeypatch.setattr(timebase, 'BLOCK', 97)
    blocks = ([fit_period(s) for s in (t, grid, irregular)],
              [fit_line(x, y), fit_line(x, y, quantile=0.05), fit_line(x, y, robust=False)])
    assert blocks[1] == whole[1]
    for a, b in zip(*(w for w in (whole[0], blocks[0])), strict=True):
        assert (a.period_ns, a.regular, a.sigma_ns, a.period_sigma_ns) == (
            b.period_ns, b.regular, b.sigma_ns, b.period_sigma_ns)
        np.testing.assert_array_equal(a.count, b.count, strict=True)
