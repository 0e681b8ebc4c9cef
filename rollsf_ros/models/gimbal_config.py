"""The gimbal's configuration: mechanics, rate loop, calibrations, and its two sensors.

Theory and the default values' sources: docs/models.md, "The gimbal".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from rollsf_ros.models.checks import check_integer, check_range
from rollsf_ros.models.encoder import EncoderConfig
from rollsf_ros.models.ground_calibration import GROUND_PERIODS
from rollsf_ros.models.platform_gyro import MemsGyroConfig

__all__ = [
    'GimbalConfig',
]


@dataclass(frozen=True, kw_only=True)
class GimbalConfig:
    """Gimbal mechanics, loop and sensors; defaults are assumptions for a small GS.

    Args:
        platform_inertia: Platform moment of inertia about x, kg·m².
        viscous_friction: Viscous drag coefficient c_v on the relative rate, N·m·s/rad.
        coulomb_friction: Dry friction torque tau_c at 0 g lateral load, N·m.
        coulomb_g_gain: Relative growth of the dry friction per g of lateral load, 1/g.
        friction_scale: Multiplier of the whole friction (1.0 nominal).
        coulomb_smoothing_rate: Relative rate eps of the smooth sign tanh(rate/eps), rad/s.
        torque_limit: Motor torque limit, ±N·m.
        loop_bandwidth_hz: Open-loop crossover of the rate loop, Hz (sets Kp = J·2π·f).
        integral_zero_hz: Zero of the PI controller, Hz (sets Ki = Kp·2π·f).
        substeps: Integration sub-steps per IMU sample.
        rate_modulation_dps: Amplitude of a square-wave rate setpoint ±a the loop tracks,
            °/s (0: off, the loop nulls the platform rate). Where the motor cannot hold
            the platform, the low half leaves it at its dragged rate and the high half
            holds it at +a, so its rate no longer follows the body's (docs/aiding.md).
        rate_modulation_period_s: Period of that square wave, s.
        ground_calibration_s: Length of the pre-launch calibration of the MEMS SF error, s
            (0: none, the raw reading is reported). With the body at rest the loop swings
            the platform by ±``ground_swing_dps``; from launch on the board reports the
            reading divided by 1 + ŝ_g (docs/aiding.md).
        ground_swing_dps: Amplitude of that calibration's square-wave setpoint, °/s.
        ground_swing_period_s: Its period, s.
        prelaunch_s: Time at rest on the launcher before t0 over which the board calibrates
            its MEMS bias against the Earth rate, s (0: none; from launch on it reports the
            reading less b̂, :mod:`rollsf_ros.models.bias_calibration`).
        launcher_earth_rate: The Earth rate along the spin axis on the launcher, rad/s.
        launch_bias_shift_dph: 1σ of the MEMS bias's shift at launch, °/h (drawn).
        mems: The platform MEMS gyro.
        encoder: The encoder.
    """

    platform_inertia: float = 1.0e-5
    viscous_friction: float = 2.0e-5
    coulomb_friction: float = 1.0e-3
    coulomb_g_gain: float = 0.01
    friction_scale: float = 1.0
    coulomb_smoothing_rate: float = 0.05
    torque_limit: float = 5.0e-3
    loop_bandwidth_hz: float = 30.0
    integral_zero_hz: float = 7.5
    substeps: int = 10
    rate_modulation_dps: float = 0.0
    rate_modulation_period_s: float = 2.0
    ground_calibration_s: float = 0.0
    ground_swing_dps: float = 295.0
    ground_swing_period_s: float = 2.5
    prelaunch_s: float = 0.0
    launcher_earth_rate: float = 0.0
    launch_bias_shift_dph: float = 3.0
    mems: MemsGyroConfig = field(default_factory=MemsGyroConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        check_range('platform_inertia', self.platform_inertia, 0.0, lo_open=True)
        check_range('viscous_friction', self.viscous_friction, 0.0)
        check_range('coulomb_friction', self.coulomb_friction, 0.0)
        check_range('coulomb_g_gain', self.coulomb_g_gain, 0.0)
        check_range('friction_scale', self.friction_scale, 0.0)
        check_range('coulomb_smoothing_rate', self.coulomb_smoothing_rate, 0.0, lo_open=True)
        check_range('torque_limit', self.torque_limit, 0.0, lo_open=True)
        check_range('loop_bandwidth_hz', self.loop_bandwidth_hz, 0.0, lo_open=True)
        check_range('integral_zero_hz', self.integral_zero_hz, 0.0, lo_open=True)
        check_integer('substeps', self.substeps, 1)
        if not isinstance(self.mems, MemsGyroConfig):
            msg = f'mems must be a MemsGyroConfig, got {type(self.mems).__name__}'
            raise ValueError(msg)
        if not isinstance(self.encoder, EncoderConfig):
            msg = f'encoder must be an EncoderConfig, got {type(self.encoder).__name__}'
            raise ValueError(msg)
        check_range('rate_modulation_dps', self.rate_modulation_dps, 0.0)
        check_range('rate_modulation_period_s', self.rate_modulation_period_s, 0.0,
                    lo_open=True)
        check_range('ground_calibration_s', self.ground_calibration_s, 0.0)
        check_range('ground_swing_dps', self.ground_swing_dps, 0.0, lo_open=True)
        check_range('ground_swing_period_s', self.ground_swing_period_s, 0.0, lo_open=True)
        check_range('prelaunch_s', self.prelaunch_s, 0.0)
        check_range('launcher_earth_rate', self.launcher_earth_rate, -1e-4, 1e-4)
        check_range('launch_bias_shift_dph', self.launch_bias_shift_dph, 0.0)
        for name in ('rate_modulation_dps', 'ground_swing_dps'):
            if getattr(self, name) >= self.mems.range_dps:
                msg = (
                    f'{name} must be below the platform gyro range '
                    f'({self.mems.range_dps} °/s), got {getattr(self, name)}'
                )
                raise ValueError(msg)
        shortest = GROUND_PERIODS * self.ground_swing_period_s
        if 0.0 < self.ground_calibration_s < shortest:
            msg = (
                f'ground_calibration_s must be 0 (off) or at least {GROUND_PERIODS} swing '
                f'periods ({shortest:g} s), got {self.ground_calibration_s}'
            )
            raise ValueError(msg)

    @property
    def rate_gain(self) -> float:
        """Proportional gain Kp of the PI loop, N·m/(rad/s)."""
        return self.platform_inertia * 2.0 * math.pi * self.loop_bandwidth_hz

    @property
    def integral_gain(self) -> float:
        """Integral gain Ki of the PI loop, N·m/rad."""
        return self.rate_gain * 2.0 * math.pi * self.integral_zero_hz
