"""The gimbal's rate loop stepped in time: a digital PI motor loop nulling the platform gyro.

Per sub-step: the PI torque from the last measured platform rate (I-P form for a setpoint,
conditional-integration anti-windup, clipped at the torque limit, held over the sub-step),
the platform rate advanced linearly implicitly against the bearing friction
(Rosenbrock–Euler), the relative angle by the trapezoid of the same rates, and the MEMS
reading of the mid-step rate; per IMU sample, the Gauss–Markov bias step and the interval
averages. One numba kernel over plain float64 vectors, so that stepping in chunks gives the
numbers of one step over everything. Theory: docs/models.md, "The gimbal" (Motor,
Integration, MEMS gyro).

References:
    Titterton & Weston, *Strapdown Inertial Navigation Technology*, 2nd ed., ch. 4
    (gimballed platforms, stabilisation loops).
    IEEE Std 952-1997 (single-axis gyro error model).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.bearing_friction import (
    friction_and_slope,
    friction_torque,
    settled_platform_rate,
)
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0

__all__ = [
    'loop_parameters',
    'settled_state',
    'step_loop',
]

FloatArray = NDArray[np.float64]

# Indices into the kernel's state and parameter vectors (plain float64 arrays keep the
# numba kernel small and its signature fixed).
_W, _ALPHA, _INTEG, _RATE_PREV, _ACC_PREV, _BIAS_GM, _MEAS_PREV, _SUBSTEP = range(8)
_N_STATE = 8
(_J, _CV, _TC, _KG, _EPS, _SCALE, _KP, _KI, _TMAX, _SF, _B0, _SIG, _PHI, _DRIVE, _RANGE, _DT,
 _MOD, _MOD_SUBSTEPS, _GSENS, _LOAD0) = range(20)


@numba.njit(cache=True)
def step_loop(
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
    """Advance the gimbal over ``len(roll_rate)`` IMU samples (state updated in place).

    Args:
        state: The loop's state vector (:func:`settled_state`), updated in place.
        p: The unit's parameter vector (:func:`loop_parameters`).
        roll_rate: True body roll rate at each new sample, rad/s, shape (n,).
        lateral_accel: Lateral specific force at each new sample, m/s², shape (n,).
        normals: Standard normals, (n, substeps + 1): the sub-steps' white noise, then the
            sample's Gauss–Markov drive.
        substeps: Sub-steps per sample.
        out_true: Out: true platform rate, interval average, rad/s.
        out_meas: Out: MEMS reading, interval average, rad/s (clipped).
        out_sat: Out: the MEMS saturated in some sub-step of the interval.
        out_alpha: Out: relative angle at the sample, rad.
        out_torque: Out: the motor torque of the last sub-step, N·m.
    """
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
            f, df = friction_and_slope(w - rb_end, a_end, p[_SCALE], p[_CV], p[_TC], p[_KG],
                                       p[_EPS])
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


def loop_parameters(config: GimbalConfig, dt: float, sf: float, bias0: float,
                    modulation_dps: float, modulation_period_s: float, *,
                    g_sensitivity: float = 0.0, launch_load: float = 0.0) -> FloatArray:
    """The kernel's parameter vector for one unit (its drawn SF error and turn-on bias).

    Args:
        config: Gimbal configuration.
        dt: IMU sample interval, s.
        sf: The unit's MEMS SF error (fraction).
        bias0: The unit's MEMS turn-on bias, rad/s.
        modulation_dps: Amplitude of the square-wave rate setpoint, °/s (0: none).
        modulation_period_s: Its period, s.
        g_sensitivity: The unit's MEMS g-sensitivity, (rad/s)/(m/s²) of lateral load.
        launch_load: The lateral load the bias figures are those of, m/s².

    Returns:
        The parameter vector :func:`step_loop` takes.
    """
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
            g_sensitivity,
            launch_load,
        ],
        dtype=np.float64,
    )


def settled_state(config: GimbalConfig, sf: float, bias: float, gm0: float, rate0: float,
                  acc0: float) -> tuple[FloatArray, float]:
    """The kernel's state with the loop settled on a constant spin, and its friction torque.

    The measured rate is nulled (omega_n = -bias/(1 + SF)) unless the platform is dragged.

    Args:
        config: Gimbal configuration.
        sf: The unit's MEMS SF error (fraction).
        bias: The MEMS bias at t0 (turn-on + Gauss–Markov), rad/s.
        gm0: The Gauss–Markov part of it, rad/s.
        rate0: Body roll rate at t0, rad/s.
        acc0: Lateral specific force at t0, m/s².

    Returns:
        ``(state, tau0)``: the state vector :func:`step_loop` advances, and the friction
        torque the loop holds, N·m.
    """
    acc0 = abs(acc0)
    w0 = settled_platform_rate(config, rate0, acc0, -bias / (1.0 + sf))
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
