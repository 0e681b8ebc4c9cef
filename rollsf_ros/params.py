"""The parameters of every node (the user contract) and the run configuration file.

The tables here are the one place a parameter is defined: the nodes declare them with a
ROS descriptor built from these specs, `rollsf run --set` validates against them before any
node starts, and the configuration reference (docs/configuration.md) is generated from
them. Nothing here imports rclpy, so the CLI can check a configuration without ROS.
"""

from __future__ import annotations

import contextlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rollsf_ros.bounded_yaml import LimitError, load_yaml, read_text
from rollsf_ros.errors import shown
from rollsf_ros.models.checks import RangeError, check_range
from rollsf_ros.node_params import (
    GimbalSimulatorParams,
    ImuSimulatorParams,
    RecorderParams,
    SfCorrectorParams,
    SinsIntegratorParams,
    check_records,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

ParamValue = bool | int | float | str | list[float] | list[str] | list[int]


class ParameterError(ValueError):
    """A parameter or configuration value that is wrong (a user error: exit code 2)."""


# Checked before anything is built: the longest list (lanes, topics), string (PATH_MAX), and
# the most lanes (each is two nodes and a filter).
MAX_ITEMS, MAX_TEXT, MAX_LANES = 256, 4096, 16


def _check_size(where: str, value: Any) -> None:
    """A list of at most MAX_ITEMS, strings of at most MAX_TEXT characters."""
    if isinstance(value, list) and len(value) > MAX_ITEMS:
        msg = f'{where}: a list of {len(value)} items; at most {MAX_ITEMS}'
        raise ParameterError(msg)
    for v in value if isinstance(value, list) else [value]:
        if isinstance(v, str) and len(v) > MAX_TEXT:
            msg = f'{where}: a string of {len(v)} characters; at most {MAX_TEXT}'
            raise ParameterError(msg)


_KINDS: dict[type, str] = {
    bool: 'a bool',
    int: 'an integer',
    float: 'a double',
    str: 'a string',
    list: 'a list',
}
"""The ROS 2 parameter type names, as an error message says them."""


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter of a node: the user contract for that name.

    Args:
        name: Parameter name.
        default: Default value; its Python type fixes the ROS parameter type.
        description: What it is, in the field's words.
        unit: Unit of the value ('' when dimensionless).
        low: Lowest allowed value (numbers only).
        high: Highest allowed value (numbers only).
        choices: Allowed values (strings only).
        size: Exact length (lists only; None: any length).
    """

    name: str
    default: ParamValue
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    size: int | None = None

    def allowed(self) -> str:
        """The allowed values, as said in an error message."""
        if self.choices:
            return 'one of ' + ', '.join(repr(c) for c in self.choices)
        if self.low is not None or self.high is not None:
            unit = f' {self.unit}' if self.unit else ''
            return f'{self.low} … {self.high}{unit}'
        if isinstance(self.default, list):
            count = f'{self.size} ' if self.size is not None else ''
            return f'a list of {count}{self._item_kind()[2:]}s'
        return _KINDS[type(self.default)]

    def _item_kind(self) -> str:
        """'a double' or 'a string': the element type of a list parameter."""
        default = self.default
        return _KINDS[type(default[0])] if isinstance(default, list) and default else 'a string'

    def check(self, node_name: str, value: Any) -> ParamValue:
        """Validate a value against this spec.

        Args:
            node_name: Node name, for the message.
            value: The value given.

        Returns:
            The value, unchanged.

        Raises:
            ParameterError: Wrong type, NaN, out of range or not among the choices; for a
                list, an element of the wrong type or not finite, or the wrong length.
        """
        where = f'{node_name}.{self.name}'
        _check_size(where, value)
        want = type(self.default)
        if want is list:
            return self._check_list(where, value)
        if want is float and isinstance(value, int) and not isinstance(value, bool):
            msg = f'{where}: expected a double, got the integer {value} (write {value}.0)'
            raise ParameterError(msg)
        if isinstance(value, bool) is not (want is bool) or not isinstance(value, want):
            msg = (f'{where}: expected {_KINDS[want]}, got {shown(value)}; '
                   f'allowed: {self.allowed()}')
            raise ParameterError(msg)
        if isinstance(value, int | float) and not isinstance(value, bool):
            lo = -math.inf if self.low is None else self.low
            hi = math.inf if self.high is None else self.high
            try:
                check_range(where, value, lo, hi, unit=self.unit)
            except RangeError as e:
                raise ParameterError(str(e)) from None
        if self.choices and value not in self.choices:
            msg = f'{where} = {shown(value)} is not allowed; allowed: {self.allowed()}'
            raise ParameterError(msg)
        return value

    def _check_list(self, where: str, value: Any) -> ParamValue:
        """A list parameter: a list of the default's element type, finite, of its size."""
        if not isinstance(value, list):
            msg = f'{where}: expected {self.allowed()}, got {shown(value)}'
            raise ParameterError(msg)
        default = self.default
        item = type(default[0]) if isinstance(default, list) and default else str
        for v in value:
            if item is float and isinstance(v, int) and not isinstance(v, bool):
                msg = f'{where}: expected {self.allowed()}, got the integer {v} (write {v}.0)'
                raise ParameterError(msg)
            if isinstance(v, bool) is not (item is bool) or not isinstance(v, item):
                msg = f'{where}: expected {self.allowed()}, got {shown(value)}'
                raise ParameterError(msg)
            if isinstance(v, float) and not math.isfinite(v):
                msg = f'{where} = {shown(value)} holds a value that is not finite'
                raise ParameterError(msg)
        if self.size is not None and len(value) != self.size:
            msg = f'{where}: expected {self.allowed()}, got {len(value)}: {shown(value)}'
            raise ParameterError(msg)
        return value


P = ParamSpec
_SEED = P('seed', 1, 'seed of the random errors drawn for this run', '', 0, 2**31 - 1)
_OUTPUT_RATE = P('output_rate_hz', 100.0, 'rate of the odometry, roll and /clock outputs', 'Hz',
                 1.0, 1000.0)
_TRANSPORT = (
    P('transport_latency_s', 0.0, 'fixed part of the latency from this board to the host '
      '(receive time = send time + latency; 0 with the random part: delivered when sent)',
      's', 0.0, 1.0),
    P('transport_random_s', 0.0, 'mean of the exponential part of that latency', 's',
      0.0, 0.1),
    P('stall_start_s', 0.0, 'start of a stall of the link to the host, from t0 (every message '
      'sent in it arrives at its end, in order)', 's', 0.0, 7200.0),
    P('stall_duration_s', 0.0, 'length of that stall (0: none)', 's', 0.0, 1.0),
)
TRANSPORT_PARAMETERS = tuple(spec.name for spec in _TRANSPORT)
"""A simulator's parameters of its board's link to the host (models.timing.StreamTiming's)."""
_IMU_TIME_BASE = (
    P('imu_time_base', 'fitted', 'the IMU sample interval each /imu/data sample is integrated '
      'over: fitted (a robust line through stamp against sample count over the last '
      'imu_time_base_window_s; host stamps with jitter) or stamps (each sample\'s own stamp '
      'step; hardware stamps at the sample instant)', choices=('fitted', 'stamps')),
    P('imu_time_base_window_s', 60.0, 'span of IMU stamps the sample period is fitted over '
      '(a sliding window, refitted every 256 samples)', 's', 0.1, 1e6),
)
IMU_MOUNTING = P('imu_mounting_rpy_deg', [0.0, 0.0, 0.0], 'rotation body ← IMU as ROS roll, '
                 'pitch, yaw (v_body = Rz(yaw)·Ry(pitch)·Rx(roll)·v_imu), applied to /imu/data '
                 'wherever it is read: graph-wide, in the parameters file\'s /** section', '°',
                 size=3)
_IMU_PERIOD = P('imu_period_s', 0.0, 'fitted time base of an irregular /imu/data (steps not '
                'whole periods): the period every sample counts, known in advance (rollsf '
                'replay: the whole bag\'s fit); 0: fitted from the stamps as they come',
                's', 0.0, 10.0)

IMU_SIMULATOR: tuple[ParamSpec, ...] = (
    P('profile', 'level_cruise', 'flight profile', choices=(
        'spin', 'spin_decay', 'level_cruise', 'spin_cone', 'ballistic')),
    P('rate_hz', 1000.0, 'IMU sample rate (a run needs ≥ 75.4 Hz: the gimbal model steps its '
      'loop at the IMU sample interval)', 'Hz', 50.0, 20000.0),
    P('duration_s', 60.0, 'flight duration', 's', 0.01, 7200.0),
    P('spin_rate_dps', 3600.0, 'roll (spin) rate at the start of the flight', '°/s', 0.0, 20000.0),
    P('spin_rate_end_dps', 1800.0, 'spin rate at the end of the flight (spin_decay)', '°/s',
      0.0, 20000.0),
    P('spin_ramp', 'linear', 'law of the spin from spin_rate_dps to spin_rate_end_dps '
      '(spin_decay; level_cruise when the two differ)', choices=('linear', 'exponential',
                                                                 'hold_ramp')),
    P('spin_hold_s', 0.0, 'hold of the start rate before the ramp (spin_ramp hold_ramp)', 's',
      0.0, 7200.0),
    P('speed_mps', 250.0, 'speed (level_cruise), launch speed (ballistic)', 'm/s', 0.0, 3000.0),
    P('heading_deg', 0.0, 'heading, clockwise from north', '°', -360.0, 360.0),
    P('elevation_deg', 45.0, 'launch elevation (ballistic)', '°', 0.0, 85.0),
    P('maneuver_g', 0.0, 'peak lift of a weave manoeuvre, normal to the velocity (ballistic; '
      '0: none)', 'g', 0.0, 200.0),
    P('maneuver_start_s', 20.0, 'start of the weave (ballistic)', 's', 0.0, 7200.0),
    P('maneuver_duration_s', 10.0, 'length of the weave (ballistic)', 's', 0.0, 7200.0),
    P('maneuver_period_s', 1.0, 'period P of the weave: lift = maneuver_g·sin(2π t/P), '
      'pull-up first (ballistic)', 's', 0.001, 3600.0),
    P('cone_half_angle_deg', 5.0, 'half-angle β of the coning motion (spin_cone)', '°', 0.0, 45.0),
    P('cone_rate_hz', 1.0, 'coning rate (spin_cone)', 'Hz', 0.0, 100.0),
    P('gravity_model', 'wgs84', 'gravity model of truth and strapdown',
      choices=('wgs84', 'constant')),
    P('latitude_deg', 50.45, 'reference latitude of the local ENU frame', '°', -90.0, 90.0),
    P('alignment', 'leveling', 'the SINS\'s initial attitude: perfect (the truth at t0, no '
      'pre-launch), leveling (roll and pitch from the accelerometers at rest, heading from the '
      'launcher\'s azimuth; the platform gyro\'s bias calibrated at rest against the Earth '
      'rate), or two_position (leveling in two positions 180° apart in roll, which cancels the '
      'lateral accelerometer biases)', choices=('perfect', 'leveling', 'two_position')),
    P('prelaunch_s', 120.0, 'time at rest on the launcher before t0 (latitude_deg, azimuth '
      'heading_deg, elevation the flight\'s at t0): leveling and the platform gyro\'s bias '
      'calibration (not with alignment perfect)', 's', 1.0, 86400.0),
    P('launcher_azimuth_sigma_deg', 0.05, '1σ of the launcher\'s surveyed azimuth: the '
      'SINS\'s heading error at t0 (drawn per seed)', '°', 0.0, 10.0),
    P('two_position_index_deg', 0.01, '1σ of the 180° roll turn of a two-position leveling '
      '(the launcher\'s index; half of it is left in roll)', '°', 0.0, 10.0),
    P('imu_model', 'siimu02', 'IMU error model preset', choices=('siimu02', 'perfect')),
    P('roll_gyro_sf_error_ppm', 600.0, 'roll (x) gyro scale-factor error', 'ppm', -1e5, 1e5),
    P('gyro_noise_scale', 1.0, 'simulated gyros\' turn-on bias, bias instability and ARW '
      'relative to the datasheet (the sf_corrector filter assumes its own figures)', '',
      0.0, 100.0),
    P('gyro_g_sensitivity_dph_per_g', 1.0, '1σ of each SINS gyro\'s g-sensitivity to the '
      'axial specific force, drawn per axis (siimu02; no datasheet figure: the stated '
      'assumption)', '°/h/g', 0.0, 1000.0),
    _SEED,
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    P('drop_fraction', 0.0, 'share of /imu/data samples lost at random (the truth keeps '
      'them)', '', 0.0, 0.5),
    P('burst_start_s', 0.0, 'start of a burst of lost /imu/data samples, from t0', 's',
      0.0, 7200.0),
    P('burst_duration_s', 0.0, 'length of that burst (0: none)', 's', 0.0, 60.0),
    *_TRANSPORT,
    _OUTPUT_RATE,
    P('publish_clock', True, 'publish /clock at the output rate (false: another node is the '
      'host\'s clock, the host_link of a graph whose messages reach the host over a link)'),
    P('real_time_factor', 1.0, 'pace of a stand-alone simulator (sim s per wall s)', '',
      0.01, 1000.0),
    P('wait_for_readers', 0, 'stand-alone: start once /imu/data has this many readers', '',
      0, 1000),
    P('start_delay_s', 1.0, 'stand-alone: then wait this long for the rest of the graph', 's',
      0.0, 600.0),
)

GIMBAL_SIMULATOR: tuple[ParamSpec, ...] = (
    P('encoder_cpr', 2500, 'encoder cycles per revolution (×4 decoding)', 'CPR', 1, 1_000_000),
    P('encoder_error_arcmin', 20.0, 'amplitude of the angle-periodic encoder error', 'arcmin',
      0.0, 600.0),
    P('gyro_noise_scale', 1.0, 'simulated platform gyro\'s bias repeatability, bias '
      'instability and ARW relative to the datasheet (the sf_corrector filter assumes its own '
      'figures)', '', 0.0, 100.0),
    P('gyro_sf_error_ppm', 280.0, 'simulated platform gyro SF error 1σ, drawn once per run '
      '(a gyro calibrated before flight: what the calibration leaves)', 'ppm', 0.0, 100000.0),
    P('friction_scale', 1.0, 'bearing friction relative to nominal (larger: platform lags)', '',
      0.0, 10000.0),
    P('g_sensitivity_dph_per_g', 1.0, '1σ of the platform gyro\'s g-sensitivity to the change '
      'of lateral load since t0, drawn per unit (no datasheet figure: the stated assumption)',
      '°/h/g', 0.0, 1000.0),
    P('rate_modulation_dps', 0.0, 'amplitude of a square-wave platform rate setpoint ±a (0: '
      'off, the loop nulls the platform rate); where the motor cannot hold the platform it '
      'still swings between its dragged rate and +a, which lets the filter calibrate the '
      'platform gyro\'s SF', '°/s', 0.0, 299.0),
    P('rate_modulation_period_s', 2.0, 'period of that square wave', 's', 0.001, 3600.0),
    P('ground_calibration_s', 0.0, 'pre-launch calibration of the platform gyro\'s SF: with the '
      'body at rest the motor swings the platform ±295 °/s (2.5 s period) this long and the '
      'board fits the gyro against the encoder; from launch on it reports the reading divided '
      'by 1 + ŝ_g (0: off; else at least 7.5 s; 60 s leaves ≈1.2 ppm 1σ: set '
      'sf_corrector.gimbal_sf_error_ppm to 1.5)', 's', 0.0, 3600.0),
    P('prelaunch_s', 0.0, 'time at rest before launch over which the board calibrates its '
      'gyro\'s bias against the Earth rate (a Kalman filter: the bias at launch, not a window '
      'mean); from launch on it reports the reading less b̂ (0: off; rollsf: '
      'imu_simulator.prelaunch_s unless the alignment is perfect)', 's', 0.0, 86400.0),
    P('launcher_earth_rate_dph', 0.0, 'the Earth rate along the spin axis on the launcher '
      '(rollsf: from imu_simulator.latitude_deg, heading_deg and the launch elevation)', '°/h',
      -15.05, 15.05),
    P('launch_bias_shift_dph', 3.0, '1σ of the platform gyro bias\'s shift at launch (drawn; '
      'what the calibration at rest cannot see)', '°/h', 0.0, 1000.0),
    P('bias_calibration_sigma_dph', 3.0, 'stated 1σ of the bias calibration at rest (the Kalman '
      'lanes\' prior with the launch shift); the pre-launch must be long enough to reach it',
      '°/h', 0.01, 1000.0),
    _SEED,
    _OUTPUT_RATE,
    P('encoder_rate_hz', 0.0, 'encoder sample rate (0: on the IMU samples, same stamps)', 'Hz',
      0.0, 100000.0),
    P('gyro_rate_hz', 0.0, 'platform gyro sample rate, at most the IMU rate (0: on the IMU '
      'samples, same stamps)', 'Hz', 0.0, 20000.0),
    P('stamp_latency_s', 0.0, 'latency of the gimbal board\'s stamps after the true sample '
      'instant', 's', -0.1, 0.1),
    P('stamp_jitter_s', 0.0, '1σ of the Gaussian jitter of each gimbal stamp', 's', 0.0, 0.001),
    P('clock_drift_ppm', 0.0, 'drift of a free-running gimbal clock against the IMU\'s (0: '
      'stamped by the flight computer)', 'ppm', -1000.0, 1000.0),
    P('drop_fraction', 0.0, 'share of each gimbal stream\'s samples lost at random', '',
      0.0, 0.5),
    P('burst_start_s', 0.0, 'start of a burst in which both gimbal streams are lost, from t0',
      's', 0.0, 7200.0),
    P('burst_duration_s', 0.0, 'length of that burst (0: none)', 's', 0.0, 60.0),
    *_TRANSPORT,
)

SF_CORRECTOR: tuple[ParamSpec, ...] = (
    P('period_s', 5.0, 'correction period Δt', 's', 0.01, 3600.0),
    P('aiding_period_s', 0.1, 'correction period of an aided lane (kalman_aided): K, bias and '
      'roll corrections at this period once the filter\'s gates pass (the paper lane keeps '
      'period_s)', 's', 0.002, 3600.0),
    P('max_roll_step_deg', 0.05, 'largest roll correction of an aided lane after its first: '
      'a larger one is spread over the next intervals', '°', 1e-6, 360.0),
    P('method', 'paper', 'estimator: the paper (K = 1 − Δ1), its exact inverse 1/(1 + Δ1), '
      'a Kalman filter over every sample (SF and bias), or that filter also resetting the '
      'lane roll (default: the lane\'s name, when it is one of these)',
      choices=('paper', 'paper_exact', 'kalman', 'kalman_aided')),
    P('gimbal_gyro_range_dps', 300.0, 'range of the platform MEMS gyro (saturation test)', '°/s',
      1.0, 100000.0),
    P('encoder_cpr', 2500, 'encoder resolution the Kalman filter assumes (quantisation noise)',
      'CPR', 1, 1_000_000),
    P('encoder_harmonics', 2, 'harmonics of the encoder error the Kalman filter estimates', '',
      0, 16),
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    *_IMU_TIME_BASE,
    IMU_MOUNTING,
    P('gimbal_joint_name', '', 'the gimbal\'s joint in /gimbal/joint_states, picked by name '
      '(empty: the first joint of each message)'),
    P('gimbal_time_offset_s', 0.0, 'calibrated offset of the gimbal stamps after the IMU\'s '
      '(taken off them; the Kalman lanes\' time-offset prior)', 's', -0.1, 0.1),
    P('gimbal_time_offset_sigma_s', 1e-4, '1σ of that calibration (Kalman lanes: prior of the '
      'time-offset state; 0: not estimated)', 's', 0.0, 0.01),
    P('gimbal_clock_drift_sigma_ppm', 0.0, 'prior 1σ of a gimbal clock drift (Kalman lanes; 0: '
      'not estimated, one clock)', 'ppm', 0.0, 1000.0),
    P('gimbal_clock', 'shared', 'the gimbal board\'s clock: shared with the IMU\'s (hardware '
      'synchronised or PPS-disciplined stamps: no drift assumed), or measured against the '
      'host from each message\'s receive time and the gimbal stamps mapped onto the IMU\'s '
      '(offline chain: rollsf montecarlo)', choices=('shared', 'measured')),
    P('gimbal_stamp_jitter_s', 0.0, '1σ of the gimbal stamp jitter the Kalman filter assumes '
      '(measurement noise ω·σ)', 's', 0.0, 0.001),
    P('encoder_fit_window_s', 0.0, 'window of the straight-line fit that reads the encoder at '
      'an IMU stamp, averaging its stamp jitter (0: the two readings either side)', 's',
      0.0, 0.1),
    # What the Kalman filter assumes of the sensors (datasheet values: RollFilterConfig's
    # defaults), apart from what the simulators draw, so that a mismatch can be flown.
    P('sf_error_ppm', 600.0, 'roll-gyro SF error 1σ the Kalman filter assumes', 'ppm',
      0.0, 100000.0),
    P('bias_dph', 150.0, 'roll-gyro turn-on bias 1σ the Kalman filter assumes', '°/h',
      0.0, 100000.0),
    P('bias_instability_dph', 100.0, 'roll-gyro bias instability (IEEE 952 B) the Kalman '
      'filter assumes', '°/h', 0.0, 100000.0),
    P('angle_random_walk_deg_rt_h', 0.5, 'roll-gyro ARW the Kalman filter assumes', '°/√h',
      1e-6, 1000.0),
    P('gimbal_bias_dph', 10.0, 'platform gyro bias repeatability 1σ the Kalman filter assumes',
      '°/h', 0.0, 100000.0),
    P('gimbal_bias_instability_dph', 7.0, 'platform gyro in-run bias stability the Kalman '
      'filter assumes', '°/h', 0.0, 100000.0),
    P('gimbal_angle_random_walk_deg_rt_h', 0.15, 'platform gyro ARW the Kalman filter assumes',
      '°/√h', 0.0, 1000.0),
    P('gimbal_bias_margin', 2.0, 'factor on both platform gyro bias figures the Kalman filter '
      'assumes: no innovation checks them and the roll\'s 1σ rests on them (2: honest up to '
      '2× the datasheet)', '', 1.0, 100.0),
    P('gimbal_sf_error_ppm', 280.0, 'platform gyro SF error 1σ the Kalman filter assumes',
      'ppm', 0.0, 100000.0),
    P('encoder_error_arcmin', 20.0, 'encoder error amplitude the Kalman filter assumes (prior '
      '1σ of each harmonic)', 'arcmin', 0.0, 600.0),
    P('initial_roll_sigma_deg', 0.0, 'roll 1σ of the SINS\'s alignment at t0 the Kalman filter '
      'carries: common to the SINS and the platform (set from the leveled roll), seen by no '
      'measurement (rollsf: from imu_simulator.alignment; 0: a perfect start)', '°', 0.0, 90.0),
    P('gimbal_bias_calibration_dph', 0.0, 'stated 1σ of the platform gyro bias calibration at '
      'rest the Kalman filter assumes: its bias prior is then this and launch_bias_shift_dph '
      'instead of gimbal_bias_dph (0: not calibrated; rollsf: '
      'gimbal_simulator.bias_calibration_sigma_dph unless the alignment is perfect)', '°/h',
      0.0, 1000.0),
    P('launch_bias_shift_dph', 3.0, '1σ of the platform gyro bias\'s shift at launch the Kalman '
      'filter assumes (with a calibration at rest)', '°/h', 0.0, 1000.0),
    P('nis_gate', 1.5, 'Kalman lanes: mean NIS of an interval above which the filter is '
      'inconsistent: the measurement noise is inflated by that NIS (×100 at most per '
      'interval) from the interval\'s start, which is filtered again, and from then on; said '
      'on /diagnostics (0: never)', '', 0.0, 1000.0),
    P('max_gap_s', 0.1, 'longest gap of a stream that is bridged; an interval with a longer '
      'one is rejected (gap)', 's', 0.001, 10.0),
    P('input_timeout_s', 1.0, 'IMU stamps the gimbal streams may lag before their samples '
      'are given up on (ERROR on /diagnostics)', 's', 0.01, 3600.0),
    P('input_wall_timeout_s', 5.0, 'wall seconds without any input while its writers are '
      'still in the graph after which the corrector says so (ERROR on /diagnostics; 0: '
      'never); keep it above the simulator\'s 3 s wait for its last acknowledgements', 's',
      0.0, 3600.0),
)

SINS_INTEGRATOR: tuple[ParamSpec, ...] = (
    _OUTPUT_RATE,
    P('use_correction', True, 'apply the K published on sf/correction (false: a lane without '
      'correction, the default of a lane named raw)'),
    P('use_bias', False, 'also subtract the roll-gyro bias published on sf/bias (rollsf: set '
      'from the lane\'s method)'),
    P('use_roll_aiding', False, 'also add the roll corrections published on sf/roll_correction '
      '(rollsf: set from the lane\'s method)'),
    P('correction_period_s', 5.0, 'period of the corrector feeding this lane (rollsf: its '
      'sf_corrector.period_s; another value is an error)', 's', 0.01, 3600.0),
    P('imu_sample_kind', 'average', 'what a /imu/data sample carries: the average rate and '
      'specific force over its sample interval, or their instantaneous (filtered) values at '
      'its stamp', choices=('average', 'instantaneous')),
    *_IMU_TIME_BASE,
    _IMU_PERIOD,
    IMU_MOUNTING,
    P('correction_wait_s', 1.0, 'IMU stamps past an interval\'s end after which its K is '
      'overdue: the lane goes on with its last K and says so', 's', 0.0, 3600.0),
    P('input_wall_timeout_s', 5.0, 'wall seconds without /imu/data while its writer is still '
      'in the graph after which the lane says it cannot go on (ERROR on /diagnostics; 0: '
      'never); keep it above the simulator\'s 3 s wait for its last acknowledgements', 's',
      0.0, 3600.0),
    P('coning', True, 'coning compensation in the attitude update'),
    P('sculling', True, 'sculling compensation in the velocity update'),
    P('gravity_model', 'wgs84', 'gravity model', choices=('wgs84', 'constant')),
    P('latitude_deg', 50.45, 'reference latitude of the local ENU frame', '°', -90.0, 90.0),
    P(
        'initial_attitude',
        [1.0, 0.0, 0.0, 0.0],
        'initial quaternion body→ENU [w, x, y, z]',
        size=4,
    ),
    P('initial_velocity', [0.0, 0.0, 0.0], 'initial ENU velocity', 'm/s', size=3),
    P('initial_position', [0.0, 0.0, 0.0], 'initial ENU position', 'm', size=3),
    P('initial_roll', 0.0, 'initial unwrapped roll angle', 'rad', -1e9, 1e9),
    P('initial_time', 0.0, 'time of the initial state (the flight start t0)', 's', 0.0, 1e10),
    P('initial_time_ns', 0, 'the same, exact in ns (overrides initial_time when > 0; for '
      'bags stamped with wall-clock time)', 'ns', 0, 2**62),
)

RECORDER: tuple[ParamSpec, ...] = (
    P('output_dir', '', 'bag folder to create (rosbag2 layout; it must not exist); empty: '
      'bags/<UTC time> (rollsf run: --out)'),
    P('topics', [], 'topics to record; empty: every topic, discovered periodically (rollsf '
      'run: the run\'s topics)'),
    P('compression', 'zstd', 'MCAP chunk compression', choices=('zstd', 'none')),
    P('discovery_period_s', 0.2, 'period of the poll for new publishers (wall clock)', 's',
      0.01, 60.0),
    P('min_free_mib', 1.0, 'stop recording (bag closed, readable) below this free disk space '
      '(0: never)', 'MiB', 0.0, 1e6),
)
"""The recorder's parameters; `output_dir` and `topics` are the run's own in `rollsf run`."""

NODES: dict[str, tuple[ParamSpec, ...]] = {
    'imu_simulator': IMU_SIMULATOR,
    'gimbal_simulator': GIMBAL_SIMULATOR,
    'sf_corrector': SF_CORRECTOR,
    'sins_integrator': SINS_INTEGRATOR,
    'recorder': RECORDER,
}
LANE_NODES = ('sf_corrector', 'sins_integrator')
"""The nodes of a lane: one of each in every lane's namespace, `/<lane>/<node>`."""

check_records(NODES)  # at every import: a parameter added to one and not the other fails here

RUN: tuple[ParamSpec, ...] = (
    P('lanes', ['raw', 'paper'], 'lanes of the run, each a namespace: its method is '
      '/<lane>/sf_corrector.method; a lane named after a method (or raw: no correction) '
      'needs none'),
)
"""The runner's own section, `rollsf:` in a parameters file (no node of that name exists)."""


def default_config_path() -> Path:
    """The embedded default configuration, `config/flight.yaml`.

    In the source tree when there is one; else the copy a wheel carries as package data
    (`rollsf_ros/data/flight.yaml`, put there by setup.py's build step); else where colcon
    installed it (`share/rollsf_ros/config`).
    """
    here = Path(__file__).resolve().parent
    in_tree = here.parent / 'config' / 'flight.yaml'
    if in_tree.is_file():
        return in_tree
    packaged = here / 'data' / 'flight.yaml'
    if packaged.is_file():
        return packaged
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('rollsf_ros')) / 'config' / 'flight.yaml'
    except (ImportError, LookupError, OSError):
        return in_tree


