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

from rollsf_ros.estimation.alignment import AlignedSamples, GsAligner, ImuBridge, IntervalAverage
from rollsf_ros.estimation.estimators import PaperEstimator, correction_schedule
from rollsf_ros.estimation.filter_config import RollFilterConfig
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.estimation.intervals import GAP, GIMBAL_SAT
from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.aided_budget import AidedBudget, aided_budget
from rollsf_ros.models.bias_calibration import BiasCalibration, calibration_sigma
from rollsf_ros.models.g_sensitivity import rate_per_specific_force
from rollsf_ros.models.gimbal import (
    EncoderConfig,
    Gimbal,
    GimbalConfig,
    GimbalOutput,
    MemsGyroConfig,
)
from rollsf_ros.models.gimbal_sensors import GimbalSensors
from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.launcher import Launcher
from rollsf_ros.models.leveling import (
    level,
    leveling_sigma,
    measured_at_rest,
    specific_force_at_rest,
    turned_about_x,
    two_position_level,
)
from rollsf_ros.models.profiles import FlightProfile, Truth, TruthStream, make_truth
from rollsf_ros.models.rotation import (
    quat_conjugate,
    quat_from_rpy,
    quat_multiply,
    quat_rotate,
    quat_to_rpy,
)
from rollsf_ros.models.strapdown import Navigation, NavState, Strapdown, integrate
from rollsf_ros.models.timing import Schedule, StreamClock, StreamTiming
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0
from rollsf_ros.params import AIDED_METHODS, BIAS_METHODS, ParameterError, correction_period

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.estimation.estimators import IntervalEstimate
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
        spin_ramp=imu['spin_ramp'],
        spin_hold_s=imu['spin_hold_s'],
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
    """The IMU of imu_simulator's parameters (`perfect`: no error but the roll-gyro SF).

    ``gyro_noise_scale`` scales the siimu02 gyros' turn-on bias, bias instability and ARW:
    a sensor worse (or better) than the datasheet the filter assumes.
    """
    if imu['imu_model'] == 'siimu02':
        config = imu_model.siimu02(imu['rate_hz'],
                                   roll_gyro_sf_error_ppm=imu['roll_gyro_sf_error_ppm'])
        config = replace(config, gyro_g_sensitivity=rate_per_specific_force(
            imu['gyro_g_sensitivity_dph_per_g']))
        scale = float(imu.get('gyro_noise_scale', 1.0))
        if scale == 1.0:
            return config
        g = config.gyro

        def scaled(v: tuple[float, float, float]) -> tuple[float, float, float]:
            return (scale * v[0], scale * v[1], scale * v[2])

        gyro = replace(g, turn_on_bias_sigma=scaled(g.turn_on_bias_sigma),
                       bias_instability_sigma=scaled(g.bias_instability_sigma),
                       random_walk=scaled(g.random_walk))
        return replace(config, gyro=gyro)
    return imu_model.perfect(imu['rate_hz']).with_roll_gyro_sf_error_ppm(
        imu['roll_gyro_sf_error_ppm'])


@dataclass(frozen=True)
class Vehicle:
    """A simulated flight: truth and what the IMU measured.

    Attributes:
        truth: The truth at the IMU sample times.
        measured: The IMU's measured increments (for ``imu_sample_kind`` 'instantaneous',
            its readings at the stamps times dt).
        imu: The IMU model (drawn errors for reports).
    """

    truth: Truth
    measured: ImuMeasurement
    imu: imu_model.ImuModel

    @property
    def velocity_body(self) -> NDArray[np.float64]:
        """Truth velocity in the body frame (the Odometry twist), (N+1, 3)."""
        truth = self.truth
        out: NDArray[np.float64] = quat_rotate(quat_conjugate(truth.quat_nb), truth.vel_n)
        return out

    @property
    def published(self) -> NDArray[np.float64]:
        """What each /imu/data sample carries: rates and specific forces, (N+1, 6)."""
        m = self.measured
        out: NDArray[np.float64] = np.hstack((m.delta_theta, m.delta_v)) / self.truth.dt
        return out


