r"""Single-axis roll-isolated gimbal: the indicator gyrostabilizer (GS) of METHOD.md.

Theory, conventions and references: docs/models.md, "The gimbal".
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numba
import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.bias_calibration import BiasCalibration, RestGyro, calibrate_at_rest
from rollsf_ros.models.checks import check_integer, check_range
from rollsf_ros.models.g_sensitivity import rate_per_specific_force
from rollsf_ros.models.ground_calibration import (
    GROUND_PERIODS,
    GroundCalibration,
    estimate_sf_error,
)
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, G0, PPM

__all__ = [
    'EncoderConfig',
    'Gimbal',
    'GimbalConfig',
    'GimbalOutput',
    'MemsGyroConfig',
    'encoder_reading',
    'friction_scale_for_residual',
    'friction_torque',
    'simulate_gimbal',
    'steady_residual_rate',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class MemsGyroConfig:
    """Platform MEMS null gyro (Tronics GYPRO4300 figures from METHOD.md; ARW assumed).

    Args:
        range_dps: Measurement range, ±°/s; the output saturates there.
        bias_repeatability_dph: Turn-on bias, 1σ, °/h (drawn once per run).
        bias_instability_dph: In-run bias stability, stationary 1σ of a first-order
            Gauss–Markov process, °/h.
        bias_correlation_time_s: Correlation time of that process, s (assumed).
        scale_factor_error_ppm: Scale-factor error, 1σ, ppm (drawn once per run).
        angle_random_walk_deg_rt_h: White rate noise (angle random walk), °/√h (assumed).
        g_sensitivity_dph_per_g: 1σ of its bias's sensitivity to the lateral load, °/h per
            g, drawn per unit (0: none; :mod:`rollsf_ros.models.g_sensitivity`).
    """

    range_dps: float = 300.0
    bias_repeatability_dph: float = 10.0
    bias_instability_dph: float = 7.0
    bias_correlation_time_s: float = 100.0
    scale_factor_error_ppm: float = 280.0
    angle_random_walk_deg_rt_h: float = 0.15
    g_sensitivity_dph_per_g: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        check_range('range_dps', self.range_dps, 0.0, lo_open=True)
        check_range('bias_repeatability_dph', self.bias_repeatability_dph, 0.0)
        check_range('bias_instability_dph', self.bias_instability_dph, 0.0)
        check_range('bias_correlation_time_s', self.bias_correlation_time_s, 0.0, lo_open=True)
        check_range('scale_factor_error_ppm', self.scale_factor_error_ppm, 0.0, 1e5)
        check_range('angle_random_walk_deg_rt_h', self.angle_random_walk_deg_rt_h, 0.0)
        check_range('g_sensitivity_dph_per_g', self.g_sensitivity_dph_per_g, 0.0)

    @property
    def range(self) -> float:
        """Measurement range, rad/s."""
        return self.range_dps * DEG

    @property
    def noise_density(self) -> float:
        """White rate noise density, rad/s/√Hz (= ARW in rad/√s)."""
        return self.angle_random_walk_deg_rt_h * DEG / 60.0

    @property
    def rest_gyro(self) -> RestGyro:
        """Its bias figures in SI, as the calibration at rest takes them."""
        return RestGyro(repeatability=self.bias_repeatability_dph * DEG_PER_HOUR,
                        instability=self.bias_instability_dph * DEG_PER_HOUR,
                        correlation_time_s=self.bias_correlation_time_s,
                        noise_density=self.noise_density)


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """Optical incremental encoder of the platform angle relative to the body (AEDB-9340).

    Args:
        encoder_cpr: Cycles per revolution (1250 or 2500 for the AEDB-9340); the count
            is ×4 decoded, so there are ``4 * encoder_cpr`` counts per revolution.
        encoder_error_arcmin: Amplitude of the angle-periodic position error, arcmin
            (±20′ per revolution for the AEDB-9340); the sum of the harmonic amplitudes.
        encoder_error_harmonics: Relative weights of harmonics 1, 2, … of the error in the
            relative angle (normalised so that their absolute values sum to 1).
        encoder_error_phases_rad: Phase of each harmonic, rad; ``None`` draws them uniformly
            in [0, 2π) from the gimbal's generator.
    """

    encoder_cpr: int = 2500
    encoder_error_arcmin: float = 20.0
    encoder_error_harmonics: tuple[float, ...] = (1.0,)
    encoder_error_phases_rad: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        check_integer('encoder_cpr', self.encoder_cpr, 1)
        check_range('encoder_error_arcmin', self.encoder_error_arcmin, 0.0, 10800.0)
        weights = self.encoder_error_harmonics
        if (
            not isinstance(weights, tuple)
            or not weights
            or not all(isinstance(w, int | float) and math.isfinite(w) and w >= 0 for w in weights)
            or sum(weights) <= 0.0
        ):
            msg = (
                'encoder_error_harmonics must be a non-empty tuple of finite weights >= 0 '
                f'with a positive sum, got {weights!r}'
            )
            raise ValueError(msg)
        phases = self.encoder_error_phases_rad
        if phases is not None and (
            not isinstance(phases, tuple)
            or len(phases) != len(weights)
            or not all(isinstance(p, int | float) and math.isfinite(p) for p in phases)
        ):
            msg = (
                'encoder_error_phases_rad must be None or a tuple of finite phases, one per '
                f'harmonic ({len(weights)}), got {phases!r}'
            )
            raise ValueError(msg)

    @property
    def count_step(self) -> float:
        """One count of the ×4-decoded encoder, rad."""
        return 2.0 * math.pi / (4 * int(self.encoder_cpr))

    @property
    def harmonic_amplitudes(self) -> FloatArray:
        """Amplitude a_h of each harmonic h = 1, 2, …, rad."""
        w = np.asarray(self.encoder_error_harmonics, dtype=np.float64)
        return np.asarray(self.encoder_error_arcmin * ARCMIN * w / w.sum(), dtype=np.float64)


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


# Indices into the kernel's state and parameter vectors (plain float64 arrays keep the
# numba kernel small and its signature fixed).
_W, _ALPHA, _INTEG, _RATE_PREV, _ACC_PREV, _BIAS_GM, _MEAS_PREV, _SUBSTEP = range(8)
_N_STATE = 8
(_J, _CV, _TC, _KG, _EPS, _SCALE, _KP, _KI, _TMAX, _SF, _B0, _SIG, _PHI, _DRIVE, _RANGE, _DT,
 _MOD, _MOD_SUBSTEPS, _GSENS, _LOAD0) = range(20)
_N_PARAM = 18


@numba.njit(cache=True)
def _friction(
    rel: float, acc: float, scale: float, c_v: float, tau_c: float, k_g: float, eps: float
) -> tuple[float, float]:
    """Bearing friction torque on the platform and its derivative w.r.t. the relative rate."""
    th = math.tanh(rel / eps)
    tc = tau_c * (1.0 + k_g * abs(acc))
    return -scale * (c_v * rel + tc * th), -scale * (c_v + tc * (1.0 - th * th) / eps)


@numba.njit(cache=True)
def _gimbal_kernel(
    state: FloatArray,
    p: FloatArray,
    roll_rate: FloatArray,
    lateral_accel: FloatArray,
    normals: FloatArray,
    substeps: int,
    out_true: FloatArray,
    out_meas: FloatArray,
    out_sat: NDArray[np.bool_],
    out_alpha: FloatArray,
    out_torque: FloatArray,
) -> None:  # pragma: no cover
    """Advance the gimbal over ``len(roll_rate)`` IMU samples (state updated in place)."""
    j_inertia = p[_J]
    kp = p[_KP]
    ki = p[_KI]
    tmax = p[_TMAX]
    gain = 1.0 + p[_SF]
    sig = p[_SIG]
    rng_lim = p[_RANGE]
    h = p[_DT] / substeps
    w = state[_W]
    alpha = state[_ALPHA]
    integ = state[_INTEG]
    r0 = state[_RATE_PREV]
    a0 = state[_ACC_PREV]
    gm = state[_BIAS_GM]
    m_prev = state[_MEAS_PREV]
    n_sub = state[_SUBSTEP]
    mod = p[_MOD]
    half = 0.5 * p[_MOD_SUBSTEPS]
    u = 0.0
    for k in range(roll_rate.shape[0]):
        r1 = roll_rate[k]
        a1 = abs(lateral_accel[k])
        gm = p[_PHI] * gm + p[_DRIVE] * normals[k, substeps]
        bias = p[_B0] + gm + p[_GSENS] * (a1 - p[_LOAD0])
        sum_true = 0.0
        sum_meas = 0.0
        n_hi = 0
        n_lo = 0
        rb_start = r0
        for j in range(substeps):
            frac = (j + 1.0) / substeps
            rb_end = r0 + (r1 - r0) * frac
            a_end = a0 + (a1 - a0) * frac
            # Digital PI on the last measured sub-step rate, torque held over the sub-step.
            # A setpoint enters the integral only (I-P form: a critically damped step
            # response, no overshoot into the MEMS range); counting sub-steps keeps the
            # square wave exact across chunks.
            e = m_prev
            if mod > 0.0:
                e -= mod if n_sub % p[_MOD_SUBSTEPS] < half else -mod
                n_sub += 1.0
            u_cmd = -(kp * m_prev + ki * integ)
            u = min(max(u_cmd, -tmax), tmax)
            if not ((u_cmd > tmax and e < 0.0) or (u_cmd < -tmax and e > 0.0)):
                integ += e * h
            f, df = _friction(w - rb_end, a_end, p[_SCALE], p[_CV], p[_TC], p[_KG], p[_EPS])
            w_new = w + h * (u + f) / (j_inertia - h * df)
            w_mid = 0.5 * (w + w_new)
            alpha += h * (w_mid - 0.5 * (rb_start + rb_end))
            m = gain * w_mid + bias + sig * normals[k, j]
            if m >= rng_lim:
                m = rng_lim
                n_hi += 1
            elif m <= -rng_lim:
                m = -rng_lim
                n_lo += 1
            sum_true += w_mid
            sum_meas += m
            w = w_new
            m_prev = m
            rb_start = rb_end
        out_true[k] = sum_true / substeps
        if n_hi == substeps:
            out_meas[k] = rng_lim
        elif n_lo == substeps:
            out_meas[k] = -rng_lim
        else:
            out_meas[k] = min(max(sum_meas / substeps, -rng_lim), rng_lim)
        out_sat[k] = n_hi + n_lo > 0
        out_alpha[k] = alpha
        out_torque[k] = u
        r0 = r1
        a0 = a1
    state[_W] = w
    state[_ALPHA] = alpha
    state[_INTEG] = integ
    state[_RATE_PREV] = r0
    state[_ACC_PREV] = a0
    state[_BIAS_GM] = gm
    state[_MEAS_PREV] = m_prev
    state[_SUBSTEP] = n_sub


def _kernel_params(config: GimbalConfig, dt: float, sf: float, bias0: float,
                   modulation_dps: float, modulation_period_s: float) -> FloatArray:
    """The kernel's parameter vector for one unit (its drawn SF error and turn-on bias)."""
    mems = config.mems
    h = dt / config.substeps
    sigma_gm = mems.bias_instability_dph * DEG_PER_HOUR
    phi = math.exp(-dt / mems.bias_correlation_time_s)
    return np.array(
        [
            config.platform_inertia,
            config.viscous_friction,
            config.coulomb_friction,
            config.coulomb_g_gain / G0,
            config.coulomb_smoothing_rate,
            config.friction_scale,
            config.rate_gain,
            config.integral_gain,
            config.torque_limit,
            sf,
            bias0,
            mems.noise_density / math.sqrt(h),
            phi,
            sigma_gm * math.sqrt(1.0 - phi * phi),
            mems.range,
            dt,
            modulation_dps * DEG,
            float(round(modulation_period_s / h)),
            0.0,  # g-sensitivity: the unit's own, set once drawn (Gimbal)
            0.0,
        ],
        dtype=np.float64,
    )


