r"""Strapdown inertial navigation in a local-level ENU frame (quaternion attitude).

Theory, conventions and references: docs/models.md, "The strapdown".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.rotation import (
    SMALL_ANGLE,
    quat_normalize,
    quat_rotate,
    quat_to_rpy,
)

if TYPE_CHECKING:
    from rollsf_ros.models.profiles import Truth

FloatArray = NDArray[np.float64]

_TAU = 2.0 * math.pi

# State vector layout (float64), shared by the kernel and the wrapper.
_T0 = 0  # time of the initial state, s
_K = 1  # samples integrated since the initial state
_Q = 2  # quaternion q_nb, 4 values
_V = 6  # velocity, ENU, 3
_P = 9  # position, ENU, 3
_ROLL_OFFSET = 12  # unwrapped roll = offset + turns·2π + wrapped Euler roll
_TURNS = 13
_ROLL_WRAPPED = 14  # Euler roll of the current q
_DTH_PREV = 15  # previous Δθ in the current body frame, 3
_DV_PREV = 18  # previous Δv in the current body frame, 3
_HAVE_PREV = 21  # 1.0 once a previous sample exists
_DTH_RAW = 22  # previous Δθ as measured (its own body axes), 3
_ROLL_AXIS_SUM = 25  # Σ Δθ_x·(body x in ENU) since the last roll aiding, 3
_ROLL_SWEPT = 28  # Σ Δθ_x since the last roll aiding
_STATE_SIZE = 29


@dataclass(frozen=True, kw_only=True)
class NavState:
    """A navigation solution at one instant.

    Attributes:
        t: time, s.
        quat_nb: attitude body→ENU ``[w, x, y, z]``.
        vel_n: velocity, ENU, m/s.
        pos_n: position, ENU, m.
        roll_unwrapped: continuous Euler roll, rad (its value mod 2π is the Euler roll of
            ``quat_nb``).
    """

    t: float
    quat_nb: FloatArray
    vel_n: FloatArray
    pos_n: FloatArray
    roll_unwrapped: float

    @classmethod
    def from_truth(cls, truth: Truth, k: int = 0) -> NavState:
        """The truth's state at sample ``k``."""
        return cls(
            t=float(truth.t[k]),
            quat_nb=np.array(truth.quat_nb[k], dtype=np.float64),
            vel_n=np.array(truth.vel_n[k], dtype=np.float64),
            pos_n=np.array(truth.pos_n[k], dtype=np.float64),
            roll_unwrapped=float(truth.roll[k]),
        )


@dataclass(frozen=True, kw_only=True)
class Navigation:
    """Navigation output for a run of samples (one row per sample).

    Attributes:
        t: sample times, s.
        quat_nb: attitude, ``(n, 4)``.
        vel_n: velocity, ENU, ``(n, 3)`` m/s.
        pos_n: position, ENU, ``(n, 3)`` m.
        roll: unwrapped Euler roll, ``(n,)`` rad.
    """

    t: FloatArray
    quat_nb: FloatArray
    vel_n: FloatArray
    pos_n: FloatArray
    roll: FloatArray


def _per_sample(name: str, value: ArrayLike, n: int) -> FloatArray:
    """A scalar as shape (1,), or a per-sample array of shape (n,)."""
    a = np.ascontiguousarray(value, dtype=np.float64).reshape(-1)
    if a.shape[0] not in (1, n):
        msg = f'{name} must be a scalar or have one value per sample ({n}), got shape {a.shape}'
        raise ValueError(msg)
    return a


