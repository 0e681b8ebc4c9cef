"""A lane's corrector and integrator of their node parameters: aligner, estimator, strapdown.

sf_corrector and sins_integrator build their models here, and so does the offline chain
(:mod:`rollsf_ros.flight.offline`), so a lane computes the same numbers in the graph and
on arrays. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rollsf_ros.estimation.alignment import GsAligner
from rollsf_ros.estimation.estimators import PaperEstimator
from rollsf_ros.estimation.filter_config import RollFilterConfig
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.strapdown import NavState, Strapdown
from rollsf_ros.models.units import DEG
from rollsf_ros.params import AIDED_METHODS, BIAS_METHODS, correction_period

__all__ = [
    'ALIGNER_PARAMETERS',
    'FILTER_SENSOR_FIGURES',
    'KALMAN_METHODS',
    'filter_config',
    'gravity_model',
    'load_estimator_kernels',
    'make_aligner',
    'make_estimator',
    'make_strapdown',
    'nav_state',
]


def gravity_model(params: dict[str, Any]) -> GravityModel:
    """The gravity model named by `gravity_model` / `latitude_deg`."""
    return GravityModel(model=params['gravity_model'], latitude_deg=params['latitude_deg'])


def nav_state(sins: dict[str, Any]) -> NavState:
    """The initial state of sins_integrator's parameters."""
    return NavState(t=sins['initial_time'], quat_nb=np.asarray(sins['initial_attitude'], float),
                    vel_n=np.asarray(sins['initial_velocity'], float),
                    pos_n=np.asarray(sins['initial_position'], float),
                    roll_unwrapped=sins['initial_roll'])


def make_strapdown(sins: dict[str, Any], dt: float) -> Strapdown:
    """The strapdown of sins_integrator's parameters."""
    return Strapdown(nav_state(sins), dt, gravity=gravity_model(sins), coning=sins['coning'],
                     sculling=sins['sculling'])


KALMAN_METHODS = BIAS_METHODS
"""sf_corrector methods of the per-sample Kalman filter (:mod:`rollsf_ros.estimation.filters`);
'kalman_aided' (`AIDED_METHODS`) also resets the lane's roll angle."""


FILTER_SENSOR_FIGURES = (
    'sf_error_ppm',
    'bias_dph',
    'bias_instability_dph',
    'angle_random_walk_deg_rt_h',
    'gimbal_bias_dph',
    'gimbal_bias_instability_dph',
    'gimbal_angle_random_walk_deg_rt_h',
    'gimbal_bias_margin',
    'gimbal_sf_error_ppm',
    'gimbal_bias_calibration_dph',
    'launch_bias_shift_dph',
    'initial_roll_sigma_deg',
    'encoder_error_arcmin',
    'nis_gate',
)
"""sf_corrector parameters that are RollFilterConfig fields of the same name: what the
filter assumes of the sensors (datasheet defaults), apart from what the simulators draw."""


def filter_config(corrector: dict[str, Any]) -> RollFilterConfig:
    """The Kalman filter of sf_corrector's parameters (its own sensor figures, not the sims').

    An aided lane corrects at `aiding_period_s` (:func:`correction_period`), its roll steps
    after the first limited to `max_roll_step_deg`.
    """
    aided = corrector['method'] in AIDED_METHODS
    figures = {k: corrector[k] for k in FILTER_SENSOR_FIGURES if k in corrector}
    return RollFilterConfig(**figures,
                            period_s=correction_period(corrector),
                            encoder_cpr=corrector['encoder_cpr'],
                            encoder_harmonics=corrector['encoder_harmonics'],
                            gimbal_gyro_range_dps=corrector['gimbal_gyro_range_dps'],
                            aid_roll=aided,
                            max_roll_step_deg=corrector['max_roll_step_deg'] if aided
                            else math.inf,
                            time_offset_sigma_s=corrector['gimbal_time_offset_sigma_s'],
                            clock_drift_sigma_ppm=corrector['gimbal_clock_drift_sigma_ppm'],
                            stamp_jitter_s=corrector['gimbal_stamp_jitter_s'])


def make_aligner(corrector: dict[str, Any]) -> GsAligner:
    """The GS reference on the IMU's stamps, of sf_corrector's parameters."""
    return GsAligner(time_offset_s=corrector['gimbal_time_offset_s'],
                     max_gap_s=corrector['max_gap_s'], timeout_s=corrector['input_timeout_s'],
                     gyro_range=corrector['gimbal_gyro_range_dps'] * DEG,
                     encoder_fit_window_s=corrector['encoder_fit_window_s'],
                     sample_kind=corrector['imu_sample_kind'])


def make_estimator(corrector: dict[str, Any], dt: float) -> PaperEstimator | KalmanRollEstimator:
    """The estimator of sf_corrector's parameters (its `method`)."""
    if corrector['method'] in KALMAN_METHODS:
        return KalmanRollEstimator(filter_config(corrector), dt=dt)
    return PaperEstimator(corrector['period_s'], corrector['method'], dt=dt,
                          residual_rate_limit=corrector['gimbal_gyro_range_dps'] * DEG)


def load_estimator_kernels(corrector: dict[str, Any], dt: float = 1e-3) -> None:
    """Run a throwaway estimator of sf_corrector's parameters on a few still samples.

    Loading its compiled kernels from numba's cache takes 0.3 s on an idle 2-core machine
    and more under load: done before the flight, it does not hold back the first K.
    """
    try:
        estimator = make_estimator(corrector, dt)
    except ValueError:
        return  # the flight's own estimator says what is wrong, with the flight's dt
    n = 4
    still = np.zeros(n)
    clear = np.zeros(n, dtype=np.bool_)
    for _ in estimator.update(np.arange(n) * dt, still, still, still, clear, None, gaps=clear):
        pass


ALIGNER_PARAMETERS = ('gimbal_time_offset_s', 'max_gap_s', 'input_timeout_s',
                      'gimbal_gyro_range_dps', 'encoder_fit_window_s', 'imu_sample_kind')
"""The sf_corrector parameters :func:`make_aligner` reads: lanes equal in these see the
same aligned samples."""
