"""The paper's analytic error budget, as printed and corrected (``METHOD.md``).

Khyzhniak & Cherniak (2024) size the problem with a SINS roll error and the position error
it causes (eqs. 4, 8; Table 2), size the GS reference (eq. 9; Table 3, called Table 4 in
its text) and bound the error of the correction coefficient (eq. 7; the "0.093" headline).
Each function here is one of the paper's formulas, named after it. ``paper_budget`` builds
every table twice: *as printed* (the paper's own inputs and arithmetic, errors included)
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

Reference for the mis-resolved gravity (Fig. 3): Titterton & Weston (2004), §12 (error
propagation); a roll error φ about a horizontal roll axis resolves g as
``(0, −g·sin φ, g·cos φ)`` instead of ``(0, 0, g)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, G0, PPM

FloatArray = TypeVar('FloatArray', float, NDArray[np.float64])

# ---------------------------------------------------------------------------------------
# The paper's inputs, as it prints them (converted to SI where it uses them consistently).

PAPER_TIMES_S: tuple[float, ...] = (10.0, 60.0, 120.0)
"""Flight times of Tables 2 and 3, s."""
PAPER_SF_ERROR = 600.0 * PPM
"""SIIMU02 roll-gyro SF error (1σ), Table 1."""
PAPER_SPIN_RATE_DPS = 3600.0
"""Roll rate of Table 2, °/s."""
PAPER_GS_BIAS_DPS = 3.3e-3
"""Δ0GS as the paper rounds it, °/s (sqrt(10² + 7²) °/h = 3.39·10⁻³ °/s)."""
PAPER_ENCODER_ERROR_DEG = 0.33
"""Encoder position error as the paper writes it, ° (±20′ = 0.333°)."""
PAPER_GS_SF_ERROR_AS_PRINTED = 280e-3
"""The MEMS SF error as it appears in the headline: 280·10⁻³ (it is 280 ppm = 280·10⁻⁶)."""
PAPER_HEADLINE_SPIN_RATE_DPS = 900.0
"""Roll rate of the headline δK, °/s."""
PAPER_RESIDUAL_RATE_DPS = 300.0
"""Uncompensated (residual) platform rate of the headline, °/s (the MEMS range)."""
PAPER_PERIOD_S = 5.0
"""Correction period Δt, s."""
PAPER_GRAVITY = 9.84
"""g that reproduces Table 2's Δr_z to its printed digits, m/s² (inferred, not stated).

``g·Δ1·ω[°/s]·t³`` gives 21.25 (needs g in [9.8356, 9.8403)), 4590 to 3 significant
figures ([9.8273, 9.8487)) and 36730 ([9.8392, 9.8419)); 9.84 is in all three. No single
g gives 4590 to 4 figures together with 36730: the paper's 4590 is 21.25·6³ exactly.
"""

PAPER_PRINTED: dict[str, tuple[float, ...]] = {
    'roll_error_deg': (21.6, 129.6, 259.2),
    'lateral_error_km': (21.25, 4590.0, 36730.0),
    'gs_bias_angle_deg': (0.033, 0.198, 0.396),
    'gs_roll_error_deg': (0.363, 0.528, 0.726),
    'correction_error': (0.093,),
    'removed_fraction': (0.90,),
}
"""The numbers as they stand in the paper's Tables 2, 3 and its headline (for display)."""


# ---------------------------------------------------------------------------------------
# The paper's formulas (SI unless the name says otherwise).


def sf_error_estimate(roll_difference: FloatArray, roll_rate: float, period: float) -> FloatArray:
    """Eq. (2): SF error from the roll difference of one period, Δ1,i ≈ Δγ_i/(ω_x·Δt).

    Args:
        roll_difference: Δγ_i, rad.
        roll_rate: Measured roll rate ω_x, rad/s.
        period: Correction period Δt, s.

    Returns:
        Δ1,i (dimensionless).
    """
    return roll_difference / (roll_rate * period)


def sins_roll_error(sf_error: float, spin_rate: float, duration: FloatArray) -> FloatArray:
    """Eq. (4): SINS roll error from the roll-gyro SF error, Δγ_B = Δ1·ω·t.

    Args:
        sf_error: Δ1 (dimensionless).
        spin_rate: Roll rate ω, rad/s (or °/s for a result in °).
        duration: Time t, s.

    Returns:
        Δγ_B, in the angle unit of spin_rate.
    """
    return sf_error * spin_rate * duration


