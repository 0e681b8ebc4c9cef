"""The `rollsf budget` tables: the paper's error budget and the aided lane's floor, as text.

The paper's Tables 2 and 3 and its headline δK (:mod:`rollsf_ros.models.budget`), each as
printed beside corrected, and the aided lane's floor from the launcher on for each
`imu_simulator.alignment` of the embedded default flight
(:func:`rollsf_ros.flight.prelaunch.prelaunch_budget`). The command line imports this module
when `rollsf budget` runs (scipy: not before its error handling). Nothing here imports rclpy.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING

from rollsf_ros.flight.prelaunch import prelaunch_budget
from rollsf_ros.models import budget as bd
from rollsf_ros.models.paper_figures import PAPER_PRINTED
from rollsf_ros.models.units import PPM
from rollsf_ros.run_config import load_config
from rollsf_ros.text_columns import aligned_columns

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rollsf_ros.models.aided_budget import AidedBudget

__all__ = [
    'WIDTH',
    'aided_budgets',
    'format_aided_budget',
    'format_budget',
]


def aided_budgets(times: tuple[float, ...]) -> dict[str, AidedBudget]:
    """The aided lane's floor of the embedded default flight, per imu_simulator.alignment."""
    out = {}
    for alignment in ('leveling', 'two_position', 'perfect'):
        config = load_config(sets=[f'imu_simulator.alignment={alignment}'])
        out[alignment] = prelaunch_budget(config.imu_simulator, config.gimbal_simulator,
                                          times)
    return out


def format_aided_budget(budgets: dict[str, AidedBudget]) -> list[str]:
    """The aided lane's floor from the launcher on, 1σ per term and time."""
    first = next(iter(budgets.values()))
    head = ['alignment', 'term', 'unit', *(f't = {t:g} s' for t in first.times_s)]
    body = [[name if i == 0 else '', r.label, r.unit, *(_fmt(v, 3) for v in r.sigma)]
            for name, b in budgets.items() for i, r in enumerate(b.rows)]
    lines = ["The aided lane's floor from the launcher on (1σ; the embedded default flight,",
             '  level cruise at 250 m/s; docs/models.md, "The pre-launch phase")',
             *aligned_columns([head, *body], left=2)]
    return lines + _notes([
        'A lane aided from the GS keeps what the GS cannot see: the alignment\'s roll at t0 '
        '(common to the SINS and the platform) and the platform gyro\'s drift since t0, '
        'its bias at launch from the calibration at rest (stated 1σ 3 °/h and a 3 °/h launch '
        'shift; uncalibrated with perfect: 10 and 7 °/h). Cross-track: the roll error tilts '
        'the lift (1 g), the heading error turns the velocity at t0.'])


WIDTH = 99
"""Wrap width of the notes."""


def _fmt(value: float | None, sig: int = 4) -> str:
    """A number to `sig` significant figures, fixed point ('—' when missing)."""
    if value is None:
        return '—'
    if value == 0.0:
        return '0'
    decimals = max(0, sig - 1 - math.floor(math.log10(abs(value))))
    return f'{value:.{decimals}f}'




def _notes(notes: Sequence[str]) -> list[str]:
    lines = []
    for note in notes:
        lines += textwrap.wrap(note, WIDTH, initial_indent='  * ', subsequent_indent='    ')
    return lines


def _table_lines(table: bd.BudgetTable) -> list[str]:
    times = [f'{t:g} s' for t in table.times_s]
    pad = [''] * (len(times) - 1)
    head1 = ['', '', 'paper', *pad, 'as printed', *pad, 'corrected', *pad]
    head2 = ['quantity', 'unit', *times, *times, *times]
    body = [
        [
            r.label,
            r.unit,
            *('—' if v is None else f'{v:g}' for v in r.paper),
            *(_fmt(v) for v in r.as_printed),
            *(_fmt(v) for v in r.corrected),
        ]
        for r in table.rows
    ]
    lines = [table.title, *aligned_columns([head1, head2, *body], left=2)]
    lines += _notes([f'{r.label}: {r.formula}.' for r in table.rows] + list(table.notes))
    return lines


def _headline_lines(h: bd.Headline) -> list[str]:
    head = [
        [
            'case',
            'ω °/s',
            'ω_n °/s',
            'bias ppm',
            'MEMS SF ppm',
            'encoder ppm',
            'δK',
            'δK ppm',
            'worst ppm',
            'removed',
        ]
    ]
    body = []
    for c in (h.as_printed, *h.corrected):
        body.append(
            [
                c.label,
                f'{c.spin_rate_dps:g}',
                f'{c.residual_rate_dps:g}',
                _fmt(c.bias_term / PPM, 3),
                _fmt(c.sf_term / PPM, 3),
                _fmt(c.encoder_term / PPM, 3),
                _fmt(c.correction_error, 3),
                _fmt(c.correction_error / PPM, 3),
                _fmt(None if c.worst_case is None else c.worst_case / PPM, 3),
                '—' if c.removed_fraction is None else f'{100.0 * c.removed_fraction:.1f} %',
            ]
        )
    period = h.corrected[0].period_s if h.corrected else h.as_printed.period_s
    lines = [
        f'Headline: correction-coefficient error δK (eq. 7), Δt = {period:g} s '
        f'(paper: δK ≈ {PAPER_PRINTED["correction_error"][0]:g}, '
        f'"{100 * PAPER_PRINTED["removed_fraction"][0]:.0f} % removed")',
        *aligned_columns([*head, *body]),
    ]
    lines += _notes(
        [
            'bias, MEMS SF, encoder: the three terms of eq. (7), Δ0GS/ω_x, '
            'ΔSF_GS·ω_n/ω_x and Δenc/(ω_x·Δt); δK their sum; worst: the encoder '
            'error at both interval ends.',
            *h.notes,
        ]
    )
    return lines


def format_budget(result: bd.Budget) -> str:
    """The budget as aligned text tables, as printed beside corrected."""
    lines = [
        *_table_lines(result.table2),
        '',
        *_table_lines(result.table3),
        '',
        *_headline_lines(result.headline),
    ]
    return '\n'.join(lines)