def _settled_state(config: GimbalConfig, sf: float, bias: float, gm0: float, rate0: float,
                   acc0: float) -> tuple[FloatArray, float]:
    """The kernel's state with the loop settled on a constant spin, and its friction torque.

    The measured rate is nulled (omega_n = -bias/(1 + SF)) unless the platform is dragged.
    """
    acc0 = abs(acc0)
    w0 = _settled_rate(config, rate0, acc0, -bias / (1.0 + sf))
    m0 = min(max((1.0 + sf) * w0 + bias, -config.mems.range), config.mems.range)
    tau0 = friction_torque(config, w0 - rate0, acc0)
    state = np.zeros(_N_STATE)
    state[_W] = w0
    state[_INTEG] = (tau0 - config.rate_gain * m0) / config.integral_gain
    state[_RATE_PREV] = rate0
    state[_ACC_PREV] = acc0
    state[_BIAS_GM] = gm0
    state[_MEAS_PREV] = m0
    return state, tau0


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
    params = _kernel_params(config, dt, sf, bias0, config.ground_swing_dps,
                            config.ground_swing_period_s)
    state, _ = _settled_state(config, sf, bias0 + gm0, gm0, 0.0, 0.0)
    normals = rng.standard_normal((n, sub + 1))
    rest = np.zeros(n)
    true, meas, alpha, torque = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    sat = np.empty(n, dtype=np.bool_)
    _gimbal_kernel(state, params, rest, rest, normals, sub, true, meas, sat, alpha, torque)
    encoder, _, _ = encoder_reading(config.encoder, np.concatenate(([0.0], alpha)), phases)
    return meas, encoder