def _spec(node: str, name: str) -> ParamSpec:
    specs = RUN if node == 'rollsf' else NODES.get(node)
    if specs is None:
        msg = f'unknown node {shown(node)}: the nodes are {", ".join(["rollsf", *NODES])}'
        raise ParameterError(msg)
    for spec in specs:
        if spec.name == name:
            return spec
    names = ', '.join(s.name for s in specs)
    msg = f'{node} has no parameter {shown(name)}; its parameters are: {names}'
    raise ParameterError(msg)


WILDCARD_NAMESPACES = ('', '/', '**', '/**', '*', '/*')
"""Namespaces of a parameters-file key that match the node in every lane (`/**/sf_corrector`;
`/*/` matches one namespace token, which a lane is)."""
LANE_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')
"""A lane is a namespace: one ROS name token (no leading digit; `_` would hide its topics)."""
METHODS = next(s.choices for s in SF_CORRECTOR if s.name == 'method')
"""The sf_corrector methods: the names a lane may have without setting its method."""
RAW = 'raw'
"""The lane name that means no correction when nothing else is set."""


GRAPH_SECTIONS = ('/**', '**')
"""Parameters-file keys of the section every node reads (ROS 2's `/**:`)."""
GRAPH_WIDE = ('imu_mounting_rpy_deg',)
"""The parameters a `/**` section may set: one value for every node that declares them."""


