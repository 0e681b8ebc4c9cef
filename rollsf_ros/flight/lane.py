"""A lane's corrector and integrator of their node parameters: aligner, estimator, strapdown.

sf_corrector and sins_integrator build their models here, and so does the offline chain
(:mod:`rollsf_ros.flight.offline`), so a lane computes the same numbers in the graph and
on arrays. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.estimation.alignment import AlignedSamples, GsAligner
from rollsf_ros.estimation.estimators import Method, PaperEstimator, RollScaleEstimator
from rollsf_ros.estimation.filter_config import RollFilterConfig
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.strapdown import NavState, Strapdown
from rollsf_ros.models.units import DEG
from rollsf_ros.node_params import BIAS_METHODS, SfCorrectorParams, SinsIntegratorParams

if TYPE_CHECKING:
    from collections import deque

    from rollsf_ros.estimation.estimators import IntervalEstimate

__all__ = [
    'KALMAN_METHODS',
    'aligner_key',
    'feed_estimator',
    'filter_config',
    'gravity_model',
    'load_estimator_kernels',
    'make_aligner',
    'make_estimator',
    'make_strapdown',
    'maps_gimbal_stamps',
    'nav_state',
]


def gravity_model(params: SinsIntegratorParams) -> GravityModel:
    """The gravity model named by `gravity_model` / `latitude_deg`."""
    return GravityModel(model=params.gravity_model, latitude_deg=params.latitude_deg)


def nav_state(sins: SinsIntegratorParams) -> NavState:
    """The initial state of sins_integrator's parameters."""
    return NavState(t=sins.initial_time, quat_nb=np.asarray(sins.initial_attitude, float),
                    vel_n=np.asarray(sins.initial_velocity, float),
                    pos_n=np.asarray(sins.initial_position, float),
                    roll_unwrapped=sins.initial_roll)


def make_strapdown(sins: SinsIntegratorParams, dt: float) -> Strapdown:
    """The strapdown of sins_integrator's parameters."""
    return Strapdown(nav_state(sins), dt, gravity=gravity_model(sins), coning=sins.coning,
                     sculling=sins.sculling)


KALMAN_METHODS = BIAS_METHODS
"""sf_corrector methods of the per-sample Kalman filter (:mod:`rollsf_ros.estimation.filters`);
'kalman_aided' (`AIDED_METHODS`) also resets the lane's roll angle."""


def filter_config(corrector: SfCorrectorParams) -> RollFilterConfig:
    """The Kalman filter of sf_corrector's parameters (its own sensor figures, not the sims').

    The filter's sensor figures are the sf_corrector parameters of the same name: what it
    assumes of the sensors (datasheet defaults), apart from what the simulators draw. It
    corrects at the corrector's period (an aided lane's `aiding_period_s`), an aided lane's
    roll steps after the first limited to `max_roll_step_deg`.
    """
    c = corrector
    return RollFilterConfig(
        sf_error_ppm=c.sf_error_ppm, bias_dph=c.bias_dph,
        bias_instability_dph=c.bias_instability_dph,
        angle_random_walk_deg_rt_h=c.angle_random_walk_deg_rt_h,
        gimbal_bias_dph=c.gimbal_bias_dph,
        gimbal_bias_instability_dph=c.gimbal_bias_instability_dph,
        gimbal_angle_random_walk_deg_rt_h=c.gimbal_angle_random_walk_deg_rt_h,
        gimbal_bias_margin=c.gimbal_bias_margin, gimbal_sf_error_ppm=c.gimbal_sf_error_ppm,
        gimbal_bias_calibration_dph=c.gimbal_bias_calibration_dph,
        launch_bias_shift_dph=c.launch_bias_shift_dph,
        initial_roll_sigma_deg=c.initial_roll_sigma_deg,
        encoder_error_arcmin=c.encoder_error_arcmin, nis_gate=c.nis_gate,
        period_s=c.correction_period_s, encoder_cpr=c.encoder_cpr,
        encoder_harmonics=c.encoder_harmonics, gimbal_gyro_range_dps=c.gimbal_gyro_range_dps,
        aid_roll=c.aided, max_roll_step_deg=c.max_roll_step_deg if c.aided else math.inf,
        time_offset_sigma_s=c.gimbal_time_offset_sigma_s,
        clock_drift_sigma_ppm=c.gimbal_clock_drift_sigma_ppm,
        stamp_jitter_s=c.gimbal_stamp_jitter_s)


