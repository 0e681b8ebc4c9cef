"""The report's plots: series decimated without losing their spikes, scales, lane styles."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.report.plots import PLOT_POINTS, decimated, merged_spans


def test_a_one_hour_imu_series_keeps_its_spikes_in_few_points() -> None:
    n = 3_600_000  # one hour at 1 kHz
    t = np.arange(n, dtype=np.float64) * 1e-3
    y = np.sin(2 * np.pi * 0.01 * t)
    y[1_234_567] = 50.0  # a single-sample spike
    y[2_000_001] = -50.0
    y[3_000_000:3_000_100] = np.nan  # a hole: NaN ignored within its buckets
    tp, yp = decimated(t, y, PLOT_POINTS)
    assert len(tp) <= PLOT_POINTS + 2 * n // PLOT_POINTS
    assert np.all(np.diff(tp) > 0)  # still in time order
    assert 50.0 in yp
    assert -50.0 in yp
    assert t[1_234_567] in tp
    np.testing.assert_allclose(np.nanmax(yp[np.abs(yp) < 2]), 1.0, atol=1e-6)
    np.testing.assert_allclose(np.nanmin(yp[np.abs(yp) < 2]), -1.0, atol=1e-6)


def test_a_bucket_of_nan_only_is_a_gap() -> None:
    t = np.arange(1000.0)
    y = np.ones(1000)
    y[100:300] = np.nan
    _, yp = decimated(t, y, 20)
    assert np.isnan(yp).any()
    assert np.nanmax(yp) == 1.0


def test_a_short_series_is_drawn_as_it_is() -> None:
    t, y = np.arange(10.0), np.arange(10.0) ** 2
    tp, yp = decimated(t, y, PLOT_POINTS)
    assert tp is t
    assert yp is y


def test_spans_closer_than_a_pixel_are_shaded_as_one() -> None:
    assert merged_spans([(0.0, 1.0), (1.05, 2.0), (5.0, 6.0)], 0.1) == [(0.0, 2.0), (5.0, 6.0)]


def test_residual_rate_plot_scales_to_the_signal() -> None:
    """A 0.3 °/s signal is drawn on its own scale, the ±300 °/s range only when approached."""
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from rollsf_ros.report.plots import residual_rate_panel

    t = np.linspace(0.0, 1.0, 1001)
    for peak, drawn in ((0.3, False), (290.0, True)):
        fig, ax = plt.subplots()
        residual_rate_panel(ax, t, peak * np.sin(40 * t), 300.0)
        top = ax.get_ylim()[1]
        assert bool(top > 300.0) is drawn, peak
        assert (len(ax.lines) == 3) is drawn, peak  # the signal, and ±range where drawn
        assert ('saturated' in ax.get_title()) is False
        plt.close(fig)
    fig, ax = plt.subplots()  # two saturated spans, far apart: each shaded
    rate = np.zeros_like(t)
    rate[100:120], rate[600:640] = 310.0, -320.0
    residual_rate_panel(ax, t, rate, 300.0)
    shaded = [p.get_x() for p in ax.patches]  # axvspan: a rectangle from each span's start
    assert np.allclose(sorted(shaded), [t[100], t[600]]), shaded
    assert 'max 320 °/s, saturated' in ax.get_title()
    plt.close(fig)


def test_lane_styles_stay_distinct() -> None:
    from rollsf_ros.report.plots import lane_styles

    styles = lane_styles(4)
    assert len({(s['ls'], s['marker']) for s in styles}) == 4
    assert [s['lw'] for s in styles] == sorted((s['lw'] for s in styles), reverse=True)
    assert len({s['markevery'][0] for s in styles}) == 4  # markers never on the same sample


def test_many_rejected_intervals_are_one_line_per_lane() -> None:
    """Thousands of rejected intervals: one line per panel and lane, a dozen values written."""
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    from rollsf_ros.report.plots import OFF_SCALE_LABELS, mark_rejected

    fig, ax = plt.subplots()
    ax.set_ylim(-10.0, 10.0)
    drawn = [(ax, float(i), 100.0 if i % 2 else 1.0, 'aided') for i in range(1000)]
    drawn.append((ax, 0.5, 2.0, 'paper'))
    mark_rejected(drawn)
    assert len(ax.lines) == 2
    assert len(ax.texts) == OFF_SCALE_LABELS
    assert ax.get_legend_handles_labels()[1] == ['aided: rejected (K held), 500 off scale',
                                                 'paper: rejected (K held)']
    x, y = ax.lines[0].get_data()
    assert len(x) == 1000
    assert max(y) == 10.0  # the off-scale ones at the edge
    assert ax.texts[0].get_text() == '100 (off scale)'
    plt.close(fig)


def test_a_series_is_held_decimated() -> None:
    from rollsf_ros.report.plots import plot_series

    t = np.arange(100_000) * 1e-3
    y = np.cos(t)
    y[54_321] = 7.0
    tp, yp = plot_series(list(t), y)  # any sequence: held as float arrays
    assert len(tp) <= PLOT_POINTS
    assert tp.dtype == np.float64
    assert 7.0 in yp


def test_a_series_decimated_a_few_buckets_at_a_time_is_the_same(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from rollsf_ros.report import plots

    t = np.arange(100_003) * 1e-3
    y = np.sin(3.0 * t)
    y[1000:1500] = np.nan  # a gap
    whole = plots.decimated(t, y, PLOT_POINTS)
    monkeypatch.setattr(plots, 'BLOCK', 7)
    blocks = plots.decimated(t, y, PLOT_POINTS)
    for a, b in zip(whole, blocks, strict=True):
        assert np.array_equal(a, b, equal_nan=True)
