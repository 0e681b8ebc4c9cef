"""The text report printed at the end of a command."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.report.fmt import (
    _fmt,
    _num,
)
from rollsf_ros.report.model import (
    REPORT_TIMES_S,
    Report,
)

if TYPE_CHECKING:


    pass


def format_table(report: Report) -> str:
    """The comparison table and the sensor summary printed at the end of a command."""
    head = f'bag {report.bag}: {report.duration_s:.1f} s, spin {report.mean_spin_rate_dps:.0f} °/s'
    if report.truth:
        head += f', true roll-gyro SF error {report.true_sf_error_ppm:.1f} ppm'
    else:
        head += ' (measured); no truth topics: what the sensors show'
    if report.partial:
        head += ' [PARTIAL: only the readable part of a damaged bag]'
    lines = [head]
    if report.truth:
        lines += _grid(_truth_rows(report))
        if any(lane.budget for lane in report.lanes.values()):
            lines.append(
                'budget rows: analytic magnitudes (worst case) from the error budget, as printed '
                "(the paper's inputs and arithmetic) and corrected; what each uses: report.json "
                'lanes.<lane>.budget.basis. rate err: measured over the last interval; budget: '
                'the residual SF error (eq. 7 / GS floor)'
            )
    for lane in report.lanes.values():
        said = []
        if math.isfinite(lane.rate_error_ppm):
            said.append(f'roll-rate error over the last interval {_fmt(lane.rate_error_ppm)} ppm')
        if math.isfinite(lane.max_roll_error_after_first_deg):
            when = ' after the first correction' if lane.intervals else ''
            said.append(f'max |roll error|{when} {_fmt(lane.max_roll_error_after_first_deg)}°')
        if lane.estimate:
            said.append(lane.estimate['statement'])
        if said:
            lines.append(f'{lane.name}: ' + '; '.join(said))
    for lane in report.lanes.values():
        if lane.intervals:
            lines.append(f'{lane.name}: K per correction interval')
            kalman = any('filter' in iv for iv in lane.intervals)
            columns = ['interval', 'end s', 'K', 'Δ1 ppm']
            if kalman:
                columns += ['bias °/h', 'Δ1+b/ω ppm', '1σ ppm', 'roll corr °']
            columns += ['|ω_n| °/s', 'eq7 printed ppm', 'eq7 corr ppm', 'sim δK ppm']
            rows = [[*columns, 'verdict']]
            for iv in lane.intervals:
                verdict = (
                    '—'
                    if iv['accepted'] is None
                    else 'accepted'
                    if iv['accepted']
                    else f'rejected: {iv["reason"]}, K held'
                )
                f = iv.get('filter') or {}
                if f.get('skipped'):
                    verdict += f' ({f["skipped"]} samples not used)'
                row = [
                    str(iv['index']),
                    _fmt(iv['t_end_s']),
                    f'{iv["correction"]:.6f}',
                    _fmt(iv['sf_error_ppm']),
                ]
                if kalman:
                    # Δ1 and bias alone only where observable; their sum always.
                    sep = bool(f.get('separable'))
                    row = [
                        *row[:3],
                        _fmt(iv['sf_error_ppm']) if sep else 'not obs.',
                        _fmt(iv.get('bias_dph')) if sep else 'not obs.',
                        _fmt(_num(f.get('effective_sf_error')) / PPM),
                        _fmt(_num(f.get('effective_sf_sigma')) / PPM),
                        _fmt(_num(f.get('roll_correction')) / DEG),
                    ]
                row += [
                    _fmt(iv.get('residual_rate_dps')),
                    _fmt(iv.get('eq7_printed_ppm')),
                    _fmt(iv.get('eq7_corrected_ppm')),
                    _fmt(iv.get('simulated_dk_ppm')),
                ]
                rows.append([*row, verdict])
            lines += ['  ' + line for line in _grid(rows)]
    imu = report.sins_minus_gs.get('imu')
    if imu:
        lanes = ', '.join(
            f'{n} {_fmt(v["final_deg"])}°' for n, v in report.sins_minus_gs.items() if n != 'imu'
        )
        left_out = imu.get('excluded_samples', 0)
        lines.append(
            f'SINS − GS roll at the end: raw roll gyro {_fmt(imu["final_deg"])}° '
            f'(apparent SF error {_fmt(imu["apparent_sf_error_ppm"])} ppm'
            + (
                f'; {left_out} samples left out: GS reference saturated or IMU sample missing'
                if left_out
                else ''
            )
            + ')'
            + (f'; lanes: {lanes}' if lanes else '')
        )
    gaps = ', '.join(
        f'{t} {g["count"]} ({g["missing_samples"]} samples)'
        for t, g in report.gaps.items()
        if g['count']
    )
    lines.append(f'stamp gaps: {gaps or "none"}')
    sat = report.saturation
    if sat:
        lines.append(
            f'platform gyro saturation (|ω_n| ≥ {sat["range_dps"]:g} °/s): '
            f'{sat["samples"]} samples ({sat["share_pct"]:.2f} %) in '
            f'{sat["span_count"]} spans, max {sat["max_abs_rate_dps"]:.1f} °/s'
        )
    if report.lost_messages is not None:
        lines.append(f'messages lost: {report.lost_messages}')
    if report.rejections:
        lines.append(f'rejections/warnings on /diagnostics: {len(report.rejections)}')
    return '\n'.join(lines)


def _truth_rows(report: Report) -> list[list[str]]:
    """The lanes against the truth; under each, its budget as printed and corrected."""
    times = [f'{t:g}' for t in REPORT_TIMES_S]
    head = (
        ['lane']
        + [f'roll {t}s °' for t in times]
        + ['roll end °']
        + [f'lat {t}s m' for t in times]
        + [f'vert {t}s m' for t in times]
        + ['K final', 'SF left ppm', 'rate err ppm', 'drift removed %']
    )
    rows = [head]
    for lane in report.lanes.values():
        row = [lane.name]
        row += [_fmt(lane.roll_error_deg.get(t)) for t in times]
        row.append(_fmt(lane.final_roll_error_deg))
        for table in (lane.lateral_error_m, lane.vertical_error_m):
            row += [_fmt(table.get(t)) for t in times]
        row += [
            f'{lane.final_correction:.6f}',
            _fmt(lane.residual_sf_error_ppm),
            _fmt(lane.rate_error_ppm),
            _fmt(lane.drift_removed_pct),
        ]
        rows.append(row)
        for variant, label in (
            ('printed', '  budget as printed'),
            ('corrected', '  budget corrected'),
        ):
            b = lane.budget.get(variant)
            if not b:
                continue
            row = [label]
            row += [_fmt(b['roll_error_deg'].get(t)) for t in times]
            row.append(_fmt(b['final_roll_error_deg']))
            for key in ('lateral_error_m', 'vertical_error_m'):
                row += [_fmt(b[key].get(t)) for t in times]
            row += ['', '', _fmt(b['rate_error_ppm']), _fmt(b['drift_removed_pct'])]
            rows.append(row)
    return rows




def _grid(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        '  '.join(
            c.ljust(w) if i == 0 and c.startswith(' ') else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in rows
    ]
