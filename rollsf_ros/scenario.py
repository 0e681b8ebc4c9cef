"""From node parameters to model objects, and the whole chain offline.

The nodes and the offline chain build their models here, from the same parameter
dictionaries (`rollsf_ros.params`), so a node and a batch run of the same configuration
simulate the same flight with the same random draws. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.estimators import PaperEstimator, correction_schedule
from rollsf_ros.models.filters import KalmanRollEstimator, RollFilterConfig
from rollsf_ros.models.gimbal import EncoderConfig, Gimbal, GimbalConfig, simulate_gimbal
from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.profiles import FlightProfile, Truth, make_truth
from rollsf_ros.models.rotation import quat_conjugate, quat_rotate
from rollsf_ros.models.strapdown import Navigation, NavState, Strapdown, integrate
from rollsf_ros.models.units import DEG
from rollsf_ros.params import AIDED_METHODS, BIAS_METHODS, ParameterError

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.models.estimators import IntervalEstimate
    from rollsf_ros.models.gimbal import GimbalOutput
    from rollsf_ros.models.imu import ImuMeasurement
    from rollsf_ros.params import RunConfig


def gravity_model(params: dict[str, Any]) -> GravityModel:
    """The gravity model named by `gravity_model` / `latitude_deg`."""
    return GravityModel(model=params['gravity_model'], latitude_deg=params['latitude_deg'])


def flight_profile(imu: dict[str, Any]) -> FlightProfile:
    """The flight profile of imu_simulator's parameters."""
    profile = imu['profile']
    return FlightProfile(
        profile=profile,
        rate_hz=imu['rate_hz'],
        duration_s=imu['duration_s'],
        spin_rate_dps=imu['spin_rate_dps'],
        spin_rate_end_dps=imu['spin_rate_end_dps'] if profile == 'spin_decay' else None,
        heading_deg=imu['heading_deg'],
        speed_mps=imu['speed_mps'],
        launch_speed_mps=imu['speed_mps'],
        elevation_deg=imu['elevation_deg'],
        maneuver_g=imu['maneuver_g'],
        maneuver_start_s=imu['maneuver_start_s'],
        maneuver_duration_s=imu['maneuver_duration_s'],
        maneuver_period_s=imu['maneuver_period_s'],
        cone_half_angle_deg=imu['cone_half_angle_deg'],
        cone_rate_hz=imu['cone_rate_hz'],
        gravity_model=imu['gravity_model'],
        latitude_deg=imu['latitude_deg'],
    )


def imu_config(imu: dict[str, Any]) -> imu_model.ImuConfig:
    """The IMU of imu_simulator's parameters (`perfect`: no error but the roll-gyro SF)."""
    if imu['imu_model'] == 'siimu02':
        return imu_model.siimu02(imu['rate_hz'],
                                 roll_gyro_sf_error_ppm=imu['roll_gyro_sf_error_ppm'])
    return imu_model.perfect(imu['rate_hz']).with_roll_gyro_sf_error_ppm(
        imu['roll_gyro_sf_error_ppm'])


@dataclass(frozen=True)
class Vehicle:
    """A simulated flight: truth and what the IMU measured.

    Attributes:
        truth: The truth at the IMU sample times.
        measured: The IMU's measured increments.
        imu: The IMU model (drawn errors for reports).
        velocity_body: Truth velocity in the body frame (Odometry twist), (N+1, 3).
    """

    truth: Truth
    measured: ImuMeasurement
    imu: imu_model.ImuModel
    velocity_body: NDArray[np.float64]


