"""Gravity and Earth rate in a local-level ENU frame at a reference latitude.

The navigation frame is a flat local ENU frame fixed to the Earth at a reference latitude
(no transport rate, no curvature): gravity points along −Up and depends on the up
coordinate only; the Earth rate is a constant vector in it. Two gravity models:

- ``constant``: ``g(h) = g_mps2`` (default 9.80665 m/s²);
- ``wgs84``: the WGS-84 normal (plumb-bob) gravity, i.e. gravitation plus centrifugal, of
  Somigliana's formula on the ellipsoid with the standard second-order height correction
  (Groves 2013, sect. 2.4, eq. 2.134 and the height correction with it; Titterton & Weston
  2004, ch. 3)::

      g0(L) = 9.7803253359 (1 + 0.00193185265 sin²L) / sqrt(1 − e² sin²L)
      g(L, h) = g0(L) [1 − (2/R0)(1 + f(1 − 2 sin²L) + Ω²R0²R_P/μ) h + (3/R0²) h²]

The truth generator (:mod:`rollsf_ros.models.profiles`) and the strapdown
(:mod:`rollsf_ros.models.strapdown`) take the same :class:`GravityModel`, so a perfect IMU
integrates back to the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.units import DEG, G0

FloatArray = NDArray[np.float64]

EARTH_RATE = 7.292115e-5
"""WGS-84 Earth rotation rate Ω_ie, rad/s."""
WGS84_R0 = 6378137.0
"""WGS-84 equatorial radius, m."""
WGS84_RP = 6356752.31425
"""WGS-84 polar radius, m."""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening."""
WGS84_E2 = 6.69437999014e-3
"""WGS-84 first eccentricity squared."""
WGS84_MU = 3.986004418e14
"""WGS-84 Earth gravitational constant, m³/s²."""
_G_EQUATOR = 9.7803253359
_SOMIGLIANA_K = 0.00193185265241  # NIMA TR8350.2 (Groves rounds it to 0.001931853)

GRAVITY_MODELS = ('constant', 'wgs84')


@dataclass(frozen=True, kw_only=True)
class GravityModel:
    """Gravity magnitude ``g(h) = g_surface · (1 − k1·h + k2·h²)`` and Earth rate in ENU.

    Attributes:
        model: ``'wgs84'`` (normal gravity at ``latitude_deg``) or ``'constant'``.
        latitude_deg: reference latitude of the local frame, in [−90, 90] °.
        g_mps2: the gravity of the ``'constant'`` model, in (0, 100] m/s² (unused by
            ``'wgs84'``).
    """

    model: str = 'wgs84'
    latitude_deg: float = 45.0
    g_mps2: float = G0

    def __post_init__(self) -> None:
        if self.model not in GRAVITY_MODELS:
            msg = f'model must be one of {GRAVITY_MODELS}, got {self.model!r}'
            raise ValueError(msg)
        check_range('latitude_deg', self.latitude_deg, -90.0, 90.0, unit='deg')
        check_range('g_mps2', self.g_mps2, 0.0, 100.0, lo_open=True, unit='m/s^2')

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """``(g_surface, k1, k2)`` of ``g(h) = g_surface·(1 − k1·h + k2·h²)`` (SI)."""
        if self.model == 'constant':
            return float(self.g_mps2), 0.0, 0.0
        s2 = math.sin(self.latitude_deg * DEG) ** 2
        g0 = _G_EQUATOR * (1.0 + _SOMIGLIANA_K * s2) / math.sqrt(1.0 - WGS84_E2 * s2)
        m = EARTH_RATE**2 * WGS84_R0**2 * WGS84_RP / WGS84_MU
        k1 = 2.0 / WGS84_R0 * (1.0 + WGS84_F * (1.0 - 2.0 * s2) + m)
        k2 = 3.0 / WGS84_R0**2
        return g0, k1, k2

    def magnitude(self, up: ArrayLike) -> FloatArray:
        """Gravity magnitude (m/s², positive) at height ``up`` (m) above the frame origin."""
        g0, k1, k2 = self.coefficients
        h = np.asarray(up, dtype=np.float64)
        return g0 * (1.0 - k1 * h + k2 * h * h)

    def gravity_n(self, up: ArrayLike) -> FloatArray:
        """Gravity vector in ENU, ``[0, 0, −g(up)]``, shape ``(..., 3)``."""
        g = self.magnitude(up)
        out = np.zeros((*g.shape, 3))
        out[..., 2] = -g
        return out

    @property
    def earth_rate_n(self) -> FloatArray:
        """Earth rotation rate in ENU, ``Ω_ie·[0, cos L, sin L]`` rad/s."""
        lat = self.latitude_deg * DEG
        return np.array([0.0, EARTH_RATE * math.cos(lat), EARTH_RATE * math.sin(lat)])
