"""The pre-launch: the launcher, the alignment at t0 and the platform gyro's bias calibration.

What the flight starts from (the integrators' initial state, :func:`aligned_initial_state`),
what the simulators say of it on /diagnostics, the priors the Kalman lanes are given of it,
and the aided lane's floor it sets (:func:`prelaunch_budget`), from the simulators'
parameters (`alignment` perfect | leveling | two_position). Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.flight.simulators import flight_profile, gimbal_config, imu_config
from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.aided_budget import AidedBudget, aided_budget
from rollsf_ros.models.bias_calibration import BiasCalibration
from rollsf_ros.models.g_sensitivity import rate_per_specific_force
from rollsf_ros.models.launcher import Launcher
from rollsf_ros.models.leveling import (
    level,
    leveling_sigma,
    measured_at_rest,
    specific_force_at_rest,
    turned_about_x,
    two_position_level,
)
from rollsf_ros.models.profiles import make_truth
from rollsf_ros.models.rotation import (
    quat_conjugate,
    quat_from_rpy,
    quat_multiply,
    quat_rotate,
    quat_to_rpy,
)
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0
from rollsf_ros.param_spec import ParameterError

if TYPE_CHECKING:
    from rollsf_ros.node_params import (
        GimbalSimulatorParams,
        ImuSimulatorParams,
        SfCorrectorParams,
    )
    from rollsf_ros.run_config import RunConfig

__all__ = [
    'ALIGNED_STATE_KEYS',
    'ALIGNMENT_STREAM',
    'aligned_initial_state',
    'aligned_state_of',
    'alignment_roll_sigma',
    'alignment_values',
    'bias_calibration_values',
    'corrector_parameters',
    'corrector_prelaunch_parameters',
    'gimbal_parameters',
    'gimbal_prelaunch_parameters',
    'initial_state_parameters',
    'launcher',
    'load_change_integral',
    'prelaunch_budget',
]


def initial_state_parameters(imu: ImuSimulatorParams) -> dict[str, Any]:
    """The integrators' initial state (the truth at t0: a perfect transfer alignment).

    Raises:
        ParameterError: imu_simulator's parameters make no valid flight (named in the
            message).
    """
    rate = imu.rate_hz
    try:
        profile = flight_profile(imu)
    except ValueError as err:
        msg = f'imu_simulator: {err}'
        raise ParameterError(msg) from err
    # the state at t0 only: the ramp and its hold do not enter it
    truth = make_truth(replace(profile, duration_s=2.0 / rate, spin_hold_s=0.0))
    return {
        'initial_attitude': [float(v) for v in truth.quat_nb[0]],
        'initial_velocity': [float(v) for v in truth.vel_n[0]],
        'initial_position': [float(v) for v in truth.pos_n[0]],
        'initial_roll': float(truth.roll[0]),
        'initial_time': float(truth.t[0]),
    }


ALIGNMENT_STREAM = 0x616C69676E
"""Entropy word of the alignment's own draws (the launcher's azimuth, the two-position
index), spawned beside the IMU seed so that no draw of the unit moves."""


def launcher(imu: ImuSimulatorParams) -> Launcher:
    """The launcher of imu_simulator's parameters: the flight's attitude at t0, at rest.

    Its azimuth and elevation are the flight's heading and pitch at t0 (the vehicle leaves
    the rail along its axis), at `latitude_deg`.
    """
    q = initial_state_parameters(imu)['initial_attitude']
    _, pitch, yaw = quat_to_rpy(np.asarray(q, dtype=np.float64))
    azimuth = (90.0 - float(yaw) / DEG + 180.0) % 360.0 - 180.0
    return Launcher(latitude_deg=imu.latitude_deg, azimuth_deg=azimuth,
                    elevation_deg=-float(pitch) / DEG + 0.0,
                    azimuth_sigma_deg=imu.launcher_azimuth_sigma_deg)


def aligned_initial_state(imu: ImuSimulatorParams) -> dict[str, Any]:
    """The integrators' initial state from imu_simulator's `alignment`.

    `perfect`: the truth at t0 (:func:`initial_state_parameters`). Otherwise roll and
    pitch leveled from the unit's own accelerometer errors (the IMU model's draws for the
    seed: the flight's), the heading from the launcher's azimuth with its 1σ drawn per seed;
    the launch is not flown, so the attitude error at t0 is the alignment's and the
    velocity at t0 lies along the aligned x axis (a boost along the body axis): the heading
    and pitch errors tilt it (docs/models.md, "The pre-launch phase").
    """
    state = initial_state_parameters(imu)
    if imu.alignment == 'perfect':
        return state
    q_true = np.asarray(state['initial_attitude'], dtype=np.float64)
    roll_true, _, yaw_true = (float(v) for v in quat_to_rpy(q_true))
    drawn = imu_model.ImuModel(imu_config(imu), np.random.default_rng(imu.seed),
                               1.0 / imu.rate_hz).accel_drawn
    z_azimuth, z_index = np.random.default_rng([imu.seed, ALIGNMENT_STREAM]).standard_normal(2)
    second = measured_at_rest(specific_force_at_rest(q_true, G0), drawn)
    if imu.alignment == 'two_position':
        turn = math.pi + float(z_index) * imu.two_position_index_deg * DEG
        first = measured_at_rest(specific_force_at_rest(turned_about_x(q_true, -turn), G0),
                                 drawn)
        roll, pitch = two_position_level(first, second)
    else:
        roll, pitch = level(second)
    # heading clockwise from North, yaw counter-clockwise from East
    yaw = yaw_true - float(z_azimuth) * imu.launcher_azimuth_sigma_deg * DEG
    q = quat_from_rpy(roll, pitch, yaw)
    error = quat_multiply(q, quat_conjugate(q_true))
    velocity = quat_rotate(error, np.asarray(state['initial_velocity'], dtype=np.float64))
    roll_error = math.remainder(roll - roll_true, 2.0 * math.pi)
    return {**state, 'initial_attitude': [float(v) for v in q],
            'initial_velocity': [float(v) for v in velocity],
            'initial_roll': state['initial_roll'] + roll_error}


ALIGNED_STATE_KEYS = ('initial_attitude_w', 'initial_attitude_x', 'initial_attitude_y',
                      'initial_attitude_z', 'initial_velocity_e', 'initial_velocity_n',
                      'initial_velocity_u', 'initial_roll')
"""The /diagnostics keys of the aligned initial state (imu_simulator's alignment status)."""


def alignment_values(imu: ImuSimulatorParams) -> dict[str, Any]:
    """What imu_simulator says of its alignment on /diagnostics (nothing for `perfect`).

    The aligned initial state (:data:`ALIGNED_STATE_KEYS`), its stated roll 1σ and the
    errors drawn (roll, pitch, heading against the truth at t0, °).
    """
    if imu.alignment == 'perfect':
        return {}
    truth = initial_state_parameters(imu)
    state = aligned_initial_state(imu)
    true_rpy = quat_to_rpy(np.asarray(truth['initial_attitude'], dtype=np.float64))
    rpy = quat_to_rpy(np.asarray(state['initial_attitude'], dtype=np.float64))
    errors = [math.remainder(float(a) - float(b), 2.0 * math.pi) / DEG
              for a, b in zip(rpy, true_rpy, strict=True)]
    flat = [*state['initial_attitude'], *state['initial_velocity'], state['initial_roll']]
    return {'alignment': imu.alignment,
            'initial_roll_sigma_deg': alignment_roll_sigma(imu) / DEG,
            **dict(zip(ALIGNED_STATE_KEYS, flat, strict=True)),
            'roll_error_deg': errors[0], 'pitch_error_deg': errors[1],
            'heading_error_deg': -errors[2]}


def aligned_state_of(values: dict[str, Any]) -> dict[str, Any]:
    """The integrators' initial state and the correctors' roll prior from those values.

    Raises:
        ValueError: A value missing or not a number.
    """
    flat = [float(values[k]) for k in ALIGNED_STATE_KEYS]
    return {'initial_attitude': flat[:4], 'initial_velocity': flat[4:7],
            'initial_roll': flat[7],
            'initial_roll_sigma_deg': float(values['initial_roll_sigma_deg'])}


def alignment_roll_sigma(imu: ImuSimulatorParams) -> float:
    """The stated roll 1σ of imu_simulator's `alignment` at t0, rad (0 for `perfect`).

    Leveling: the accelerometers' bias 1σ (turn-on and in-run) over g·cos E. Two-position:
    what the turn leaves, half the index's 1σ and the y–z cross-coupling's 1σ.
    """
    if imu.alignment == 'perfect':
        return 0.0
    accel = imu_config(imu).accel
    if imu.alignment == 'two_position':
        return math.hypot(0.5 * imu.two_position_index_deg * DEG, accel.misalignment_sigma)
    bias = math.hypot(accel.turn_on_bias_sigma[1], accel.bias_instability_sigma[1])
    return leveling_sigma(bias, G0, launcher(imu).elevation_deg)[0]


def gimbal_prelaunch_parameters(imu: ImuSimulatorParams) -> dict[str, Any]:
    """gimbal_simulator's pre-launch parameters of imu_simulator's (none for `perfect`)."""
    if imu.alignment == 'perfect':
        return {}
    return {'prelaunch_s': imu.prelaunch_s,
            'launcher_earth_rate_dph': launcher(imu).earth_rate / DEG_PER_HOUR}


def corrector_prelaunch_parameters(imu: ImuSimulatorParams, gimbal: GimbalSimulatorParams
                                   ) -> dict[str, Any]:
    """What the Kalman lanes are told of the pre-launch (none for `perfect`)."""
    if imu.alignment == 'perfect':
        return {}
    return {'initial_roll_sigma_deg': alignment_roll_sigma(imu) / DEG,
            'gimbal_bias_calibration_dph': gimbal.bias_calibration_sigma_dph}


def bias_calibration_values(gimbal: GimbalSimulatorParams, calibration: BiasCalibration
                            ) -> dict[str, Any]:
    """What gimbal_simulator says of its bias calibration at rest on /diagnostics."""
    return {'prelaunch_s': calibration.duration_s,
            'launcher_earth_rate_dph': gimbal.launcher_earth_rate_dph,
            'bias_calibration_dph': calibration.bias / DEG_PER_HOUR,
            'bias_calibration_sigma_dph': calibration.sigma / DEG_PER_HOUR,
            'bias_calibration_stated_dph': gimbal.bias_calibration_sigma_dph}


def gimbal_parameters(config: RunConfig) -> GimbalSimulatorParams:
    """gimbal_simulator's parameters of a live run, its pre-launch included."""
    return config.gimbal_simulator.with_values(
        gimbal_prelaunch_parameters(config.imu_simulator))


def corrector_parameters(config: RunConfig, lane: str) -> SfCorrectorParams:
    """A lane's sf_corrector parameters in a live run, the pre-launch's priors included."""
    return config.corrector(lane).with_values(
        corrector_prelaunch_parameters(config.imu_simulator, config.gimbal_simulator))


def prelaunch_budget(imu: ImuSimulatorParams, gimbal: GimbalSimulatorParams,
                     times: tuple[float, ...]) -> AidedBudget:
    """The aided lane's floor of these parameters (:func:`models.aided_budget.aided_budget`).

    The stated figures: the alignment's roll 1σ, the accelerometer bias over g in pitch, the
    launcher's azimuth 1σ; the platform gyro's bias at launch from its calibration's stated
    1σ and the launch shift (uncalibrated with `perfect`: its turn-on and in-run 1σ).
    """
    mems = gimbal_config(gimbal).mems
    perfect = imu.alignment == 'perfect'
    accel = imu_config(imu).accel
    bias = math.hypot(accel.turn_on_bias_sigma[0], accel.bias_instability_sigma[0])
    if perfect:
        initial = math.hypot(mems.bias_repeatability_dph, mems.bias_instability_dph)
    else:
        initial = math.hypot(gimbal.bias_calibration_sigma_dph,
                             gimbal.launch_bias_shift_dph)
    return aided_budget(
        times, roll_alignment=alignment_roll_sigma(imu),
        heading_alignment=0.0 if perfect else imu.launcher_azimuth_sigma_deg * DEG,
        pitch_alignment=0.0 if perfect else leveling_sigma(bias, G0, 0.0)[1],
        initial_bias=initial * DEG_PER_HOUR,
        instability=mems.bias_instability_dph * DEG_PER_HOUR,
        tau=mems.bias_correlation_time_s, speed=imu.speed_mps,
        g_sensitivity=rate_per_specific_force(mems.g_sensitivity_dph_per_g),
        load_change=load_change_integral(imu, times))


def load_change_integral(imu: ImuSimulatorParams, times: tuple[float, ...]) -> tuple[float, ...]:
    """∫|Δa| dt of the lateral load's change since t0 at each time (its truth), m/s.

    Beyond the flight it grows at the last sample's rate.
    """
    truth = make_truth(flight_profile(imu))
    lateral = np.hypot(truth.specific_force_b[:, 1], truth.specific_force_b[:, 2])
    change = np.abs(lateral - lateral[0])
    t = truth.t - truth.t[0]
    cumulative = np.concatenate(([0.0], np.cumsum(0.5 * np.diff(t) * (change[1:] + change[:-1]))))
    return tuple(float(np.interp(x, t, cumulative)) + max(x - float(t[-1]), 0.0)
                 * float(change[-1]) for x in times)
