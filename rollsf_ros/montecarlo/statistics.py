"""The statistics over the flights: each metric's summary and the pooled roll consistency.

Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.montecarlo.metrics import METRICS

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = [
    'COVERAGE_SIGMA',
    'consistency',
    'pooled_consistency',
    'statistics',
    'summarize',
]


def statistics(values: Sequence[float]) -> dict[str, float | int]:
    """Summary of one metric over the flights (finite values only; ``n`` counts them).

    Args:
        values: One value per flight.

    Returns:
        n, nonfinite, mean, std (n − 1), rms, mean_abs, median_abs, p95_abs, max_abs.
    """
    x = np.asarray(values, dtype=np.float64)
    finite = x[np.isfinite(x)]
    n = int(finite.size)
    nan = math.nan
    if n == 0:
        return {
            'n': 0,
            'nonfinite': int(x.size),
            'mean': nan,
            'std': nan,
            'rms': nan,
            'mean_abs': nan,
            'median_abs': nan,
            'p95_abs': nan,
            'max_abs': nan,
        }
    a = np.abs(finite)
    return {
        'n': n,
        'nonfinite': int(x.size - n),
        'mean': float(np.mean(finite)),
        'std': float(np.std(finite, ddof=1)) if n > 1 else 0.0,
        'rms': float(np.sqrt(np.mean(finite**2))),
        'mean_abs': float(np.mean(a)),
        'median_abs': float(np.median(a)),
        'p95_abs': float(np.percentile(a, 95.0)),
        'max_abs': float(np.max(a)),
    }


def summarize(rows: Sequence[dict[str, Any]], lanes: Sequence[str]) -> dict[str, Any]:
    """Statistics per lane and metric over the flight rows (in index order).

    A lane with roll consistency figures (``roll_z``) also gets ``consistency``.
    """
    ordered = sorted(rows, key=lambda r: int(r['index']))
    out: dict[str, Any] = {}
    for lane in lanes:
        out[lane] = {m.key: statistics([r['lanes'][lane][m.key] for r in ordered])
                     for m in METRICS}
        if all('roll_z' in r['lanes'][lane] for r in ordered) and ordered:
            out[lane]['consistency'] = consistency(
                [r['lanes'][lane]['roll_z'] for r in ordered],
                [r['lanes'][lane]['nis_inflation'] for r in ordered])
    return out


COVERAGE_SIGMA = 2.0
"""Coverage is the share of |e| within this many of the filter's 1σ (95.45 % if honest)."""


def consistency(z: Sequence[Sequence[float]], inflation: Sequence[float]) -> dict[str, Any]:
    """Pooled roll consistency of a lane: NEES, coverage, divergence, NIS inflation.

    Args:
        z: Per flight, e/σ at each accepted interval end (:func:`roll_consistency`).
        inflation: Per flight, the filter's final ``nis_inflation``.

    Returns:
        n (interval ends), nees (mean of z²), coverage_pct (share of |z| ≤
        ``COVERAGE_SIGMA``), max_abs_z, nonfinite (non-finite z: a diverged filter),
        flights_inflated (flights whose filter inflated its covariance), max_inflation.
    """
    return pooled_consistency(np.array([v for row in z for v in row], dtype=np.float64),
                              inflation)


def pooled_consistency(flat: NDArray[np.float64], inflation: Sequence[float]) -> dict[str, Any]:
    """:func:`consistency` of the e/σ of every flight one after the other."""
    ok = flat[np.isfinite(flat)]
    return {
        'n': int(ok.size),
        'nees': float(np.mean(ok**2)) if ok.size else math.nan,
        'coverage_pct': 100.0 * float(np.mean(np.abs(ok) <= COVERAGE_SIGMA))
        if ok.size else math.nan,
        'coverage_sigma': COVERAGE_SIGMA,
        'max_abs_z': float(np.max(np.abs(ok))) if ok.size else math.nan,
        'nonfinite': int(flat.size - ok.size),
        'flights_inflated': int(sum(1 for v in inflation if v > 1.0)),
        'max_inflation': float(max(inflation)) if inflation else 1.0,
    }