def simulate_vehicle(imu: dict[str, Any]) -> Vehicle:
    """Truth and IMU measurement of a whole flight, from imu_simulator's parameters.

    Raises:
        ValueError: A parameter the models reject (named in the message), or an IMU range
            that cannot hold the flight.
    """
    truth = make_truth(flight_profile(imu))
    config = imu_config(imu)
    try:
        config.check_truth(truth.delta_theta, truth.delta_v, truth.dt)
    except ValueError as err:
        msg = (f'the {imu["imu_model"]} IMU cannot measure this flight (spin_rate_dps '
               f'{imu["spin_rate_dps"]}): {err}; lower spin_rate_dps or choose another imu_model')
        raise ValueError(msg) from err
    model = imu_model.ImuModel(config, np.random.default_rng(imu['seed']), truth.dt)
    measured = model.measure(truth.delta_theta, truth.delta_v)
    return Vehicle(truth=truth, measured=measured, imu=model,
                   velocity_body=quat_rotate(quat_conjugate(truth.quat_nb), truth.vel_n))


def initial_state_parameters(imu: dict[str, Any]) -> dict[str, Any]:
    """The integrators' initial state (the truth at t0: a perfect transfer alignment).

    Raises:
        ParameterError: imu_simulator's parameters make no valid flight (named in the
            message).
    """
    rate = imu['rate_hz']
    try:
        profile = flight_profile(imu)
    except ValueError as err:
        msg = f'imu_simulator: {err}'
        raise ParameterError(msg) from err
    truth = make_truth(replace(profile, duration_s=2.0 / rate))
    return {
        'initial_attitude': [float(v) for v in truth.quat_nb[0]],
        'initial_velocity': [float(v) for v in truth.vel_n[0]],
        'initial_position': [float(v) for v in truth.pos_n[0]],
        'initial_roll': float(truth.roll[0]),
        'initial_time': float(truth.t[0]),
    }


def gimbal_config(gimbal: dict[str, Any]) -> GimbalConfig:
    """The gimbal of gimbal_simulator's parameters."""
    return GimbalConfig(
        friction_scale=gimbal['friction_scale'],
        encoder=EncoderConfig(encoder_cpr=gimbal['encoder_cpr'],
                              encoder_error_arcmin=gimbal['encoder_error_arcmin']),
    )


def make_gimbal(gimbal: dict[str, Any], dt: float, roll_rate: float,
                lateral_accel: float) -> Gimbal:
    """The gimbal stepper, settled on the first true sample."""
    return Gimbal(gimbal_config(gimbal), dt, np.random.default_rng(gimbal['seed']), roll_rate,
                  initial_lateral_accel=lateral_accel)


GIMBAL_STEP_LIMIT = 0.25
"""Largest Kp/J·h at which the gimbal's explicit rate-loop sub-step is stable: the bound
:class:`rollsf_ros.models.gimbal.Gimbal` enforces (test/test_params.py ties the two)."""


def lowest_imu_rate_hz(gimbal: dict[str, Any]) -> float:
    """The lowest IMU rate the gimbal model can run at, Hz.

    The gimbal steps its rate loop in `substeps` sub-steps of the IMU sample interval (its
    loop is tied to the IMU's clock), so a slow IMU makes the sub-step too long for the
    loop's bandwidth: 75.4 Hz for the nominal 30 Hz loop and 10 sub-steps.
    """
    config = gimbal_config(gimbal)
    return config.rate_gain / config.platform_inertia / (GIMBAL_STEP_LIMIT * config.substeps)


def check_flight(config: RunConfig) -> None:
    """Cross-parameter checks of a live run, before any node is built or anything written.

    Each parameter has its own range (`rollsf_ros.params`); these are the limits that come
    from two parameters together, which a node would otherwise hit mid-flight.

    Raises:
        ParameterError: One line naming the parameters and the fix.
    """
    rate = config.get('imu_simulator', 'rate_hz')
    lowest = math.ceil(lowest_imu_rate_hz(config.nodes['gimbal_simulator']) * 10.0) / 10.0
    if rate < lowest:
        msg = (
            f'imu_simulator.rate_hz = {rate} Hz is below {lowest} Hz, the lowest the gimbal '
            'model runs at (its rate loop steps at the IMU sample interval); '
            f'set imu_simulator.rate_hz to {lowest} or more'
        )
        raise ParameterError(msg)


