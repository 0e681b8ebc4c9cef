r"""Single-axis roll-isolated gimbal: the indicator gyrostabilizer (GS) of METHOD.md.

The gimbal as the node runs it: a unit drawn once (MEMS turn-on bias and SF error, encoder
phases, g-sensitivity), its pre-launch calibrations flown, then stepped sample by sample.
Its parts: the configuration (:mod:`~rollsf_ros.models.gimbal_config`), the rate loop
(:mod:`~rollsf_ros.models.gimbal_loop`) against the bearing friction
(:mod:`~rollsf_ros.models.bearing_friction`), the platform gyro
(:mod:`~rollsf_ros.models.platform_gyro`) and the encoder
(:mod:`~rollsf_ros.models.encoder`). Theory, conventions and references: docs/models.md,
"The gimbal".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.bias_calibration import BiasCalibration, calibrate_at_rest
from rollsf_ros.models.checks import check_range
from rollsf_ros.models.encoder import encoder_reading
from rollsf_ros.models.g_sensitivity import rate_per_specific_force
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.gimbal_loop import loop_parameters, settled_state, step_loop
from rollsf_ros.models.ground_calibration import GroundCalibration, estimate_sf_error
from rollsf_ros.models.platform_gyro import board_reading
from rollsf_ros.models.units import DEG_PER_HOUR, PPM

__all__ = [
    'Gimbal',
    'GimbalOutput',
    'simulate_gimbal',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GimbalOutput:
    """Gimbal readings and truth, one row per IMU sample (aligned with the input samples).

    Attributes:
        encoder_angle: Encoder reading, count × step, rad (platform relative to body).
        encoder_count: Raw ×4-decoded encoder count (multi-turn).
        residual_rate: MEMS measured platform rate, interval average, rad/s (clipped; divided
            by 1 + ``mems_sf_calibration``).
        residual_rate_true: True platform inertial rate, interval average, rad/s.
        saturated: MEMS saturated at some time in the interval.
        relative_angle_true: True platform angle relative to the body at t[k], rad.
        encoder_error: Periodic position error e(alpha) at t[k], rad (before quantisation).
        motor_torque: Motor torque applied in the last sub-step before t[k], N·m.
        mems_bias: The MEMS turn-on bias drawn for this run, rad/s.
        mems_scale_factor_error: The MEMS scale-factor error drawn for this run (fraction).
        mems_sf_calibration: The board's ground-calibrated ŝ_g: the readings are divided by
            1 + ŝ_g (0: not calibrated).
    """

    encoder_angle: FloatArray
    encoder_count: NDArray[np.int64]
    residual_rate: FloatArray
    residual_rate_true: FloatArray
    saturated: NDArray[np.bool_]
    relative_angle_true: FloatArray
    encoder_error: FloatArray
    motor_torque: FloatArray
    mems_bias: float
    mems_scale_factor_error: float
    mems_sf_calibration: float = 0.0

    @property
    def reported_sf_error(self) -> float:
        """SF error of the readings as reported, (1 + s_g)/(1 + ŝ_g) − 1 (fraction)."""
        return (1.0 + self.mems_scale_factor_error) / (1.0 + self.mems_sf_calibration) - 1.0

    def then(self, later: GimbalOutput) -> GimbalOutput:
        """These rows followed by a later step's (the drawn errors are the same)."""
        rows = {name: np.concatenate([getattr(self, name), getattr(later, name)])
                for name in ('encoder_angle', 'encoder_count', 'residual_rate',
                             'residual_rate_true', 'saturated', 'relative_angle_true',
                             'encoder_error', 'motor_torque')}
        return GimbalOutput(**rows, mems_bias=later.mems_bias,
                            mems_scale_factor_error=later.mems_scale_factor_error,
                            mems_sf_calibration=later.mems_sf_calibration)


