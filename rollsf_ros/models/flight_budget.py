"""A flight's error budget: the paper's formulas over a roll-error history (the report's).

The floor an estimator referenced to the GS cannot go below (eq. 7 with the encoder term
averaged out), the roll error a span carried on the corrected SINS adds, eq. (4) with an
SF correction from the first accepted interval on, and the position error of any
roll-error history (the paper's Fig. 3 picture, integrated numerically). The paper's own
formulas are :mod:`rollsf_ros.models.budget_terms`.
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.units import G0

__all__ = [
    'bridge_roll_sigma',
    'corrected_sins_roll_error',
    'gs_rate_floor',
    'position_error_from_roll',
]

FloatArray = TypeVar('FloatArray', float, NDArray[np.float64])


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