def period_warning(config: RunConfig, duration_s: float) -> str | None:
    """A one-line warning when no correction interval can close in a flight, else None.

    Args:
        config: The run configuration (its lanes and sf_corrector.period_s).
        duration_s: The flight's length, s.
    """
    period = config.get('sf_corrector', 'period_s')
    corrected = [lane for lane in config.lanes if lane != 'raw']
    if not corrected or period <= duration_s:
        return None
    return (
        f'sf_corrector.period_s = {period} s is longer than the {duration_s:g} s flight: '
        f'no correction interval closes and the {", ".join(corrected)} lane(s) stay '
        'uncorrected; lower sf_corrector.period_s or fly longer'
    )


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
"""sf_corrector methods of the per-sample Kalman filter (:mod:`rollsf_ros.models.filters`);
'kalman_aided' (`AIDED_METHODS`) also resets the lane's roll angle."""


def filter_config(corrector: dict[str, Any]) -> RollFilterConfig:
    """The Kalman filter of sf_corrector's parameters (sensor figures: the paper's hardware)."""
    return RollFilterConfig(period_s=corrector['period_s'], encoder_cpr=corrector['encoder_cpr'],
                            encoder_harmonics=corrector['encoder_harmonics'],
                            gimbal_gyro_range_dps=corrector['gimbal_gyro_range_dps'],
                            aid_roll=corrector['method'] in AIDED_METHODS)


def make_estimator(corrector: dict[str, Any], dt: float) -> PaperEstimator | KalmanRollEstimator:
    """The estimator of sf_corrector's parameters (its `method`)."""
    if corrector['method'] in KALMAN_METHODS:
        return KalmanRollEstimator(filter_config(corrector), dt=dt)
    return PaperEstimator(corrector['period_s'], corrector['method'], dt=dt,
                          residual_rate_limit=corrector['gimbal_gyro_range_dps'] * DEG)


def lane_schedules(t: NDArray[np.float64], estimates: list[IntervalEstimate]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[tuple[int, float]]]:
    """Per sample K and bias, and the roll aids (index of the first sample after, angle).

    The sins_integrator's rule: an interval's K and bias apply to the samples after its
    t_end up to the next interval's; its roll correction is applied after its t_end sample,
    i.e. before the first later sample.
    """
    k = correction_schedule(t, estimates)
    ends = np.array([e.t_end for e in estimates], dtype=np.float64)
    biases = np.concatenate(([0.0], [e.bias for e in estimates]))
    bias = biases[np.searchsorted(ends, t, side='left')]
    aids = [(int(np.searchsorted(t, e.t_end, side='right')), e.roll_correction)
            for e in estimates if e.roll_correction != 0.0]
    return k, bias, [(i, r) for i, r in aids if i < len(t)]


def integrate_lane(initial: NavState, delta_theta: NDArray[np.float64],
                   delta_v: NDArray[np.float64], dt: float, sins: dict[str, Any],
                   k: NDArray[np.float64], bias: NDArray[np.float64],
                   aids: list[tuple[int, float]]) -> Navigation:
    """A lane's strapdown over a whole record, with its K, bias and roll aids.

    One `Strapdown` stepped between the aids (what the sins_integrator node does), so an
    aided lane runs the node's code; without aids it is `integrate`.
    """
    gravity = gravity_model(sins)
    if not aids:
        return integrate(initial, delta_theta, delta_v, dt, gravity=gravity,
                         coning=sins['coning'], sculling=sins['sculling'], roll_scale=k,
                         roll_bias=bias)
    sd = Strapdown(initial, dt, gravity=gravity, coning=sins['coning'],
                   sculling=sins['sculling'])
    n1 = delta_theta.shape[0]
    q, v, p, roll = np.empty((n1, 4)), np.empty((n1, 3)), np.empty((n1, 3)), np.empty(n1)
    first = sd.state
    q[0], v[0], p[0], roll[0] = first.quat_nb, first.vel_n, first.pos_n, first.roll_unwrapped
    start = 1
    for stop, angle in [*aids, (n1, 0.0)]:
        if stop > start:
            nav = sd.step(delta_theta[start:stop], delta_v[start:stop],
                          roll_scale=k[start:stop], roll_bias=bias[start:stop])
            q[start:stop], v[start:stop], p[start:stop] = nav.quat_nb, nav.vel_n, nav.pos_n
            roll[start:stop] = nav.roll
            start = stop
        if angle != 0.0:
            sd.aid_roll(angle)
    t = first.t + np.arange(n1, dtype=np.float64) * dt
    return Navigation(t=t, quat_nb=q, vel_n=v, pos_n=p, roll=roll)