def roll_difference_error(
    sf_error: float, spin_rate: float, period: float, gs_bias: float, encoder_error: float
) -> float:
    """Eq. (5) as printed: Δγ_i = Δ1·ω̂_x·Δt − (Δ0GS·Δt + Δenc).

    The SINS part is the signal the method estimates from; the bracket (eq. 9 over one
    period) is the GS error that corrupts it. The paper subtracts the two; for uncorrelated
    errors of either sign the bound is on the magnitude of the bracket.

    Args:
        sf_error: Δ1.
        spin_rate: ω̂_x, rad/s.
        period: Δt, s.
        gs_bias: Δ0GS, rad/s.
        encoder_error: Δenc, rad.

    Returns:
        Δγ_i, rad.
    """
    return sf_error * spin_rate * period - (gs_bias * period + encoder_error)


def lateral_position_error(
    sf_error: float, spin_rate: float, duration: FloatArray, gravity: float = G0
) -> FloatArray:
    """Eq. (8) as written: Δr_z ≈ g·Δ1·ω·t³/6 (small roll error, ω in rad/s).

    Gravity mis-resolved by the roll error Δ1·ω·t gives a lateral acceleration error
    g·Δ1·ω·t, integrated twice.

    Args:
        sf_error: Δ1.
        spin_rate: ω, rad/s.
        duration: t, s.
        gravity: g, m/s².

    Returns:
        Δr_z, m.
    """
    return gravity * sf_error * spin_rate * duration**3 / 6.0


def lateral_position_error_as_printed(
    sf_error: float, spin_rate_dps: float, duration: FloatArray, gravity: float = PAPER_GRAVITY
) -> FloatArray:
    """Table 2's arithmetic: Δr_z = g·Δ1·ω·t³ with ω in °/s taken as rad/s and no 1/6.

    This reproduces the paper's column (see ``PAPER_GRAVITY`` for the g it needs); it is
    (6·180/π)≈344 times eq. (8).

    Args:
        sf_error: Δ1.
        spin_rate_dps: ω, °/s (the number, used as if it were rad/s).
        duration: t, s.
        gravity: g, m/s².

    Returns:
        "Δr_z", m.
    """
    return gravity * sf_error * spin_rate_dps * duration**3


def position_error_exact(
    sf_error: float, spin_rate: float, duration: FloatArray, gravity: float = G0
) -> tuple[FloatArray, FloatArray]:
    """Position error of a roll error φ = a·t, a = Δ1·ω, without the small-angle step.

    The paper's Fig. 3 picture: roll axis horizontal, no other motion. The SINS resolves
    the specific force g (up) with roll wrong by φ, so its acceleration error is
    g·sin φ sideways and g·(1 − cos φ) downwards. Integrating twice from rest,
    x = ∬g·sin(a t) = (g/a²)·(a t − sin a t) and z = ∬g·(1 − cos a t) =
    (g/a²)·((a t)²/2 − 1 + cos a t). Written as g·t²·f(a t) with series for small a t,
    so that a → 0 gives eq. (8) (and 0 for a = 0) without cancellation.

    Args:
        sf_error: Δ1.
        spin_rate: ω, rad/s.
        duration: t, s.
        gravity: g, m/s².

    Returns:
        (lateral, vertical) position error magnitudes, m.
    """
    t = np.asarray(duration, dtype=np.float64)
    x = sf_error * spin_rate * t
    x2 = x * x
    small = np.abs(x) < 1e-2
    with np.errstate(divide='ignore', invalid='ignore'):
        lat = np.where(
            small, x / 6.0 - x * x2 / 120.0 + x * x2 * x2 / 5040.0, (x - np.sin(x)) / x2
        )
        vert = np.where(
            small,
            x2 / 24.0 - x2 * x2 / 720.0 + x2 * x2 * x2 / 40320.0,
            (0.5 * x2 - 1.0 + np.cos(x)) / x2,
        )
    lateral = gravity * t * t * lat
    vertical = gravity * t * t * vert
    if isinstance(duration, np.ndarray):
        return lateral, vertical
    return float(lateral), float(vertical)


def gs_bias(repeatability: float, stability: float) -> float:
    """Δ0GS = sqrt(Δrep² + Δstab²): the uncorrelated MEMS bias terms combined (Table 3).

    Args:
        repeatability: Bias repeatability Δrep (1σ), rad/s.
        stability: In-run bias stability Δstab (1σ), rad/s.

    Returns:
        Δ0GS, rad/s.
    """
    return math.hypot(repeatability, stability)


