"""Unit conversions, applied once at the edge (parameters, reports)."""

from __future__ import annotations

import math

DEG = math.pi / 180.0
"""One degree in rad."""
ARCMIN = DEG / 60.0
"""One arc minute in rad."""
DEG_PER_HOUR = DEG / 3600.0
"""One °/h in rad/s."""
PPM = 1e-6
"""One part per million, as a fraction."""
G0 = 9.80665
"""Standard gravity, m/s² (used for g-loads, not for the navigation gravity model)."""
SQRT_HOUR = 60.0
"""√(1 h) in √s: a density per √h divided by this is a density per √s."""
MILLI_G = 1e-3 * G0
"""One mg in m/s²."""