CHUNK_S = 1.0
"""Flight seconds generated at a time (the simulators and the offline chain alike): the
truth, the IMU's noise and the losses are drawn window by window, each process carrying its
state across, so any windows give the numbers of one window over the flight, bit for bit."""


class VehicleSimulation:
    """The flight and its IMU, generated as they are flown: the next rows on each call.

    Args:
        imu: imu_simulator's parameters.

    Raises:
        ValueError: A parameter the models reject (named in the message).
    """

    def __init__(self, imu: dict[str, Any]) -> None:
        self.params = imu
        self.truth = TruthStream(flight_profile(imu))
        self.config = imu_config(imu)
        self.dt = self.truth.dt
        self.model = imu_model.ImuModel(self.config, np.random.default_rng(imu['seed']),
                                        self.dt)
        self.rows_total = self.truth.rows_total
        self.chunk_rows = max(1, round(CHUNK_S / self.dt))
        self.next_row = 0

    @property
    def finished(self) -> bool:
        """Whether every row has been generated."""
        return self.next_row >= self.rows_total

    def check_range(self) -> None:
        """The IMU's ranges checked against the whole flight, before it is flown.

        One pass over the true increments, window by window: what
        :meth:`ImuConfig.check_truth` says of the whole record.

        Raises:
            ValueError: The IMU cannot measure this flight (the message says what to set).
        """
        most = np.zeros(6)
        for start in range(0, self.rows_total, self.chunk_rows):
            inc = self.truth.increments(start, min(start + self.chunk_rows, self.rows_total))
            np.maximum(most, np.max(np.abs(inc), axis=0), out=most)
        try:
            self.config.check_measurement_range(max_rate=most[:3] / self.dt,
                                                max_specific_force=most[3:] / self.dt)
        except ValueError as err:
            raise _cannot_measure(self.params, err) from err

    def check_truth(self, truth: Truth) -> None:
        """The IMU's ranges checked against a truth record of this flight.

        Raises:
            ValueError: The IMU cannot measure it (the message says what to set).
        """
        try:
            self.config.check_truth(truth.delta_theta, truth.delta_v, truth.dt)
        except ValueError as err:
            raise _cannot_measure(self.params, err) from err

    def advance(self, count: int | None = None) -> Vehicle:
        """The next ``count`` rows (default ``chunk_rows``; fewer at the end of the flight).

        Raises:
            ValueError: Every row has been generated.
        """
        if self.finished:
            msg = 'the flight is over: every row has been generated'
            raise ValueError(msg)
        start = self.next_row
        stop = min(start + (self.chunk_rows if count is None else count), self.rows_total)
        self.next_row = stop
        truth = self.truth.rows(start, stop)
        if self.params['imu_sample_kind'] == 'instantaneous':
            # the error model on the rate and specific force at each stamp (times dt)
            rate, force = truth.omega_b * truth.dt, truth.specific_force_b * truth.dt
            if start == 0:
                rate[0] = force[0] = 0.0
            measured = self.model.measure(rate, force)
        else:
            measured = self.model.measure(truth.delta_theta, truth.delta_v)
        return Vehicle(truth=truth, measured=measured, imu=self.model)


def simulate_vehicle(imu: dict[str, Any]) -> Vehicle:
    """Truth and IMU measurement of a whole flight, from imu_simulator's parameters.

    :class:`VehicleSimulation` in one window over the flight (the node flies it in
    windows of ``CHUNK_S``: the same numbers, bit for bit, test/test_scenario_flight.py).

    Raises:
        ValueError: A parameter the models reject (named in the message), or an IMU range
            that cannot hold the flight.
    """
    sim = VehicleSimulation(imu)
    vehicle = sim.advance(sim.rows_total)
    sim.check_truth(vehicle.truth)
    return vehicle


def _cannot_measure(imu: dict[str, Any], err: ValueError) -> ValueError:
    msg = (f'the {imu["imu_model"]} IMU cannot measure this flight (spin_rate_dps '
           f'{imu["spin_rate_dps"]}): {err}; lower spin_rate_dps or choose another imu_model')
    return ValueError(msg)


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


