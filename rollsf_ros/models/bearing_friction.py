"""Bearing friction on the gimbal's platform, and where the rate loop settles against it.

Viscous drag on the relative rate plus a dry (Coulomb) torque that grows with the lateral
g-load on the bearings, the sign smoothed by tanh so that the platform's ODE stays well
posed through a stick::

    tau_friction = -s·[c_v·alpha_dot + tau_c·(1 + k_g·a_lat/g)·tanh(alpha_dot/eps)]

When it exceeds the motor's torque limit the loop cannot hold the platform, which is
dragged to where the two balance (:func:`steady_residual_rate`). Theory and the default
values: docs/models.md, "The gimbal" (Dynamics).

References:
    Beader (2000), *Application of roll-isolated inertial measurement units to the
    instrumentation of spinning vehicles*, Sandia National Laboratories, OSTI 772048
    (the load-dependent residual rate).
    Palmgren / SKF bearing friction model (load-dependent and viscous friction moments).
"""

from __future__ import annotations

import dataclasses
import math

import numba

from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.units import G0

__all__ = [
    'friction_and_slope',
    'friction_scale_for_residual',
    'friction_torque',
    'settled_platform_rate',
    'steady_residual_rate',
]


@numba.njit(cache=True)
def friction_and_slope(
    rel: float, acc: float, scale: float, c_v: float, tau_c: float, k_g: float, eps: float
) -> tuple[float, float]:
    """Bearing friction torque on the platform and its derivative w.r.t. the relative rate.

    Args:
        rel: Relative rate alpha_dot = omega_n − omega_bx, rad/s.
        acc: Lateral specific force on the bearings, m/s².
        scale: ``friction_scale`` s.
        c_v: Viscous drag coefficient, N·m·s/rad.
        tau_c: Dry friction torque at 0 g, N·m.
        k_g: Relative growth of the dry friction per m/s² of lateral load.
        eps: Relative rate of the smooth sign tanh(rel/eps), rad/s.

    Returns:
        ``(torque, d torque / d rel)``, N·m and N·m·s/rad.
    """
    th = math.tanh(rel / eps)
    tc = tau_c * (1.0 + k_g * abs(acc))
    return -scale * (c_v * rel + tc * th), -scale * (c_v + tc * (1.0 - th * th) / eps)


def friction_torque(config: GimbalConfig, relative_rate: float, lateral_accel: float) -> float:
    """Bearing friction torque on the platform, N·m.

    Args:
        config: Gimbal configuration.
        relative_rate: Platform rate relative to the body, omega_n - omega_bx, rad/s.
        lateral_accel: Lateral specific force on the bearings (magnitude), m/s².

    Returns:
        The friction torque (opposes the relative rate), N·m.
    """
    f, _ = friction_and_slope(
        float(relative_rate),
        float(lateral_accel),
        config.friction_scale,
        config.viscous_friction,
        config.coulomb_friction,
        config.coulomb_g_gain / G0,
        config.coulomb_smoothing_rate,
    )
    return float(f)


def settled_platform_rate(
    config: GimbalConfig, roll_rate: float, lateral_accel: float, null_rate: float
) -> float:
    """Platform rate after the loop has settled on a constant spin.

    The loop nulls the measured rate (``omega_n = null_rate``) if the motor can hold the
    friction there; otherwise the platform is dragged to where the friction equals the torque
    limit (bisection: the friction is monotone in the platform rate).

    Args:
        config: Gimbal configuration.
        roll_rate: Constant body roll rate, rad/s.
        lateral_accel: Constant lateral specific force (magnitude), m/s².
        null_rate: Platform rate at which the MEMS reads zero, rad/s.

    Returns:
        The platform inertial rate omega_n, rad/s.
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
    return settled_platform_rate(config, float(roll_rate), float(lateral_accel), 0.0)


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