class Strapdown:
    """Stateful strapdown integrator: :meth:`step` processes the next batch of samples.

    Args:
        initial: the state at the first sample (its time is t[0]).
        dt: sample interval, s (> 0).
        gravity: the gravity model (the same object the truth used).
        coning: apply the coning terms of the module docstring (else φ = Δθ).
        sculling: apply the sculling term (the rotation compensation J_r⁻¹ always applies).
        earth_rate: rotate the navigation frame at Ω_ie and apply Coriolis.

    Raises:
        ValueError: for a bad ``dt`` or initial state.
    """

    def __init__(
        self,
        initial: NavState,
        dt: float,
        *,
        gravity: GravityModel,
        coning: bool = True,
        sculling: bool = True,
        earth_rate: bool = False,
    ) -> None:
        check_range('dt', dt, 0.0, lo_open=True, unit='s')
        q = np.asarray(initial.quat_nb, dtype=np.float64).reshape(-1)
        v = np.asarray(initial.vel_n, dtype=np.float64).reshape(-1)
        p = np.asarray(initial.pos_n, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) < 0.5:
            msg = f'initial.quat_nb must be a finite unit quaternion [w, x, y, z], got {q}'
            raise ValueError(msg)
        if v.shape != (3,) or p.shape != (3,) or not np.all(np.isfinite(np.r_[v, p])):
            msg = 'initial.vel_n and initial.pos_n must be finite 3-vectors'
            raise ValueError(msg)
        check_range('initial.t', initial.t)
        check_range('initial.roll_unwrapped', initial.roll_unwrapped)
        self.dt = float(dt)
        self.gravity = gravity
        self.coning = bool(coning)
        self.sculling = bool(sculling)
        self.earth_rate = bool(earth_rate)
        self._grav = np.array(gravity.coefficients)
        self._omega_ie = gravity.earth_rate_n
        s = np.zeros(_STATE_SIZE)
        s[_T0] = initial.t
        q = quat_normalize(q)
        s[_Q : _Q + 4] = q
        s[_V : _V + 3] = v
        s[_P : _P + 3] = p
        roll = float(quat_to_rpy(q)[0])
        s[_ROLL_WRAPPED] = roll
        s[_ROLL_OFFSET] = initial.roll_unwrapped - roll
        self._s = s

    @property
    def state(self) -> NavState:
        """The current navigation state (a copy)."""
        s = self._s
        return NavState(
            t=float(s[_T0] + s[_K] * self.dt),
            quat_nb=s[_Q : _Q + 4].copy(),
            vel_n=s[_V : _V + 3].copy(),
            pos_n=s[_P : _P + 3].copy(),
            roll_unwrapped=float(s[_ROLL_OFFSET] + s[_TURNS] * _TAU + s[_ROLL_WRAPPED]),
        )

    def step(
        self,
        delta_theta: ArrayLike,
        delta_v: ArrayLike,
        *,
        roll_scale: ArrayLike = 1.0,
        roll_bias: ArrayLike = 0.0,
    ) -> Navigation:
        """Integrate the next ``n`` samples.

        Args:
            delta_theta: gyro increments ``(n, 3)`` rad over the next sample intervals.
            delta_v: accelerometer increments ``(n, 3)`` m/s (body axes).
            roll_scale: factor on the x gyro increment, scalar or ``(n,)``.
            roll_bias: x gyro bias, rad/s, subtracted after scaling, scalar or ``(n,)``.

        Returns:
            The solution at the ``n`` new samples.

        Raises:
            ValueError: for mismatched shapes.
        """
        dth = np.ascontiguousarray(delta_theta, dtype=np.float64)
        dv = np.ascontiguousarray(delta_v, dtype=np.float64)
        if dth.ndim != 2 or dth.shape[1] != 3 or dv.shape != dth.shape:
            msg = (
                f'delta_theta and delta_v must both have shape (n, 3), got {dth.shape} '
                f'and {dv.shape}'
            )
            raise ValueError(msg)
        n = dth.shape[0]
        k0 = self._s[_K]
        q = np.empty((n, 4))
        v = np.empty((n, 3))
        p = np.empty((n, 3))
        roll = np.empty(n)
        self._run(dth, dv, roll_scale, roll_bias, q, v, p, roll)
        t = self._s[_T0] + (k0 + 1.0 + np.arange(n, dtype=np.float64)) * self.dt
        return Navigation(t=t, quat_nb=q, vel_n=v, pos_n=p, roll=roll)

    def step_into(self, delta_theta: FloatArray, delta_v: FloatArray, roll_scale: FloatArray,
                  roll_bias: FloatArray, out: Navigation) -> None:
        """:meth:`step` written into the caller's arrays (rows of a whole record's solution).

        Args:
            delta_theta: gyro increments ``(n, 3)``, C-contiguous float64.
            delta_v: accelerometer increments ``(n, 3)``, likewise.
            roll_scale: factor on the x gyro increment, ``(n,)``.
            roll_bias: x gyro bias, rad/s, ``(n,)``.
            out: ``n`` rows to write (``t`` is left as it is): C-contiguous views, e.g.
                ``nav.quat_nb[a:b]``.
        """
        self._run(delta_theta, delta_v, roll_scale, roll_bias, out.quat_nb, out.vel_n,
                  out.pos_n, out.roll)

    def _run(
        self,
        dth: FloatArray,
        dv: FloatArray,
        roll_scale: ArrayLike,
        roll_bias: ArrayLike,
        q: FloatArray,
        v: FloatArray,
        p: FloatArray,
        roll: FloatArray,
    ) -> None:
        n = dth.shape[0]
        _strapdown_kernel(
            dth,
            dv,
            _per_sample('roll_scale', roll_scale, n),
            _per_sample('roll_bias', roll_bias, n),
            self.dt,
            self._grav,
            self._omega_ie,
            self.coning,
            self.sculling,
            self.earth_rate,
            self._s,
            q,
            v,
            p,
            roll,
        )

    def aid_roll(self, delta_roll: float) -> None:
        """Correct a roll-channel attitude error of ``delta_roll`` (rad) at the current sample.

        A roll-gyro error δω_x rotates the computed attitude about body x as it was *then*:
        the attitude error grows as ψ̇_n = C_nb·[δω_x, 0, 0] (Savage 2000, the attitude
        error equation), so in a flight whose roll axis turns (a ballistic pitch-over, a
        weave) it is not a rotation about today's body x. With the error taken to grow
        with the swept roll angle (a scale-factor error, the one the lanes correct) it is
        ``ψ_n = delta_roll · Σ Δθ_x·x_n / Σ Δθ_x`` over the samples since the last aiding
        (x_n: body x in ENU), and the correction is ``q ← exp(ψ_n) ⊗ q``. With a fixed roll
        axis (spin, level cruise) this is ``q ⊗ Rx(delta_roll)``: the Euler roll changes by
        exactly ``delta_roll``, pitch and yaw not at all. The unwrapped roll follows the
        Euler roll's change; the body-frame increments kept for coning/sculling are not
        changed. A zero correction (a rejected interval) changes nothing: the error then
        keeps accumulating until a correction undoes all of it.
        """
        d = check_range('delta_roll', delta_roll)
        if d == 0.0:  # nothing corrected (a rejected interval): the error keeps its axes
            return
        s = self._s
        old = s[_ROLL_OFFSET] + s[_TURNS] * _TAU + s[_ROLL_WRAPPED]
        q = s[_Q : _Q + 4]
        # nothing swept since the last aiding: today's body x
        axis = (s[_ROLL_AXIS_SUM : _ROLL_AXIS_SUM + 3] / s[_ROLL_SWEPT] if s[_ROLL_SWEPT]
                else quat_rotate(q, [1.0, 0.0, 0.0]))
        q = _aided_attitude(d * axis, q)
        s[_Q : _Q + 4] = q
        w, x, y, z = q.tolist()
        wrapped = float(np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
        change = d + (wrapped - s[_ROLL_WRAPPED] - d + math.pi) % _TAU - math.pi
        s[_ROLL_WRAPPED] = wrapped
        s[_ROLL_OFFSET] = old + change - s[_TURNS] * _TAU - wrapped
        s[_ROLL_AXIS_SUM : _ROLL_SWEPT + 1] = 0.0


def _aided_attitude(phi: FloatArray, q: FloatArray) -> FloatArray:
    """``normalize(exp(φ) ⊗ q)`` for one φ and q, on Python floats.

    :func:`quat_from_rotvec`, :func:`quat_multiply` and :func:`quat_normalize`: the same
    operations in the same order, bit for bit (≈10× faster than numpy on 0-d arrays); the
    sums and transcendental functions still numpy's.
    """
    angle2 = float(np.einsum('...i,...i->...', phi, phi))
    angle = math.sqrt(angle2)
    k = 0.5 - angle2 / 48.0 if angle < SMALL_ANGLE else float(np.sin(0.5 * angle)) / angle
    pw = float(np.cos(0.5 * angle))
    px, py, pz = (k * v for v in phi.tolist())
    qw, qx, qy, qz = q.tolist()
    out = np.array((
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ))
    normalized: FloatArray = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return normalized


def integrate(
    initial: NavState,
    delta_theta: ArrayLike,
    delta_v: ArrayLike,
    dt: float,
    *,
    gravity: GravityModel,
    coning: bool = True,
    sculling: bool = True,
    earth_rate: bool = False,
    roll_scale: ArrayLike = 1.0,
    roll_bias: ArrayLike = 0.0,
) -> Navigation:
    """Integrate a whole record: one :class:`Strapdown` and one :meth:`~Strapdown.step`.

    Args:
        initial: the state at t[0].
        delta_theta: gyro increments ``(N+1, 3)``; row 0 (the empty interval) is ignored.
        delta_v: accelerometer increments ``(N+1, 3)``; row 0 ignored.
        dt: sample interval, s.
        gravity: the gravity model.
        coning: see :class:`Strapdown`.
        sculling: see :class:`Strapdown`.
        earth_rate: see :class:`Strapdown`.
        roll_scale: x gyro factor, scalar or ``(N+1,)`` (row 0 ignored).
        roll_bias: x gyro bias rad/s, scalar or ``(N+1,)`` (row 0 ignored).

    Returns:
        The solution at all N + 1 samples, row 0 the initial state.

    Raises:
        ValueError: for mismatched shapes.
    """
    dth = np.ascontiguousarray(delta_theta, dtype=np.float64)
    dv = np.ascontiguousarray(delta_v, dtype=np.float64)
    if dth.ndim != 2 or dth.shape[0] < 1 or dth.shape[1] != 3 or dv.shape != dth.shape:
        msg = (
            f'delta_theta and delta_v must both have shape (N+1, 3), got {dth.shape} '
            f'and {dv.shape}'
        )
        raise ValueError(msg)
    n1 = dth.shape[0]
    rs = _per_sample('roll_scale', roll_scale, n1)
    rb = _per_sample('roll_bias', roll_bias, n1)
    sd = Strapdown(
        initial, dt, gravity=gravity, coning=coning, sculling=sculling, earth_rate=earth_rate
    )
    q = np.empty((n1, 4))
    v = np.empty((n1, 3))
    p = np.empty((n1, 3))
    roll = np.empty(n1)
    first = sd.state
    q[0], v[0], p[0], roll[0] = first.quat_nb, first.vel_n, first.pos_n, first.roll_unwrapped
    sd._run(
        dth[1:],
        dv[1:],
        rs if rs.shape[0] == 1 else rs[1:],
        rb if rb.shape[0] == 1 else rb[1:],
        q[1:],
        v[1:],
        p[1:],
        roll[1:],
    )
    t = first.t + np.arange(n1, dtype=np.float64) * sd.dt
    return Navigation(t=t, quat_nb=q, vel_n=v, pos_n=p, roll=roll)


@numba.njit(cache=True, inline='always')
def _cross(
    ax: float, ay: float, az: float, bx: float, by: float, bz: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@numba.njit(cache=True, inline='always')
def _rotate(
    w: float, ux: float, uy: float, uz: float, ax: float, ay: float, az: float
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """``q ⊗ a ⊗ q*`` (rotation.quat_rotate): t = 2 u×a, a' = a + w t + u×t."""
    tx, ty, tz = _cross(ux, uy, uz, ax, ay, az)
    tx, ty, tz = 2.0 * tx, 2.0 * ty, 2.0 * tz
    cx, cy, cz = _cross(ux, uy, uz, tx, ty, tz)
    return ax + w * tx + cx, ay + w * ty + cy, az + w * tz + cz


@numba.njit(cache=True, inline='always')
def _exp(px: float, py: float, pz: float) -> tuple[float, float, float, float]:  # pragma: no cover
    """Quaternion of a rotation vector (rotation.quat_from_rotvec)."""
    a2 = px * px + py * py + pz * pz
    a = math.sqrt(a2)
    k = 0.5 - a2 / 48.0 if a < 1e-4 else math.sin(0.5 * a) / a
    return math.cos(0.5 * a), k * px, k * py, k * pz


@numba.njit(cache=True, inline='always')
def _mul(
    aw: float, ax: float, ay: float, az: float, bw: float, bx: float, by: float, bz: float
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """Hamilton product (rotation.quat_multiply)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@numba.njit(cache=True, inline='always')
def jr_inv_coefficient(a: float) -> float:  # pragma: no cover - compiled
    """c(φ) = 1/φ² − (1 + cos φ)/(2 φ sin φ) = (1 − (φ/2)·cot(φ/2))/φ² of J_r⁻¹."""
    if a < 0.3:
        a2 = a * a
        # Bernoulli series; the first omitted term (a^10) is < 1e-14 of 1/12 at a = 0.3
        return 1.0 / 12.0 + a2 * (
            1.0 / 720.0 + a2 * (1.0 / 30240.0 + a2 * (1.0 / 1209600.0 + a2 / 47900160.0))
        )
    return 1.0 / (a * a) - (1.0 + math.cos(a)) / (2.0 * a * math.sin(a))


@numba.njit(cache=True, inline='always')
def coning_coefficients(t: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """(q, p) of φ = Δθ + q·c + p·c×Δθ, c = Δθ_{k-1}×Δθ_k, at t = |Δθ_k| (module docs).

    With a = t/2 and n = a² − sin²a: q = cos a·n/(4a sin³a), p = n/(8a² sin²a).
    """
    if t < 0.3:
        t2 = t * t
        # series (exact rational coefficients); first omitted terms < 1e-14 relative at 0.3
        q = 1.0 / 12.0 - t2 * (
            1.0 / 360.0 + t2 * (1.0 / 3360.0 + t2 * (1.0 / 60480.0 + t2 / 1368576.0))
        )
        p = 1.0 / 24.0 + t2 * (
            1.0 / 480.0 + t2 * (1.0 / 12096.0 + t2 * (1.0 / 345600.0 + t2 / 10644480.0))
        )
        return q, p
    a = 0.5 * t
    sa = math.sin(a)
    n = a * a - sa * sa
    return math.cos(a) * n / (4.0 * a * sa**3), n / (8.0 * a * a * sa * sa)


@numba.njit(cache=True)
def _strapdown_kernel(
    dtheta: FloatArray,
    dvel: FloatArray,
    roll_scale: FloatArray,
    roll_bias: FloatArray,
    dt: float,
    grav: FloatArray,
    omega_ie: FloatArray,
    coning: bool,
    sculling: bool,
    earth_rate: bool,
    s: FloatArray,
    q_out: FloatArray,
    v_out: FloatArray,
    p_out: FloatArray,
    roll_out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """The sequential update of the module docstring, one sample per iteration."""
    n = dtheta.shape[0]
    many_scale = roll_scale.shape[0] > 1
    many_bias = roll_bias.shape[0] > 1
    g0, k1, k2 = grav[0], grav[1], grav[2]
    if earth_rate:
        ex, ey, ez = omega_ie[0], omega_ie[1], omega_ie[2]
    else:
        ex, ey, ez = 0.0, 0.0, 0.0
    zx, zy, zz = ex * dt, ey * dt, ez * dt
    # nav-frame rotation over one sample, applied on the left: exp(−ζ)
    nw, nx, ny, nz = _exp(-zx, -zy, -zz)
    qw, qx, qy, qz = s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3]
    vx, vy, vz = s[_V], s[_V + 1], s[_V + 2]
    px, py, pz = s[_P], s[_P + 1], s[_P + 2]
    turns, r_prev, offset = s[_TURNS], s[_ROLL_WRAPPED], s[_ROLL_OFFSET]
    have_prev = s[_HAVE_PREV] > 0.5
    pax, pay, paz = s[_DTH_PREV], s[_DTH_PREV + 1], s[_DTH_PREV + 2]
    pux, puy, puz = s[_DV_PREV], s[_DV_PREV + 1], s[_DV_PREV + 2]
    rax, ray, raz = s[_DTH_RAW], s[_DTH_RAW + 1], s[_DTH_RAW + 2]
    mx_, my_, mz_, swept = (s[_ROLL_AXIS_SUM], s[_ROLL_AXIS_SUM + 1], s[_ROLL_AXIS_SUM + 2],
                            s[_ROLL_SWEPT])
    for i in range(n):
        sc = roll_scale[i] if many_scale else roll_scale[0]
        bi = roll_bias[i] if many_bias else roll_bias[0]
        ax = sc * dtheta[i, 0] - bi * dt
        ay, az = dtheta[i, 1], dtheta[i, 2]
        ux, uy, uz = dvel[i, 0], dvel[i, 1], dvel[i, 2]
        if not have_prev:  # first sample: take the steady case, no coning/sculling term
            pax, pay, paz, pux, puy, puz = ax, ay, az, ux, uy, uz
            rax, ray, raz = ax, ay, az
        # attitude rotation vector with the coning term
        fx, fy, fz = ax, ay, az
        if coning:
            cx, cy, cz = _cross(rax, ray, raz, ax, ay, az)
            cq, cp = coning_coefficients(math.sqrt(ax * ax + ay * ay + az * az))
            dx, dy, dz = _cross(cx, cy, cz, ax, ay, az)
            fx, fy, fz = fx + cq * cx + cp * dx, fy + cq * cy + cp * dy, fz + cq * cz + cp * dz
        # specific-force increment in b(k-1): J_r(φ)⁻¹ Δv + sculling
        wx, wy, wz = _cross(fx, fy, fz, ux, uy, uz)
        w2x, w2y, w2z = _cross(fx, fy, fz, wx, wy, wz)
        c = jr_inv_coefficient(math.sqrt(fx * fx + fy * fy + fz * fz))
        bx = ux + 0.5 * wx + c * w2x
        by = uy + 0.5 * wy + c * w2y
        bz = uz + 0.5 * wz + c * w2z
        if sculling:
            s1x, s1y, s1z = _cross(pax, pay, paz, ux, uy, uz)
            s2x, s2y, s2z = _cross(pux, puy, puz, ax, ay, az)
            bx += (s1x + s2x) / 12.0
            by += (s1y + s2y) / 12.0
            bz += (s1z + s2z) / 12.0
        # to the navigation frame at t[k-1]
        dnx, dny, dnz = _rotate(qw, qx, qy, qz, bx, by, bz)
        if earth_rate:
            rx, ry, rz = _cross(zx, zy, zz, dnx, dny, dnz)
            dnx, dny, dnz = dnx - 0.5 * rx, dny - 0.5 * ry, dnz - 0.5 * rz
        # gravity at the mid-interval height, Coriolis at the mid-interval velocity
        hm = pz + 0.5 * vz * dt
        dnz -= g0 * (1.0 - k1 * hm + k2 * hm * hm) * dt
        if earth_rate:
            mx, my, mz = vx + 0.5 * dnx, vy + 0.5 * dny, vz + 0.5 * dnz
            cx, cy, cz = _cross(ex, ey, ez, mx, my, mz)
            dnx, dny, dnz = dnx - 2.0 * cx * dt, dny - 2.0 * cy * dt, dnz - 2.0 * cz * dt
        nvx, nvy, nvz = vx + dnx, vy + dny, vz + dnz
        px += 0.5 * (vx + nvx) * dt
        py += 0.5 * (vy + nvy) * dt
        pz += 0.5 * (vz + nvz) * dt
        vx, vy, vz = nvx, nvy, nvz
        # where a roll-channel error of this sample points: Δθ_x along body x in ENU
        mx_ += ax * (1.0 - 2.0 * (qy * qy + qz * qz))
        my_ += ax * 2.0 * (qx * qy + qw * qz)
        mz_ += ax * 2.0 * (qx * qz - qw * qy)
        swept += ax
        # attitude: q ⊗ exp(φ), then the nav-frame rotation on the left
        sw, sx, sy, sz = _exp(fx, fy, fz)
        qw, qx, qy, qz = _mul(qw, qx, qy, qz, sw, sx, sy, sz)
        if earth_rate:
            qw, qx, qy, qz = _mul(nw, nx, ny, nz, qw, qx, qy, qz)
        norm = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * norm, qx * norm, qy * norm, qz * norm
        # this sample's increments in the new body frame b(k): rotate by exp(φ)*
        pax, pay, paz = _rotate(sw, -sx, -sy, -sz, ax, ay, az)
        rax, ray, raz = ax, ay, az
        pux, puy, puz = _rotate(sw, -sx, -sy, -sz, ux, uy, uz)
        have_prev = True
        # unwrapped Euler roll by turn counting (less than half a turn per sample)
        r = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        d = r - r_prev
        if d > math.pi:
            turns -= 1.0
        elif d < -math.pi:
            turns += 1.0
        r_prev = r
        q_out[i, 0], q_out[i, 1], q_out[i, 2], q_out[i, 3] = qw, qx, qy, qz
        v_out[i, 0], v_out[i, 1], v_out[i, 2] = vx, vy, vz
        p_out[i, 0], p_out[i, 1], p_out[i, 2] = px, py, pz
        roll_out[i] = offset + turns * _TAU + r
    s[_K] += n
    s[_Q], s[_Q + 1], s[_Q + 2], s[_Q + 3] = qw, qx, qy, qz
    s[_V], s[_V + 1], s[_V + 2] = vx, vy, vz
    s[_P], s[_P + 1], s[_P + 2] = px, py, pz
    s[_TURNS], s[_ROLL_WRAPPED] = turns, r_prev
    s[_DTH_PREV], s[_DTH_PREV + 1], s[_DTH_PREV + 2] = pax, pay, paz
    s[_DV_PREV], s[_DV_PREV + 1], s[_DV_PREV + 2] = pux, puy, puz
    s[_DTH_RAW], s[_DTH_RAW + 1], s[_DTH_RAW + 2] = rax, ray, raz
    s[_HAVE_PREV] = 1.0 if have_prev else 0.0
    s[_ROLL_AXIS_SUM], s[_ROLL_AXIS_SUM + 1], s[_ROLL_AXIS_SUM + 2] = mx_, my_, mz_
    s[_ROLL_SWEPT] = swept
