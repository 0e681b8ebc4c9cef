"""The platform's MEMS gyro: its figures, and the reading the gimbal board reports.

The gyro is the null indicator of the gimbal's rate loop (Tronics GYPRO4300, METHOD.md),
modelled in the IEEE Std 952-1997 form ``m = (1 + SF)·omega_n + b0 + b_gm(t) + n(t)``,
clipped at ±range; the loop that samples it is :mod:`rollsf_ros.models.gimbal_loop`.
Theory and figures: docs/models.md, "The gimbal" (MEMS gyro).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.bias_calibration import RestGyro
from rollsf_ros.models.checks import check_range
from rollsf_ros.models.units import DEG, DEG_PER_HOUR

__all__ = [
    'MemsGyroConfig',
    'board_reading',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class MemsGyroConfig:
    """Platform MEMS null gyro (Tronics GYPRO4300 figures from METHOD.md; ARW assumed).

    Args:
        range_dps: Measurement range, ±°/s; the output saturates there.
        bias_repeatability_dph: Turn-on bias, 1σ, °/h (drawn once per run).
        bias_instability_dph: In-run bias stability, stationary 1σ of a first-order
            Gauss–Markov process, °/h.
        bias_correlation_time_s: Correlation time of that process, s (assumed).
        scale_factor_error_ppm: Scale-factor error, 1σ, ppm (drawn once per run).
        angle_random_walk_deg_rt_h: White rate noise (angle random walk), °/√h (assumed).
        g_sensitivity_dph_per_g: 1σ of its bias's sensitivity to the lateral load, °/h per
            g, drawn per unit (0: none; :mod:`rollsf_ros.models.g_sensitivity`).
    """

    range_dps: float = 300.0
    bias_repeatability_dph: float = 10.0
    bias_instability_dph: float = 7.0
    bias_correlation_time_s: float = 100.0
    scale_factor_error_ppm: float = 280.0
    angle_random_walk_deg_rt_h: float = 0.15
    g_sensitivity_dph_per_g: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        check_range('range_dps', self.range_dps, 0.0, lo_open=True)
        check_range('bias_repeatability_dph', self.bias_repeatability_dph, 0.0)
        check_range('bias_instability_dph', self.bias_instability_dph, 0.0)
        check_range('bias_correlation_time_s', self.bias_correlation_time_s, 0.0, lo_open=True)
        check_range('scale_factor_error_ppm', self.scale_factor_error_ppm, 0.0, 1e5)
        check_range('angle_random_walk_deg_rt_h', self.angle_random_walk_deg_rt_h, 0.0)
        check_range('g_sensitivity_dph_per_g', self.g_sensitivity_dph_per_g, 0.0)

    @property
    def range(self) -> float:
        """Measurement range, rad/s."""
        return self.range_dps * DEG

    @property
    def noise_density(self) -> float:
        """White rate noise density, rad/s/√Hz (= ARW in rad/√s)."""
        return self.angle_random_walk_deg_rt_h * DEG / 60.0

    @property
    def rest_gyro(self) -> RestGyro:
        """Its bias figures in SI, as the calibration at rest takes them."""
        return RestGyro(repeatability=self.bias_repeatability_dph * DEG_PER_HOUR,
                        instability=self.bias_instability_dph * DEG_PER_HOUR,
                        correlation_time_s=self.bias_correlation_time_s,
                        noise_density=self.noise_density)


def board_reading(
    measured: FloatArray,
    limit: float,
    *,
    bias: float | None = None,
    sf_error: float | None = None,
) -> FloatArray:
    """The MEMS reading as the board reports it: less its bias b̂, divided by 1 + ŝ_g.

    A full-scale reading stays full scale (the corrector's saturation test reads it); a
    corrected one is clipped to the range.

    Args:
        measured: The gyro's interval-average readings, rad/s (clipped at ±limit).
        limit: The gyro's range, rad/s.
        bias: The pre-launch bias estimate b̂, rad/s (None: not calibrated,
            :mod:`rollsf_ros.models.bias_calibration`).
        sf_error: The ground-calibrated SF error ŝ_g (None: not calibrated,
            :mod:`rollsf_ros.models.ground_calibration`).

    Returns:
        The reported readings, rad/s.
    """
    meas = measured
    if bias is not None:
        unbiased = np.clip(meas - bias, -limit, limit)
        meas = np.where(np.abs(meas) >= limit, meas, unbiased)
    if sf_error is not None:
        calibrated = np.clip(meas / (1.0 + sf_error), -limit, limit)
        meas = np.where(np.abs(meas) >= limit, meas, calibrated)
    return meas
