"""The analytic error budget beside the measurement: per lane and per interval (eq. 7)."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models.budget import BudgetInputs
from rollsf_ros.models.budget_terms import (
    correction_error,
    correction_error_worst_case,
    gs_bias,
    gs_roll_error,
    lateral_position_error_as_printed,
)
from rollsf_ros.models.flight_budget import (
    bridge_roll_sigma,
    corrected_sins_roll_error,
    gs_rate_floor,
    position_error_from_roll,
)
from rollsf_ros.models.paper_figures import (
    PAPER_ENCODER_ERROR_DEG,
    PAPER_GRAVITY,
    PAPER_GS_BIAS_DPS,
    PAPER_GS_SF_ERROR_AS_PRINTED,
)
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.fmt import num
from rollsf_ros.report.model import (
    REPORT_TIMES_S,
    Bridge,
    BudgetFigures,
    BudgetInputsUsed,
    Floor,
    Interval,
    LaneBudget,
    LaneReport,
)
from rollsf_ros.report.pairing import by_span

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData
    from rollsf_ros.report.metrics import FlightWindows


__all__ = [
    'BUDGET_BASIS',
    'BUDGET_GRID',
    'INTERVAL_BUDGET_FIELDS',
    'POSITION_BASIS',
    'bridged_spans',
    'budget_of',
    'interval_budget',
    'lane_budget',
    'lane_kind',
]


INTERVAL_BUDGET_FIELDS = (
    'spin_rate_dps',
    'residual_rate_dps',
    'eq7_printed_ppm',
    'eq7_corrected_ppm',
    'simulated_dk_ppm',
)
"""Per-interval eq. (7) figures added by :func:`interval_budget`."""


def interval_budget(intervals: list[Interval], windows: FlightWindows, t0: float
                    ) -> list[Interval]:
    """Eq. (7) beside the simulation, per interval of a corrected lane.

    ω_x is the roll gyro's mean over the interval, ω_n the platform MEMS's mean |ω_n|
    (`/gimbal/imu`), Δt the interval's length. As printed: the paper's rounded Δ0GS and
    Δenc and its 280·10⁻³ MEMS SF error; corrected: eq. (7) worst case (2·Δenc), unrounded
    datasheet values. With the truth, `simulated_dk_ppm` is the interval's own estimate
    applied on its own interval (for a rejected interval, whose K was held, the estimate
    it did not publish: K = 1/(1 + Δ1 estimate)).

    Args:
        intervals: A lane's intervals (:func:`.diagnostics.lane_from_topics`).
        windows: The bag's streams, indexed (:class:`.metrics.FlightWindows`).
        t0: Stamp of the flight start, s.

    Returns:
        The intervals with their ``INTERVAL_BUDGET_FIELDS`` (NaN where not timed).
    """
    datasheet = BudgetInputs()
    bias_gs = gs_bias(datasheet.gs_bias_repeatability, datasheet.gs_bias_stability)
    out: list[Interval] = []
    nan = math.nan
    for iv in intervals:
        if iv.t_start_s is None or iv.t_end_s is None:
            out.append(replace(iv, spin_rate_dps=nan, residual_rate_dps=nan, eq7_printed_ppm=nan,
                               eq7_corrected_ppm=nan, simulated_dk_ppm=nan))
            continue
        start, end = t0 + float(iv.t_start_s), t0 + float(iv.t_end_s)
        period = end - start
        omega = windows.imu.mean(start, end)
        residual = windows.gimbal.mean(start, end, absolute=True)
        printed = corrected = nan
        if period > 0.0 and math.isfinite(omega) and omega != 0.0 and math.isfinite(residual):
            printed = correction_error(
                omega / DEG,
                period,
                PAPER_GS_BIAS_DPS,
                PAPER_GS_SF_ERROR_AS_PRINTED,
                residual / DEG,
                PAPER_ENCODER_ERROR_DEG,
            ) / PPM
            corrected = correction_error_worst_case(
                omega,
                period,
                bias_gs,
                datasheet.gs_sf_error,
                residual,
                datasheet.encoder_error,
            ) / PPM
        k = float(iv.correction)
        if iv.accepted is False:
            k = 1.0 / (1.0 + float(iv.sf_error_ppm) * PPM)
        bias = float(iv.bias_dph if iv.bias_dph is not None else 0.0) * DEG_PER_HOUR
        out.append(replace(
            iv,
            spin_rate_dps=omega / DEG,
            residual_rate_dps=residual / DEG,
            eq7_printed_ppm=printed,
            eq7_corrected_ppm=corrected,
            simulated_dk_ppm=windows.rate_error((start, end, k, bias)),
        ))
    return out


def lane_kind(lane: LaneReport, data: dict[str, TopicData]) -> str:
    """The lane's kind of budget: raw, paper (eqs. 1-3), kalman, kalman_aided (roll reset)."""
    if not lane.intervals:
        return 'raw'
    if f'/{lane.name}/sf/roll_correction' in data:
        return 'kalman_aided'
    if any(iv.filter is not None for iv in lane.intervals):
        return 'kalman'
    return 'paper'


