"""The text report printed at the end of a command, at most ``WIDTH`` columns wide.

What a person reads at the end of a run: the lanes' measured errors (only the columns that
have a value in this flight), the error budget beside them as its own short table, each
lane's correction intervals, and the sensors (SINS − GS, per-stream timing and losses,
saturation). Everything else (every report time, the budget's bases, the filter's
figures) is in report.json and the plots. A figure that could not be given is said so
on its own line, never shown as a value.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING, Any

from rollsf_ros.estimation.timebase import IRREGULAR_RESIDUAL
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.report.fmt import fixed, fmt, num
from rollsf_ros.report.metrics import rate_window_s
from rollsf_ros.report.model import LANE_LEFT_OUT_EXIT, MAX_GAP_S, REPORT_TIMES_S
from rollsf_ros.text_columns import aligned_columns

if TYPE_CHECKING:
    from rollsf_ros.report.model import Interval, LaneReport, Report

__all__ = [
    'BRIDGES_LISTED',
    'SHOWN_ENDS',
    'STATISTICS_DOC',
    'WIDTH',
    'format_table',
    'skipped_line',
]


WIDTH = 100
"""Columns of the printed report."""

BRIDGES_LISTED = 5
"""Bridged spans printed per lane (all are in report.json)."""


SHOWN_ENDS = 3
"""Intervals listed at each end of a long lane's table (the rest: report.json)."""
STATISTICS_DOC = 'docs/results.md'
"""Where the statistics over the fixed seed list are (`rollsf montecarlo --seeds`)."""


def format_table(report: Report, *, draw: str | None = None) -> str:
    """The comparison table and the sensor summary printed at the end of a command.

    Args:
        report: The report.
        draw: The seeds of the simulated flight, named in the footer (None: not known).
    """
    spin = fixed(report.mean_spin_rate_dps, 0)
    head = f'bag {report.bag}: {report.duration_s:.1f} s, spin {spin} °/s'
    if report.truth:
        if math.isfinite(report.true_sf_error_ppm):
            head += f', true roll-gyro SF error {report.true_sf_error_ppm:.1f} ppm'
        span = report.true_sf_span_s
        if span and report.flight_s and report.flight_s[1] - span[1] > 1e-6:
            head += f' (over {span[0]:.3f}–{span[1]:.3f} s)'
    else:
        head += ' (measured); no truth topics: what the sensors show'
    if report.partial:
        head += ' [PARTIAL: only the readable part of a damaged bag]'
    lines = _wrap(head)
    if report.skipped:
        lines += _wrap(skipped_line(report.skipped))
    for statement in report.cannot_judge:
        lines += _wrap(f'cannot judge: {statement}')
    if report.truth and report.lanes:
        lines += aligned_columns(_error_rows(report))
        if any(lane.incomplete for lane in report.lanes.values()):
            lines.append('* stops short of the flight: its end figures are left out (below)')
        # A flight is one draw of the sensor errors: its figures are not the method's.
        seeds = f' (seeds {draw})' if draw else ''
        lines += _wrap(
            f'one draw{seeds}: see {STATISTICS_DOC} for the statistics over 20 seeds; '
            "drift rm %: 1 − the lane's max |roll error| after its first correction over "
            "the raw lane's max"
        )
        if any(lane.budget for lane in report.lanes.values()):
            lines.append('')
            lines += aligned_columns(_budget_rows(report), left=2)
            lines += _wrap(
                "budget: analytic magnitudes (worst case), as printed (the paper's inputs and "
                'arithmetic) and corrected; what each uses: report.json '
                'lanes.<lane>.budget.basis. SF ppm: measured, the rate error over the last '
                'interval; budget, the residual SF error (eq. 7 / GS floor)'
            )
    lines += _bridge_lines(report)
    for lane in report.lanes.values():
        said = []
        if math.isfinite(lane.rate_error_ppm):
            window, rate = fmt(rate_window_s(report.lanes)), fmt(lane.rate_error_ppm)
            said.append(f'roll-rate error over the last {window} s {rate} ppm')
        if math.isfinite(lane.max_roll_error_after_first_deg):
            when = ' after the first correction' if lane.intervals else ''
            said.append(f'max |roll error|{when} {fmt(lane.max_roll_error_after_first_deg)}°')
        if lane.estimate:
            said.append(lane.estimate.statement)
            if lane.estimate.timing_statement:
                said.append(lane.estimate.timing_statement)
        if said:
            lines += _wrap(f'{lane.name}: ' + '; '.join(said))
    for lane in report.lanes.values():
        if lane.intervals:
            lines.append(f'{lane.name}: K per correction interval')
            rows, notes = _interval_rows(lane)
            lines += ['  ' + line for line in aligned_columns(rows)]
            lines += [f'  {note}' for note in notes]
    lines += _sensor_lines(report)
    lines += _incomplete_lines(report)
    return '\n'.join(lines)