def launcher(imu: dict[str, Any]) -> Launcher:
    """The launcher of imu_simulator's parameters: the flight's attitude at t0, at rest.

    Its azimuth and elevation are the flight's heading and pitch at t0 (the vehicle leaves
    the rail along its axis), at `latitude_deg`.
    """
    q = initial_state_parameters(imu)['initial_attitude']
    _, pitch, yaw = quat_to_rpy(np.asarray(q, dtype=np.float64))
    azimuth = (90.0 - float(yaw) / DEG + 180.0) % 360.0 - 180.0
    return Launcher(latitude_deg=imu['latitude_deg'], azimuth_deg=azimuth,
                    elevation_deg=-float(pitch) / DEG + 0.0,
                    azimuth_sigma_deg=imu['launcher_azimuth_sigma_deg'])


def aligned_initial_state(imu: dict[str, Any]) -> dict[str, Any]:
    """The integrators' initial state from imu_simulator's `alignment`.

    `perfect`: the truth at t0 (:func:`initial_state_parameters`). Otherwise roll and
    pitch leveled from the unit's own accelerometer errors (the IMU model's draws for the
    seed: the flight's), the heading from the launcher's azimuth with its 1σ drawn per seed;
    the launch is not flown, so the attitude error at t0 is the alignment's and the
    velocity at t0 lies along the aligned x axis (a boost along the body axis): the heading
    and pitch errors tilt it (docs/models.md, "The pre-launch phase").
    """
    state = initial_state_parameters(imu)
    if imu['alignment'] == 'perfect':
        return state
    q_true = np.asarray(state['initial_attitude'], dtype=np.float64)
    roll_true, _, yaw_true = (float(v) for v in quat_to_rpy(q_true))
    drawn = imu_model.ImuModel(imu_config(imu), np.random.default_rng(imu['seed']),
                               1.0 / imu['rate_hz']).accel_drawn
    z_azimuth, z_index = np.random.default_rng([imu['seed'], ALIGNMENT_STREAM]).standard_normal(2)
    second = measured_at_rest(specific_force_at_rest(q_true, G0), drawn)
    if imu['alignment'] == 'two_position':
        turn = math.pi + float(z_index) * imu['two_position_index_deg'] * DEG
        first = measured_at_rest(specific_force_at_rest(turned_about_x(q_true, -turn), G0),
                                 drawn)
        roll, pitch = two_position_level(first, second)
    else:
        roll, pitch = level(second)
    # heading clockwise from North, yaw counter-clockwise from East
    yaw = yaw_true - float(z_azimuth) * imu['launcher_azimuth_sigma_deg'] * DEG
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