POSITION_BASIS = (
    " Every position budget is the paper's Fig. 3 picture (roll axis level, gravity "
    'mis-resolved by the roll error), so it applies to level flight; on another profile it '
    'is only an order of magnitude.'
)

BUDGET_BASIS = {
    'raw': (
        'no correction: residual SF = the true effective Δ1; roll eq. (4) Δ1·ω·t (ω·t: the '
        'true angle swept). Printed: lateral Table 2 arithmetic g·Δ1·ω[°/s]·t³ (g = '
        f"{PAPER_GRAVITY}, ω the mean spin, no 1/6), vertical 0 (the paper's small-angle "
        'model, cos φ = 1); corrected: ∬g·sin, ∬g·(1 − cos) of Δ1·θ(t) (position_error_exact '
        'at a constant spin).'
    ),
    'paper': (
        'eqs. 1-3, no roll reset: roll Δ1·ω·T over the first accepted interval (end T), then '
        'δK·ω·(t − T); δK = eq. (7) with the mean |ω_n| of the accepted intervals, the '
        "flight's mean ω, Δt = the interval length. "
        f'Printed: Δ0GS = {PAPER_GS_BIAS_DPS:g} °/s, ΔSF_GS = '
        f'{PAPER_GS_SF_ERROR_AS_PRINTED:g}, Δenc = {PAPER_ENCODER_ERROR_DEG:g}° (once); '
        'corrected: worst case, hypot(10, 7) °/h, 280 ppm, 2·20′. Positions: ∬g·sin, '
        '∬g·(1 − cos) of that roll history.'
    ),
    'kalman': (
        'Kalman over every sample, no roll reset: residual SF = the GS floor Δ0GS/ω '
        f'(printed Δ0GS = {PAPER_GS_BIAS_DPS:g} °/s, corrected hypot(10, 7) °/h; encoder '
        'harmonics fitted, ω_n term not counted); roll Δ1·ω·T, then floor·ω·(t − T). '
        'Positions: ∬g·sin, ∬g·(1 − cos) of that roll history.'
    ),
    'kalman_aided': (
        'Kalman with the roll reset from the GS: residual SF = the GS floor Δ0GS/ω; roll '
        'Δ1·ω·t until the first reset T, then the GS roll error eq. (9): printed '
        f'{PAPER_GS_BIAS_DPS:g} °/s·t + {PAPER_ENCODER_ERROR_DEG:g}° (Δenc as the paper '
        'counts it), corrected hypot(10, 7) °/h·t (the filter fits the encoder harmonics, '
        'so Δenc is left out). Positions: ∬g·sin, ∬g·(1 − cos) of that roll history.'
    ),
}
"""What each kind of lane's budget is made of (report.json `budget.basis`)."""

BUDGET_GRID = 4001
"""Time steps of the numerical double integral of a lane's roll-error history."""