_FAULT_WORDS = {'log_time': 'log time past 2262', 'nanosec': 'stamp nanosec ≥ 10^9',
                'negative_sec': 'negative stamp', 'nonfinite': 'NaN/Inf sample'}


def skipped_line(skipped: dict[str, dict[str, int]]) -> str:
    """The messages left out of the report, per topic and fault, on one line."""
    said = [f'{topic}: ' + ', '.join(f'{n} {_FAULT_WORDS.get(k, k)}' for k, n in faults.items())
            for topic, faults in skipped.items()]
    return 'messages left out, not used (the figures are from the rest): ' + '; '.join(said)


def _times(report: Report) -> list[str]:
    """Report times that some lane reached, except one equal to the flight's end."""
    reached = {t for lane in report.lanes.values() for t in lane.roll_error_deg}
    return [
        f'{t:g}'
        for t in REPORT_TIMES_S
        if f'{t:g}' in reached and abs(t - report.duration_s) > 1e-6
    ]


def _error_rows(report: Report) -> list[list[str]]:
    """Per lane: roll error at the report times and the end, position at the end, SF left.

    The final K is the last row of the lane's interval table.
    """
    times = _times(report)
    head = [
        'lane',
        *[f'roll {t} s °' for t in times],
        'roll end °',
        'lat end m',
        'vert end m',
        'SF left ppm',
        'rate ppm',
        'drift rm %',
    ]
    rows = [head]
    for lane in report.lanes.values():
        end = _end(lane)
        rows.append(
            [
                f'{lane.name}*' if lane.incomplete else lane.name,
                *[fmt(lane.roll_error_deg.get(t)) for t in times],
                fmt(lane.final_roll_error_deg),
                fmt(end['lat']),
                fmt(end['vert']),
                fmt(lane.residual_sf_error_ppm),
                fmt(lane.rate_error_ppm),
                fmt(lane.drift_removed_pct),
            ]
        )
    return _drop_empty(rows)


def _end(lane: LaneReport) -> dict[str, float]:
    """A lane's position errors at the flight's end (NaN where left out)."""
    return {'lat': lane.final_lateral_error_m, 'vert': lane.final_vertical_error_m}


def _budget_rows(report: Report) -> list[list[str]]:
    """Per lane: the measured end figures, and the budget as printed and corrected."""
    rows = [['lane', '', 'roll end °', 'lat end m', 'vert end m', 'SF ppm', 'drift rm %']]
    for lane in report.lanes.values():
        if not lane.budget:
            continue
        end = _end(lane)
        rows.append(
            [
                lane.name,
                'measured',
                fmt(lane.final_roll_error_deg),
                fmt(end['lat']),
                fmt(end['vert']),
                fmt(lane.rate_error_ppm),
                fmt(lane.drift_removed_pct),
            ]
        )
        for variant in ('printed', 'corrected'):
            b = getattr(lane.budget, variant)
            label = 'budget as printed' if variant == 'printed' else 'budget corrected'
            if not b:
                continue
            rows.append(
                [
                    '',
                    label,
                    fmt(b.final_roll_error_deg),
                    fmt(b.final_lateral_error_m),
                    fmt(b.final_vertical_error_m),
                    fmt(b.rate_error_ppm),
                    fmt(b.drift_removed_pct),
                ]
            )
    return rows


