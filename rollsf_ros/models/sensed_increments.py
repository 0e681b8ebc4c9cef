"""The ideal IMU inputs of a truth motion and their exact increments over each sample.

``ω_b = ω_nb^b + C_bn·Ω_ie`` and ``f_b = C_bn·(a_n − g_n(h) + 2Ω_ie × v_n)`` at any instant
(one fused numba pass), and their integrals over the sample intervals by Gauss–Legendre
quadrature with enough nodes that the truncation error is below
``QUADRATURE_TOLERANCE`` of the integrand's scale (Abramowitz & Stegun 25.4.30).
Theory: docs/models.md, "Flight profiles".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.gravity import GravityModel

__all__ = [
    'QUADRATURE_TOLERANCE',
    'Kinematics',
    'gauss_legendre_increments',
    'quadrature_nodes',
    'sensed',
    'sensed_array',
]

FloatArray = NDArray[np.float64]

QUADRATURE_TOLERANCE = 1e-16
"""Gauss–Legendre truncation bound, relative to the integrand's scale."""


class Kinematics(NamedTuple):
    """Truth motion evaluated at a set of instants (arrays with one row per instant)."""

    quat_nb: FloatArray
    """Attitude, body (FLU) to ENU, ``(M, 4)``."""
    omega_nb_b: FloatArray
    """Body rate relative to the navigation frame, body axes, ``(M, 3)`` rad/s."""
    pos_n: FloatArray
    """Position, ENU, ``(M, 3)`` m."""
    vel_n: FloatArray
    """Velocity relative to the navigation frame, ENU, ``(M, 3)`` m/s."""
    acc_n: FloatArray
    """Acceleration d(vel_n)/dt, ENU, ``(M, 3)`` m/s²."""


def sensed(
    kin: Kinematics, gravity: GravityModel, earth_rate: bool
) -> tuple[FloatArray, FloatArray]:
    """Ideal gyro and accelerometer inputs of a motion: ``(ω_b, f_b)``, ``(M, 3)`` each.

    ``ω_b = ω_nb^b + C_bn·Ω_ie``, ``f_b = C_bn·(a_n − g_n(h) + 2Ω_ie × v_n)`` (Ω_ie terms only
    with ``earth_rate``).
    """
    out = sensed_array(kin, gravity, earth_rate)
    return out[:, :3], out[:, 3:]


def sensed_array(kin: Kinematics, gravity: GravityModel, earth_rate: bool) -> FloatArray:
    """:func:`sensed` as one array, ``[ω_b, f_b]`` per row, ``(M, 6)``."""
    out = np.empty((kin.quat_nb.shape[0], 6))
    _sensed_kernel(
        np.ascontiguousarray(kin.quat_nb),
        np.ascontiguousarray(kin.omega_nb_b),
        np.ascontiguousarray(kin.vel_n),
        np.ascontiguousarray(kin.acc_n),
        np.ascontiguousarray(kin.pos_n[:, 2]),
        np.array(gravity.coefficients),
        gravity.earth_rate_n if earth_rate else np.zeros(3),
        out,
    )
    return out


@numba.njit(cache=True, inline='always')
def _rotate_inverse(
    w: float, ux: float, uy: float, uz: float, ax: float, ay: float, az: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """``q* ⊗ a ⊗ q``: t = 2 u×a, a' = a − w t + u×t (as rotation.quat_rotate_inverse)."""
    tx = 2.0 * (uy * az - uz * ay)
    ty = 2.0 * (uz * ax - ux * az)
    tz = 2.0 * (ux * ay - uy * ax)
    return (
        ax - w * tx + (uy * tz - uz * ty),
        ay - w * ty + (uz * tx - ux * tz),
        az - w * tz + (ux * ty - uy * tx),
    )


@numba.njit(cache=True)
def _sensed_kernel(  # pragma: no cover - compiled
    q: FloatArray,
    omega_nb: FloatArray,
    vel: FloatArray,
    acc: FloatArray,
    up: FloatArray,
    grav: FloatArray,
    w_ie: FloatArray,
    out: FloatArray,
) -> None:
    """Fused :func:`sensed`, ``out[i] = [ω_b, f_b]`` in one pass (w_ie zero without Earth rate)."""
    g0, k1, k2 = grav[0], grav[1], grav[2]
    ex, ey, ez = w_ie[0], w_ie[1], w_ie[2]
    for i in range(q.shape[0]):
        w, ux, uy, uz = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        h = up[i]
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        fx = acc[i, 0] + 2.0 * (ey * vz - ez * vy)
        fy = acc[i, 1] + 2.0 * (ez * vx - ex * vz)
        fz = acc[i, 2] + 2.0 * (ex * vy - ey * vx) + g0 * (1.0 - k1 * h + k2 * h * h)
        bx, by, bz = _rotate_inverse(w, ux, uy, uz, ex, ey, ez)
        out[i, 0] = omega_nb[i, 0] + bx
        out[i, 1] = omega_nb[i, 1] + by
        out[i, 2] = omega_nb[i, 2] + bz
        out[i, 3], out[i, 4], out[i, 5] = _rotate_inverse(w, ux, uy, uz, fx, fy, fz)


def quadrature_nodes(max_rate: float, dt: float, tol: float = QUADRATURE_TOLERANCE) -> int:
    """Fewest Gauss–Legendre nodes (4 to 16) that integrate ``e^{iωt}`` over ``dt`` to ``tol``.

    Uses the Gauss–Legendre remainder ``h^(2n+1)(n!)^4/((2n+1)((2n)!)^3)·f^(2n)`` with
    ``|f^(2n)| = ω^(2n)`` (Abramowitz & Stegun 25.4.30), relative to ``h·|f|``.
    """
    x = abs(max_rate) * dt
    for n in range(4, 17):
        bound = x ** (2 * n) * math.factorial(n) ** 4 / ((2 * n + 1) * math.factorial(2 * n) ** 3)
        if bound < tol:
            return n
    return 16


def gauss_legendre_increments(
    integrand: Callable[[FloatArray], FloatArray], t: FloatArray, n_nodes: int
) -> FloatArray:
    """Integrals of ``integrand`` over each sample interval (t[k-1], t[k]].

    Args:
        integrand: vectorised function of instants ``(M,) -> (M, m)``.
        t: sample instants ``(N+1,)``, increasing.
        n_nodes: Gauss–Legendre nodes per interval (exact for polynomials of degree
            ``2·n_nodes − 1``).

    Returns:
        ``(N+1, m)`` increments, row 0 zeros (the empty interval before t[0]).
    """
    x, w = np.polynomial.legendre.leggauss(n_nodes)
    h = np.diff(t)
    n = h.shape[0]
    nodes = (t[:-1, None] + h[:, None] * (0.5 * (1.0 + x))).ravel()
    y = integrand(nodes)
    y = y.reshape(n, n_nodes, -1)
    out = np.zeros((n + 1, y.shape[2]))
    out[1:] = np.einsum('knj,n->kj', y, w) * (0.5 * h)[:, None]
    return out
