"""The launcher's Earth rate along the vehicle's axis: closed-form cases."""

from __future__ import annotations

import math

import pytest

from rollsf_ros.models.checks import RangeError
from rollsf_ros.models.gravity import EARTH_RATE
from rollsf_ros.models.launcher import Launcher, earth_rate_along_axis


def test_the_axis_sees_the_earth_rate_projected_on_it() -> None:
    # at a pole pointing up: all of it; on the equator pointing north: all of it; east: none
    assert earth_rate_along_axis(90.0, 0.0, 90.0) == pytest.approx(EARTH_RATE, rel=1e-15)
    assert earth_rate_along_axis(0.0, 0.0, 0.0) == pytest.approx(EARTH_RATE, rel=1e-15)
    assert abs(earth_rate_along_axis(50.0, 90.0, 0.0)) < 1e-20
    # level, due north at 50.45° N: Ω·cos L, 9.58 °/h; pointing south the sign turns
    north = earth_rate_along_axis(50.45, 0.0, 0.0)
    assert north == pytest.approx(EARTH_RATE * math.cos(math.radians(50.45)), rel=1e-15)
    assert earth_rate_along_axis(50.45, 180.0, 0.0) == pytest.approx(-north, rel=1e-12)
    # elevated 50° along the meridian: cos L cos E + sin L sin E = cos(L − E)
    assert earth_rate_along_axis(50.45, 0.0, 50.0) == pytest.approx(
        EARTH_RATE * math.cos(math.radians(0.45)), rel=1e-14)


def test_a_launcher_beyond_the_pole_is_refused() -> None:
    with pytest.raises(RangeError, match='latitude_deg'):
        Launcher(latitude_deg=91.0, azimuth_deg=0.0, elevation_deg=0.0)
    assert Launcher(latitude_deg=-90.0, azimuth_deg=0.0, elevation_deg=90.0).earth_rate == (
        pytest.approx(-EARTH_RATE, rel=1e-15))