def _graph_wide(name: str, value: Any, out: dict[tuple[str | None, str], dict[str, Any]]
                ) -> None:
    """A `/**` parameter, checked and given to every lane node (`/**/` of each)."""
    if name not in GRAPH_WIDE:
        msg = (f'/**: {name!r} is not a graph-wide parameter (the /** section sets '
               f'{", ".join(GRAPH_WIDE)}): set it in its node\'s section')
        raise ParameterError(msg)
    for node in LANE_NODES:
        out.setdefault((None, node), {})[name] = _spec(node, name).check('/**', value)


def _node_key(key: str) -> tuple[str | None, str]:
    """A parameters-file node key as (lane, node); lane None for the root or a wildcard.

    `sf_corrector`, `/sf_corrector`, `/**/sf_corrector` → (None, 'sf_corrector');
    `/paper_1s/sf_corrector` → ('paper_1s', 'sf_corrector').

    Raises:
        ParameterError: A namespace on a node that is not a lane's, or one that is not a
            lane name.
    """
    namespace, _, node = key.strip().rpartition('/')
    if namespace in WILDCARD_NAMESPACES:
        return None, node
    lane = namespace.removeprefix('/')
    if node not in LANE_NODES:
        msg = f'{shown(key)}: {node} runs in the root namespace: write {node} or /**/{node}'
        raise ParameterError(msg)
    if not LANE_NAME.fullmatch(lane):
        msg = (f'{shown(key)}: {shown(lane)} is not a lane name (a letter, then letters, '
               f'digits and _): write /<lane>/{node}')
        raise ParameterError(msg)
    return lane, node


