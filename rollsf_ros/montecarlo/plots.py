"""The Monte Carlo's files: ``montecarlo.json`` and one histogram PNG per metric.

Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.montecarlo.metrics import METRICS
from rollsf_ros.montecarlo.text import describe_flight, format_number

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.montecarlo.result import MonteCarloResult

__all__ = [
    'write_outputs',
]


def write_outputs(result: MonteCarloResult, out_dir: Path) -> list[Path]:
    """Write ``montecarlo.json`` and one histogram PNG per metric into ``out_dir``.

    Args:
        result: The Monte Carlo.
        out_dir: An existing folder.

    Returns:
        The files written.
    """
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    path = out_dir / 'montecarlo.json'
    result.write_json(path)
    written = [path]
    lanes = list(result.summary)
    bins = int(np.clip(np.sqrt(result.runs) * 2, 10, 60))
    for m in METRICS:
        # One panel per lane: the lanes differ by orders of magnitude (raw vs corrected).
        fig, axes = plt.subplots(
            len(lanes), 1, figsize=(8, 1.2 + 2.2 * len(lanes)), dpi=100, squeeze=False
        )
        for ax, lane in zip(axes[:, 0], lanes, strict=True):
            values = result.values(lane, m.key)
            s = result.summary[lane][m.key]
            finite = values[np.isfinite(values)]
            # one bin for a figure equal in every flight but for rounding (the raw lane's
            # drift left: 100 % ± 1e-14), which numpy cannot split into bins
            spread = finite.size > 0 and np.ptp(finite) > 1e-9 * max(1.0, np.abs(finite).max())
            ax.hist(finite, bins=bins if spread else 1, color='tab:blue', alpha=0.8)
            for sign in (-1.0, 1.0):
                if s['p95_abs'] is not None and math.isfinite(s['p95_abs']):
                    ax.axvline(sign * s['p95_abs'], color='k', ls='--', lw=1)
            ax.set_title(
                f'{lane}: mean {format_number(s["mean"])}, σ {format_number(s["std"])}, '
                f'p95 |x| {format_number(s["p95_abs"])} {m.unit}',
                fontsize=9,
            )
            ax.set_ylabel('flights')
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel(f'{m.label}, {m.unit} (dashed: ±p95 of |x|)')
        fig.suptitle(
            f'{m.label}: {result.runs} flights, {describe_flight(result.config)}', fontsize=10
        )
        fig.tight_layout()
        png = out_dir / f'hist_{m.key}.png'
        fig.savefig(png)
        plt.close(fig)
        written.append(png)
    return written