def _bridge_lines(report: Report) -> list[str]:
    """Per aided lane: the spans it carried on its SINS, their budget beside what happened."""
    lines: list[str] = []
    for lane in report.lanes.values():
        if not lane.bridges:
            continue
        lines.append('')
        lines += _wrap(f'{lane.name}: {len(lane.bridges)} spans carried on the corrected SINS '
                       '(intervals rejected: K and bias held, no roll correction)')
        rows = [['span s', 'angle °', 'sat. s', 'budget 1σ °', 'filter saw °', 'truth °']]
        for b in lane.bridges[:BRIDGES_LISTED]:
            rows.append([f'{b.t_start_s:.2f}–{b.t_end_s:.2f}', fmt(b.angle_deg),
                         fmt(b.saturated_s), fmt(b.budget_deg), fmt(b.filter_deg),
                         fmt(b.truth_deg)])
        lines += ['  ' + line for line in aligned_columns(_drop_empty(rows))]
        more = len(lane.bridges) - BRIDGES_LISTED
        note = f'{more} more in report.json (lanes.{lane.name}.bridges); ' if more > 0 else ''
        seen = [b for b in lane.bridges if math.isfinite(num(b.truth_deg))]
        if seen:
            worst = max(seen, key=lambda b: abs(b.truth_deg))
            note += (f'largest |truth| {fmt(abs(worst.truth_deg))}° at '
                     f'{worst.t_start_s:.2f} s against a budget of '
                     f'{fmt(worst.budget_deg)}°; ')
        lines += _wrap(
            f'  {note}budget: the 1σ of residual SF × angle + bias × time (the filter\'s at the '
            "span's start, with their correlation) + the roll gyro's ARW × √time; filter saw: "
            'its lane roll error after the GS re-anchor less the one left at the start; truth: '
            'the Euler roll error growth')
    return lines


def _interval_rows(lane: LaneReport) -> tuple[list[list[str]], list[str]]:
    """A lane's intervals; the verdicts that do not fit a column as notes below."""
    kalman = any(iv.filter is not None for iv in lane.intervals)
    columns = ['#', 'end s', 'K', 'Δ1 ppm']
    if kalman:
        # The filter's own figures; eq. (7) bounds the paper's estimator: in report.json.
        columns += ['bias °/h', 'Δ1+b/ω ppm', '1σ ppm', 'roll corr °', 'sim δK ppm']
    else:
        columns += ['|ω_n| °/s', 'eq7 print ppm', 'eq7 corr ppm', 'sim δK ppm']
    rows = [[*columns, 'verdict']]
    notes = []
    runs = _rejected_runs(lane.intervals)
    shown = _shown(len(lane.intervals), runs)
    for i, iv in enumerate(lane.intervals):
        if i not in shown:
            if i - 1 in shown:
                rows.append(['…'] + [''] * (len(columns)))
            continue
        f = iv.filter or {}
        if iv.accepted is None:
            verdict = '—'
        elif iv.accepted:
            verdict = 'accepted'
        else:
            verdict = 'rejected'
        row = [str(iv.index), fmt(iv.t_end_s), f'{iv.correction:.6f}']
        if kalman:
            # Δ1 and bias alone only where observable; their sum always.
            sep = bool(f.get('separable'))
            row += [
                fmt(iv.sf_error_ppm) if sep else 'not obs.',
                fmt(iv.bias_dph) if sep else 'not obs.',
                fmt(num(f.get('effective_sf_error')) / PPM),
                fmt(num(f.get('effective_sf_sigma')) / PPM),
                fmt(num(f.get('roll_correction')) / DEG),
            ]
        else:
            row += [
                fmt(iv.sf_error_ppm),
                fmt(iv.residual_rate_dps),
                fmt(iv.eq7_printed_ppm),
                fmt(iv.eq7_corrected_ppm),
            ]
        rows.append([*row, fmt(iv.simulated_dk_ppm), verdict])
    notes += _rejected_notes(lane.intervals, runs)
    hidden = len(lane.intervals) - len(shown)
    if hidden:
        notes.append(f'{hidden} intervals more in report.json: lanes.{lane.name}.intervals')
    return rows, notes


def _rejected_runs(intervals: list[Interval]) -> list[tuple[int, int]]:
    """Runs [first, last] of consecutive rejected intervals with the same reason."""
    runs: list[tuple[int, int]] = []
    for i, iv in enumerate(intervals):
        if iv.accepted is not False:
            continue
        if runs and runs[-1][1] == i - 1 and intervals[i - 1].reason == iv.reason:
            runs[-1] = (runs[-1][0], i)
        else:
            runs.append((i, i))
    return runs


def _rejected_notes(intervals: list[Interval], runs: list[tuple[int, int]]) -> list[str]:
    """One line per run of rejected intervals."""
    notes = []
    for a, b in runs:
        first, last = intervals[a], intervals[b]
        skipped = sum(int((iv.filter or {}).get('skipped') or 0)
                      for iv in intervals[a:b + 1])
        which = (f'interval {first.index}' if a == b
                 else f'intervals {first.index}–{last.index}')
        used = f' ({skipped} samples not used)' if skipped else ''
        notes.append(f'{which} rejected: {first.reason}, K held{used}')
    return notes