@dataclass(frozen=True)
class RunConfig:
    """The validated parameters of a run.

    Attributes:
        nodes: By node: the root and `/**/` values (what every lane starts from).
        lanes: The lanes, in order.
        source: The parameters file read.
        lanes_nodes: By lane, then by lane node (`sf_corrector`, `sins_integrator`): the
            lane's own parameters, its `/<lane>/<node>` sections over the `/**/` ones. A
            lane without correction has no `sf_corrector`.
    """

    nodes: dict[str, dict[str, Any]]
    lanes: tuple[str, ...]
    source: str
    lanes_nodes: dict[str, dict[str, dict[str, Any]]]

    def get(self, node: str, name: str) -> Any:
        """One parameter value of a root node (or the `/**/` value of a lane node)."""
        return self.nodes[node][name]

    def lane_params(self, lane: str, node: str) -> dict[str, Any]:
        """A lane node's parameters.

        Raises:
            KeyError: Not a lane of the run, or its `sf_corrector` when it has none.
        """
        return self.lanes_nodes[lane][node]

    @property
    def imu_simulator(self) -> ImuSimulatorParams:
        """imu_simulator's parameters."""
        return ImuSimulatorParams.of(self.nodes['imu_simulator'])

    @property
    def gimbal_simulator(self) -> GimbalSimulatorParams:
        """gimbal_simulator's parameters (as configured: the pre-launch's not added)."""
        return GimbalSimulatorParams.of(self.nodes['gimbal_simulator'])

    @property
    def recorder(self) -> RecorderParams:
        """The recorder's parameters."""
        return RecorderParams.of(self.nodes['recorder'])

    def corrector(self, lane: str) -> SfCorrectorParams:
        """A corrected lane's sf_corrector parameters.

        Raises:
            KeyError: Not a lane of the run, or a lane without correction.
        """
        return SfCorrectorParams.of(self.lanes_nodes[lane]['sf_corrector'])

    def integrator(self, lane: str) -> SinsIntegratorParams:
        """A lane's sins_integrator parameters.

        Raises:
            KeyError: Not a lane of the run.
        """
        return SinsIntegratorParams.of(self.lanes_nodes[lane]['sins_integrator'])

    def method(self, lane: str) -> str | None:
        """The sf_corrector method of a lane; None for a lane without correction."""
        corrector = self.lanes_nodes[lane].get('sf_corrector')
        return None if corrector is None else str(corrector['method'])

    def period(self, lane: str) -> float:
        """The paper's Δt of a lane, s: the window its figures are taken over.

        Its corrector's `period_s` (an aided lane's too, which corrects more often:
        :attr:`SfCorrectorParams.correction_period_s`); for a lane without correction the
        `/**/` one, as for the others.
        """
        corrector = self.lanes_nodes[lane].get('sf_corrector', self.nodes['sf_corrector'])
        return SfCorrectorParams.of(corrector).period_s

    @property
    def methods(self) -> dict[str, str | None]:
        """Each lane's method (None: no correction), in lane order."""
        return {lane: self.method(lane) for lane in self.lanes}

    @property
    def corrected(self) -> tuple[str, ...]:
        """The lanes with a sf_corrector."""
        return tuple(lane for lane in self.lanes if self.method(lane) is not None)