def friction_torque(config: GimbalConfig, relative_rate: float, lateral_accel: float) -> float:
    """Bearing friction torque on the platform, N·m.

    Args:
        config: Gimbal configuration.
        relative_rate: Platform rate relative to the body, omega_n - omega_bx, rad/s.
        lateral_accel: Lateral specific force on the bearings (magnitude), m/s².

    Returns:
        The friction torque (opposes the relative rate), N·m.
    """
    f, _ = _friction(
        float(relative_rate),
        float(lateral_accel),
        config.friction_scale,
        config.viscous_friction,
        config.coulomb_friction,
        config.coulomb_g_gain / G0,
        config.coulomb_smoothing_rate,
    )
    return float(f)


def _settled_rate(
    config: GimbalConfig, roll_rate: float, lateral_accel: float, null_rate: float
) -> float:
    """Platform rate after the loop has settled on a constant spin.

    The loop nulls the measured rate (``omega_n = null_rate``) if the motor can hold the
    friction there; otherwise the platform is dragged to where the friction equals the torque
    limit (bisection: the friction is monotone in the platform rate).
    """
    tau = friction_torque(config, null_rate - roll_rate, lateral_accel)
    if abs(tau) <= config.torque_limit:
        return null_rate
    target = math.copysign(config.torque_limit, tau)
    lo, hi = null_rate, roll_rate  # friction(lo) beyond the limit, friction(hi) = 0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):  # converged to adjacent floats
            break
        if abs(friction_torque(config, mid - roll_rate, lateral_accel)) > abs(target):
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def steady_residual_rate(config: GimbalConfig, roll_rate: float, lateral_accel: float) -> float:
    """Settled residual rate of an ideal-MEMS gimbal on a constant spin, rad/s.

    Zero while the motor can hold the friction; beyond, the rate at which the dragged
    platform's friction equals the torque limit.

    Args:
        config: Gimbal configuration.
        roll_rate: Constant body roll rate, rad/s.
        lateral_accel: Constant lateral specific force (magnitude), m/s².

    Returns:
        The platform inertial rate omega_n, rad/s.
    """
    return _settled_rate(config, float(roll_rate), float(lateral_accel), 0.0)