def _ground_swing(config: GimbalConfig, dt: float, sf: float, bias0: float,
                  phases: FloatArray, rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """The calibration swing with the body at rest: MEMS readings and encoder angles.

    The loop tracks ±``ground_swing_dps`` from a settled null; the unit's SF error, turn-on
    bias and encoder phases are the flight's, its bias drift and noise drawn from ``rng``.
    Returns the n interval-average readings and the n + 1 encoder angles at their ends.
    """
    n = round(config.ground_calibration_s / dt)
    sub = int(config.substeps)
    gm0 = float(rng.standard_normal() * config.mems.bias_instability_dph * DEG_PER_HOUR)
    params = loop_parameters(config, dt, sf, bias0, config.ground_swing_dps,
                             config.ground_swing_period_s)
    state, _ = settled_state(config, sf, bias0 + gm0, gm0, 0.0, 0.0)
    normals = rng.standard_normal((n, sub + 1))
    rest = np.zeros(n)
    true, meas, alpha, torque = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    sat = np.empty(n, dtype=np.bool_)
    step_loop(state, params, rest, rest, normals, sub, true, meas, sat, alpha, torque)
    encoder, _, _ = encoder_reading(config.encoder, np.concatenate(([0.0], alpha)), phases)
    return meas, encoder


class Gimbal:
    """The gimbal as a stateful stepper: what the gimbal node runs sample by sample.

    The turn-on MEMS bias and scale-factor error, the initial Gauss–Markov bias and the
    encoder phases are drawn from ``rng`` at construction (always all of them, so that
    changing one sigma or giving the phases does not shift the other draws); the gimbal then
    keeps its own generator seeded from ``rng``, so that stepping in chunks draws exactly the
    numbers of one step over everything, whatever else the caller does with ``rng``. A ground
    calibration (``config.ground_calibration_s``) is run at construction, before launch, on a
    generator drawn from ``rng`` after all of these.

    Initial condition: the loop has settled before t[0] on the initial spin (the measured rate
    nulled, the integrator holding the friction torque, alpha = 0; or, if the friction exceeds
    the torque limit, the platform already dragged to its equilibrium), so no start transient.

    Args:
        config: Gimbal configuration.
        dt: IMU sample interval, s.
        rng: Seeded generator.
        initial_roll_rate: True body roll rate at t[0], rad/s.
        initial_lateral_accel: Lateral specific force magnitude at t[0], m/s².

    Raises:
        ValueError: For a bad dt, initial value, or a sub-step too long for the loop.
    """

    def __init__(
        self,
        config: GimbalConfig,
        dt: float,
        rng: np.random.Generator,
        initial_roll_rate: float,
        *,
        initial_lateral_accel: float = 0.0,
    ) -> None:
        config.validate()
        check_range('dt', dt, 0.0, lo_open=True)
        check_range('initial_roll_rate', initial_roll_rate)
        check_range('initial_lateral_accel', initial_lateral_accel)
        h = dt / config.substeps
        if config.rate_gain / config.platform_inertia * h > 0.25:
            most = 0.25 / (2.0 * math.pi * config.loop_bandwidth_hz)
            msg = (
                f'substeps must make dt/substeps <= {most:.3g} s for a '
                f'{config.loop_bandwidth_hz} Hz loop, got {config.substeps} (dt={dt})'
            )
            raise ValueError(msg)
        if config.rate_modulation_dps > 0.0 and config.rate_modulation_period_s < 2.0 * h:
            msg = (
                f'rate_modulation_period_s must be at least two sub-steps ({2.0 * h:.3g} s), '
                f'got {config.rate_modulation_period_s}'
            )
            raise ValueError(msg)
        mems = config.mems
        self._config = config
        self._dt = float(dt)
        z = rng.standard_normal(3)
        self._bias0 = float(z[0] * mems.bias_repeatability_dph * DEG_PER_HOUR)
        self._sf = float(z[1] * mems.scale_factor_error_ppm * PPM)
        sigma_gm = mems.bias_instability_dph * DEG_PER_HOUR
        gm0 = float(z[2] * sigma_gm)
        n_harm = len(config.encoder.encoder_error_harmonics)
        drawn = rng.uniform(0.0, 2.0 * math.pi, n_harm)
        given = config.encoder.encoder_error_phases_rad
        self._phases = np.asarray(drawn if given is None else given, dtype=np.float64)
        self._rng = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
        self._stochastic = sigma_gm > 0.0 or mems.noise_density > 0.0
        self._state, tau0 = settled_state(config, self._sf, self._bias0 + gm0, gm0,
                                          float(initial_roll_rate), float(initial_lateral_accel))
        self._initial_torque = -tau0
        self._calibration: GroundCalibration | None = None
        if config.ground_calibration_s > 0.0:
            # its own generator, drawn last: the flight's draws stay those of no calibration
            ground = np.random.default_rng(int(rng.integers(0, 2**63 - 1)))
            reading, encoder = _ground_swing(config, self._dt, self._sf, self._bias0,
                                             self._phases, ground)
            self._calibration = estimate_sf_error(
                reading, encoder, self._dt, round(config.ground_swing_period_s / self._dt))
        self._bias_calibration: BiasCalibration | None = None
        if config.prelaunch_s > 0.0:
            # drawn after everything else: the flight's draws stay those of no calibration
            self._bias_calibration = calibrate_at_rest(
                mems.rest_gyro, config.prelaunch_s, earth_rate=config.launcher_earth_rate,
                launch_shift_sigma=config.launch_bias_shift_dph * DEG_PER_HOUR,
                flight_bias=self._bias0, gm_at_launch=gm0, scale_factor_error=self._sf,
                rng=np.random.default_rng(int(rng.integers(0, 2**63 - 1))))
        # drawn last, always; on the change of lateral load since t0 (the bias figures are
        # the launch load's)
        self._g_sensitivity = float(rng.standard_normal()) * rate_per_specific_force(
            mems.g_sensitivity_dph_per_g)
        self._params = loop_parameters(
            config, self._dt, self._sf, self._bias0, config.rate_modulation_dps,
            config.rate_modulation_period_s, g_sensitivity=self._g_sensitivity,
            launch_load=abs(float(initial_lateral_accel)))

    @property
    def config(self) -> GimbalConfig:
        """The configuration."""
        return self._config

    @property
    def dt(self) -> float:
        """IMU sample interval, s."""
        return self._dt

    @property
    def mems_bias(self) -> float:
        """The MEMS turn-on bias drawn for this run, rad/s."""
        return self._bias0

    @property
    def mems_scale_factor_error(self) -> float:
        """The MEMS scale-factor error drawn for this run (fraction)."""
        return self._sf

    @property
    def _sf_calibration(self) -> float:
        return 0.0 if self._calibration is None else self._calibration.sf_error

    @property
    def ground_calibration(self) -> GroundCalibration | None:
        """The board's pre-launch estimate of the MEMS SF error (None: not calibrated)."""
        return self._calibration

    @property
    def g_sensitivity(self) -> float:
        """The MEMS g-sensitivity drawn for this run, (rad/s)/(m/s²) of lateral load."""
        return self._g_sensitivity

    @property
    def bias_calibration(self) -> BiasCalibration | None:
        """The board's bias calibration at rest before launch (None: not calibrated)."""
        return self._bias_calibration

    @property
    def encoder_error_phases(self) -> FloatArray:
        """Phase of each harmonic of the encoder position error, rad."""
        return self._phases.copy()

    def initial_output(self) -> GimbalOutput:
        """Row 0 at t[0]: the encoder at alpha = 0, empty-interval rates (zeros)."""
        enc, count, err = encoder_reading(self._config.encoder, np.zeros(1), self._phases)
        zero = np.zeros(1)
        return GimbalOutput(
            encoder_angle=enc,
            encoder_count=count,
            residual_rate=zero.copy(),
            residual_rate_true=zero.copy(),
            saturated=np.zeros(1, dtype=np.bool_),
            relative_angle_true=zero.copy(),
            encoder_error=err,
            motor_torque=np.array([self._initial_torque]),
            mems_bias=self._bias0,
            mems_scale_factor_error=self._sf,
            mems_sf_calibration=self._sf_calibration,
        )

    def step(self, roll_rate: FloatArray, lateral_accel: FloatArray) -> GimbalOutput:
        """Advance over the next samples.

        Args:
            roll_rate: True body roll rate at each new sample t[k], rad/s, shape (n,).
            lateral_accel: Lateral specific force magnitude at each new sample, m/s², (n,).

        Returns:
            The gimbal readings for the n new samples.

        Raises:
            ValueError: If the arrays differ in shape or hold non-finite values.
        """
        rate = np.ascontiguousarray(roll_rate, dtype=np.float64).reshape(-1)
        acc = np.ascontiguousarray(lateral_accel, dtype=np.float64).reshape(-1)
        if rate.shape != acc.shape:
            msg = f'lateral_accel must have the shape of roll_rate {rate.shape}, got {acc.shape}'
            raise ValueError(msg)
        if not (np.isfinite(rate).all() and np.isfinite(acc).all()):
            msg = 'roll_rate and lateral_accel must be finite'
            raise ValueError(msg)
        n = rate.shape[0]
        sub = int(self._config.substeps)
        if self._stochastic:
            normals = self._rng.standard_normal((n, sub + 1))
        else:
            normals = np.zeros((n, sub + 1))
        true = np.empty(n)
        meas = np.empty(n)
        sat = np.empty(n, dtype=np.bool_)
        alpha = np.empty(n)
        torque = np.empty(n)
        step_loop(
            self._state, self._params, rate, acc, normals, sub, true, meas, sat, alpha, torque
        )
        meas = board_reading(
            meas, self._config.mems.range,
            bias=None if self._bias_calibration is None else self._bias_calibration.bias,
            sf_error=None if self._calibration is None else self._calibration.sf_error)
        enc, count, err = encoder_reading(self._config.encoder, alpha, self._phases)
        return GimbalOutput(
            encoder_angle=enc,
            encoder_count=count,
            residual_rate=meas,
            residual_rate_true=true,
            saturated=sat,
            relative_angle_true=alpha,
            encoder_error=err,
            motor_torque=torque,
            mems_bias=self._bias0,
            mems_scale_factor_error=self._sf,
            mems_sf_calibration=self._sf_calibration,
        )


def simulate_gimbal(
    roll_rate: FloatArray,
    lateral_accel: FloatArray,
    dt: float,
    config: GimbalConfig,
    rng: np.random.Generator,
) -> GimbalOutput:
    """Run the gimbal over a whole flight.

    Args:
        roll_rate: True body roll rate at t[k] = k·dt, rad/s, shape (N+1,).
        lateral_accel: Lateral specific force magnitude at t[k], m/s², shape (N+1,).
        dt: Sample interval, s.
        config: Gimbal configuration.
        rng: Seeded generator.

    Returns:
        Readings aligned with t (N+1 rows); row 0 is the initial state (encoder at
        alpha = 0, empty-interval rates zero, not saturated).

    Raises:
        ValueError: For inputs of different or too short shape, or bad values.
    """
    rate = np.asarray(roll_rate, dtype=np.float64).reshape(-1)
    acc = np.asarray(lateral_accel, dtype=np.float64).reshape(-1)
    if rate.shape != acc.shape or rate.shape[0] < 1:
        msg = (
            f'roll_rate and lateral_accel must have the same shape (N+1,) with N >= 0, got '
            f'{rate.shape} and {acc.shape}'
        )
        raise ValueError(msg)
    gimbal = Gimbal(config, dt, rng, float(rate[0]), initial_lateral_accel=float(acc[0]))
    return gimbal.initial_output().then(gimbal.step(rate[1:], acc[1:]))
