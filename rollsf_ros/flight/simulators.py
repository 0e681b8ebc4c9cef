"""The simulators' models of their node parameters: the flight, the IMU, the gimbal, the streams.

imu_simulator and gimbal_simulator build their models here, and so does the offline chain
(:mod:`rollsf_ros.flight.offline`), from the same parameter records
(`rollsf_ros.node_params`): a node and a batch run of one configuration simulate the same flight
with the same random draws. Nothing here imports rclpy.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.encoder import EncoderConfig
from rollsf_ros.models.g_sensitivity import rate_per_specific_force
from rollsf_ros.models.gimbal import Gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.gimbal_sensors import GimbalSensors
from rollsf_ros.models.platform_gyro import MemsGyroConfig
from rollsf_ros.models.profiles import FlightProfile
from rollsf_ros.models.timing import Schedule, StreamClock, StreamTiming
from rollsf_ros.models.units import DEG_PER_HOUR
from rollsf_ros.params import TRANSPORT_PARAMETERS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.node_params import GimbalSimulatorParams, ImuSimulatorParams

__all__ = [
    'GIMBAL_LINK',
    'IMU_LINK',
    'flight_profile',
    'gimbal_config',
    'gimbal_timing',
    'imu_clock',
    'imu_config',
    'imu_schedule',
    'imu_timing',
    'link_parameters',
    'make_gimbal',
    'make_gimbal_sensors',
    'transport',
]


def flight_profile(imu: ImuSimulatorParams) -> FlightProfile:
    """The flight profile of imu_simulator's parameters."""
    profile = imu.profile
    return FlightProfile(
        profile=profile,
        rate_hz=imu.rate_hz,
        duration_s=imu.duration_s,
        spin_rate_dps=imu.spin_rate_dps,
        spin_rate_end_dps=imu.spin_rate_end_dps if profile == 'spin_decay' else None,
        spin_ramp=imu.spin_ramp,
        spin_hold_s=imu.spin_hold_s,
        heading_deg=imu.heading_deg,
        speed_mps=imu.speed_mps,
        launch_speed_mps=imu.speed_mps,
        elevation_deg=imu.elevation_deg,
        maneuver_g=imu.maneuver_g,
        maneuver_start_s=imu.maneuver_start_s,
        maneuver_duration_s=imu.maneuver_duration_s,
        maneuver_period_s=imu.maneuver_period_s,
        cone_half_angle_deg=imu.cone_half_angle_deg,
        cone_rate_hz=imu.cone_rate_hz,
        gravity_model=imu.gravity_model,
        latitude_deg=imu.latitude_deg,
    )


def imu_config(imu: ImuSimulatorParams) -> imu_model.ImuConfig:
    """The IMU of imu_simulator's parameters (`perfect`: no error but the roll-gyro SF).

    ``gyro_noise_scale`` scales the siimu02 gyros' turn-on bias, bias instability and ARW:
    a sensor worse (or better) than the datasheet the filter assumes.
    """
    if imu.imu_model == 'siimu02':
        config = imu_model.siimu02(imu.rate_hz,
                                   roll_gyro_sf_error_ppm=imu.roll_gyro_sf_error_ppm)
        config = replace(config, gyro_g_sensitivity=rate_per_specific_force(
            imu.gyro_g_sensitivity_dph_per_g))
        scale = imu.gyro_noise_scale
        if scale == 1.0:
            return config
        g = config.gyro

        def scaled(v: tuple[float, float, float]) -> tuple[float, float, float]:
            return (scale * v[0], scale * v[1], scale * v[2])

        gyro = replace(g, turn_on_bias_sigma=scaled(g.turn_on_bias_sigma),
                       bias_instability_sigma=scaled(g.bias_instability_sigma),
                       random_walk=scaled(g.random_walk))
        return replace(config, gyro=gyro)
    return imu_model.perfect(imu.rate_hz).with_roll_gyro_sf_error_ppm(
        imu.roll_gyro_sf_error_ppm)