def alignment_values(imu: dict[str, Any]) -> dict[str, Any]:
    """What imu_simulator says of its alignment on /diagnostics (nothing for `perfect`).

    The aligned initial state (:data:`ALIGNED_STATE_KEYS`), its stated roll 1σ and the
    errors drawn (roll, pitch, heading against the truth at t0, °).
    """
    if imu['alignment'] == 'perfect':
        return {}
    truth = initial_state_parameters(imu)
    state = aligned_initial_state(imu)
    true_rpy = quat_to_rpy(np.asarray(truth['initial_attitude'], dtype=np.float64))
    rpy = quat_to_rpy(np.asarray(state['initial_attitude'], dtype=np.float64))
    errors = [math.remainder(float(a) - float(b), 2.0 * math.pi) / DEG
              for a, b in zip(rpy, true_rpy, strict=True)]
    flat = [*state['initial_attitude'], *state['initial_velocity'], state['initial_roll']]
    return {'alignment': imu['alignment'],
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


def alignment_roll_sigma(imu: dict[str, Any]) -> float:
    """The stated roll 1σ of imu_simulator's `alignment` at t0, rad (0 for `perfect`).

    Leveling: the accelerometers' bias 1σ (turn-on and in-run) over g·cos E. Two-position:
    what the turn leaves, half the index's 1σ and the y–z cross-coupling's 1σ.
    """
    if imu['alignment'] == 'perfect':
        return 0.0
    accel = imu_config(imu).accel
    if imu['alignment'] == 'two_position':
        return math.hypot(0.5 * imu['two_position_index_deg'] * DEG, accel.misalignment_sigma)
    bias = math.hypot(accel.turn_on_bias_sigma[1], accel.bias_instability_sigma[1])
    return leveling_sigma(bias, G0, launcher(imu).elevation_deg)[0]


def gimbal_prelaunch_parameters(imu: dict[str, Any]) -> dict[str, Any]:
    """gimbal_simulator's pre-launch parameters of imu_simulator's (none for `perfect`)."""
    if imu['alignment'] == 'perfect':
        return {}
    return {'prelaunch_s': imu['prelaunch_s'],
            'launcher_earth_rate_dph': launcher(imu).earth_rate / DEG_PER_HOUR}


def corrector_prelaunch_parameters(imu: dict[str, Any], gimbal: dict[str, Any]
                                   ) -> dict[str, Any]:
    """What the Kalman lanes are told of the pre-launch (none for `perfect`)."""
    if imu['alignment'] == 'perfect':
        return {}
    return {'initial_roll_sigma_deg': alignment_roll_sigma(imu) / DEG,
            'gimbal_bias_calibration_dph': gimbal['bias_calibration_sigma_dph']}


def bias_calibration_values(gimbal: dict[str, Any], calibration: BiasCalibration
                            ) -> dict[str, Any]:
    """What gimbal_simulator says of its bias calibration at rest on /diagnostics."""
    return {'prelaunch_s': calibration.duration_s,
            'launcher_earth_rate_dph': gimbal['launcher_earth_rate_dph'],
            'bias_calibration_dph': calibration.bias / DEG_PER_HOUR,
            'bias_calibration_sigma_dph': calibration.sigma / DEG_PER_HOUR,
            'bias_calibration_stated_dph': gimbal['bias_calibration_sigma_dph']}


def gimbal_parameters(config: RunConfig) -> dict[str, Any]:
    """gimbal_simulator's parameters of a live run, its pre-launch included."""
    return {**config.nodes['gimbal_simulator'],
            **gimbal_prelaunch_parameters(config.nodes['imu_simulator'])}


def corrector_parameters(config: RunConfig, lane: str) -> dict[str, Any]:
    """A lane's sf_corrector parameters in a live run, the pre-launch's priors included."""
    return {**config.lane_params(lane, 'sf_corrector'),
            **corrector_prelaunch_parameters(config.nodes['imu_simulator'],
                                             config.nodes['gimbal_simulator'])}


def prelaunch_budget(imu: dict[str, Any], gimbal: dict[str, Any],
                     times: tuple[float, ...]) -> AidedBudget:
    """The aided lane's floor of these parameters (:func:`models.aided_budget.aided_budget`).

    The stated figures: the alignment's roll 1σ, the accelerometer bias over g in pitch, the
    launcher's azimuth 1σ; the platform gyro's bias at launch from its calibration's stated
    1σ and the launch shift (uncalibrated with `perfect`: its turn-on and in-run 1σ).
    """
    mems = gimbal_config(gimbal).mems
    perfect = imu['alignment'] == 'perfect'
    accel = imu_config(imu).accel
    bias = math.hypot(accel.turn_on_bias_sigma[0], accel.bias_instability_sigma[0])
    if perfect:
        initial = math.hypot(mems.bias_repeatability_dph, mems.bias_instability_dph)
    else:
        initial = math.hypot(gimbal['bias_calibration_sigma_dph'],
                             gimbal['launch_bias_shift_dph'])
    return aided_budget(
        times, roll_alignment=alignment_roll_sigma(imu),
        heading_alignment=0.0 if perfect else imu['launcher_azimuth_sigma_deg'] * DEG,
        pitch_alignment=0.0 if perfect else leveling_sigma(bias, G0, 0.0)[1],
        initial_bias=initial * DEG_PER_HOUR,
        instability=mems.bias_instability_dph * DEG_PER_HOUR,
        tau=mems.bias_correlation_time_s, speed=imu['speed_mps'],
        g_sensitivity=rate_per_specific_force(mems.g_sensitivity_dph_per_g),
        load_change=load_change_integral(imu, times))


def load_change_integral(imu: dict[str, Any], times: tuple[float, ...]) -> tuple[float, ...]:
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


def check_prelaunch(config: RunConfig) -> None:
    """The pre-launch must be long enough for the bias calibration's stated 1σ.

    Raises:
        ParameterError: One line naming the parameters and the fix.
    """
    imu, gim = config.nodes['imu_simulator'], config.nodes['gimbal_simulator']
    if imu['alignment'] == 'perfect':
        return
    rest = gimbal_config(gim).mems.rest_gyro.at_rest(gim['launch_bias_shift_dph'] * DEG_PER_HOUR)
    stated = gim['bias_calibration_sigma_dph'] * DEG_PER_HOUR
    seconds = imu['prelaunch_s']
    got = calibration_sigma(rest, seconds)
    if got <= stated:
        return
    longest = 86400.0
    if calibration_sigma(rest, longest) > stated:
        msg = (f'gimbal_simulator.bias_calibration_sigma_dph = {stated / DEG_PER_HOUR:g} °/h is '
               'below what any pre-launch gives this platform gyro '
               f'({calibration_sigma(rest, longest) / DEG_PER_HOUR:.2f} °/h after a day: its '
               'in-run bias and noise); raise it')
        raise ParameterError(msg)
    lo, hi = seconds, longest
    while hi - lo > 0.5:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if calibration_sigma(rest, mid) <= stated else (mid, hi)
    msg = (f'imu_simulator.prelaunch_s = {seconds:g} s is too short for the platform gyro\'s bias '
           f'calibration at rest to reach its stated 1σ (gimbal_simulator.'
           f'bias_calibration_sigma_dph = {stated / DEG_PER_HOUR:g} °/h; {seconds:g} s gives '
           f'{got / DEG_PER_HOUR:.2f} °/h): set prelaunch_s to {math.ceil(hi)} or more')
    raise ParameterError(msg)


def gimbal_config(gimbal: dict[str, Any]) -> GimbalConfig:
    """The gimbal of gimbal_simulator's parameters.

    ``gyro_noise_scale`` scales the platform gyro's bias repeatability, bias instability and
    ARW against the GYPRO4300 datasheet.
    """
    scale = float(gimbal.get('gyro_noise_scale', 1.0))
    d = MemsGyroConfig()
    return GimbalConfig(
        friction_scale=gimbal['friction_scale'],
        rate_modulation_dps=gimbal['rate_modulation_dps'],
        rate_modulation_period_s=gimbal['rate_modulation_period_s'],
        ground_calibration_s=gimbal['ground_calibration_s'],
        prelaunch_s=gimbal['prelaunch_s'],
        launcher_earth_rate=gimbal['launcher_earth_rate_dph'] * DEG_PER_HOUR,
        launch_bias_shift_dph=gimbal['launch_bias_shift_dph'],
        mems=MemsGyroConfig(bias_repeatability_dph=scale * d.bias_repeatability_dph,
                            bias_instability_dph=scale * d.bias_instability_dph,
                            scale_factor_error_ppm=gimbal['gyro_sf_error_ppm'],
                            angle_random_walk_deg_rt_h=scale * d.angle_random_walk_deg_rt_h,
                            g_sensitivity_dph_per_g=gimbal['g_sensitivity_dph_per_g']),
        encoder=EncoderConfig(encoder_cpr=gimbal['encoder_cpr'],
                              encoder_error_arcmin=gimbal['encoder_error_arcmin']),
    )


def imu_timing(imu: dict[str, Any]) -> StreamTiming:
    """The losses of /imu/data (the IMU's stamps are the time base: no latency, no drift)."""
    return StreamTiming(drop_fraction=imu['drop_fraction'], burst_start_s=imu['burst_start_s'],
                        burst_duration_s=imu['burst_duration_s'])


def imu_clock(imu: dict[str, Any]) -> StreamClock:
    """The losses of /imu/data, drawn as the grid advances (any batches: the same)."""
    return StreamClock(imu_timing(imu), imu['seed'], 0)


def imu_schedule(imu: dict[str, Any], grid_ns: NDArray[np.int64]) -> Schedule:
    """Which IMU samples of the grid reach the graph."""
    return imu_clock(imu).take(grid_ns)


def gimbal_timing(gimbal: dict[str, Any], rate_hz: float) -> StreamTiming:
    """The timing of one of the gimbal board's streams (one latency, drift and burst)."""
    return StreamTiming(rate_hz=rate_hz, latency_s=gimbal['stamp_latency_s'],
                        jitter_s=gimbal['stamp_jitter_s'],
                        clock_drift_ppm=gimbal['clock_drift_ppm'],
                        drop_fraction=gimbal['drop_fraction'],
                        burst_start_s=gimbal['burst_start_s'],
                        burst_duration_s=gimbal['burst_duration_s'])


def make_gimbal_sensors(gimbal: dict[str, Any], model: Gimbal, t0_ns: int) -> GimbalSensors:
    """The encoder and platform gyro of gimbal_simulator's parameters, on their own clocks."""
    seed = gimbal['seed']
    return GimbalSensors(
        model.config.encoder, model.encoder_error_phases,
        StreamClock(gimbal_timing(gimbal, gimbal['encoder_rate_hz']), seed, 1),
        StreamClock(gimbal_timing(gimbal, gimbal['gyro_rate_hz']), seed, 2), t0_ns)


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
    try:
        lowest = math.ceil(lowest_imu_rate_hz(config.nodes['gimbal_simulator']) * 10.0) / 10.0
    except ValueError as err:  # a gimbal no node could build (ground_calibration_s)
        msg = f'gimbal_simulator.{err}'
        raise ParameterError(msg) from err
    if rate < lowest:
        msg = (
            f'imu_simulator.rate_hz = {rate} Hz is below {lowest} Hz, the lowest the gimbal '
            'model runs at (its rate loop steps at the IMU sample interval); '
            f'set imu_simulator.rate_hz to {lowest} or more'
        )
        raise ParameterError(msg)
    check_prelaunch(config)


def period_warning(config: RunConfig, duration_s: float) -> str | None:
    """A one-line warning when a corrected lane can close no correction interval, else None.

    Args:
        config: The run configuration (its lanes and each one's sf_corrector.period_s).
        duration_s: The flight's length, s.
    """
    long = {lane: config.lane_params(lane, 'sf_corrector')['period_s']
            for lane in config.corrected}
    long = {lane: period for lane, period in long.items() if period > duration_s}
    if not long:
        return None
    values = set(long.values())
    periods = (f'= {values.pop()} s' if len(values) == 1 else
               '(' + ', '.join(f'{lane} {period} s' for lane, period in long.items()) + ')')
    return (
        f'sf_corrector.period_s {periods} is longer than the {duration_s:g} s flight: '
        f'no correction interval closes and the {", ".join(long)} lane(s) stay '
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
    aided = [e for e in estimates if e.roll_correction != 0.0]
    after = np.searchsorted(t, [e.t_end for e in aided], side='right').tolist()
    return k, bias, [(i, e.roll_correction) for i, e in zip(after, aided, strict=True)
                     if i < len(t)]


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
    first = sd.state
    t = first.t + np.arange(n1, dtype=np.float64) * dt
    nav = Navigation(t=t, quat_nb=np.empty((n1, 4)), vel_n=np.empty((n1, 3)),
                     pos_n=np.empty((n1, 3)), roll=np.empty(n1))
    nav.quat_nb[0], nav.vel_n[0], nav.pos_n[0] = first.quat_nb, first.vel_n, first.pos_n
    nav.roll[0] = first.roll_unwrapped
    # contiguous once, and each stretch written in place (600 stretches a minute aided)
    dth, dv = np.ascontiguousarray(delta_theta), np.ascontiguousarray(delta_v)
    scale = np.ascontiguousarray(k, dtype=np.float64)
    rate_bias = np.ascontiguousarray(bias, dtype=np.float64)
    start = 1
    for stop, angle in [*aids, (n1, 0.0)]:
        if stop > start:
            rows = Navigation(t=t[start:stop], quat_nb=nav.quat_nb[start:stop],
                              vel_n=nav.vel_n[start:stop], pos_n=nav.pos_n[start:stop],
                              roll=nav.roll[start:stop])
            sd.step_into(dth[start:stop], dv[start:stop], scale[start:stop],
                         rate_bias[start:stop], rows)
            start = stop
        if angle != 0.0:
            sd.aid_roll(angle)
    return nav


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
class SensorStreams:
    """What reached the graph: each stream at its own stamps (lost samples left out).

    Attributes:
        imu_ns: /imu/data stamps, ns.
        imu: Its rates and specific forces, (n, 6).
        encoder_ns: /gimbal/joint_states stamps, ns (in the order sent).
        encoder: Encoder readings, rad.
        gyro_ns: /gimbal/imu stamps, ns (in the order sent).
        gyro: Platform gyro readings, rad/s.
    """

    imu_ns: NDArray[np.int64]
    imu: NDArray[np.float64]
    encoder_ns: NDArray[np.int64]
    encoder: NDArray[np.float64]
    gyro_ns: NDArray[np.int64]
    gyro: NDArray[np.float64]


@dataclass(frozen=True)
class OfflineRun:
    """The whole chain run offline on arrays: what the graph computes, without ROS.

    Attributes:
        vehicle: Truth and IMU.
        gimbal: The gimbal on the IMU's grid (physics and grid-rate readings).
        streams: The sensor streams as the graph received them.
        lanes: Every lane.
    """

    vehicle: Vehicle
    gimbal: GimbalOutput
    streams: SensorStreams
    lanes: dict[str, Lane]


def sensor_streams(config: RunConfig, vehicle: Vehicle) -> tuple[GimbalOutput, SensorStreams]:
    """The gimbal over the flight and every sensor stream as the simulator nodes send it."""
    imu = config.nodes['imu_simulator']
    gim = gimbal_parameters(config)
    truth = vehicle.truth
    grid = np.round(truth.t * 1e9).astype(np.int64)
    lateral = np.hypot(truth.specific_force_b[:, 1], truth.specific_force_b[:, 2])
    model = make_gimbal(gim, truth.dt, float(truth.omega_b[0, 0]), float(lateral[0]))
    first = model.initial_output()
    rest = model.step(truth.omega_b[1:, 0], lateral[1:])
    gimbal = first.then(rest)
    enc, gyro = make_gimbal_sensors(gim, model, int(grid[0])).push(
        grid[1:], rest.relative_angle_true, rest.residual_rate, rest.saturated)
    kept = imu_schedule(imu, grid).kept
    kept[0] = False  # no measurement at t0
    samples = vehicle.published
    return gimbal, SensorStreams(
        imu_ns=grid[kept], imu=samples[kept],
        encoder_ns=enc.stamp_ns[enc.kept], encoder=enc.value[enc.kept],
        gyro_ns=gyro.stamp_ns[gyro.kept], gyro=gyro.value[gyro.kept])


def align_streams(corrector: dict[str, Any], streams: SensorStreams) -> GsAligner:
    """The sf_corrector's aligner fed a whole flight (its ``pop(final=True)`` is the node's)."""
    aligner = make_aligner(corrector)
    aligner.add_imu(streams.imu_ns, streams.imu[:, 0])
    aligner.add_encoders(streams.encoder_ns, streams.encoder)
    aligner.add_gyros(streams.gyro_ns, streams.gyro)
    return aligner


def simulate_offline(config: RunConfig) -> OfflineRun:
    """Truth → IMU → gimbal → sensor streams → estimator → strapdown, per lane, on arrays.

    Args:
        config: The run configuration (the same one `rollsf run` uses).

    Returns:
        Every lane's estimates, K schedule and navigation solution.
    """
    imu = config.nodes['imu_simulator']
    vehicle = simulate_vehicle(imu)
    truth = vehicle.truth
    gimbal, streams = sensor_streams(config, vehicle)
    initial = aligned_initial_state(imu)
    # The node's inputs depend on a few of a lane's parameters only: computed once for
    # each setting of those (every lane of the default configuration shares them).
    lane_inputs: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    aligned: dict[tuple[Any, ...], tuple[AlignedSamples, float]] = {}
    lanes: dict[str, Lane] = {}
    # what /imu/data carries is the simulator's to say, as in the graph (flight_nodes)
    stream = {'imu_sample_kind': imu['imu_sample_kind']}
    for name in config.lanes:
        sins = {**config.lane_params(name, 'sins_integrator'), **initial, **stream}
        kind = sins['imu_sample_kind']
        if kind not in lane_inputs:
            lane_inputs[kind] = _lane_increments(streams, truth, sins)
        t_lane, increments = lane_inputs[kind]
        estimates: list[IntervalEstimate] = []
        if config.method(name) is not None:
            corrector = {**corrector_parameters(config, name), **stream}
            # The node's estimator on the whole record (the node feeds it in batches: the
            # same estimates), on the streams aligned onto the IMU's stamps as in the node.
            key = tuple(corrector[k] for k in ALIGNER_PARAMETERS)
            if key not in aligned:
                aligner = align_streams(corrector, streams)
                aligned[key] = (aligner.pop(final=True), aligner.dt_ns * 1e-9)  # type: ignore[operator]
            samples, dt = aligned[key]
            estimator = make_estimator(corrector, dt)
            t_rel = (samples.stamp_ns - samples.stamp_ns[0]) * 1e-9
            estimates = estimator.update(t_rel, samples.roll_rate, samples.residual_rate,
                                         samples.encoder_angle, samples.flags & GIMBAL_SAT > 0,
                                         None, gaps=samples.flags & GAP > 0)
        k, bias, aids = lane_schedules(t_lane, estimates)
        nav = integrate_lane(nav_state(sins), increments[:, :3], increments[:, 3:], truth.dt,
                             sins, k, bias, aids)
        lanes[name] = Lane(name=name, estimates=estimates, correction=k, navigation=nav,
                           bias=bias, aids=aids)
    return OfflineRun(vehicle=vehicle, gimbal=gimbal, streams=streams, lanes=lanes)


ALIGNER_PARAMETERS = ('gimbal_time_offset_s', 'max_gap_s', 'input_timeout_s',
                      'gimbal_gyro_range_dps', 'encoder_fit_window_s', 'imu_sample_kind')
"""The sf_corrector parameters :func:`make_aligner` reads: lanes equal in these see the
same aligned samples."""


def _lane_increments(streams: SensorStreams, truth: Truth, sins: dict[str, Any]
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A lane integrator's sample times and increments, as the node forms them.

    Lost samples are bridged on the IMU's interval; instantaneous samples are averaged
    over their intervals. Returns (t from the flight start, s; increments (n+1, 6)).
    """
    t0_ns = round(sins['initial_time'] * 1e9)
    bridge = ImuBridge(math.inf)
    bridge.dt_ns = int(streams.imu_ns[0]) - t0_ns
    lane_imu = bridge.push(streams.imu_ns, streams.imu)
    lane_samples = lane_imu.samples
    if sins['imu_sample_kind'] == 'instantaneous':
        lane_samples = IntervalAverage().push(lane_samples)
    t_lane = (np.concatenate(([t0_ns], lane_imu.stamp_ns)) - t0_ns) * 1e-9 + truth.t[0]
    increments = np.vstack((np.zeros((1, 6)), lane_samples * truth.dt))
    return t_lane, increments


def mean_spin_rate(truth: Truth) -> float:
    """Mean roll rate of a flight, rad/s."""
    span = float(truth.t[-1] - truth.t[0])
    return float(np.sum(truth.delta_theta[:, 0]) / span) if span > 0 else math.nan