@dataclass(frozen=True)
class Lane:
    """One lane of an offline run.

    Attributes:
        name: Lane (method) name.
        estimates: Its intervals.
        correction: K per sample.
        navigation: Its strapdown solution.
        bias: Roll-gyro bias subtracted per sample (after K), rad/s.
        aids: Roll corrections applied: (index of the first sample after, angle rad).
    """

    name: str
    estimates: list[IntervalEstimate]
    correction: NDArray[np.float64]
    navigation: Navigation
    bias: NDArray[np.float64]
    aids: list[tuple[int, float]]


@dataclass(frozen=True)
class OfflineRun:
    """The whole chain run offline on arrays: what the graph computes, without ROS."""

    vehicle: Vehicle
    gimbal: GimbalOutput
    lanes: dict[str, Lane]


def simulate_offline(config: RunConfig) -> OfflineRun:
    """Truth → IMU → gimbal → estimator → strapdown, per lane, on whole arrays.

    Args:
        config: The run configuration (the same one `rollsf run` uses).

    Returns:
        Every lane's estimates, K schedule and navigation solution.
    """
    imu = config.nodes['imu_simulator']
    vehicle = simulate_vehicle(imu)
    truth = vehicle.truth
    gim = config.nodes['gimbal_simulator']
    lateral = np.hypot(truth.specific_force_b[:, 1], truth.specific_force_b[:, 2])
    gimbal = simulate_gimbal(truth.omega_b[:, 0], lateral, truth.dt, gimbal_config(gim),
                             np.random.default_rng(gim['seed']))
    sins = {**config.nodes['sins_integrator'], **initial_state_parameters(imu)}
    corrector = config.nodes['sf_corrector']
    rate_x = vehicle.measured.delta_theta[:, 0] / truth.dt
    lanes: dict[str, Lane] = {}
    for name in config.lanes:
        estimates: list[IntervalEstimate] = []
        if name != 'raw':
            # The node's estimator on the whole record (the node feeds it in batches: the
            # same estimates); saturation from the platform-gyro range, as in the node.
            estimator = make_estimator({**corrector, 'method': name}, truth.dt)
            estimates = estimator.update(truth.t, rate_x, gimbal.residual_rate,
                                         gimbal.encoder_angle)
        k, bias, aids = lane_schedules(truth.t, estimates)
        nav = integrate_lane(nav_state(sins), vehicle.measured.delta_theta,
                             vehicle.measured.delta_v, truth.dt, sins, k, bias, aids)
        lanes[name] = Lane(name=name, estimates=estimates, correction=k, navigation=nav,
                           bias=bias, aids=aids)
    return OfflineRun(vehicle=vehicle, gimbal=gimbal, lanes=lanes)


def mean_spin_rate(truth: Truth) -> float:
    """Mean roll rate of a flight, rad/s."""
    span = float(truth.t[-1] - truth.t[0])
    return float(np.sum(truth.delta_theta[:, 0]) / span) if span > 0 else math.nan