def load_config(path: Path | None = None, sets: Sequence[str] = ()) -> RunConfig:
    """Read a ROS 2 parameters file and `NODE.PARAM=VALUE` overrides into a RunConfig.

    A lane node's parameters come from its `/<lane>/<node>` section over the `/**/` one
    (whatever their order in the file); on each level a `--set` over the file.

    Args:
        path: The parameters file; the embedded default when None.
        sets: Overrides, each `NODE.PARAM=VALUE` with VALUE in YAML syntax; NODE may be
            `/<lane>/sf_corrector` or `/<lane>/sins_integrator` (that lane only).

    Returns:
        Every node's parameters: defaults, then the file, then the overrides.

    Raises:
        ParameterError: The file is missing or malformed, or a name or value is invalid.
    """
    path = path or default_config_path()
    try:
        doc = load_yaml(read_text(path))
    except OSError as err:
        msg = f'{path}: cannot read the configuration ({err.strerror}): give a readable --config'
        raise ParameterError(msg) from err
    except LimitError as err:
        msg = f'{path}: not read as a configuration: {err}'
        raise ParameterError(msg) from err
    except yaml.YAMLError as err:
        msg = f'{path}: not valid YAML ({str(err).splitlines()[0]})'
        raise ParameterError(msg) from err
    if not isinstance(doc, dict):
        msg = f'{path}: expected a ROS 2 parameters file (NODE: ros__parameters: ...)'
        raise ParameterError(msg)
    values: dict[str, dict[str, Any]] = {
        node: {s.name: s.default for s in specs} for node, specs in NODES.items()
    }
    values['rollsf'] = {s.name: s.default for s in RUN}
    # What was given, by (lane or None for `/**/`, node): a lane's section beats `/**/`.
    given: dict[tuple[str | None, str], dict[str, Any]] = {}
    for key, section in doc.items():
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        try:
            if not isinstance(params, dict):
                msg = f'section {shown(key)} has no ros__parameters mapping'
                raise ParameterError(msg)
            if str(key).strip() in GRAPH_SECTIONS:
                for name, value in params.items():
                    _graph_wide(str(name), value, given)
                continue
            lane, node = _node_key(str(key))
            for name, value in params.items():
                spec = _spec(node, str(name))
                given.setdefault((lane, node), {})[spec.name] = spec.check(node, value)
        except ParameterError as err:
            msg = f'{path}: {err}'  # which file said it
            raise ParameterError(msg) from err
    from_sets: dict[tuple[str | None, str], dict[str, Any]] = {}
    for item in sets:
        target, sep, text = item.partition('=')
        key, dot, name = target.partition('.')
        if not sep or not dot:
            msg = (f'--set {shown(item)}: expected NODE.PARAM=VALUE, e.g. '
                   'imu_simulator.duration_s=12.0')
            raise ParameterError(msg)
        graph = key.strip() in GRAPH_SECTIONS
        if graph and name not in GRAPH_WIDE:
            _graph_wide(name, None, from_sets)  # the error: not a graph-wide parameter
        lane, node = (None, LANE_NODES[-1]) if graph else _node_key(key)
        spec = _spec(node, name)
        try:
            value = load_yaml(text)
        except LimitError as err:
            msg = f'--set {shown(item)}: {err}'
            raise ParameterError(msg) from err
        except yaml.YAMLError as err:
            msg = f'--set {shown(item)}: the value is not valid YAML'
            raise ParameterError(msg) from err
        if isinstance(spec.default, float) and _is_int(value):
            value = float(value)  # on the command line 12 means 12.0
        elif isinstance(spec.default, float) and isinstance(value, str):
            with contextlib.suppress(ValueError):
                value = float(value)  # YAML 1.1 reads 1e-3 (no dot) and nan as strings
        elif _is_float_list(spec.default) and isinstance(value, list):
            value = [float(v) if _is_int(v) else v for v in value]  # [1, 0] means [1.0, 0.0]
        if graph:
            _graph_wide(name, value, from_sets)
            continue
        where = node if lane is None else f'/{lane}/{node}'
        from_sets.setdefault((lane, node), {})[name] = spec.check(where, value)
    for (lane, node), params in [*given.items(), *from_sets.items()]:
        if lane is None:
            values[node].update(params)
    lanes = tuple(values['rollsf']['lanes'])
    if len(set(lanes)) != len(lanes) or not 1 <= len(lanes) <= MAX_LANES:
        msg = (f'rollsf.lanes = {shown(list(lanes))}: give each lane once, at least one'
               f' and at most {MAX_LANES}')
        raise ParameterError(msg)
    for lane in lanes:
        if not LANE_NAME.fullmatch(lane):
            msg = (f'rollsf.lanes: {shown(lane)} is not a lane name (a namespace: a letter, then '
                   'letters, digits and _)')
            raise ParameterError(msg)
    # A section for a lane that is not run is kept for another --lanes; a --set is not.
    for lane, node in from_sets:
        if lane is not None and lane not in lanes:
            msg = (f'--set /{lane}/{node}: {shown(lane)} is not a lane of this run '
                   f'(rollsf.lanes: {", ".join(lanes)})')
            raise ParameterError(msg)
    wildcard = {node: {**given.get((None, node), {}), **from_sets.get((None, node), {})}
                for node in LANE_NODES}
    if 'method' in wildcard['sf_corrector']:
        msg = ('sf_corrector.method is set for every lane: a method is a lane\'s own, set it '
               'under /<lane>/sf_corrector (or name the lane after it)')
        raise ParameterError(msg)
    lanes_nodes: dict[str, dict[str, dict[str, Any]]] = {}
    for lane in lanes:
        own = {node: {**given.get((lane, node), {}), **from_sets.get((lane, node), {})}
               for node in LANE_NODES}
        lanes_nodes[lane] = _lane_nodes(lane, values, wildcard, own)
    return RunConfig(nodes=values, lanes=lanes, source=str(path), lanes_nodes=lanes_nodes)