def _shown(n: int, runs: list[tuple[int, int]]) -> set[int]:
    """The intervals a table lists.

    All of a short lane; of a long one (an aided lane's 0.1 s intervals) the first and last
    few and the first of each run of rejected ones.
    """
    if n <= 2 * SHOWN_ENDS + 2:
        return set(range(n))
    return {*range(SHOWN_ENDS), *range(n - SHOWN_ENDS, n), *(a for a, _ in runs)}


def _sensor_lines(report: Report) -> list[str]:
    """SINS − GS, per-stream timing and losses, saturation, losses and warnings."""
    lines: list[str] = []
    imu = report.sins_minus_gs.get('imu')
    if imu:
        lanes = ', '.join(
            f'{n} {fmt(v["final_deg"])}°' for n, v in report.sins_minus_gs.items() if n != 'imu'
        )
        left_out = imu.get('excluded_samples', 0)
        bridged = imu.get('bridged_samples', 0)
        apparent = imu['apparent_sf_error_ppm']
        lines += _wrap(
            f'SINS − GS roll at the end: raw roll gyro {fmt(imu["final_deg"])}° ('
            + (f'apparent SF error {fmt(apparent)} ppm' if math.isfinite(num(apparent))
               else 'no SF figure: see "cannot judge"' if report.cannot_judge
               else 'apparent SF error — ppm')
            + (f'; {bridged} lost IMU samples bridged as the lanes bridge them' if bridged else '')
            + (
                f'; {left_out} IMU intervals left out: GS reference not known there (platform '
                f'gyro saturated, a hole in a stream over {MAX_GAP_S:g} s, or outside a '
                'gimbal stream)'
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
    if report.streams:
        lines += _wrap("streams (flight time; rate: steps over span; steps: p1/median/p99/max; "
                       "offset: of the stamps on /imu/data's grid):")
        lines += ['  ' + line for line in aligned_columns(_stream_rows(report))]
        lines += _stamp_lines(report)
        lines += _clock_lines(report)
    sat = report.saturation
    if sat:
        lines += _wrap(
            f'platform gyro saturation (|ω_n| ≥ {sat["range_dps"]:g} °/s): '
            f'{sat["samples"]} samples ({sat["share_pct"]:.2f} %) in '
            f'{sat["span_count"]} spans, max {sat["max_abs_rate_dps"]:.1f} °/s'
        )
    cal = report.ground_calibration
    if cal:
        lines += _wrap(
            f'platform gyro SF calibrated at rest before launch ({fmt(cal["duration_s"])} s): '
            f's_g {fmt(cal["sf_error_ppm"])} ± {fmt(cal["sf_sigma_ppm"])} ppm (1σ), '
            'taken out of its readings'
        )
    if report.lost_messages is not None:
        lines.append(f'messages lost: {report.lost_messages}')
    if report.rejections:
        lines.append(f'rejections/warnings on /diagnostics: {len(report.rejections)}')
    return lines


def _stream_rows(report: Report) -> list[list[str]]:
    # the step distribution shows the jitter (its std is in report.json: jitter_s)
    rows = [['stream', 'count', 'span s', 'rate Hz', 'steps ms', 'offset µs', 'gaps', 'lost']]
    for topic, s in report.streams.items():
        span = s.get('span_s')
        gaps = s.get('gaps') or {}
        cut = s.get('incomplete') or {}
        steps = s.get('steps_s')
        regular = s.get('regular', True)
        lost = (gaps.get('missing_samples') or 0) + cut.get('missing_samples', 0)
        rows.append(
            [
                topic,
                str(s['count']),
                f'{span[0]:.3f}–{span[1]:.3f}' if span else '—',
                fmt(s.get('mean_rate_hz', s.get('rate_hz'))),
                '/'.join(f'{steps[k] * 1e3:.3g}' for k in ('p1', 'median', 'p99', 'max'))
                if steps else '—',
                fmt(_us(s.get('offset_s'))),
                str(gaps.get('count', 0)) if regular else 'irregular',
                (str(lost) if regular else '—') + (' (end)' if cut.get('missing_samples') else ''),
            ]
        )
    return rows


def _stamp_lines(report: Report) -> list[str]:
    """What is said of each stream's stamps: irregular, repeated or backward."""
    lines: list[str] = []
    irregular = [t for t, s in report.streams.items() if not s.get('regular', True)]
    if irregular:
        lines += _wrap(
            f'irregular: no loss count: {", ".join(irregular)} (steps are not whole periods '
            f'plus jitter: p99 of their distance from a whole number of median steps > '
            f'{IRREGULAR_RESIDUAL:g} of it); each sample counts one fitted period')
    for topic, s in report.streams.items():
        dropped = s.get('stamps_dropped')
        if dropped:
            lines += _wrap(
                f'stamps out of order on {topic}: {dropped["repeated"]} repeated '
                f'({dropped["merged"]} of them identical repeats, merged), '
                f'{dropped["backwards"]} backwards: those samples dropped, the rest used')
    return lines


def _clock_lines(report: Report) -> list[str]:
    """Each stream's clock against the log time, or (once per reason) why not."""
    measured = {t: s for t, s in report.streams.items() if s.get('clock_rate_ppm') is not None}
    lines: list[str] = []
    if measured:
        lines += _wrap('clocks against the log time (the recorder\'s receive clock; rate ± 1σ, '
                       'offset = receive − stamp on the lower envelope at the first log time):')
        rows = [['stream', 'rate ppm', 'offset ms']]
        for topic, s in measured.items():
            sigma = s.get('clock_rate_sigma_ppm')
            rows.append([topic,
                         f'{fixed(s["clock_rate_ppm"], 3)} ± '
                         + (fixed(sigma, 3) if sigma is not None else '—'),
                         fixed(s['clock_offset_s'] * 1e3, 4)])
        lines += ['  ' + line for line in aligned_columns(rows)]
    for topic, s in report.streams.items():
        vs = s.get('clock_rate_vs_imu_ppm')
        if vs is not None:
            lines.append(f'gimbal clock against the IMU\'s ({topic}): {fixed(vs, 3)} ± '
                         f'{fixed(s["clock_rate_vs_imu_sigma_ppm"], 3)} ppm')
        if s.get('clock_rate_varies'):
            (a, b), (sa, sb) = s['clock_rate_halves_ppm'], s['clock_rate_halves_sigma_ppm']
            lines += _wrap(f'clock rate of {topic} not constant: {fixed(a, 3)} ± {fixed(sa, 3)} '
                           f'ppm over the first half, {fixed(b, 3)} ± {fixed(sb, 3)} over the '
                           'second (a crystal warming?): the rate above is the mean')
        steps = s.get('clock_steps_back_s')
        if steps:
            lines += _wrap(f'log time steps back on {topic} (the host clock set during the '
                           f'recording): by {", ".join(f"{v:.3f}" for v in steps)} s; the clock '
                           'is estimated on each side')
    unmeasured: dict[str, list[str]] = {}
    for topic, s in report.streams.items():
        note = s.get('clock_note')
        if note:
            unmeasured.setdefault(note, []).append(topic)
    for note, topics in unmeasured.items():
        every = len(topics) == len(report.streams) and len(topics) > 1
        where = 'any stream' if every else ', '.join(topics)
        lines += _wrap(f'clock rate not measurable on {where}: {note}'
                       if all(report.streams[t].get('clock_rate_ppm') is None for t in topics)
                       else f'clock of {where}: {note}')
    return lines


def _us(value: Any) -> float:
    return num(value) * 1e6


def _incomplete_lines(report: Report) -> list[str]:
    """What stops short of the flight, and which figures were left out for it."""
    lines: list[str] = []
    flight = report.flight_s
    if flight:
        for topic, s in report.streams.items():
            cut = s.get('incomplete')
            if cut:
                lines += _wrap(f'INCOMPLETE stream {topic}: {cut["reason"]}')
    for lane in report.lanes.values():
        if lane.incomplete:
            lines += _wrap(
                f'INCOMPLETE lane {lane.name}: {lane.incomplete["reason"]}: its end figures '
                '(roll/position at the end, SF left, rate error, drift removed) are left out'
            )
    for name, entry in report.sins_minus_gs.items():
        cut = entry.get('incomplete')
        if cut:
            what = 'raw roll gyro' if name == 'imu' else f'lane {name}'
            lines += _wrap(
                f'INCOMPLETE SINS − GS ({what}): {cut["reason"]}: its end value is left out'
            )
    for name, why in report.left_out.items():
        lines += _wrap(f'LEFT OUT lane {name}: {why} (exit code {LANE_LEFT_OUT_EXIT})')
    return lines


def _drop_empty(rows: list[list[str]]) -> list[list[str]]:
    """Leave out the columns (after the first) that have no value in any row."""
    keep = [
        i for i in range(len(rows[0])) if i == 0 or any(r[i] not in ('—', '') for r in rows[1:])
    ]
    return [[r[i] for i in keep] for r in rows]


def _wrap(text: str) -> list[str]:
    return textwrap.wrap(text, WIDTH, subsequent_indent='  ', break_on_hyphens=False)