def gs_roll_error(gs_bias: float, duration: FloatArray, encoder_error: float) -> FloatArray:
    """Eq. (9): roll error of an ideal GS, Δγ_GS = Δ0GS·t + Δenc.

    Args:
        gs_bias: Δ0GS, rad/s.
        duration: t (Δt over one period), s.
        encoder_error: Δenc, rad.

    Returns:
        Δγ_GS, rad.
    """
    return gs_bias * duration + encoder_error


def non_ideal_gs_roll_error(
    gs_bias: float,
    gs_sf_error: float,
    residual_rate: float,
    duration: FloatArray,
    encoder_error: float,
) -> FloatArray:
    """Eq. (6): roll error of a GS whose platform is not held still.

    Δγ_GS ≈ Δ0GS·Δt + ∫ΔSF_GS·ω_n dt + Δenc, here with a constant residual rate ω_n (the
    paper writes Δω_GS for both MEMS terms; the middle one is the SF error times ω_n).

    Args:
        gs_bias: Δ0GS, rad/s.
        gs_sf_error: MEMS SF error ΔSF_GS.
        residual_rate: |ω_n|, rad/s.
        duration: Δt, s.
        encoder_error: Δenc, rad.

    Returns:
        Δγ_GS, rad.
    """
    return gs_bias * duration + gs_sf_error * abs(residual_rate) * duration + encoder_error


def correction_error(
    spin_rate: float,
    period: float,
    gs_bias: float,
    gs_sf_error: float,
    residual_rate: float,
    encoder_error: float,
) -> float:
    """Eq. (7): error of the correction coefficient, δK = (K − K_true)/K_true.

    δK ≈ (Δ0GS + ΔSF_GS·ω_n)/ω_x + Δenc/(ω_x·Δt). With ω_n = 0 it is the ideal-GS form
    (Δ0GS·Δt + Δenc)/(ω_x·Δt). δK is the residual SF error after correction.

    Args:
        spin_rate: ω_x, rad/s.
        period: Δt, s.
        gs_bias: Δ0GS, rad/s.
        gs_sf_error: ΔSF_GS.
        residual_rate: ω_n, rad/s.
        encoder_error: Δenc, rad.

    Returns:
        δK.
    """
    omega = abs(spin_rate)
    return (gs_bias + gs_sf_error * abs(residual_rate)) / omega + encoder_error / (omega * period)


def correction_error_worst_case(
    spin_rate: float,
    period: float,
    gs_bias: float,
    gs_sf_error: float,
    residual_rate: float,
    encoder_error: float,
) -> float:
    """Eq. (7) with the encoder error at both ends of the interval (project addition).

    The paper's estimator uses the GS *increment* γ_GS(t_i) − γ_GS(t_{i-1}); an
    angle-periodic encoder error e(α) enters it as e(α_i) − e(α_{i-1}), anywhere in
    [−2Δenc, 2Δenc] depending on the encoder phase at the two ends. This is eq. (7) with
    2·Δenc: the bound a single interval can reach.

    Args:
        spin_rate: ω_x, rad/s.
        period: Δt, s.
        gs_bias: Δ0GS, rad/s.
        gs_sf_error: ΔSF_GS.
        residual_rate: ω_n, rad/s.
        encoder_error: Δenc (amplitude), rad.

    Returns:
        Worst-case δK of one interval.
    """
    return correction_error(
        spin_rate, period, gs_bias, gs_sf_error, residual_rate, 2.0 * encoder_error
    )


# ---------------------------------------------------------------------------------------
# The tables.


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


# ---------------------------------------------------------------------------------------
# A flight's budget: the formulas above over a roll-error history (used by the report).


def gs_rate_floor(gs_bias: float, spin_rate: float) -> float:
    """Residual SF error an estimator referenced to the GS cannot go below: Δ0GS/ω.

    Eq. (7) for an estimator that uses every sample of a long interval: the encoder term
    Δenc/(ω·Δt) is averaged out (or fitted, as the Kalman lanes fit its harmonics) and an
    ideal platform has ω_n = 0; the GS MEMS bias Δ0GS stays, and it cannot be told from a
    roll-gyro SF error at a constant spin.

    Args:
        gs_bias: Δ0GS, rad/s (or °/s, with spin_rate in °/s).
        spin_rate: ω_x, same unit as gs_bias.

    Returns:
        The residual SF error floor (dimensionless).

    Raises:
        ValueError: spin_rate is zero or not finite.
    """
    if not (math.isfinite(spin_rate) and spin_rate != 0.0):
        msg = f'spin_rate must be a finite nonzero rate, got {spin_rate!r}'
        raise ValueError(msg)
    return abs(gs_bias) / abs(spin_rate)