def gimbal_config(gimbal: GimbalSimulatorParams) -> GimbalConfig:
    """The gimbal of gimbal_simulator's parameters.

    ``gyro_noise_scale`` scales the platform gyro's bias repeatability, bias instability and
    ARW against the GYPRO4300 datasheet.
    """
    scale = gimbal.gyro_noise_scale
    d = MemsGyroConfig()
    return GimbalConfig(
        friction_scale=gimbal.friction_scale,
        rate_modulation_dps=gimbal.rate_modulation_dps,
        rate_modulation_period_s=gimbal.rate_modulation_period_s,
        ground_calibration_s=gimbal.ground_calibration_s,
        prelaunch_s=gimbal.prelaunch_s,
        launcher_earth_rate=gimbal.launcher_earth_rate_dph * DEG_PER_HOUR,
        launch_bias_shift_dph=gimbal.launch_bias_shift_dph,
        mems=MemsGyroConfig(bias_repeatability_dph=scale * d.bias_repeatability_dph,
                            bias_instability_dph=scale * d.bias_instability_dph,
                            scale_factor_error_ppm=gimbal.gyro_sf_error_ppm,
                            angle_random_walk_deg_rt_h=scale * d.angle_random_walk_deg_rt_h,
                            g_sensitivity_dph_per_g=gimbal.g_sensitivity_dph_per_g),
        encoder=EncoderConfig(encoder_cpr=gimbal.encoder_cpr,
                              encoder_error_arcmin=gimbal.encoder_error_arcmin),
    )


def transport(board: ImuSimulatorParams | GimbalSimulatorParams) -> dict[str, float]:
    """A board's link to the host of its simulator's parameters (:class:`StreamTiming`'s)."""
    return {name: getattr(board, name) for name in TRANSPORT_PARAMETERS}


IMU_LINK = ('seed', 'drop_fraction', 'burst_start_s', 'burst_duration_s', *TRANSPORT_PARAMETERS)
"""imu_simulator's parameters of its /imu/data stream (host_link's `imu.<name>`)."""
GIMBAL_LINK = ('seed', 'encoder_rate_hz', 'gyro_rate_hz', 'stamp_latency_s', 'stamp_jitter_s',
               'clock_drift_ppm', 'drop_fraction', 'burst_start_s', 'burst_duration_s',
               *TRANSPORT_PARAMETERS)
"""gimbal_simulator's parameters of its two streams (host_link's `gimbal.<name>`)."""


def link_parameters(imu: ImuSimulatorParams, gimbal: GimbalSimulatorParams) -> dict[str, Any]:
    """The host_link's parameters, of the two simulators' (the same streams, the same seeds)."""
    return {**{f'imu.{n}': getattr(imu, n) for n in IMU_LINK},
            **{f'gimbal.{n}': getattr(gimbal, n) for n in GIMBAL_LINK}}


def imu_timing(imu: ImuSimulatorParams) -> StreamTiming:
    """The losses and link of /imu/data (its stamps are the time base: no latency, drift)."""
    return StreamTiming(drop_fraction=imu.drop_fraction, burst_start_s=imu.burst_start_s,
                        burst_duration_s=imu.burst_duration_s, **transport(imu))


def imu_clock(imu: ImuSimulatorParams) -> StreamClock:
    """The losses of /imu/data, drawn as the grid advances (any batches: the same)."""
    return StreamClock(imu_timing(imu), imu.seed, 0)


def imu_schedule(imu: ImuSimulatorParams, grid_ns: NDArray[np.int64]) -> Schedule:
    """Which IMU samples of the grid reach the graph."""
    return imu_clock(imu).take(grid_ns)


def gimbal_timing(gimbal: GimbalSimulatorParams, rate_hz: float) -> StreamTiming:
    """The timing of one of the gimbal board's streams (one latency, drift and burst)."""
    return StreamTiming(rate_hz=rate_hz, latency_s=gimbal.stamp_latency_s,
                        jitter_s=gimbal.stamp_jitter_s,
                        clock_drift_ppm=gimbal.clock_drift_ppm,
                        drop_fraction=gimbal.drop_fraction,
                        burst_start_s=gimbal.burst_start_s,
                        burst_duration_s=gimbal.burst_duration_s, **transport(gimbal))


def make_gimbal_sensors(gimbal: GimbalSimulatorParams, model: Gimbal, t0_ns: int) -> GimbalSensors:
    """The encoder and platform gyro of gimbal_simulator's parameters, on their own clocks."""
    seed = gimbal.seed
    return GimbalSensors(
        model.config.encoder, model.encoder_error_phases,
        StreamClock(gimbal_timing(gimbal, gimbal.encoder_rate_hz), seed, 1),
        StreamClock(gimbal_timing(gimbal, gimbal.gyro_rate_hz), seed, 2), t0_ns)


def make_gimbal(gimbal: GimbalSimulatorParams, dt: float, roll_rate: float,
                lateral_accel: float) -> Gimbal:
    """The gimbal stepper, settled on the first true sample."""
    return Gimbal(gimbal_config(gimbal), dt, np.random.default_rng(gimbal.seed), roll_rate,
                  initial_lateral_accel=lateral_accel)
