"""The paper's inputs and printed results: Khyzhniak & Cherniak (2024), Tables 1-3, eq. (7).

As it prints them, converted to SI where the paper uses them consistently; what each one
reproduces (or does not) is in :mod:`rollsf_ros.models.budget`'s notes.
"""

from __future__ import annotations

from rollsf_ros.models.units import PPM

__all__ = [
    'PAPER_ENCODER_ERROR_DEG',
    'PAPER_GRAVITY',
    'PAPER_GS_BIAS_DPS',
    'PAPER_GS_SF_ERROR_AS_PRINTED',
    'PAPER_HEADLINE_SPIN_RATE_DPS',
    'PAPER_PERIOD_S',
    'PAPER_PRINTED',
    'PAPER_RESIDUAL_RATE_DPS',
    'PAPER_SF_ERROR',
    'PAPER_SPIN_RATE_DPS',
    'PAPER_TIMES_S',
]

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