def friction_scale_for_residual(
    config: GimbalConfig, roll_rate: float, lateral_accel: float, residual_rate: float
) -> float:
    """The ``friction_scale`` that drags the platform to a given residual rate.

    Args:
        config: Gimbal configuration (its ``friction_scale`` is ignored).
        roll_rate: Constant body roll rate, rad/s.
        lateral_accel: Constant lateral specific force (magnitude), m/s².
        residual_rate: Wanted settled platform rate, same sign as and smaller than roll_rate.

    Returns:
        The friction scale.

    Raises:
        ValueError: If the residual is not between 0 and the roll rate.
    """
    if not (roll_rate != 0.0 and 0.0 < residual_rate / roll_rate < 1.0):
        msg = f'residual_rate must lie strictly between 0 and roll_rate, got {residual_rate!r}'
        raise ValueError(msg)
    unit = dataclasses.replace(config, friction_scale=1.0)
    return config.torque_limit / abs(
        friction_torque(unit, residual_rate - roll_rate, lateral_accel)
    )


def encoder_reading(
    encoder: EncoderConfig, relative_angle: FloatArray, phases: FloatArray
) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """Encoder reading of the true relative angle.

    Args:
        encoder: Encoder configuration.
        relative_angle: True platform angle relative to the body, unwrapped, rad.
        phases: Phase of each harmonic of the position error, rad.

    Returns:
        ``(encoder_angle, encoder_count, encoder_error)``: reading (rad), raw ×4 count, and
        the periodic position error e(alpha) before quantisation (rad).
    """
    alpha = np.asarray(relative_angle, dtype=np.float64)
    amps = encoder.harmonic_amplitudes
    err = np.zeros_like(alpha)
    for i, (amp, phase) in enumerate(zip(amps, phases, strict=True)):
        if amp != 0.0:
            err += amp * np.sin((i + 1) * alpha + phase)
    step = encoder.count_step
    count = np.floor((alpha + err) / step).astype(np.int64)
    return (count * step).astype(np.float64), count, err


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
        self._params = _kernel_params(config, self._dt, self._sf, self._bias0,
                                      config.rate_modulation_dps, config.rate_modulation_period_s)
        self._state, tau0 = _settled_state(config, self._sf, self._bias0 + gm0, gm0,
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
        self._params[_GSENS] = self._g_sensitivity
        self._params[_LOAD0] = abs(float(initial_lateral_accel))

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
        _gimbal_kernel(
            self._state, self._params, rate, acc, normals, sub, true, meas, sat, alpha, torque
        )
        if self._bias_calibration is not None:
            limit = self._config.mems.range
            unbiased = np.clip(meas - self._bias_calibration.bias, -limit, limit)
            meas = np.where(np.abs(meas) >= limit, meas, unbiased)
        if self._calibration is not None:
            # a full-scale reading stays full scale: the corrector's saturation test reads it
            limit = self._config.mems.range
            calibrated = np.clip(meas / (1.0 + self._calibration.sf_error), -limit, limit)
            meas = np.where(np.abs(meas) >= limit, meas, calibrated)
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
