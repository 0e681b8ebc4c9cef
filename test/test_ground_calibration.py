"""Issue 10's target through a dragged platform, with the platform gyro calibrated on the
launcher: statistics over seeds 1..20 on the offline chain.

`config/high_g.yaml` calibrates the platform gyro's SF for 60 s before launch
(`gimbal_simulator.ground_calibration_s`). At friction 2.3 the platform is dragged at
≈237 °/s all flight, where an uncalibrated s_g and the roll gyro's Δ1 are one regressor.
Figures and commands: docs/aiding.md, "Ground calibration".
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tools.aiding_figures import figures

SEEDS = range(1, 21)
HIGH_G = Path(__file__).resolve().parents[1] / 'config' / 'high_g.yaml'
FIGURES = ('max_after_deg', 'cross_m')


def _statistics(friction: float) -> dict[str, np.ndarray]:
    rows = [figures(HIGH_G, seed, [f'gimbal_simulator.friction_scale={friction}'])
            for seed in SEEDS]
    return {key: np.array([r[key] for r in rows]) for key in (*FIGURES, 'sg_error_ppm')}


@pytest.fixture(scope='module')
def dragged() -> dict[str, np.ndarray]:
    return _statistics(2.3)


@pytest.fixture(scope='module')
def held() -> dict[str, np.ndarray]:
    return _statistics(2.0)


def test_the_dragged_platform_meets_the_roll_target(dragged: dict[str, np.ndarray]) -> None:
    # Measured max |roll error| after the first correction 0.40 / 0.95 / 1.00°
    # (median / p95 / worst); uncalibrated 5.05 / 15.4 / 17.4°.
    assert np.percentile(dragged['max_after_deg'], 95) <= 1.0


def test_the_dragged_platform_is_within_twice_the_held_one(
    dragged: dict[str, np.ndarray], held: dict[str, np.ndarray]
) -> None:
    # friction 2.0 on the same configuration: the reference case
    for key in FIGURES:
        for stat in (np.median, lambda v: np.percentile(v, 95), np.max):
            assert stat(dragged[key]) <= 2.0 * stat(held[key]), key


def test_the_filter_sees_what_the_calibration_left(dragged: dict[str, np.ndarray]) -> None:
    # the filter's s_g against the reported readings' (1 + s_g)/(1 + ŝ_g) − 1, with the
    # 1.5 ppm the configuration assumes
    assert np.percentile(dragged['sg_error_ppm'], 95) <= 3.0 * 1.5