def lane_budget(
    kind: str,
    *,
    sf_error: float,
    spin_rate: float,
    residual_rate: float,
    period: float,
    first_correction: float,
    duration: float,
    swept: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> LaneBudget:
    """The analytic error budget of one lane, as printed and corrected.

    The formulas of :mod:`~rollsf_ros.models.budget_terms`, on the flight's inputs (from the
    bag) and the datasheet's (``BudgetInputs``; the paper's ``PAPER_*`` printed), as worst-case
    magnitudes; eq. (4)'s ω·t is the true angle ``swept``, eq. (7)'s ω the mean spin.

    Args:
        kind: 'raw', 'paper', 'kalman' or 'kalman_aided' (what the lane's budget is).
        sf_error: The flight's true effective roll-gyro SF error Δ1.
        spin_rate: Mean roll rate ω, rad/s.
        residual_rate: Mean |ω_n| of the platform MEMS over the lane's accepted intervals
            (over the flight for a lane without any), rad/s.
        period: Correction period Δt, s (NaN for raw).
        first_correction: End of the first accepted interval T, flight time s (inf: none).
        duration: Flight duration, s.
        swept: (flight time s, |true angle swept| rad) from the start; None: ω·t.

    Returns:
        The budget, as printed and corrected, its basis and its inputs.

    Raises:
        ValueError: An unknown kind.
    """
    if kind not in BUDGET_BASIS:
        msg = f'kind must be one of {", ".join(BUDGET_BASIS)}, got {kind!r}'
        raise ValueError(msg)
    datasheet = BudgetInputs()
    bias_gs = gs_bias(datasheet.gs_bias_repeatability, datasheet.gs_bias_stability)
    times, t_eval, grid, at = _budget_grid(duration, first_correction)
    omega_dps = spin_rate / DEG
    residual_dps = residual_rate / DEG if math.isfinite(residual_rate) else 0.0
    theta_grid = _swept_angle(grid, spin_rate, swept)
    theta_first = (float(_swept_angle(first_correction, spin_rate, swept))
                   if math.isfinite(first_correction) else math.inf)
    raw_final = abs(sf_error) * float(_swept_angle(duration, spin_rate, swept)) / DEG
    floors = (_aided_floors(grid, bias_gs, datasheet.gs_sf_error * residual_dps * DEG,
                            np.where(grid < first_correction, abs(sf_error) * theta_grid, 0.0))
              if kind == 'kalman_aided' else {})
    out: dict[str, BudgetFigures] = {}
    for variant in ('printed', 'corrected'):
        printed = variant == 'printed'
        rate = _rate_error(kind, printed, sf_error=sf_error, spin_rate=spin_rate,
                           period=period, residual_dps=residual_dps, gs_bias_rate=bias_gs)
        phi = corrected_sins_roll_error(sf_error, rate, theta_grid, theta_first)
        if kind == 'kalman_aided':
            phi = np.where(grid < first_correction, phi, _gs_roll_error(printed, grid, bias_gs))
        # Table 2's arithmetic for a raw lane as printed (ω in °/s as rad/s, no 1/6)
        table2 = (np.abs(lateral_position_error_as_printed(sf_error, omega_dps, t_eval))
                  if kind == 'raw' and printed else None)
        out[variant] = _budget_figures(grid, phi, at, times, rate=rate, raw_final=raw_final,
                                       floors=floors, lateral_as_printed=table2)
    return LaneBudget(
        printed=out['printed'],
        corrected=out['corrected'],
        basis=BUDGET_BASIS[kind] + POSITION_BASIS,
        inputs=BudgetInputsUsed(
            kind=kind,
            sf_error_ppm=sf_error / PPM,
            spin_rate_dps=omega_dps,
            swept_deg=float(_swept_angle(duration, spin_rate, swept)) / DEG,
            residual_rate_dps=residual_dps,
            period_s=period,
            first_correction_s=first_correction,
            duration_s=duration,
            gs_bias_dph=bias_gs / DEG_PER_HOUR,
            gs_sf_error_ppm=datasheet.gs_sf_error / PPM,
            encoder_error_arcmin=datasheet.encoder_error / ARCMIN,
        ),
    )


def _budget_grid(duration: float, first_correction: float) -> tuple[
        list[float], NDArray[np.float64], NDArray[np.float64], NDArray[np.intp]]:
    """The times a budget is given at and the grid its roll-error history is integrated on.

    Returns:
        The report's times within the flight (s), those and the flight's end (s), the
        grid (s; it holds them and the first correction as knots), and their indices in it.
    """
    times = [w for w in REPORT_TIMES_S if w <= duration + 1e-3]
    t_eval = np.array([*times, duration])
    grid = np.linspace(0.0, max([duration, *times]), BUDGET_GRID)
    knots = [*t_eval, *([first_correction] if first_correction <= grid[-1] else [])]
    grid = np.union1d(grid, knots)
    at = np.searchsorted(grid, t_eval)
    return times, t_eval, grid, at


def _budget_figures(grid: NDArray[np.float64], phi: NDArray[np.float64],
                    at: NDArray[np.intp], times: list[float], *, rate: float,
                    raw_final: float, floors: dict[str, Floor],
                    lateral_as_printed: NDArray[np.float64] | None) -> BudgetFigures:
    """A lane's budget figures from its roll-error history: roll and position at the times.

    Args:
        grid: Flight times of the history, s.
        phi: The roll error over them, rad.
        at: The indices in ``grid`` of the report's times and of the flight's end.
        times: The report's times within the flight, s.
        rate: The rate error the lane is left with (:func:`_rate_error`).
        raw_final: The raw lane's final roll error, ° (for the share removed).
        floors: What limits an aided lane (empty for the others).
        lateral_as_printed: Table 2's lateral error at ``at`` (its arithmetic, with no
            vertical error: the small-angle model of eq. 8 has cos φ = 1); None: from φ.
    """
    lat_grid, vert_grid = position_error_from_roll(grid, phi)
    roll, lat, vert = phi[at] / DEG, lat_grid[at], vert_grid[at]
    if lateral_as_printed is not None:
        lat = lateral_as_printed
        vert = np.zeros_like(lateral_as_printed)
    keys = [f'{w:g}' for w in times]
    return BudgetFigures(
        roll_error_deg=dict(zip(keys, map(float, roll[:-1]), strict=True)),
        lateral_error_m=dict(zip(keys, map(float, lat[:-1]), strict=True)),
        vertical_error_m=dict(zip(keys, map(float, vert[:-1]), strict=True)),
        final_roll_error_deg=float(roll[-1]),
        final_lateral_error_m=float(lat[-1]),
        final_vertical_error_m=float(vert[-1]),
        rate_error_ppm=float(rate) / PPM,
        drift_removed_pct=(
            100.0 * (1.0 - float(roll[-1]) / raw_final) if raw_final else math.nan
        ),
        floors=floors,
    )


def _swept_angle(t: Any, spin_rate: float,
                 swept: tuple[NDArray[np.float64], NDArray[np.float64]] | None) -> Any:
    """The angle swept by flight time t, rad: the true one (``swept``) or |ω|·t."""
    if swept is None:
        return abs(spin_rate) * np.asarray(t, dtype=np.float64)
    if np.ndim(t) == 0:
        return np.interp(t, swept[0], swept[1])
    # a grid over the whole flight reads all of the truth's pages: a part at a time
    return by_span(lambda when: np.interp(when, swept[0], swept[1]), swept[0],
                   np.asarray(t, dtype=np.float64))


def _rate_error(kind: str, printed: bool, *, sf_error: float, spin_rate: float,
                period: float, residual_dps: float, gs_bias_rate: float) -> float:
    """The roll-gyro rate error a lane is left with: the SF error it runs on after correction.

    Args:
        kind: The lane's kind (:data:`BUDGET_BASIS`).
        printed: The paper's inputs and arithmetic (else the datasheet's, corrected).
        sf_error: The flight's true effective SF error Δ1 (a raw lane keeps it).
        spin_rate: Mean roll rate ω, rad/s.
        period: Correction period Δt, s.
        residual_dps: Mean |ω_n| of the platform MEMS, °/s.
        gs_bias_rate: The platform MEMS bias (repeatability and stability), rad/s.
    """
    datasheet = BudgetInputs()
    omega_dps = spin_rate / DEG
    if kind == 'raw':
        return sf_error
    if kind == 'paper' and printed:
        return correction_error(
            omega_dps,
            period,
            PAPER_GS_BIAS_DPS,
            PAPER_GS_SF_ERROR_AS_PRINTED,
            residual_dps,
            PAPER_ENCODER_ERROR_DEG,
        )
    if kind == 'paper':
        return correction_error_worst_case(
            spin_rate,
            period,
            gs_bias_rate,
            datasheet.gs_sf_error,
            residual_dps * DEG,
            datasheet.encoder_error,
        )
    return (
        gs_rate_floor(PAPER_GS_BIAS_DPS, omega_dps)
        if printed
        else gs_rate_floor(gs_bias_rate, spin_rate)
    )


def _gs_roll_error(printed: bool, grid: NDArray[np.float64],
                   gs_bias_rate: float) -> NDArray[np.float64]:
    """An aided lane's roll error once aided: the GS reference's own (the paper's or ours)."""
    gs: NDArray[np.float64] = (
        gs_roll_error(PAPER_GS_BIAS_DPS * DEG, grid, PAPER_ENCODER_ERROR_DEG * DEG)
        if printed
        else gs_roll_error(gs_bias_rate, grid, 0.0)
    )
    return gs


def _aided_floors(grid: NDArray[np.float64], gs_bias_rate: float, gs_sf_rate: float,
                  before_first: NDArray[np.float64]) -> dict[str, Floor]:
    """What limits an aided lane, term by term, at the end of the flight (datasheet 1σ).

    The aided lane's roll error is what the filter cannot see: the GS's own drift. Its
    terms, each alone as a roll error history and the position error it makes (the
    picture of :func:`position_error_from_roll`):

    - ``gs_bias``: the platform MEMS bias Δ0GS·t (12.2 °/h: g·b·t³/6 ≈ 21 m lateral at
      60 s); only ε − g is measured, so it is common to the SINS and the GS;
    - ``gs_sf_residual``: the platform MEMS SF error times the residual rate, s_g·|ω_n|·t
      (eq. 6's middle term): at a constant spin ω_n ∝ ω, one regressor with the roll
      gyro's SF, so a platform that keeps slipping (friction 2.3 in config/high_g.yaml:
      ω_n ≈ 237 °/s) leaves 280 ppm × 237 °/s ≈ 0.066 °/s of roll drift;
    - ``before_first``: the roll error grown before the first correction (Δ1·θ up to T),
      which leaves a velocity error behind.

    A span of rejected intervals is bridged on the corrected SINS: its own budget, beside
    what happened, is one row per span (:func:`bridged_spans`).
    """
    out: dict[str, Floor] = {}
    for name, phi in (('gs_bias', gs_bias_rate * grid), ('gs_sf_residual', gs_sf_rate * grid),
                      ('before_first', before_first)):
        lat, vert = position_error_from_roll(grid, phi)
        out[name] = Floor(final_roll_error_deg=float(phi[-1]) / DEG,
                          final_lateral_error_m=float(lat[-1]),
                          final_vertical_error_m=float(vert[-1]))
    return out


def budget_of(
    lane: LaneReport,
    data: dict[str, TopicData],
    *,
    sf_error: float,
    spin_rate: float,
    flight_residual_rate: float,
    duration: float,
    swept: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
) -> LaneBudget | None:
    """A lane's :func:`lane_budget` from its intervals and the flight's measured inputs.

    ω_n is the mean over the intervals whose K the lane applied (a rejected interval sets
    none); over the flight (``flight_residual_rate``) for a lane without any.

    Returns:
        The budget; None without a finite SF error and a spin.
    """
    if not (math.isfinite(sf_error) and math.isfinite(spin_rate) and spin_rate != 0.0):
        return None
    ivs = [iv for iv in lane.intervals if iv.t_start_s is not None and iv.t_end_s is not None]
    first = next((iv.t_end_s for iv in ivs if iv.accepted and iv.t_end_s is not None), math.inf)
    period = (float(np.median([float(iv.t_end_s) - float(iv.t_start_s) for iv in ivs
                               if iv.t_end_s is not None and iv.t_start_s is not None]))
              if ivs else math.nan)
    used = [iv.residual_rate_dps for iv in ivs
            if iv.accepted and math.isfinite(iv.residual_rate_dps)]
    return lane_budget(
        lane_kind(lane, data),
        sf_error=sf_error,
        spin_rate=spin_rate,
        residual_rate=float(np.mean(used)) * DEG if used else flight_residual_rate,
        period=period,
        first_correction=first,
        duration=duration,
        swept=swept,
    )


def bridged_spans(
    lane: LaneReport,
    windows: FlightWindows,
    t0: float,
    *,
    limit: float,
    roll_error: tuple[Any, Any] | None,
) -> list[Bridge]:
    """Each span an aided lane carried on its corrected SINS: its budget beside what happened.

    A span is a run of rejected intervals (K and bias held, no roll correction; after a
    saturated platform gyro the filter re-anchors the GS reference on the SINS). Its
    budget is the 1σ of δΔ1·θ + δb·T + N·√T: the SF and bias errors left at the span's
    start (1σ and correlation of the last accepted interval before it) times the angle θ
    the roll gyro swept and the span's time T, and the roll gyro's angle random walk N
    (the datasheet's, ``BudgetInputs``) over T. What happened: the lane's Euler roll error
    growth over the span from the truth (``truth_deg``, between the lane's first output
    after the span's start and its last one at its end), and as the filter saw it
    (``filter_deg``): its lane roll error at the span's last interval (SINS − GS with the
    encoder error fitted, the GS re-anchored after the saturated samples, ``saturated_s``,
    which no sensor but the SINS saw) less the one it left at the span's start.

    Args:
        lane: An aided lane with its intervals.
        windows: The bag's streams, indexed (:class:`.metrics.FlightWindows`).
        t0: Stamp of the flight start, s.
        limit: Platform gyro range, rad/s (a sample at or above it is saturated).
        roll_error: The lane's (flight time s, roll error °), or None without truth.

    Returns:
        One entry per span, in flight order.
    """
    spans: list[Bridge] = []
    before: Mapping[str, Any] = {}
    run: list[Interval] = []
    for iv in [*lane.intervals, None]:
        if iv is not None and iv.accepted is False and iv.t_start_s is not None:
            run.append(iv)
            continue
        if run:
            spans.append(_span(run, before, windows, t0, limit, roll_error))
            run = []
        if iv is not None and iv.accepted and iv.filter is not None:
            before = iv.filter
    return spans


def _span(
    run: list[Interval],
    before: Mapping[str, Any],
    windows: FlightWindows,
    t0: float,
    limit: float,
    roll_error: tuple[Any, Any] | None,
) -> Bridge:
    """One span's entry of :func:`bridged_spans` (``before``: the filter's figures then)."""
    start, end = run[0].t_start_s, run[-1].t_end_s
    if start is None or end is None:
        msg = f'a bridged span needs timed intervals: {run[0].index}–{run[-1].index} are not'
        raise ValueError(msg)
    duration = end - start
    angle = abs(windows.imu.mean(t0 + start, t0 + end)) * duration
    sf, bias = num(before.get('sf_sigma')), num(before.get('bias_sigma'))
    rho = num(before.get('sf_bias_correlation'))
    walk = BudgetInputs().roll_gyro_random_walk
    left = num(before.get('lane_roll_error')) + num(before.get('roll_correction'))
    seen = num((run[-1].filter or {}).get('lane_roll_error')) - left
    return Bridge(
        t_start_s=start,
        t_end_s=end,
        intervals=len(run),
        reasons=sorted({str(iv.reason) for iv in run}),
        angle_deg=angle / DEG,
        saturated_s=windows.gimbal.time_at_limit(t0 + start, t0 + end, limit),
        sf_term_deg=sf * angle / DEG,
        bias_term_deg=bias * duration / DEG,
        sf_bias_correlation=rho,
        walk_term_deg=walk * math.sqrt(duration) / DEG,
        budget_deg=bridge_roll_sigma(sf, bias, rho, angle, duration, random_walk=walk) / DEG,
        truth_deg=_change(roll_error, start, end),
        filter_deg=seen / DEG,
    )


def _change(series: tuple[Any, Any] | None, start: float, end: float) -> float:
    """A series' change from its first sample after ``start`` to its last at ``end``."""
    if series is None:
        return math.nan
    t, v = (np.asarray(a, dtype=np.float64) for a in series)
    i0 = int(np.searchsorted(t, start + 1e-9, side='right'))
    i1 = int(np.searchsorted(t, end + 1e-9, side='right')) - 1
    return float(v[i1] - v[i0]) if i0 < i1 else math.nan
