"""The aided lane's floor from the launcher on: its terms against their closed forms."""

from __future__ import annotations

import math

import pytest

from rollsf_ros.models.aided_budget import aided_budget, gs_drift_sigma
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0


def test_a_held_bias_drifts_b_t_in_roll_and_g_b_t3_over_6_across() -> None:
    b = 4.0 * DEG_PER_HOUR
    budget = aided_budget((60.0,), roll_alignment=0.0, heading_alignment=0.0,
                          pitch_alignment=0.0, initial_bias=b, instability=0.0, tau=100.0,
                          speed=250.0)
    assert budget.row('gs_drift_roll').sigma[0] * DEG == pytest.approx(b * 60.0, rel=1e-12)
    assert budget.row('gs_cross_track').sigma[0] == pytest.approx(
        G0 * b * 60.0**3 / 6.0, rel=1e-4)


def test_the_in_run_walk_matches_its_closed_form() -> None:
    sigma, tau, t = 7.0 * DEG_PER_HOUR, 100.0, 60.0
    e1, e2 = math.exp(-t / tau), math.exp(-2.0 * t / tau)
    want = sigma * math.sqrt(2 * tau * t - 3 * tau**2 + 4 * tau**2 * e1 - tau**2 * e2)
    got = gs_drift_sigma(t, initial_bias=0.0, instability=sigma, tau=tau)
    assert got == pytest.approx(want, rel=1e-4)


def test_the_alignment_and_heading_terms() -> None:
    phi, psi, theta = 0.1146 * DEG, 0.05 * DEG, 0.1146 * DEG
    budget = aided_budget((60.0,), roll_alignment=phi, heading_alignment=psi,
                          pitch_alignment=theta, initial_bias=0.0, instability=0.0,
                          tau=100.0, speed=250.0)
    # the ½·g·φ·t² ≈ 35 m for 0.115° with 1 g of lift
    assert budget.row('alignment_cross_track').sigma[0] == pytest.approx(35.3, abs=0.1)
    assert budget.row('heading_cross_track').sigma[0] == pytest.approx(psi * 250 * 60)
    assert budget.row('cross_track').sigma[0] == pytest.approx(
        math.hypot(0.5 * G0 * phi * 3600.0, psi * 250 * 60), rel=1e-12)
    assert budget.row('vertical').sigma[0] == pytest.approx(theta * 250 * 60)
