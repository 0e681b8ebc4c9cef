"""The paper's error budget: its printed tables reproduced, and the corrected figures.

Paper figures are quoted from the seed text (Khyzhniak & Cherniak 2024), corrected ones from
METHOD.md; each is compared at the precision its source prints.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rollsf_ros.models import budget as bd
from rollsf_ros.models import budget_terms as terms
from rollsf_ros.models import flight_budget as fb
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, G0, PPM

TIMES = (10.0, 60.0, 120.0)


def sig(x: float, n: int) -> float:
    """x rounded to n significant figures."""
    return float(f'{x:.{n - 1}e}')


def vals(column: tuple[float | None, ...]) -> list[float]:
    """A column with every value present."""
    assert None not in column
    return [v for v in column if v is not None]


@pytest.fixture(scope='module')
def budget() -> bd.Budget:
    return bd.paper_budget()


# --- Table 2 ----------------------------------------------------------------------------


def test_table2_roll_error_as_printed(budget: bd.Budget) -> None:
    row = budget.table2.row('roll_error')
    # The paper prints one decimal: 21,6 / 129,6 / 259,2 °.
    assert [round(v, 1) for v in vals(row.as_printed)] == [21.6, 129.6, 259.2]
    assert vals(row.corrected) == pytest.approx(vals(row.as_printed), rel=1e-12)


def test_table2_lateral_error_as_printed(budget: bd.Budget) -> None:
    row = budget.table2.row('lateral_error')
    # Printed 21,25 / 4590 / 36730 km: 4, 3 and 4 significant figures.
    a = vals(row.as_printed)
    assert round(a[0], 2) == 21.25
    assert sig(a[1], 3) == 4590.0
    assert sig(a[2], 4) == 36730.0


def test_table2_gravity_is_why_g0_misses_the_printed_digits() -> None:
    """With standard gravity the paper's arithmetic is 0.34 % under its column: the paper's
    g is not stated; ~9.84 m/s² fits (see paper_figures.PAPER_GRAVITY)."""
    t = np.array(TIMES)
    with_g0 = terms.lateral_position_error_as_printed(600 * PPM, 3600.0, t, gravity=G0) / 1e3
    printed = np.array([21.25, 4590.0, 36730.0])
    ratio = with_g0 / printed
    # 9.80665/9.84 = 0.9966: below 1 by more than the printed rounding (0.02 %) and less
    # than 0.5 %.
    assert np.all((ratio > 0.995) & (ratio < 0.998))
    assert round(float(with_g0[0]), 2) != 21.25


def test_table2_corrected_eq8(budget: bd.Budget) -> None:
    row = budget.table2.row('lateral_error')
    # METHOD.md: eq. 8 as written, ω in rad/s: 0.062 / 13.3 / 106.5 km.
    c = vals(row.corrected)
    assert (round(c[0], 3), round(c[1], 1), round(c[2], 1)) == (0.062, 13.3, 106.5)
    # The printed column is ~6·180/π = 344 times eq. 8 (the rest is g).
    assert vals(row.as_printed)[0] / c[0] == pytest.approx(6 * 180 / math.pi * 9.84 / G0, rel=1e-9)


def test_table2_corrected_exact(budget: bd.Budget) -> None:
    lat = vals(budget.table2.row('lateral_error_exact').corrected)
    vert = vals(budget.table2.row('vertical_error_exact').corrected)
    # METHOD.md: lateral 0.061 / 10.3 / 38.0 km, vertical 0.006 / 6.4 / 62.4 km.
    assert [round(v, p) for v, p in zip(lat, (3, 1, 1), strict=True)] == [0.061, 10.3, 38.0]
    assert [round(v, p) for v, p in zip(vert, (3, 1, 1), strict=True)] == [0.006, 6.4, 62.4]


def test_exact_position_error_matches_numerical_integration() -> None:
    """The closed form against an ODE integration of the mis-resolved gravity."""
    a = 600 * PPM * 3600 * DEG

    def rhs(t: float, y: np.ndarray) -> list[float]:
        return [G0 * math.sin(a * t), y[0], G0 * (1 - math.cos(a * t)), y[2]]

    sol = solve_ivp(
        rhs, (0.0, 120.0), [0.0] * 4, t_eval=TIMES, rtol=1e-12, atol=1e-9, method='DOP853'
    )
    lat, vert = terms.position_error_exact(600 * PPM, 3600 * DEG, np.array(TIMES))
    # rtol 1e-12 integration: agreement to 1e-8 relative is far below the printed digits.
    assert lat == pytest.approx(sol.y[1], rel=1e-8)
    assert vert == pytest.approx(sol.y[3], rel=1e-8, abs=1e-9)


def test_exact_position_error_small_angle_limit_and_series_branch() -> None:
    # Tiny roll error: the exact lateral error is eq. 8 (next term is (a t)²/20 relative).
    lat, vert = terms.position_error_exact(1e-9, 1.0, 10.0)
    assert lat == pytest.approx(terms.lateral_position_error(1e-9, 1.0, 10.0), rel=1e-12)
    assert vert == pytest.approx(G0 * 1e-18 * 10.0**4 / 24, rel=1e-9)
    assert terms.position_error_exact(0.0, 1.0, 10.0) == (0.0, 0.0)
    # Series and closed form meet at |a t| = 1e-2 to near double precision.
    below = terms.position_error_exact(1.0, 1.0, 1e-2 * (1 - 1e-9))
    above = terms.position_error_exact(1.0, 1.0, 1e-2 * (1 + 1e-9))
    assert below[0] == pytest.approx(above[0], rel=1e-6)
    assert below[1] == pytest.approx(above[1], rel=1e-5)


# --- Table 3/4 --------------------------------------------------------------------------


def test_table3_as_printed(budget: bd.Budget) -> None:
    bias = vals(budget.table3.row('gs_bias_angle').as_printed)
    roll = vals(budget.table3.row('gs_roll_error').as_printed)
    # Printed to 3 decimals: 0,033 / 0,198 / 0,396 and 0,363 / 0,528 / 0,726 °.
    assert [round(v, 3) for v in bias] == [0.033, 0.198, 0.396]
    assert [round(v, 3) for v in roll] == [0.363, 0.528, 0.726]


def test_table3_corrected(budget: bd.Budget) -> None:
    bias = terms.gs_bias(10 * DEG_PER_HOUR, 7 * DEG_PER_HOUR)
    # METHOD.md: sqrt(10² + 7²) °/h = 3.39e-3 °/s (the paper rounds it to 3.3e-3).
    assert round(bias / DEG, 5) == 3.39e-3
    corrected = vals(budget.table3.row('gs_bias_angle').corrected)
    printed = vals(budget.table3.row('gs_bias_angle').as_printed)
    # The rounding costs the paper 2.7 %: 3.39/3.3 = 1.027.
    assert np.divide(corrected, printed) == pytest.approx(1.0275, abs=5e-4)
    roll = vals(budget.table3.row('gs_roll_error').corrected)
    # Δenc = 20′ = 0.3333° rather than 0.33°.
    assert np.subtract(roll, corrected) == pytest.approx(20 / 60, rel=1e-12)
    # eq. 6 with ω_n = 300 °/s adds 280 ppm · 300 °/s · t = 0.084 °/s · t.
    non_ideal = vals(budget.table3.row('gs_roll_error_non_ideal').corrected)
    assert np.subtract(non_ideal, roll) == pytest.approx(0.084 * np.array(TIMES), rel=1e-9)


# --- Headline, eq. (7) ------------------------------------------------------------------


def test_headline_as_printed(budget: bd.Budget) -> None:
    h = budget.headline.as_printed
    # Printed: δK ≈ 0,093, "compensates 90 %".
    assert round(h.correction_error, 3) == 0.093
    assert h.removed_fraction is not None
    assert 0.90 <= h.removed_fraction < 0.91


def _case(budget: bd.Budget, spin: float, residual: float) -> bd.CorrectionCase:
    for c in budget.headline.corrected:
        if c.spin_rate_dps == pytest.approx(spin) and c.residual_rate_dps == residual:
            return c
    raise AssertionError((spin, residual))


def test_headline_corrected(budget: bd.Budget) -> None:
    worst = _case(budget, 900, 300)
    # METHOD.md: δK ≈ 1.7e-4, ≈170 ppm, ≈72 % removed (171.2 ppm and 71.5 % unrounded).
    assert sig(worst.correction_error, 2) == 1.7e-4
    assert worst.correction_error / PPM == pytest.approx(170, abs=2)
    assert worst.removed_fraction == pytest.approx(0.72, abs=0.006)
    # (3.3e-3 + 0.084)/900: the bias + MEMS SF terms are 9.7e-5.
    assert sig(worst.bias_term + worst.sf_term, 2) == 9.7e-5
    # METHOD.md's "+ 7.3e-5" is 0.33°/(900·5); with Δenc = 20′ it is 7.4e-5.
    assert sig(worst.encoder_term, 2) == 7.4e-5
    ideal = _case(budget, 900, 0)
    # ≈78 ppm, ≈87 % for an ideal GS.
    assert round(ideal.correction_error / PPM) == 78
    assert ideal.removed_fraction is not None
    assert round(100 * ideal.removed_fraction) == 87
    fast = _case(budget, 3600, 300)
    # ≈43 ppm, ≈93 % at 3600 °/s.
    assert round(fast.correction_error / PPM) == 43
    assert fast.removed_fraction is not None
    assert round(100 * fast.removed_fraction) == 93


def test_worst_case_counts_the_encoder_twice() -> None:
    args = (900 * DEG, 5.0, 3e-5, 280 * PPM, 0.0)
    one = terms.correction_error(*args, 20 * ARCMIN)
    two = terms.correction_error_worst_case(*args, 20 * ARCMIN)
    assert two - one == pytest.approx(20 * ARCMIN / (900 * DEG * 5.0), rel=1e-12)


def test_equations_2_5_7_agree() -> None:
    """Eq. (5) into eq. (2) leaves Δ1 minus the ideal-GS δK of eq. (7) (the paper's own
    derivation of eq. 7)."""
    sf, w, dt, b, enc = 600 * PPM, 900 * DEG, 5.0, 3e-5, 20 * ARCMIN
    est = terms.sf_error_estimate(terms.roll_difference_error(sf, w, dt, b, enc), w, dt)
    assert est == pytest.approx(sf - terms.correction_error(w, dt, b, 0.0, 0.0, enc), rel=1e-12)
    non_ideal = terms.non_ideal_gs_roll_error(b, 280 * PPM, 0.0, dt, enc)
    assert non_ideal == terms.gs_roll_error(b, dt, enc)
    assert terms.sins_roll_error(sf, w, 5.0) == pytest.approx(600e-6 * 900 * 5 * DEG, rel=1e-12)


# --- Inputs and serialisation -----------------------------------------------------------


def test_budget_serialises_to_strict_json(budget: bd.Budget) -> None:
    data = json.loads(json.dumps(budget.to_dict(), allow_nan=False))
    assert data['headline']['as_printed']['correction_error'] == pytest.approx(0.0934, abs=1e-4)
    assert data['inputs']['encoder_error_arcmin'] == pytest.approx(20.0)


@pytest.mark.parametrize(
    ('field', 'value'),
    [
        ('period', 0.0),
        ('period', math.nan),
        ('spin_rate', -1.0),
        ('times', ()),
        ('times', (10.0, -1.0)),
        ('encoder_error', -1e-3),
        ('sf_error', math.inf),
        ('headline_spin_rates', (0.0,)),
        ('gravity', 0.0),
    ],
)
def test_inputs_rejected(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        bd.BudgetInputs(**{field: value})  # type: ignore[arg-type]


def test_inputs_drive_corrected_columns_only() -> None:
    b = bd.paper_budget(bd.BudgetInputs(sf_error=300 * PPM, times=(10.0, 30.0)))
    row = b.table2.row('roll_error')
    # 300 ppm · 3600 °/s · 10 s = 10.8°; the paper has no 30 s column.
    assert row.corrected[0] == pytest.approx(10.8, rel=1e-12)
    assert row.as_printed[1] is None
    assert row.as_printed[0] == pytest.approx(21.6)
    assert row.paper == (21.6, None)


# --- a flight's budget (the report's) ----------------------------------------------------


def test_position_error_from_roll_matches_the_closed_form() -> None:
    """A straight-line roll error: the numerical double integral is position_error_exact."""
    t = np.linspace(0.0, 60.0, 6001)
    a = 600e-6 * 3600 * DEG  # rad/s: the paper's drift, 2.16 °/s
    lat, vert = fb.position_error_from_roll(t, a * t)
    want_lat, want_vert = terms.position_error_exact(600e-6, 3600 * DEG, t[1:])
    # Trapezoid twice: second order in the 10 ms step, 4e-8 of the final value measured;
    # 1e-6 of it (a few cm of 10 km) is far below any figure the report prints.
    assert np.max(np.abs(lat[1:] - want_lat)) <= 1e-6 * want_lat[-1]
    assert np.max(np.abs(vert[1:] - want_vert)) <= 1e-6 * want_vert[-1]
    assert lat[0] == vert[0] == 0.0


@pytest.mark.parametrize(
    ('t', 'phi'),
    [([0.0], [0.0]), ([0.0, 1.0], [0.0]), ([1.0, 2.0], [0.0, 0.0]), ([0.0, 1.0, 1.0], [0, 0, 0])],
)
def test_position_error_from_roll_rejects_bad_times(t: list[float], phi: list[float]) -> None:
    with pytest.raises(ValueError, match='duration'):
        fb.position_error_from_roll(np.array(t), np.array(phi, dtype=float))


def test_corrected_roll_error_is_eq4_then_the_residual() -> None:
    """Δ1·θ up to the first correction, then δK·(θ − θ_T) on top; eq. (4) with no correction."""
    theta = np.array([0.0, 1.0, 2.0, 5.0])
    got = fb.corrected_sins_roll_error(600e-6, 40e-6, theta, 2.0)
    assert got == pytest.approx([0.0, 600e-6, 1200e-6, 1200e-6 + 3 * 40e-6], rel=1e-12)
    never = fb.corrected_sins_roll_error(600e-6, 0.0, theta, math.inf)
    assert never == pytest.approx(terms.sins_roll_error(600e-6, 1.0, theta), rel=1e-12)
    assert fb.corrected_sins_roll_error(-600e-6, -40e-6, 5.0, 2.0) == pytest.approx(1.32e-3)


def test_gs_rate_floor() -> None:
    """Δ0GS/ω: hypot(10, 7) °/h over 3600 °/s is 0.94 ppm; eq. (7) with Δenc = ω_n = 0."""
    bias = terms.gs_bias(10 * DEG_PER_HOUR, 7 * DEG_PER_HOUR)
    floor = fb.gs_rate_floor(bias, 3600 * DEG)
    assert floor / PPM == pytest.approx(math.hypot(10, 7) / 3600 / 3600 / PPM, rel=1e-12)
    assert floor == pytest.approx(terms.correction_error(3600 * DEG, 5.0, bias, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='spin_rate'):
        fb.gs_rate_floor(bias, 0.0)
