"""The Monte Carlo in text: the flight and seeds in a line, the per-lane summary table.

Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rollsf_ros.montecarlo.metrics import METRICS
from rollsf_ros.text_columns import aligned_columns

if TYPE_CHECKING:
    from rollsf_ros.montecarlo.result import MonteCarloResult
    from rollsf_ros.run_config import RunConfig

__all__ = [
    'describe_flight',
    'describe_seeds',
    'format_number',
    'format_summary',
]


def format_number(value: float | None, sig: int = 4) -> str:
    """A number to ``sig`` significant figures ('—' when missing), for the table and plots.

    Args:
        value: The number (None or non-finite: missing).
        sig: Significant figures.
    """
    if value is None or not math.isfinite(value):
        return '—'
    if value == 0.0:
        return '0'
    mag = math.floor(math.log10(abs(value)))
    if mag >= 6 or mag < -3:
        return f'{value:.{sig - 1}e}'
    return f'{value:.{max(0, sig - 1 - mag)}f}'


def describe_flight(config: RunConfig) -> str:
    """One line: the flight every Monte Carlo run flies."""
    imu = config.imu_simulator
    return (
        f'{imu.profile} {imu.duration_s:g} s at {imu.spin_rate_dps:g} °/s, '
        f'{imu.rate_hz:g} Hz, IMU {imu.imu_model}, '
        f'Δt = {", ".join(f"{p:g}" for p in sorted({config.period(n) for n in config.lanes}))} s'
    )


def describe_seeds(result: MonteCarloResult) -> str:
    """The flights' seeds in a few words (a list as ``a..b`` when it is a range)."""
    if result.seeds is None:
        return f'master seed {result.seed}'
    v = list(result.seeds)
    if len(v) > 2 and v == list(range(v[0], v[0] + len(v))):
        listed = f'{v[0]}..{v[-1]}'
    else:
        listed = ','.join(str(x) for x in v)
    return f'seeds {listed} (IMU s, gimbal s + 1)'


def format_summary(result: MonteCarloResult) -> str:
    """The per-lane table: median, p95 and worst of |x| of every metric; consistency."""
    sf = result.config.imu_simulator.roll_gyro_sf_error_ppm
    mode = (
        f'roll-gyro SF drawn per flight, N(0, ({abs(sf):g} ppm)²)'
        if result.sf_mode == 'drawn'
        else f'roll-gyro SF fixed at {sf:g} ppm'
    )
    head = [['lane', 'metric', 'unit', 'median |x|', 'p95 |x|', 'worst |x|']]
    body = []
    for lane, stats in result.summary.items():
        for i, m in enumerate(METRICS):
            s = stats[m.key]
            body.append(
                [
                    lane if i == 0 else '',
                    m.label,
                    m.unit,
                    format_number(s['median_abs']),
                    format_number(s['p95_abs']),
                    format_number(s['max_abs']),
                ]
            )
    checks = []
    for lane, stats in result.summary.items():
        c = stats.get('consistency')
        if c:
            checks.append(
                f'  {lane}: roll NEES {format_number(c["nees"], 3)}, '
                f'|e| ≤ {c["coverage_sigma"]:g}σ in '
                f'{format_number(c["coverage_pct"], 3)} % of {c["n"]} interval ends (95.4 % if '
                f'honest), max |e|/σ {format_number(c["max_abs_z"], 3)}, '
                f'{c["nonfinite"]} non-finite; '
                f'NIS inflation in {c["flights_inflated"]} of {result.runs} '
                f'flights (max ×{format_number(c["max_inflation"], 3)})'
            )
    lines = [
        f'Monte Carlo: {result.runs} flights, {describe_seeds(result)}, '
        f'{describe_flight(result.config)}',
        f'  {mode}; other IMU, MEMS and encoder errors drawn from their 1σ figures',
        *aligned_columns([*head, *body], left=3),
        '  of |x| over the flights: median, 95th percentile, worst; at the last sample '
        'unless said;',
        '  drift left = 100 % − drift removed, from the max after the 1st correction.',
        *checks,
        f'  {result.runs} flights in {result.wall_s:.1f} s ({result.scheduler}, '
        f'{result.workers} worker{"s" if result.workers > 1 else ""}).',
    ]
    return '\n'.join(lines)


