"""The vehicle on its launcher: the launcher's pose and the Earth rate its axis sees at rest.

Theory and conventions: docs/models.md, "The pre-launch phase".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.gravity import EARTH_RATE
from rollsf_ros.models.units import DEG

__all__ = ['Launcher', 'earth_rate_along_axis']


@dataclass(frozen=True, kw_only=True)
class Launcher:
    """Where and how the vehicle rests before launch.

    Args:
        latitude_deg: Geodetic latitude, ° (north positive).
        azimuth_deg: Azimuth of the launcher rail (the vehicle's x axis), clockwise from
            North, °.
        elevation_deg: Elevation of the rail above the horizontal, °.
        azimuth_sigma_deg: 1σ of the launcher's surveyed azimuth, ° (the SINS's heading
            at t0 comes from it).
    """

    latitude_deg: float
    azimuth_deg: float
    elevation_deg: float
    azimuth_sigma_deg: float = 0.0

    def __post_init__(self) -> None:
        check_range('latitude_deg', self.latitude_deg, -90.0, 90.0)
        check_range('azimuth_deg', self.azimuth_deg, -360.0, 360.0)
        check_range('elevation_deg', self.elevation_deg, -90.0, 90.0)
        check_range('azimuth_sigma_deg', self.azimuth_sigma_deg, 0.0, 180.0)

    @property
    def earth_rate(self) -> float:
        """The Earth rate along the vehicle's x (spin) axis at rest, rad/s."""
        return earth_rate_along_axis(self.latitude_deg, self.azimuth_deg, self.elevation_deg)


def earth_rate_along_axis(latitude_deg: float, azimuth_deg: float,
                          elevation_deg: float) -> float:
    """The Earth rate's component along a body axis at rest, rad/s.

    In ENU the Earth rate is Ω_ie·(0, cos L, sin L); an axis at azimuth A (clockwise from
    North) and elevation E is (cos E sin A, cos E cos A, sin E), so the component is
    Ω_ie·(cos L·cos E·cos A + sin L·sin E) (Titterton & Weston 2004, §10.2: the gyrocompass
    measurement). 50.45° N, due North, level: 9.57 °/h.
    """
    lat, az, el = latitude_deg * DEG, azimuth_deg * DEG, elevation_deg * DEG
    return EARTH_RATE * (math.cos(lat) * math.cos(el) * math.cos(az)
                         + math.sin(lat) * math.sin(el))