def _lane_nodes(lane: str, values: dict[str, dict[str, Any]],
                wildcard: dict[str, dict[str, Any]], own: dict[str, dict[str, Any]]
                ) -> dict[str, dict[str, Any]]:
    """One lane's sf_corrector (when corrected) and sins_integrator parameters.

    Args:
        lane: The lane.
        values: Every node's root and `/**/` values.
        wildcard: What the `/**/` sections and --sets gave, by lane node.
        own: What the lane's own sections and --sets gave, by lane node.

    Raises:
        ParameterError: A corrected lane without a method, or an integrator period that
            is not its corrector's.
    """
    integrator = {**values['sins_integrator'], **own['sins_integrator']}
    explicit = {**wildcard['sins_integrator'], **own['sins_integrator']}
    corrected = explicit.get('use_correction', lane != RAW)
    if not corrected:
        return {'sins_integrator': {**integrator, 'use_correction': False}}
    corrector = {**values['sf_corrector'], **own['sf_corrector']}
    if 'method' not in own['sf_corrector']:
        if lane not in METHODS:
            msg = (f'rollsf.lanes: lane {shown(lane)} has no method: set one under /{lane}/'
                   f'sf_corrector (method: paper) or --set /{lane}/sf_corrector.method=paper;'
                   f' the methods are {", ".join(METHODS)}')
            raise ParameterError(msg)
        corrector['method'] = lane
    typed = SfCorrectorParams.of(corrector)
    period = typed.correction_period_s
    if 'correction_period_s' in explicit and explicit['correction_period_s'] != period:
        name = 'aiding_period_s' if typed.aided else 'period_s'
        msg = (f'/{lane}/sins_integrator.correction_period_s = '
               f'{explicit["correction_period_s"]} s is not its corrector\'s {name} = '
               f'{period} s: leave it out, the lane\'s integrator takes its corrector\'s')
        raise ParameterError(msg)
    integrator.update(use_correction=True, correction_period_s=period,
                      use_bias=typed.estimates_bias, use_roll_aiding=typed.aided)
    return {'sf_corrector': corrector, 'sins_integrator': integrator}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_float_list(default: ParamValue) -> bool:
    return isinstance(default, list) and bool(default) and isinstance(default[0], float)
