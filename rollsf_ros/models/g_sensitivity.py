"""g-sensitivity of the MEMS gyros: a bias that follows the specific force.

A vibratory MEMS gyro's bias shifts with the acceleration it carries (IEEE Std 1431-2004,
the acceleration-sensitive drift term). Neither datasheet in METHOD.md gives a figure, so
both gyros here take the stated assumption of 1 °/h per g (1σ, drawn per unit and axis),
fixed before any tuning. Which load each gyro sees and why: docs/models.md, "g-sensitivity".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.units import DEG_PER_HOUR, G0

__all__ = ['ASSUMED_DPH_PER_G', 'g_sensitive_rate', 'rate_per_specific_force']

ASSUMED_DPH_PER_G = 1.0
"""The g-sensitivity assumed for both gyros, °/h per g (1σ): no datasheet figure is cited."""


def rate_per_specific_force(dph_per_g: float) -> float:
    """A g-sensitivity in datasheet units as SI: (rad/s) per (m/s²)."""
    return dph_per_g * DEG_PER_HOUR / G0


def g_sensitive_rate(coefficients: ArrayLike, load: ArrayLike) -> NDArray[np.float64]:
    """The bias each gyro axis gains from a load: coefficient × load (rad/s, or rad for Δv).

    Args:
        coefficients: Per gyro axis, (rad/s) per (m/s²), shape (k,).
        load: The specific-force component (or its increment Δv) each coefficient acts on,
            shape (n,).

    Returns:
        Shape (n, k).
    """
    out: NDArray[np.float64] = np.outer(np.asarray(load, dtype=np.float64),
                                        np.asarray(coefficients, dtype=np.float64))
    return out
