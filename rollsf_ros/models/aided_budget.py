"""The aided lane's error budget from the launcher on: the alignment and the GS floor.

An aided lane's roll follows the GS reference, so what is left of its roll error is what the
GS cannot see: the alignment's roll error at t0 (common to the SINS and the platform) and the
platform gyro's drift since t0. Theory and the measured figures beside these:
docs/models.md, "The pre-launch phase", and docs/results.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.units import G0

__all__ = ['AidedBudget', 'AidedBudgetRow', 'aided_budget', 'gs_drift_sigma']

GRID = 601
"""Quadrature nodes of the covariance integrals over [0, t]."""


@dataclass(frozen=True)
class AidedBudgetRow:
    """One term of the budget at each time: its 1σ.

    Attributes:
        quantity: Key.
        label: What it is and its formula.
        unit: '°' or 'm'.
        sigma: 1σ per time.
    """

    quantity: str
    label: str
    unit: str
    sigma: tuple[float, ...]


@dataclass(frozen=True)
class AidedBudget:
    """The rows and their root-sum-squares per figure (roll, cross-track, vertical)."""

    times_s: tuple[float, ...]
    rows: tuple[AidedBudgetRow, ...]

    def row(self, quantity: str) -> AidedBudgetRow:
        """The row of a quantity.

        Raises:
            KeyError: No such row.
        """
        for r in self.rows:
            if r.quantity == quantity:
                return r
        raise KeyError(quantity)


def _ou_covariance(v: NDArray[np.float64], sigma: float, tau: float) -> NDArray[np.float64]:
    """Covariance of a Gauss–Markov bias's departure from what its value at 0 predicts."""
    a, b = np.meshgrid(v, v, indexing='ij')
    out: NDArray[np.float64] = sigma**2 * (np.exp(-np.abs(a - b) / tau) - np.exp(-(a + b) / tau))
    return out


def _functional_sigma(t: float, power: int, constant: float, sigma: float, tau: float) -> float:
    """1σ of ∫₀ᵗ (t − v)^power / power! · e(v) dv for a bias error e = constant + GM part.

    power 0 is the roll (∫e), 2 the cross-track per unit g (∬∫e, a lateral acceleration g·φ).
    """
    v = np.linspace(0.0, t, GRID)
    w = (t - v) ** power / math.factorial(power)
    h = np.full(GRID, t / (GRID - 1))
    h[0] = h[-1] = 0.5 * h[0]  # trapezoid weights
    wh = w * h
    var_gm = float(wh @ _ou_covariance(v, sigma, tau) @ wh)
    var_c = (constant * float(np.sum(wh))) ** 2
    return math.sqrt(max(var_c + var_gm, 0.0))


def gs_drift_sigma(t: float, *, initial_bias: float, instability: float, tau: float) -> float:
    """1σ of the GS roll drift after t, rad: the bias error at t0 held, the in-run part's walk.

    The bias error at launch (1σ ``initial_bias``: the calibration's and the launch shift's,
    or uncalibrated the turn-on and in-run 1σ) is taken as constant over the flight
    (conservative: its in-run share decays over τ); the Gauss–Markov part's departure from
    its value at launch adds σ²·(2τt − 3τ² + 4τ²e^(−t/τ) − τ²e^(−2t/τ)).
    """
    check_range('t', t, 0.0)
    return _functional_sigma(t, 0, initial_bias, instability, tau)


def aided_budget(times: tuple[float, ...], *, roll_alignment: float, heading_alignment: float,
                 pitch_alignment: float, initial_bias: float, instability: float, tau: float,
                 speed: float, g_sensitivity: float = 0.0,
                 load_change: tuple[float, ...] | None = None,
                 gravity: float = G0) -> AidedBudget:
    """The aided lane's roll, cross-track and vertical floor at each time (level cruise).

    Level cruise, lift = weight: a roll error φ tilts the lift (g) sideways, g·φ; the velocity
    at t0 lies along the aligned axis, so a heading error ψ is ψ·V·t across the track and a
    pitch error θ is θ·V·t in height. Terms (all 1σ):

    - alignment roll φ0: ½·g·φ0·t² across;
    - GS drift φ_g(t) = ∫e_b: :func:`gs_drift_sigma`; across g·∬φ_g;
    - heading ψ0: ψ0·V·t across; pitch θ0: θ0·V·t in height;
    - the platform gyro's g-sensitivity k on the change of lateral load Δa since t0:
      k·∫|Δa| dt in roll (0 in level cruise: the load stays 1 g).

    Args:
        times: Times from t0, s.
        roll_alignment: Roll 1σ at t0, rad.
        heading_alignment: Heading 1σ at t0, rad.
        pitch_alignment: Pitch 1σ at t0, rad.
        initial_bias: Platform gyro bias error 1σ at launch, rad/s.
        instability: Its in-run Gauss–Markov σ, rad/s.
        tau: Its correlation time, s.
        speed: V, m/s.
        g_sensitivity: The platform gyro's g-sensitivity 1σ, (rad/s)/(m/s²).
        load_change: ∫|Δa| dt of its lateral load's change since t0 at each time, m/s
            (None: none).
        gravity: g, m/s².
    """
    t = np.asarray(times, dtype=np.float64)
    deg = 180.0 / math.pi
    gs = tuple(gs_drift_sigma(float(x), initial_bias=initial_bias, instability=instability,
                              tau=tau) for x in t)
    gs_cross = tuple(gravity * _functional_sigma(float(x), 2, initial_bias, instability, tau)
                     for x in t)
    g_sens = tuple(abs(g_sensitivity) * np.asarray(load_change or np.zeros(t.shape)))
    align = tuple(0.5 * gravity * roll_alignment * t**2)
    heading = tuple(heading_alignment * speed * t)
    rows = [
        AidedBudgetRow('alignment_roll', 'alignment roll φ0', '°',
                       tuple(roll_alignment * deg for _ in t)),
        AidedBudgetRow('gs_drift_roll', 'GS drift ∫δb_g dt', '°',
                       tuple(g * deg for g in gs)),
        AidedBudgetRow('g_sensitivity_roll', 'GS g-sensitivity k·∫|Δa_lat| dt', '°',
                       tuple(k * deg for k in g_sens)),
        AidedBudgetRow('roll', 'roll, root-sum-square', '°',
                       tuple(math.sqrt(roll_alignment**2 + g * g + k * k) * deg
                             for g, k in zip(gs, g_sens, strict=True))),
        AidedBudgetRow('alignment_cross_track', 'alignment roll ½·g·φ0·t²', 'm', align),
        AidedBudgetRow('heading_cross_track', 'heading ψ0·V·t', 'm', heading),
        AidedBudgetRow('gs_cross_track', 'GS drift g·∬φ_g', 'm', gs_cross),
        AidedBudgetRow('cross_track', 'cross-track, root-sum-square', 'm',
                       tuple(math.sqrt(a * a + h * h + g * g)
                             for a, h, g in zip(align, heading, gs_cross, strict=True))),
        AidedBudgetRow('vertical', 'pitch θ0·V·t', 'm', tuple(pitch_alignment * speed * t)),
    ]
    return AidedBudget(times_s=tuple(float(x) for x in t), rows=tuple(rows))
