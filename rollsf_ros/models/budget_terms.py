"""The paper's error-budget formulas, each named after it (SI unless the name says otherwise).

Khyzhniak & Cherniak (2024): the SF error from a period's roll difference (eq. 2), the SINS
roll error (eq. 4) and the position error it causes (eq. 8, with Table 2's arithmetic and
the exact integral beside it), the roll difference (eq. 5), the GS reference's roll error
(eqs. 6, 9) and the correction coefficient's error (eq. 7, and its worst case with the
encoder error at both ends of an interval, a project addition). The tables that put them
together, as printed and corrected, are :mod:`rollsf_ros.models.budget`.

Reference for the mis-resolved gravity (Fig. 3): Titterton & Weston (2004), §12 (error
propagation); a roll error φ about a horizontal roll axis resolves g as
``(0, −g·sin φ, g·cos φ)`` instead of ``(0, 0, g)``.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.paper_figures import PAPER_GRAVITY
from rollsf_ros.models.units import G0

__all__ = [
    'correction_error',
    'correction_error_worst_case',
    'gs_bias',
    'gs_roll_error',
    'lateral_position_error',
    'lateral_position_error_as_printed',
    'non_ideal_gs_roll_error',
    'position_error_exact',
    'roll_difference_error',
    'sf_error_estimate',
    'sins_roll_error',
]

FloatArray = TypeVar('FloatArray', float, NDArray[np.float64])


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
