"""Strapdown IMU error model: a gyro triad and an accelerometer triad.

The IMU's configuration and named units (:func:`siimu02`, :func:`perfect`), and the running
model that measures true increments chunk by chunk. Each triad's figures are
:mod:`~rollsf_ros.models.sensor_errors`, its error terms
:mod:`~rollsf_ros.models.sensor_triad`, its range and quantisation
:mod:`~rollsf_ros.models.quantised_output`. Theory, conventions and references:
docs/models.md, "IMU error model".
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.g_sensitivity import g_sensitive_rate
from rollsf_ros.models.sensor_errors import AXES, SensorErrors, checked_scalar
from rollsf_ros.models.sensor_triad import (
    NOISE_TERMS,
    DrawnErrors,
    SensorTriad,
    spawn_streams,
)
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0, MILLI_G, PPM

__all__ = [
    'ImuConfig',
    'ImuMeasurement',
    'ImuModel',
    'perfect',
    'siimu02',
    'simulate_imu',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class ImuConfig:
    """The IMU: its gyro and accelerometer triads and its sample rate.

    Attributes:
        gyro: Gyro-triad errors (``kind='gyro'``).
        accel: Accelerometer-triad errors (``kind='accel'``).
        rate_hz: Sample rate, Hz (> 0).
        gyro_g_sensitivity: 1σ of each gyro's g-sensitivity to the axial specific force,
            (rad/s)/(m/s²), drawn per axis (0: none; :mod:`rollsf_ros.models.g_sensitivity`).
    """

    gyro: SensorErrors
    accel: SensorErrors
    rate_hz: float
    gyro_g_sensitivity: float = 0.0

    def __post_init__(self) -> None:
        """Validate the sensors' kinds and the rate.

        Raises:
            ValueError: Wrong sensor kind or a rate that is not finite and > 0.
        """
        if not isinstance(self.gyro, SensorErrors) or self.gyro.kind != 'gyro':
            msg = f"gyro must be a SensorErrors with kind='gyro', got {self.gyro!r}"
            raise ValueError(msg)
        if not isinstance(self.accel, SensorErrors) or self.accel.kind != 'accel':
            msg = f"accel must be a SensorErrors with kind='accel', got {self.accel!r}"
            raise ValueError(msg)
        r = check_range('rate_hz', self.rate_hz, 0.0, lo_open=True, unit='Hz')
        object.__setattr__(self, 'rate_hz', r)
        check_range('gyro_g_sensitivity', self.gyro_g_sensitivity, 0.0)

    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return 1.0 / self.rate_hz

    def with_roll_gyro_sf_error_ppm(self, sf_error_ppm: float) -> ImuConfig:
        """The same IMU with the roll (x) gyro's scale-factor error set exactly.

        The x-axis SF error becomes ``sf_error_ppm`` with no random part; y and z are kept.

        Args:
            sf_error_ppm: Roll-gyro scale-factor error, ppm.

        Returns:
            A new :class:`ImuConfig`.

        Raises:
            ValueError: NaN or out of [-1e5, 1e5] ppm (the node's ``roll_gyro_sf_error_ppm``).
        """
        sf = checked_scalar(
            'gyro', 'scale_factor_error', 'roll_gyro_sf_error_ppm', sf_error_ppm, PPM
        )
        g = self.gyro
        gyro = dataclasses.replace(
            g,
            scale_factor_error=(sf, g.scale_factor_error[1], g.scale_factor_error[2]),
            scale_factor_error_sigma=(0.0, *g.scale_factor_error_sigma[1:]),
        )
        return dataclasses.replace(self, gyro=gyro)

    def check_measurement_range(
        self, *, max_rate: ArrayLike = 0.0, max_specific_force: ArrayLike = 0.0
    ) -> None:
        """Raise if the configured ranges cannot hold the flight's largest inputs.

        Args:
            max_rate: Largest |angular rate| per axis (or one value for all), rad/s.
            max_specific_force: Largest |specific force| per axis (or one value), m/s².

        Raises:
            ValueError: A range is smaller than the input it must hold; the message says
                which axis and what to set.
        """
        checks = (
            ('gyro', self.gyro, max_rate, 'range_dps', DEG, '°/s', 'rad/s'),
            ('accel', self.accel, max_specific_force, 'range_g', G0, 'g', 'm/s²'),
        )
        for kind, errors, value, name, factor, unit, si in checks:
            need = np.broadcast_to(np.abs(np.asarray(value, dtype=np.float64)), (3,))
            for i, axis in enumerate(AXES):
                have = errors.measurement_range[i]
                if not need[i] <= have:
                    what = 'spin rate' if (kind == 'gyro' and i == 0) else 'input'
                    msg = (
                        f'{kind} {name} {have / factor:g} on the {axis} axis cannot hold the '
                        f'{what} {need[i] / factor:g} {unit}: set {kind} {name} >= '
                        f'{need[i] / factor:g} (measurement_range >= {need[i]:.6g} {si})'
                    )
                    raise ValueError(msg)

    def check_truth(self, delta_theta_true: ArrayLike, delta_v_true: ArrayLike, dt: float) -> None:
        """:meth:`check_measurement_range` for the largest average rates in a truth record.

        Args:
            delta_theta_true: True angle increments, (N+1, 3), rad.
            delta_v_true: True velocity increments, (N+1, 3), m/s.
            dt: Sample interval, s.

        Raises:
            ValueError: A range cannot hold the record.
        """
        dth = _as_increments('delta_theta_true', delta_theta_true)
        dv = _as_increments('delta_v_true', delta_v_true)
        if dth.shape[0] == 0:
            return
        self.check_measurement_range(
            max_rate=np.max(np.abs(dth), axis=0) / dt,
            max_specific_force=np.max(np.abs(dv), axis=0) / dt,
        )


def siimu02(rate_hz: float = 1000.0, *, roll_gyro_sf_error_ppm: float = 600.0) -> ImuConfig:
    """Collins Aerospace SIIMU02, as used in the paper (METHOD.md), plus assumed figures.

    From the paper: gyro range ±9000 °/s, gyro bias instability 100 °/h (taken as IEEE 952
    B: GM σ = 107.6 °/h, Allan floor 66.4 °/h), roll-gyro SF error 600 ppm (here the fixed
    value of the x gyro, so that every run has the paper's error; change it with
    ``roll_gyro_sf_error_ppm``).

    Assumed, not from the paper (typical tactical MEMS IMU figures): gyro turn-on bias 1σ
    150 °/h; GM correlation time 100 s (Allan peak near 190 s); ARW 0.5 °/√h; RRW 10 °/h/√h;
    y/z gyro SF error 1σ 600 ppm; misalignment 1σ 0.1 mrad per element (after calibration;
    note at 3600 °/s this couples 0.36 °/s into y and z); angle LSB 2^-20 rad (0.2″, below
    the ARW's 4.6 µrad per 1 ms sample). Accelerometers: range ±100 g, turn-on bias 1σ
    2 mg, bias instability 0.1 mg with T_c = 100 s, VRW 0.05 m/s/√h, no RRW, SF error 1σ
    300 ppm, misalignment 1σ 0.1 mrad, velocity LSB 2^-18 m/s (3.8 µm/s, below the VRW's
    26 µm/s per 1 ms sample).

    Args:
        rate_hz: Sample rate, Hz (the project runs at 1 kHz).
        roll_gyro_sf_error_ppm: Fixed scale-factor error of the x (roll) gyro, ppm.

    Returns:
        The IMU configuration.
    """
    gyro = SensorErrors.gyro(
        bias_sigma_dph=150.0,
        bias_instability_dph=100.0,
        bias_correlation_time_s=100.0,
        arw_deg_per_sqrth=0.5,
        rrw_dph_per_sqrth=10.0,
        sf_error_ppm=0.0,
        sf_error_sigma_ppm=(0.0, 600.0, 600.0),
        misalignment_sigma_rad=1e-4,
        range_dps=9000.0,
        quantization_rad=2.0**-20,
    )
    accel = SensorErrors.accel(
        bias_sigma_mg=2.0,
        bias_instability_mg=0.1,
        bias_correlation_time_s=100.0,
        vrw_mps_per_sqrth=0.05,
        sf_error_sigma_ppm=300.0,
        misalignment_sigma_rad=1e-4,
        range_g=100.0,
        quantization_mps=2.0**-18,
    )
    config = ImuConfig(gyro=gyro, accel=accel, rate_hz=rate_hz)
    return config.with_roll_gyro_sf_error_ppm(roll_gyro_sf_error_ppm)


def perfect(rate_hz: float = 1000.0) -> ImuConfig:
    """An error-free IMU: no bias, noise, SF, misalignment, range or quantisation.

    Its output equals the true increments exactly.

    Args:
        rate_hz: Sample rate, Hz.

    Returns:
        The IMU configuration.
    """
    return ImuConfig(
        gyro=SensorErrors(kind='gyro'), accel=SensorErrors(kind='accel'), rate_hz=rate_hz
    )



@dataclass(frozen=True, eq=False)
class ImuMeasurement:
    """Measured increments, on the time grid of the input.

    Attributes:
        delta_theta: Measured angle increments, rad, shape (n, 3).
        delta_v: Measured velocity increments, m/s, shape (n, 3).
        gyro_saturated: True where a gyro axis hit its range, shape (n, 3).
        accel_saturated: True where an accelerometer axis hit its range, shape (n, 3).
    """

    delta_theta: FloatArray
    delta_v: FloatArray
    gyro_saturated: NDArray[np.bool_]
    accel_saturated: NDArray[np.bool_]


def _as_increments(name: str, value: ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        msg = f'{name} must have shape (n, 3), got {arr.shape}'
        raise ValueError(msg)
    if not np.all(np.isfinite(arr)):
        msg = f'{name} must be finite (no NaN or inf)'
        raise ValueError(msg)
    return arr



class ImuModel:
    """A running IMU: measures true increments chunk by chunk, state carried.

    Args:
        config: The IMU.
        rng: Random generator of the run; the run's errors are drawn from it here, the
            noise on every :meth:`measure` call.
        dt: Sample interval, s; default ``1/config.rate_hz`` (must agree with it).

    Raises:
        ValueError: ``dt`` not finite and > 0 or not 1/rate_hz.
    """

    def __init__(
        self, config: ImuConfig, rng: np.random.Generator, dt: float | None = None
    ) -> None:
        if dt is None:
            dt = config.dt
        check_range('dt', dt, 0.0, lo_open=True, unit='s')
        if abs(dt * config.rate_hz - 1.0) > 1e-9:
            msg = (
                f'dt = {dt} s does not match rate_hz = {config.rate_hz} Hz: dt must be '
                f'1/rate_hz = {config.dt} s'
            )
            raise ValueError(msg)
        self.config = config
        self.dt = float(dt)
        streams = spawn_streams(rng, 2 * 3 * len(NOISE_TERMS))
        self._gyro = SensorTriad(config.gyro, rng, streams[:9], self.dt)
        self._accel = SensorTriad(config.accel, rng, streams[9:], self.dt)
        self._samples = 0
        # drawn last, always: no other draw moves with the figure
        self.gyro_g_sensitivity = config.gyro_g_sensitivity * rng.standard_normal(3)

    @property
    def gyro_drawn(self) -> DrawnErrors:
        """The gyro errors of this run (turn-on bias, SF error, misalignment)."""
        return self._gyro.drawn

    @property
    def accel_drawn(self) -> DrawnErrors:
        """The accelerometer errors of this run."""
        return self._accel.drawn

    @property
    def samples_processed(self) -> int:
        """Rows measured so far, row 0 included."""
        return self._samples

    def measure(self, delta_theta_true: ArrayLike, delta_v_true: ArrayLike) -> ImuMeasurement:
        """Measure the next chunk of true increments.

        The first row ever given is the empty interval before t[0]: it must be zeros and
        its output is zeros (no noise is drawn for it).

        Args:
            delta_theta_true: True angle increments ∫ω dt, rad, shape (n, 3).
            delta_v_true: True velocity increments ∫f dt, m/s, shape (n, 3).

        Returns:
            The measured increments and saturation flags for these n rows.

        Raises:
            ValueError: Wrong shapes, non-finite values, or a non-zero row 0.
        """
        dth = _as_increments('delta_theta_true', delta_theta_true)
        dv = _as_increments('delta_v_true', delta_v_true)
        n = dth.shape[0]
        if dv.shape[0] != n:
            msg = (
                f'delta_theta_true and delta_v_true must have the same rows, '
                f'got {n} and {dv.shape[0]}'
            )
            raise ValueError(msg)
        start = 0
        if self._samples == 0 and n > 0:
            if np.any(dth[0] != 0.0) or np.any(dv[0] != 0.0):
                msg = 'row 0 of delta_theta_true and delta_v_true (the empty interval) must be 0'
                raise ValueError(msg)
            start = 1
        out_th = np.zeros((n, 3))
        out_v = np.zeros((n, 3))
        sat_g = np.zeros((n, 3), dtype=np.bool_)
        sat_a = np.zeros((n, 3), dtype=np.bool_)
        if n > start and np.any(self.gyro_g_sensitivity != 0.0):
            # the axial load only: the lateral one turns with the spin and averages out
            dth = dth + g_sensitive_rate(self.gyro_g_sensitivity, dv[:, 0])
        if n > start:
            self._gyro.process(dth[start:], out_th[start:], sat_g[start:])
            self._accel.process(dv[start:], out_v[start:], sat_a[start:])
        self._samples += n
        return ImuMeasurement(out_th, out_v, sat_g, sat_a)

    def describe(self) -> str:
        """Configured vs drawn error figures, in datasheet units, for a run report.

        Returns:
            A small text table.
        """
        lines = [
            'sensor axis   turn-on bias: configured -> drawn     SF error: configured -> drawn'
        ]
        for triad, errors, unit, factor in (
            (self._gyro, self.config.gyro, '°/h', DEG_PER_HOUR),
            (self._accel, self.config.accel, 'mg', MILLI_G),
        ):
            d = triad.drawn
            for i, axis in enumerate(AXES):
                fixed = errors.turn_on_bias[i] / factor
                sigma = errors.turn_on_bias_sigma[i] / factor
                bias = (
                    f'{fixed:8.2f} ± {sigma:6.2f} -> {d.turn_on_bias[i] / factor:8.2f} {unit:3s}'
                )
                sf = (
                    f'{errors.scale_factor_error[i] / PPM:7.1f} ± '
                    f'{errors.scale_factor_error_sigma[i] / PPM:6.1f} -> '
                    f'{d.scale_factor_error[i] / PPM:7.1f} ppm'
                )
                lines.append(f'{errors.kind:6s} {axis}    {bias}    {sf}')
            mis = np.abs(d.misalignment[~np.eye(3, dtype=bool)]).max() * 1e3
            lines.append(
                f'{errors.kind:6s} misalignment 1σ {errors.misalignment_sigma * 1e3:.3f} mrad '
                f'-> largest drawn {mis:.3f} mrad'
            )
        return '\n'.join(lines)


def simulate_imu(
    truth_delta_theta: ArrayLike,
    truth_delta_v: ArrayLike,
    dt: float,
    config: ImuConfig,
    rng: np.random.Generator,
) -> ImuMeasurement:
    """Measure a whole truth record: :class:`ImuModel` built and called once.

    Args:
        truth_delta_theta: True angle increments, rad, (N+1, 3), row 0 zeros.
        truth_delta_v: True velocity increments, m/s, (N+1, 3), row 0 zeros.
        dt: Sample interval, s (1/config.rate_hz).
        config: The IMU.
        rng: Random generator of the run.

    Returns:
        The measured record.
    """
    return ImuModel(config, rng, dt).measure(truth_delta_theta, truth_delta_v)