def make_aligner(corrector: SfCorrectorParams) -> GsAligner:
    """The GS reference on the IMU's stamps, of sf_corrector's parameters."""
    return GsAligner(time_offset_s=corrector.gimbal_time_offset_s,
                     max_gap_s=corrector.max_gap_s, timeout_s=corrector.input_timeout_s,
                     gyro_range=corrector.gimbal_gyro_range_dps * DEG,
                     encoder_fit_window_s=corrector.encoder_fit_window_s,
                     sample_kind=corrector.imu_sample_kind)


def make_estimator(corrector: SfCorrectorParams, dt: float) -> RollScaleEstimator:
    """The estimator of sf_corrector's parameters (its `method`).

    Raises:
        ValueError: The period too short for the sample interval ``dt``, or a parameter
            the estimator rejects.
    """
    if corrector.method in KALMAN_METHODS:
        return KalmanRollEstimator(filter_config(corrector), dt=dt)
    method: Method = 'paper_exact' if corrector.method == 'paper_exact' else 'paper'
    return PaperEstimator(corrector.correction_period_s, method, dt=dt,
                          residual_rate_limit=corrector.gimbal_gyro_range_dps * DEG)


def load_estimator_kernels(corrector: SfCorrectorParams, dt: float = 1e-3) -> None:
    """Run a throwaway estimator of sf_corrector's parameters on a few still samples.

    Loading its compiled kernels from numba's cache takes 0.3 s on an idle 2-core machine
    and more under load: done before the flight, it does not hold back the first K.
    """
    try:
        estimator = make_estimator(corrector, dt)
    except ValueError:
        return  # the flight's own estimator says what is wrong, with the flight's dt
    n, still = 4, np.zeros(4)
    estimator.update(AlignedSamples(stamp_ns=np.arange(n, dtype=np.int64) * round(dt * 1e9),
                                    roll_rate=still, residual_rate=still, encoder_angle=still,
                                    flags=np.zeros(n, dtype=np.int64)), 0)


def feed_estimator(estimator: RollScaleEstimator, samples: AlignedSamples, t0_ns: int,
                   drifts: deque[tuple[int, float, float]]) -> list[IntervalEstimate]:
    """Aligned samples into a lane's estimator, the clock-drift measurements due among them.

    Each measurement (receive time ns, drift, variance; a Kalman lane's, in order) is
    applied before the first sample stamped at or after the receive time it was made at,
    and taken off ``drifts``; those due after the last sample stay for the next call, so
    batches of any size apply them at the same samples.

    Args:
        estimator: The lane's estimator.
        samples: The streams aligned on the IMU's stamps.
        t0_ns: The stamp the estimator's times count from.
        drifts: The pending measurements (empty for a lane that measures no clock).

    Returns:
        The intervals the samples close, in order.
    """
    if not drifts:
        return estimator.update(samples, t0_ns)
    estimates: list[IntervalEstimate] = []
    start, n = 0, len(samples)
    while True:
        stop = n
        if drifts:
            stop = max(start, int(np.searchsorted(samples.stamp_ns, drifts[0][0], side='left')))
        if stop > start:
            estimates += estimator.update(samples.rows(start, stop), t0_ns)
            start = stop
        if not drifts or stop >= n:
            return estimates
        _, drift, variance = drifts.popleft()
        if isinstance(estimator, KalmanRollEstimator):
            estimator.measure_clock_drift(drift, variance)


def aligner_key(corrector: SfCorrectorParams) -> tuple[float | str | bool, ...]:
    """What the aligned samples depend on: what :func:`make_aligner` reads, and the stamp map.

    The stamp map: whether the gimbal stamps are mapped through the measured clocks first
    (:func:`maps_gimbal_stamps`). Lanes equal in these see the same aligned samples.
    """
    c = corrector
    return (c.gimbal_time_offset_s, c.max_gap_s, c.input_timeout_s, c.gimbal_gyro_range_dps,
            c.encoder_fit_window_s, c.imu_sample_kind, maps_gimbal_stamps(c))


def maps_gimbal_stamps(corrector: SfCorrectorParams) -> bool:
    """Whether a lane maps the gimbal stamps through the measured clocks (the paper's lanes).

    A Kalman lane takes the clocks as measurements of its drift state instead
    (:func:`feed_estimator`).
    """
    return corrector.gimbal_clock == 'measured' and corrector.method not in KALMAN_METHODS
