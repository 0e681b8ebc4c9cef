"""report.json and the PNG plots written next to a bag.

Every time series is drawn decimated to at most ``PLOT_POINTS`` points (:func:`decimated`:
each bucket's minimum and maximum, in time order, so spikes, saturation and the envelope
stay visible): a one-hour flight's 3.6 M IMU intervals are drawn as 20 000 points, the
same picture at the plots' resolution (880 px wide). The per-interval correction plot is
not decimated (one point per interval).

Lanes often coincide (every lane is the raw one until its first correction), so each is
drawn in its own style: line style, width (the first widest, drawn underneath) and
markers at staggered samples, so that a line on top never hides one below it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from rollsf_ros.bag.spill import release_mapped
from rollsf_ros.models.units import DEG_PER_HOUR, PPM
from rollsf_ros.report.fmt import (
    num,
)
from rollsf_ros.report.model import (
    GIMBAL_GYRO_RANGE_DPS,
    LaneReport,
    Report,
)
from rollsf_ros.report.pairing import BLOCK, block_maxima, blockwise, runs

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from numpy.typing import NDArray


__all__ = [
    'LINE_STYLES',
    'MARKERS',
    'MARKS',
    'NEAR_LIMIT',
    'OFF_SCALE_LABELS',
    'PLOT_POINTS',
    'PLOT_SPANS',
    'decimated',
    'lane_styles',
    'mark_rejected',
    'merged_spans',
    'plot_series',
    'residual_rate_panel',
    'write_outputs',
]


def write_outputs(report: Report, out_dir: Path) -> list[Path]:
    """Write report.json and the PNG plots.

    Args:
        report: The report.
        out_dir: Folder to write into (the bag folder for run and replay); created if needed.

    Returns:
        The files written.
    """
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / 'report.json']
    report.write_json(written[0])

    def save(fig: Any, ax: Any, name: str) -> None:
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path)
        plt.close(fig)
        written.append(path)

    # A min/max-decimated line is a dense zigzag: Agg rasterizes it in parts, or its cell
    # buffers take ≈ 90 MB for one panel of a long flight (in parts: ≈ 15 MB, and a few
    # pixels differ where the parts join)
    with mpl.rc_context({'agg.path.chunksize': AGG_PATH_CHUNK}):
        _draw(report, plt, save)
    return written


AGG_PATH_CHUNK = 1000
"""Vertices of a line Agg rasterizes at a time (matplotlib's ``agg.path.chunksize``)."""


def _draw(report: Report, plt: Any, save: Callable[[Any, Any, str], None]) -> None:
    """Each plot of the report that has something to show, saved by ``save``."""
    if report.roll_error_series:
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        series = report.roll_error_series
        for style, (name, (t, err)) in zip(lane_styles(len(series)), series.items(), strict=True):
            tp, yp = decimated(*_floats(t, np.maximum(np.abs(err), 1e-6)), PLOT_POINTS)
            ax.semilogy(tp, yp, label=name, **style)
        ax.set_xlabel('flight time, s')
        ax.set_ylabel('|roll error|, °')
        ax.set_title('Roll error per lane (against the truth)')
        save(fig, ax, 'roll_error.png')
    corrected = {n: lane for n, lane in report.lanes.items() if lane.intervals}
    if corrected:
        fig, (ax_k, ax_d) = plt.subplots(2, 1, figsize=(8, 7.5), dpi=110, sharex=True)
        _correction_panels(report, corrected, ax_k, ax_d)
        ax_d.set_xlabel('correction interval')
        ax_k.grid(True, which='both', alpha=0.3)
        ax_k.legend(fontsize='small')
        save(fig, ax_d, 'correction.png')
    if report.residual_rate_series is not None:
        t, rate = (np.asarray(x, dtype=np.float64) for x in report.residual_rate_series)
        limit = float(report.saturation.get('range_dps', GIMBAL_GYRO_RANGE_DPS))
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        residual_rate_panel(ax, t, rate, limit)
        save(fig, ax, 'residual_rate.png')
    if report.sins_minus_gs_series:
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        series = report.sins_minus_gs_series
        for style, (name, (t, diff)) in zip(lane_styles(len(series)), series.items(), strict=True):
            label = 'raw roll gyro (open loop)' if name == 'imu' else f'lane {name}'
            ax.plot(*decimated(*_floats(t, diff), PLOT_POINTS), label=label, **style)
        for i, span in enumerate(report.saturation.get('spans', [])):
            ax.axvspan(
                span['t_start_s'],
                span['t_end_s'],
                color='r',
                alpha=0.15,
                label='platform gyro saturated (left out)' if i == 0 else None,
            )
        ax.set_xlabel('flight time, s')
        ax.set_ylabel('SINS − GS roll, °')
        ax.set_title('SINS roll minus the gyrostabilizer roll reference')
        save(fig, ax, 'sins_minus_gs.png')


LINE_STYLES = ('-', '--', '-.', ':')
MARKERS = ('o', 's', '^', 'D', 'v', 'P')
MARKS = 12
"""Markers per line; lane i's are shifted by i/n of their spacing, so they never overlap."""


def lane_styles(n: int) -> list[dict[str, Any]]:
    """Matplotlib keywords for n lines that stay distinct where they coincide."""
    out = []
    for i in range(n):
        out.append(
            {
                'ls': LINE_STYLES[i % len(LINE_STYLES)],
                'lw': max(3.2 - 0.8 * i, 1.0),
                'marker': MARKERS[i % len(MARKERS)],
                'ms': 5,
                'markevery': (i / max(n, 1) / MARKS, 1.0 / MARKS),
                'zorder': 2 + i,  # later (thinner) lines on top of the wider ones
            }
        )
    return out


NEAR_LIMIT = 0.5
"""The MEMS range is drawn only where |ω_n| comes within this share of it."""


def residual_rate_panel(
    ax: Any, t: NDArray[np.float64], rate: NDArray[np.float64], limit: float
) -> None:
    """Platform MEMS rate on its own scale; its ±range only where the rate approaches it."""
    tp, rp = decimated(t, rate, PLOT_POINTS)
    peak = float(np.nanmax(block_maxima(rate, np.abs))) if rate.size else math.nan
    ax.plot(tp, rp, lw=0.8, label='platform MEMS rate ω_n (/gimbal/imu, measured)')
    if math.isfinite(peak) and peak >= NEAR_LIMIT * limit:
        for sign in (1.0, -1.0):
            ax.axhline(
                sign * limit,
                color='r',
                ls='--',
                lw=1,
                label=f'±{limit:g} °/s range (saturation)' if sign > 0 else None,
            )
        hit = blockwise(lambda r: np.abs(r) >= limit, rate, dtype=np.bool_)
        spans = merged_spans(
            [(t[a], t[b]) for a, b in zip(*runs(hit), strict=True)], (t[-1] - t[0]) / PLOT_SPANS)
        for i, (a, b) in enumerate(spans):
            ax.axvspan(a, b, color='r', alpha=0.15, label='saturated' if i == 0 else None)
        where = 'saturated' if peak >= limit else 'near its range'
    else:
        where = f'{100 * peak / limit:.2g} % of its ±{limit:g} °/s range'
    ax.set_xlabel('flight time, s')
    ax.set_ylabel('ω_n, °/s')
    ax.set_title(f'Platform MEMS rate ω_n (measured): max {peak:.3g} °/s, {where}')


PLOT_POINTS = 20_000
"""Above this many samples a series is decimated for plotting (min/max per bucket)."""


def _floats(t: Any, y: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.asarray(t, dtype=np.float64), np.asarray(y, dtype=np.float64)


def plot_series(t: Any, y: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A series as the report holds it for its plots: :func:`decimated` to ``PLOT_POINTS``.

    Decimated as soon as it is computed, so that a long flight's report does not hold its
    whole-flight series until the plots are drawn.
    """
    return decimated(*_floats(t, y), PLOT_POINTS)


def decimated(
    t: NDArray[np.float64], y: NDArray[np.float64], points: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most ``points`` samples: each bucket's min and max, in time order.

    Peaks and saturation stay; NaN samples are ignored in a bucket (a bucket of NaN only
    stays NaN: a gap in the line). The samples after the last whole bucket are kept.
    """
    if len(t) <= points:
        return t, y
    size = -(-2 * len(t) // points)  # two samples per bucket
    n = len(t) // size * size
    step = max(BLOCK // size, 1) * size  # whole buckets at a time: a block's temporaries
    tt: list[NDArray[np.float64]] = []
    yy: list[NDArray[np.float64]] = []
    for a in range(0, n, step):
        tb = t[a : min(a + step, n)].reshape(-1, size)
        yb = y[a : min(a + step, n)].reshape(-1, size)
        nan = np.isnan(yb)
        lo = np.argmin(np.where(nan, np.inf, yb), axis=1)
        hi = np.argmax(np.where(nan, -np.inf, yb), axis=1)
        rows = np.arange(len(tb))
        first, second = np.minimum(lo, hi), np.maximum(lo, hi)
        tt.append(np.column_stack((tb[rows, first], tb[rows, second])).ravel())
        yy.append(np.column_stack((yb[rows, first], yb[rows, second])).ravel())
        release_mapped()
    return np.concatenate((*tt, t[n:])), np.concatenate((*yy, y[n:]))


PLOT_SPANS = 2000
"""Saturated spans closer than 1/PLOT_SPANS of the flight are shaded as one (< a pixel)."""


def merged_spans(spans: list[tuple[float, float]], gap: float) -> list[tuple[float, float]]:
    """Time spans (in order) joined where they are less than ``gap`` apart."""
    out: list[tuple[float, float]] = []
    for a, b in spans:
        if out and a - out[-1][1] < gap:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


class _CorrectionValues(NamedTuple):
    """A lane's per-interval K and Δ1, in ppm, with their error bars."""

    k_ppm: list[float]
    k_err: list[float]
    d_ppm: list[float]
    d_err: list[float]
    kalman: bool
    """The bars are the filter's 1σ (else the eq. (7) bound)."""
    effective: bool
    """Some Δ1 is the effective SF error Δ1 + b/ω (SF and bias not separable)."""
    biased: bool
    """The lane removes a bias: K is its effective factor K − b/ω."""


def _correction_values(lane: LaneReport) -> _CorrectionValues:
    """K − 1 (or K − b/ω − 1) and Δ1 of each interval, with their 1σ or eq. (7) bound."""
    kalman = any(iv.filter is not None for iv in lane.intervals)
    k_ppm: list[float] = []
    k_err: list[float] = []
    d_ppm: list[float] = []
    d_err: list[float] = []
    effective = False
    biased = any(iv.bias_dph is not None for iv in lane.intervals)
    for iv in lane.intervals:
        f = iv.filter or {}
        # a lane that also subtracts a bias applies K − b/ω as its effective factor
        omega = num(f.get('mean_rate'))
        slope = (
            (iv.bias_dph or 0.0) * DEG_PER_HOUR / omega
            if biased and math.isfinite(omega) and omega != 0.0
            else 0.0
        )
        k_ppm.append((iv.correction - slope - 1.0) / PPM)
        if kalman:
            sigma = num(f.get('effective_sf_sigma')) / PPM
            k_err.append(sigma)
            if f.get('separable'):
                d_ppm.append(iv.sf_error_ppm)
                d_err.append(num(f.get('sf_sigma')) / PPM)
            else:
                effective = True
                d_ppm.append(num(f.get('effective_sf_error')) / PPM)
                d_err.append(sigma)
        else:
            bound = num(iv.eq7_corrected_ppm)
            k_err.append(bound)
            d_ppm.append(iv.sf_error_ppm)
            d_err.append(bound)
    return _CorrectionValues(k_ppm, k_err, d_ppm, d_err, kalman, effective, biased)


OFF_SCALE_LABELS = 12
"""Off-scale rejected intervals whose value is written beside them, per panel and lane."""


def mark_rejected(drawn: list[tuple[Any, float, float, str]]) -> None:
    """Cross each rejected interval (axes, x, value, lane); one off the scale at its edge.

    The first ``OFF_SCALE_LABELS`` of those off the scale have their value written beside
    them (the legend counts them all), so that an outlier neither hides nor stretches the
    scale of the accepted ones. One line per panel and lane: a line per cross made a long
    flight's plot quadratic in its rejected intervals (5740 on a 900 s flight: 44 s).
    """
    groups: dict[tuple[Any, str], list[tuple[float, float]]] = {}
    for ax, xi, yi, name in drawn:
        groups.setdefault((ax, name), []).append((xi, yi))
    for (ax, name), points in groups.items():
        lo, hi = ax.get_ylim()
        x = np.array([p[0] for p in points])
        y = np.array([p[1] for p in points])
        shown = np.minimum(np.maximum(y, lo), hi)
        off = np.flatnonzero(shown != y)
        counted = f', {off.size} off scale' if off.size else ''
        ax.plot(x, shown, 'rx', ls='none', ms=10, mew=2,
                label=f'{name}: rejected (K held){counted}')
        for i in off[:OFF_SCALE_LABELS]:
            ax.annotate(
                f'{y[i]:.4g} (off scale)',
                (x[i], shown[i]),
                textcoords='offset points',
                xytext=(5, -8 if shown[i] == hi else 8),
                va='top' if shown[i] == hi else 'bottom',
                rotation=90,  # neighbouring intervals' labels side by side, not overlapping
                fontsize='small',
                color='r',
            )


def _correction_panels(report: Report, lanes: dict[str, LaneReport], ax_k: Any, ax_d: Any) -> None:
    """K − 1 (top) and Δ1 (bottom) per interval, with their uncertainty.

    For a lane that also removes a bias the top panel is its effective factor K − b/ω − 1
    (ω the interval's mean rate), comparable with the true 1/(1 + Δ1) − 1.

    Error bars: the filter's 1σ for a Kalman lane (`effective_sf_sigma` for K and, where SF
    and bias are separable, `sf_sigma` for Δ1; otherwise the effective SF error Δ1 + b/ω
    with its σ); the eq. (7) corrected worst-case bound for the paper's estimator (not a
    σ). Rejected intervals are crossed; values off the scale of the accepted ones are drawn
    at its edge, with their value.
    """
    offsets = np.linspace(-0.15, 0.15, len(lanes)) if len(lanes) > 1 else np.zeros(1)
    limits: dict[Any, list[float]] = {ax_k: [], ax_d: []}
    drawn: list[tuple[Any, float, float, str]] = []
    for off, (name, lane) in zip(offsets, lanes.items(), strict=True):
        x = np.array([iv.index for iv in lane.intervals], dtype=float) + off
        values = _correction_values(lane)
        what = '1σ (filter)' if values.kalman else 'eq. (7) bound'
        d_label = 'Δ1 (+ b/ω where not separable)' if values.effective else 'Δ1'
        k_label = 'K − b/ω − 1' if values.biased else 'K − 1'
        for ax, y, err, label in ((ax_k, values.k_ppm, values.k_err, k_label),
                                  (ax_d, values.d_ppm, values.d_err, d_label)):
            ya, ea = np.array(y, dtype=float), np.nan_to_num(np.array(err, dtype=float))
            ok = np.array([iv.accepted is not False for iv in lane.intervals])
            ax.errorbar(
                x[ok],
                ya[ok],
                yerr=ea[ok],
                fmt='o-',
                capsize=4,
                ms=5,
                label=f'{name}: {label} ± {what}',
            )
            limits[ax] += [*(ya[ok] - ea[ok]), *(ya[ok] + ea[ok])]
            for xi, yi in zip(x[~ok], ya[~ok], strict=True):
                drawn.append((ax, float(xi), float(yi), name))
    if math.isfinite(report.true_sf_error_ppm):
        true_k = (1.0 / (1.0 + report.true_sf_error_ppm * PPM) - 1.0) / PPM
        ax_k.axhline(true_k, color='k', ls='--', lw=1, label='1/(1 + Δ1 true) − 1')
        ax_d.axhline(report.true_sf_error_ppm, color='k', ls='--', lw=1, label='Δ1 true')
        limits[ax_k].append(true_k)
        limits[ax_d].append(report.true_sf_error_ppm)
    for ax, bounds in limits.items():
        finite = [v for v in bounds if math.isfinite(v)]
        if finite:
            lo, hi = min(finite), max(finite)
            pad = max(0.15 * (hi - lo), 5.0)
            ax.set_ylim(lo - pad, hi + pad)
    mark_rejected(drawn)
    from matplotlib.ticker import MaxNLocator

    ax_d.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_k.set_ylabel('K − 1, ppm')
    ax_d.set_ylabel('SF error, ppm')
    ax_k.set_title('Correction coefficient K and SF error per interval, with uncertainty')
