"""The paper's analytic error budget, as printed and corrected (``METHOD.md``).

Khyzhniak & Cherniak (2024) size the problem with a SINS roll error and the position error
it causes (eqs. 4, 8; Table 2), size the GS reference (eq. 9; Table 3, called Table 4 in
its text) and bound the error of the correction coefficient (eq. 7; the "0.093" headline).
The formulas are :mod:`rollsf_ros.models.budget_terms`, the paper's numbers
:mod:`rollsf_ros.models.paper_figures`; here the tables are put together. ``paper_budget``
builds every table twice: *as printed* (the paper's own inputs and arithmetic, errors included)
and *corrected* (the formula as written, SI units, unrounded inputs).

What checking the paper shows (details in the notes of each table):

- Table 2's Δr_z is ``g·Δ1·ω·t³`` with ω in °/s used as if in rad/s and without eq. (8)'s
  1/6. It reproduces to its printed digits only with g ≈ 9.84 m/s² (the paper states no
  g; 9.80665 gives 21.18/4575/36603 km); 4590 is exactly 21.25·6³.
- The headline uses 280·10⁻³ for the 280 ppm MEMS SF error, and reads δK = 0.093 as
  "90 % of the error removed", i.e. as a fraction of Δ1, although δK = (K − K_true)/K_true
  is itself the residual SF error.
- Eq. (7) counts the encoder error once; an interval's GS *increment* carries it at both
  ends, so the worst case per interval is 2·Δenc/(ω·Δt) (``correction_error_worst_case``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.budget_terms import (
    correction_error,
    correction_error_worst_case,
    gs_bias,
    gs_roll_error,
    lateral_position_error,
    lateral_position_error_as_printed,
    non_ideal_gs_roll_error,
    position_error_exact,
    sins_roll_error,
)
from rollsf_ros.models.checks import check_range
from rollsf_ros.models.paper_figures import (
    PAPER_ENCODER_ERROR_DEG,
    PAPER_GRAVITY,
    PAPER_GS_BIAS_DPS,
    PAPER_GS_SF_ERROR_AS_PRINTED,
    PAPER_HEADLINE_SPIN_RATE_DPS,
    PAPER_PERIOD_S,
    PAPER_PRINTED,
    PAPER_RESIDUAL_RATE_DPS,
    PAPER_SF_ERROR,
    PAPER_SPIN_RATE_DPS,
    PAPER_TIMES_S,
)
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, G0, PPM

__all__ = [
    'Budget',
    'BudgetInputs',
    'BudgetRow',
    'BudgetTable',
    'CorrectionCase',
    'Headline',
    'headline',
    'paper_budget',
    'table2',
    'table3',
]


@dataclass(frozen=True, kw_only=True)
class BudgetInputs:
    """Inputs of the corrected budget (SI). Defaults are the paper's hardware figures.

    Attributes:
        sf_error: SINS roll-gyro SF error Δ1 (600 ppm, SIIMU02).
        spin_rate: Roll rate of Table 2, rad/s (3600 °/s).
        times: Flight times of Tables 2 and 3, s.
        gs_bias_repeatability: MEMS bias repeatability Δrep, rad/s (10 °/h, GYPRO4300).
        gs_bias_stability: MEMS in-run bias stability Δstab, rad/s (7 °/h).
        gs_sf_error: MEMS SF error (280 ppm).
        encoder_error: Encoder position error amplitude Δenc, rad (20′, AEDB-9340).
        period: Correction period Δt, s.
        residual_rate: Uncompensated platform rate ω_n of a non-ideal GS, rad/s (300 °/s).
        roll_gyro_random_walk: SINS roll-gyro angle random walk, rad/√s (0.5 °/√h: the SIIMU02
            figure the simulator and the Kalman filter assume).
        headline_spin_rates: Roll rates of the δK cases, rad/s (900 and 3600 °/s).
        gravity: g, m/s².

    Raises:
        ValueError: A value out of range (named in the message).
    """

    sf_error: float = PAPER_SF_ERROR
    spin_rate: float = PAPER_SPIN_RATE_DPS * DEG
    times: tuple[float, ...] = PAPER_TIMES_S
    gs_bias_repeatability: float = 10.0 * DEG_PER_HOUR
    gs_bias_stability: float = 7.0 * DEG_PER_HOUR
    gs_sf_error: float = 280.0 * PPM
    encoder_error: float = 20.0 * ARCMIN
    period: float = PAPER_PERIOD_S
    residual_rate: float = PAPER_RESIDUAL_RATE_DPS * DEG
    roll_gyro_random_walk: float = 0.5 * DEG / 60.0
    headline_spin_rates: tuple[float, ...] = (PAPER_HEADLINE_SPIN_RATE_DPS * DEG, 3600.0 * DEG)
    gravity: float = G0

    def __post_init__(self) -> None:
        check_range('sf_error', self.sf_error, -0.5, 0.5)
        check_range('spin_rate', self.spin_rate, 0.0, lo_open=True)
        if not self.times:
            msg = 'times must hold at least one time'
            raise ValueError(msg)
        for v in self.times:
            check_range('times', v, 0.0, lo_open=True)
        check_range('gs_bias_repeatability', self.gs_bias_repeatability, 0.0)
        check_range('gs_bias_stability', self.gs_bias_stability, 0.0)
        check_range('gs_sf_error', self.gs_sf_error, -0.5, 0.5)
        check_range('encoder_error', self.encoder_error, 0.0, math.pi)
        check_range('period', self.period, 0.0, lo_open=True)
        check_range('residual_rate', self.residual_rate, 0.0)
        check_range('roll_gyro_random_walk', self.roll_gyro_random_walk, 0.0)
        if not self.headline_spin_rates:
            msg = 'headline_spin_rates must hold at least one rate'
            raise ValueError(msg)
        for v in self.headline_spin_rates:
            check_range('headline_spin_rates', v, 0.0, lo_open=True)
        check_range('gravity', self.gravity, 0.0, lo_open=True)


@dataclass(frozen=True)
class BudgetRow:
    """One quantity of a table, per time column, in the unit given.

    ``quantity`` is the key, ``label`` a short name with the equation number, ``formula``
    the formula. ``paper`` holds what the paper prints, ``as_printed`` the paper's arithmetic
    redone, ``corrected`` the formula done right; None where a variant has no value.
    """

    quantity: str
    label: str
    formula: str
    unit: str
    paper: tuple[float | None, ...]
    as_printed: tuple[float | None, ...]
    corrected: tuple[float | None, ...]


@dataclass(frozen=True)
class BudgetTable:
    """A table of the paper with its as-printed and corrected values."""

    name: str
    title: str
    times_s: tuple[float, ...]
    rows: tuple[BudgetRow, ...]
    notes: tuple[str, ...] = ()

    def row(self, quantity: str) -> BudgetRow:
        """The row of a quantity.

        Raises:
            KeyError: No such row.
        """
        for r in self.rows:
            if r.quantity == quantity:
                return r
        raise KeyError(quantity)


@dataclass(frozen=True)
class CorrectionCase:
    """One evaluation of eq. (7): the terms, δK, and what share of Δ1 it leaves.

    Attributes:
        label: Which case.
        spin_rate_dps: ω_x, °/s.
        residual_rate_dps: ω_n, °/s (0: ideal GS).
        period_s: Δt, s.
        bias_term: Δ0GS/ω_x.
        sf_term: ΔSF_GS·ω_n/ω_x.
        encoder_term: Δenc/(ω_x·Δt).
        correction_error: δK, eq. (7).
        worst_case: δK with the encoder error at both interval ends.
        removed_fraction: Share of the SF error removed: 1 − δK/Δ1 (as printed: the
            paper's reading, 1 − δK); None when Δ1 = 0.
    """

    label: str
    spin_rate_dps: float
    residual_rate_dps: float
    period_s: float
    bias_term: float
    sf_term: float
    encoder_term: float
    correction_error: float
    worst_case: float | None
    removed_fraction: float | None


@dataclass(frozen=True)
class Headline:
    """The paper's δK headline, as printed and corrected."""

    as_printed: CorrectionCase
    corrected: tuple[CorrectionCase, ...]
    sf_error: float
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class Budget:
    """Tables 2 and 3 and the δK headline."""

    table2: BudgetTable
    table3: BudgetTable
    headline: Headline
    inputs: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (NaN never appears; missing values are None)."""
        return asdict(self)


def table2(inputs: BudgetInputs | None = None) -> BudgetTable:
    """Table 2: SINS roll error (eq. 4) and the lateral position error (eq. 8).

    Args:
        inputs: Corrected-budget inputs (None: the paper's hardware figures).

    Returns:
        The table, Δγ_B in °, Δr_z in km.
    """
    p = inputs or BudgetInputs()
    t_paper = np.array(PAPER_TIMES_S)
    t = np.array(p.times)
    omega_dps = p.spin_rate / DEG
    lat, vert = position_error_exact(p.sf_error, p.spin_rate, t, p.gravity)
    paper_cols = _paper_cols(p.times)
    rows = (
        BudgetRow(
            'roll_error',
            'Δγ_B, eq. (4)',
            'Δ1·ω·t',
            '°',
            paper_cols(PAPER_PRINTED['roll_error_deg']),
            paper_cols(sins_roll_error(PAPER_SF_ERROR, PAPER_SPIN_RATE_DPS, t_paper)),
            _tup(sins_roll_error(p.sf_error, omega_dps, t)),
        ),
        BudgetRow(
            'lateral_error',
            'Δr_z, eq. (8)',
            'g·Δ1·ω·t³/6',
            'km',
            paper_cols(PAPER_PRINTED['lateral_error_km']),
            paper_cols(
                lateral_position_error_as_printed(PAPER_SF_ERROR, PAPER_SPIN_RATE_DPS, t_paper)
                / 1e3
            ),
            _tup(lateral_position_error(p.sf_error, p.spin_rate, t, p.gravity) / 1e3),
        ),
        BudgetRow(
            'lateral_error_exact',
            'Δr_z, exact',
            '∬g·sin(Δ1·ω·t) dt²',
            'km',
            _none(t),
            _none(t),
            _tup(lat / 1e3),
        ),
        BudgetRow(
            'vertical_error_exact',
            'vertical, exact',
            '∬g·(1 − cos(Δ1·ω·t)) dt²',
            'km',
            _none(t),
            _none(t),
            _tup(vert / 1e3),
        ),
    )
    notes = (
        'Δγ_B checks: Δ1·ω·t with ω in °/s.',
        "As printed (the paper's inputs: 600 ppm, 3600 °/s): Δr_z = g·Δ1·ω·t³ with ω in °/s "
        f'used as rad/s and no 1/6 (~344× eq. 8);'
        f' it reproduces the printed digits only with g ≈ {PAPER_GRAVITY} m/s² (not stated in'
        " the paper; 9.80665 gives 0.34 % less). The paper's 4590 is 21.25·6³.",
        f'Corrected: eq. (8) with ω in rad/s, g = {p.gravity:g} m/s²; the exact rows integrate'
        ' the mis-resolved gravity without the small-angle step (roll axis horizontal).',
    )
    return BudgetTable(
        'table2',
        f'Table 2: SINS roll error and position error (Δ1 = {p.sf_error / PPM:g} ppm,'
        f' ω = {omega_dps:g} °/s)',
        p.times,
        rows,
        notes,
    )


def table3(inputs: BudgetInputs | None = None) -> BudgetTable:
    """Table 3 (the text calls it Table 4): roll error of the GS reference (eq. 9).

    Args:
        inputs: Corrected-budget inputs (None: the paper's hardware figures).

    Returns:
        The table, in °.
    """
    p = inputs or BudgetInputs()
    t_paper = np.array(PAPER_TIMES_S)
    t = np.array(p.times)
    bias = gs_bias(p.gs_bias_repeatability, p.gs_bias_stability)
    paper_cols = _paper_cols(p.times)
    rows = (
        BudgetRow(
            'gs_bias_angle',
            'Δ0GS·t',
            'sqrt(Δrep² + Δstab²)·t',
            '°',
            paper_cols(PAPER_PRINTED['gs_bias_angle_deg']),
            paper_cols(PAPER_GS_BIAS_DPS * t_paper),
            _tup(bias * t / DEG),
        ),
        BudgetRow(
            'gs_roll_error',
            'Δγ_GS, eq. (9)',
            'Δ0GS·t + Δenc',
            '°',
            paper_cols(PAPER_PRINTED['gs_roll_error_deg']),
            paper_cols(gs_roll_error(PAPER_GS_BIAS_DPS, t_paper, PAPER_ENCODER_ERROR_DEG)),
            _tup(gs_roll_error(bias, t, p.encoder_error) / DEG),
        ),
        BudgetRow(
            'gs_roll_error_non_ideal',
            'Δγ_GS non-ideal, eq. (6)',
            f'Δ0GS·t + ΔSF_GS·ω_n·t + Δenc, ω_n = {p.residual_rate / DEG:g} °/s',
            '°',
            _none(t),
            _none(t),
            _tup(
                non_ideal_gs_roll_error(bias, p.gs_sf_error, p.residual_rate, t, p.encoder_error)
                / DEG
            ),
        ),
    )
    notes = (
        f'As printed: Δ0GS rounded to {PAPER_GS_BIAS_DPS:g} °/s and Δenc = '
        f'{PAPER_ENCODER_ERROR_DEG:g}°; these check.',
        f'Corrected: Δ0GS = sqrt(Δrep² + Δstab²) = {bias / DEG_PER_HOUR:.2f} °/h = '
        f'{bias / DEG:.3e} °/s, Δenc = {p.encoder_error / ARCMIN:g}′ = '
        f'{p.encoder_error / DEG:.4f}°.',
        f'Non-ideal (eq. 6): a platform left turning at ω_n = {p.residual_rate / DEG:g} °/s '
        f'adds the MEMS SF error times its angle, ΔSF_GS·ω_n·t (ΔSF_GS = '
        f'{p.gs_sf_error / PPM:g} ppm).',
        'The paper heads this table "Table 3" and cites it as Table 4 (its Table 1 of the '
        'GYPRO4300 is also labelled "Table 2").',
    )
    return BudgetTable('table3', 'Table 3/4: GS roll error (eq. 9)', p.times, rows, notes)


def headline(inputs: BudgetInputs | None = None) -> Headline:
    """The δK headline (eq. 7): the paper's 0.093 and the corrected cases.

    Corrected cases: for each headline roll rate, a non-ideal GS (ω_n = residual_rate) and
    an ideal one (ω_n = 0).

    Args:
        inputs: Corrected-budget inputs (None: the paper's hardware figures).

    Returns:
        The headline cases.
    """
    p = inputs or BudgetInputs()
    bias = gs_bias(p.gs_bias_repeatability, p.gs_bias_stability)
    # The paper's arithmetic, in its degrees (the ratios are unit-free).
    w, wn = PAPER_HEADLINE_SPIN_RATE_DPS, PAPER_RESIDUAL_RATE_DPS
    dk = correction_error(
        w,
        PAPER_PERIOD_S,
        PAPER_GS_BIAS_DPS,
        PAPER_GS_SF_ERROR_AS_PRINTED,
        wn,
        PAPER_ENCODER_ERROR_DEG,
    )
    printed = CorrectionCase(
        label='as printed (MEMS SF 280e-3)',
        spin_rate_dps=w,
        residual_rate_dps=wn,
        period_s=PAPER_PERIOD_S,
        bias_term=PAPER_GS_BIAS_DPS / w,
        sf_term=PAPER_GS_SF_ERROR_AS_PRINTED * wn / w,
        encoder_term=PAPER_ENCODER_ERROR_DEG / (w * PAPER_PERIOD_S),
        correction_error=dk,
        worst_case=None,
        removed_fraction=1.0 - dk,
    )
    cases = []
    for omega in p.headline_spin_rates:
        for residual, kind in ((p.residual_rate, 'non-ideal GS'), (0.0, 'ideal GS')):
            dk = correction_error(omega, p.period, bias, p.gs_sf_error, residual, p.encoder_error)
            cases.append(
                CorrectionCase(
                    label=f'corrected, {kind}',
                    spin_rate_dps=omega / DEG,
                    residual_rate_dps=residual / DEG,
                    period_s=p.period,
                    bias_term=bias / omega,
                    sf_term=p.gs_sf_error * residual / omega,
                    encoder_term=p.encoder_error / (omega * p.period),
                    correction_error=dk,
                    worst_case=correction_error_worst_case(
                        omega, p.period, bias, p.gs_sf_error, residual, p.encoder_error
                    ),
                    removed_fraction=1.0 - dk / abs(p.sf_error) if p.sf_error else None,
                )
            )
    notes = (
        'As printed: (3.3e-3 + 280e-3·300)/900 + 0.33/(900·5): 280 ppm written as 280e-3; the '
        'paper reads δK = 0.093 as "90 % removed" (1 − δK), but δK is the residual SF error.',
        f'Corrected: ΔSF_GS = {p.gs_sf_error / PPM:g} ppm, Δ0GS = '
        f'{bias / DEG_PER_HOUR:.2f} °/h, Δenc = {p.encoder_error / ARCMIN:g}′; removed = '
        f'1 − δK/Δ1 with Δ1 = {p.sf_error / PPM:g} ppm.',
        "Worst case: the encoder error enters an interval's GS increment at both ends "
        '(2·Δenc); a single interval can reach it, depending on the encoder phase.',
    )
    return Headline(printed, tuple(cases), p.sf_error, notes)


def paper_budget(inputs: BudgetInputs | None = None) -> Budget:
    """Tables 2 and 3 and the δK headline, each as printed and corrected.

    Args:
        inputs: Corrected-budget inputs (None: the paper's hardware figures).

    Returns:
        The budget; ``to_dict()`` serialises it to JSON-ready data.
    """
    p = inputs or BudgetInputs()
    return Budget(table2(p), table3(p), headline(p), _inputs_dict(p))


def _inputs_dict(p: BudgetInputs) -> dict[str, Any]:
    """The inputs in the units of the report (names say the unit)."""
    return {
        'sf_error_ppm': p.sf_error / PPM,
        'spin_rate_dps': p.spin_rate / DEG,
        'times_s': list(p.times),
        'gs_bias_repeatability_dph': p.gs_bias_repeatability / DEG_PER_HOUR,
        'gs_bias_stability_dph': p.gs_bias_stability / DEG_PER_HOUR,
        'gs_sf_error_ppm': p.gs_sf_error / PPM,
        'encoder_error_arcmin': p.encoder_error / ARCMIN,
        'period_s': p.period,
        'residual_rate_dps': p.residual_rate / DEG,
        'headline_spin_rates_dps': [w / DEG for w in p.headline_spin_rates],
        'gravity_mps2': p.gravity,
    }


def _tup(values: NDArray[np.float64]) -> tuple[float | None, ...]:
    return tuple(float(v) for v in np.atleast_1d(values))


def _none(t: NDArray[np.float64]) -> tuple[float | None, ...]:
    return (None,) * t.size


def _paper_cols(times: tuple[float, ...]) -> Any:
    """Map a paper column (at its times 10/60/120 s) onto the requested times.

    Times the paper has no column for get None.
    """

    def cols(values: Any) -> tuple[float | None, ...]:
        by_time = dict(zip(PAPER_TIMES_S, np.atleast_1d(values), strict=True))
        return tuple(float(by_time[t]) if t in by_time else None for t in times)

    return cols