def bridge_roll_sigma(
    sf_sigma: float,
    bias_sigma: float,
    correlation: float,
    angle: float,
    duration: float,
    *,
    random_walk: float,
) -> float:
    """1σ of the roll error a span carried on the corrected SINS adds: δΔ1·θ + δb·T + ARW.

    The SF and bias errors left (1σ each, and their correlation) times the angle θ swept
    and the span's time T, and the roll gyro's angle random walk over T (N·√T), which no
    correction before the span can take out. At a constant spin the SF and bias are
    strongly anticorrelated (only their sum Δ1 + b/ω is seen), so their correlation is
    kept: the sum of the two terms alone can be many times their 1σ.

    Args:
        sf_sigma: 1σ of δΔ1 (dimensionless).
        bias_sigma: 1σ of δb, rad/s.
        correlation: corr(δΔ1, δb).
        angle: θ, rad.
        duration: T, s.
        random_walk: N, the roll gyro's angle random walk, rad/√s.

    Returns:
        The 1σ, rad (NaN where an input is).
    """
    a, b = sf_sigma * abs(angle), bias_sigma * duration
    walk = random_walk * random_walk * duration
    return math.sqrt(max(a * a + 2.0 * correlation * a * b + b * b + walk, 0.0))


def corrected_sins_roll_error(
    sf_error: float,
    residual_sf_error: float,
    swept_angle: FloatArray,
    swept_at_correction: float,
) -> FloatArray:
    """Eq. (4) with an SF correction from the first accepted interval on, no roll reset.

    Eq. (4) Δγ = Δ1·ω·t written with the angle swept θ = ∫ω dt (= ω·t at a constant
    spin), so that it holds for a varying spin too. Before the first correction (θ_T swept
    by then) the roll error grows as Δ1·θ; after it at the residual SF error δK (eq. 7)
    the correction leaves: Δγ = Δ1·min(θ, θ_T) + δK·max(θ − θ_T, 0). The paper's method
    does not reset the roll angle, so the first term stays. Magnitudes: the worst case.

    Args:
        sf_error: Δ1 before the correction.
        residual_sf_error: δK after it.
        swept_angle: θ, rad (or ° for a result in °).
        swept_at_correction: θ_T at the first correction, same unit (inf: never).

    Returns:
        |Δγ|, in the angle unit of swept_angle.
    """
    theta = np.abs(np.asarray(swept_angle, dtype=np.float64))
    before = np.minimum(theta, abs(swept_at_correction))
    after = np.maximum(theta - abs(swept_at_correction), 0.0)
    out = abs(sf_error) * before + abs(residual_sf_error) * after
    if isinstance(swept_angle, np.ndarray):
        return out
    return float(out)


def position_error_from_roll(
    duration: NDArray[np.float64], roll_error: NDArray[np.float64], gravity: float = G0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position error of any roll-error history φ(t), integrated numerically.

    ``position_error_exact`` for a roll error that is not a straight line (a correction
    changes its slope): the same picture (Fig. 3, roll axis horizontal, from rest), lateral
    ∬g·sin φ dt² and vertical ∬g·(1 − cos φ) dt², each by the trapezoid rule twice
    (second order in the step: for a linear φ at 4000 steps over 10 s, within 1.3e-7 of
    the final value of ``position_error_exact`` at every time).

    Args:
        duration: Times t from 0 (the first must be 0), increasing, s.
        roll_error: φ at those times, rad.
        gravity: g, m/s².

    Returns:
        (lateral, vertical) position error at each time, m.

    Raises:
        ValueError: Arrays of different length, fewer than 2 times, a first time that is
            not 0, or times that do not increase.
    """
    t = np.asarray(duration, dtype=np.float64)
    phi = np.asarray(roll_error, dtype=np.float64)
    if t.ndim != 1 or t.shape != phi.shape or t.size < 2:
        msg = f'duration and roll_error must be 1-D of one length >= 2, got {t.shape}, {phi.shape}'
        raise ValueError(msg)
    if t[0] != 0.0 or not np.all(np.diff(t) > 0.0):
        msg = 'duration must start at 0 and increase strictly'
        raise ValueError(msg)

    def twice(a: NDArray[np.float64]) -> NDArray[np.float64]:
        h = np.diff(t)
        v = np.concatenate(([0.0], np.cumsum(0.5 * h * (a[1:] + a[:-1]))))
        return np.concatenate(([0.0], np.cumsum(0.5 * h * (v[1:] + v[:-1]))))

    # 1 − cos φ as 2·sin²(φ/2): no cancellation for small φ.
    return twice(gravity * np.sin(phi)), twice(2.0 * gravity * np.sin(0.5 * phi) ** 2)
