"""Quaternion and rotation helpers, vectorised over leading axes.

Quaternions are scalar first, ``q = [w, x, y, z]``, arrays of shape ``(..., 4)``; vectors
have shape ``(..., 3)``. ``q_ab`` rotates frame-b vectors into frame a (``v_a = q ⊗ v_b ⊗ q*``)
and composes as ``q_ac = q_ab ⊗ q_bc``; the DCM of ``q_ab`` is ``C_ab``. ROS RPY (REP-103):
``q = Rz(yaw) · Ry(pitch) · Rx(roll)``. The rotation vector / quaternion exponential follow
Savage, *Strapdown Analytics* (2000), sect. 3.2.2, and Groves (2013), sect. 2.2.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

SMALL_ANGLE = 1e-4
"""Below this angle (rad) sin(x)/x-type factors use their series (error < 1e-18)."""


def _f(a: ArrayLike) -> FloatArray:
    return np.asarray(a, dtype=np.float64)


def cross(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Vector product ``a × b`` over the last axis (broadcast; faster than ``np.cross``)."""
    a, b = _f(a), _f(b)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx), axis=-1)


def quat_multiply(p: ArrayLike, q: ArrayLike) -> FloatArray:
    """Hamilton product ``p ⊗ q`` (broadcast over leading axes)."""
    p, q = _f(p), _f(q)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        (
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ),
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate ``q*`` (the inverse of a unit quaternion)."""
    out = np.array(q, dtype=np.float64)
    out[..., 1:] *= -1.0
    return out


def quat_normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternion along ``q``."""
    q = _f(q)
    out: FloatArray = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return out


def quat_rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors: ``q ⊗ [0, v] ⊗ q*`` for unit ``q``.

    Uses ``t = 2 u×v``, ``v' = v + w t + u×t`` (u the vector part), 15 multiplies.
    """
    q, v = _f(q), _f(v)
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + q[..., :1] * t + cross(u, t)


def quat_rotate_inverse(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors by the inverse: ``q* ⊗ [0, v] ⊗ q`` for unit ``q`` (no copy of ``q``)."""
    q, v = _f(q), _f(v)
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v - q[..., :1] * t + cross(u, t)


def quat_from_rotvec(phi: ArrayLike) -> FloatArray:
    """Quaternion exponential of a rotation vector (exact; series near zero).

    ``q = [cos(|φ|/2), sin(|φ|/2)/|φ| · φ]`` (Savage 2000, eq. 3.2.2.1-8).
    """
    phi = _f(phi)
    angle2 = np.einsum('...i,...i->...', phi, phi)
    angle = np.sqrt(angle2)
    small = angle < SMALL_ANGLE
    safe = np.where(small, 1.0, angle)
    k = np.where(small, 0.5 - angle2 / 48.0, np.sin(0.5 * safe) / safe)
    return np.concatenate((np.cos(0.5 * angle)[..., None], k[..., None] * phi), axis=-1)


def quat_to_rotvec(q: ArrayLike) -> FloatArray:
    """Rotation vector (quaternion logarithm) with angle in [0, π].

    The sign of ``q`` is chosen with ``w >= 0`` so the shortest rotation is returned.
    """
    q = _f(q)
    sign = np.where(q[..., :1] < 0.0, -1.0, 1.0)
    w = sign[..., 0] * q[..., 0]
    u = sign * q[..., 1:]
    s = np.sqrt(np.einsum('...i,...i->...', u, u))
    angle = 2.0 * np.arctan2(s, w)
    # angle/s = (2/w)·atan(x)/x with x = s/w; its series for small x avoids 0/0
    small = s < SMALL_ANGLE * w
    w_safe = np.where(small, w, 1.0)
    x2 = (s / w_safe) ** 2
    k = np.where(small, 2.0 / w_safe * (1.0 - x2 / 3.0), angle / np.where(small, 1.0, s))
    out: FloatArray = k[..., None] * u
    return out


def quat_to_dcm(q: ArrayLike) -> FloatArray:
    """Direction cosine matrix ``C`` (shape ``(..., 3, 3)``) of a unit quaternion."""
    q = _f(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    c = np.empty((*q.shape[:-1], 3, 3))
    c[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    c[..., 0, 1] = 2.0 * (x * y - w * z)
    c[..., 0, 2] = 2.0 * (x * z + w * y)
    c[..., 1, 0] = 2.0 * (x * y + w * z)
    c[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    c[..., 1, 2] = 2.0 * (y * z - w * x)
    c[..., 2, 0] = 2.0 * (x * z - w * y)
    c[..., 2, 1] = 2.0 * (y * z + w * x)
    c[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return c


def dcm_to_quat(c: ArrayLike) -> FloatArray:
    """Unit quaternion (``w >= 0``) of a DCM, by Shepperd's method (largest pivot)."""
    c = _f(c)
    tr = c[..., 0, 0] + c[..., 1, 1] + c[..., 2, 2]
    cand = np.stack((tr, c[..., 0, 0], c[..., 1, 1], c[..., 2, 2]), axis=-1)
    pivot = np.argmax(cand, axis=-1)
    q = np.empty((*c.shape[:-2], 4))
    # each branch gives 4·q_i·q_j products from the largest diagonal combination
    r = [
        (
            1.0 + tr,
            c[..., 2, 1] - c[..., 1, 2],
            c[..., 0, 2] - c[..., 2, 0],
            c[..., 1, 0] - c[..., 0, 1],
        ),
        (
            c[..., 2, 1] - c[..., 1, 2],
            1.0 + 2.0 * c[..., 0, 0] - tr,
            c[..., 0, 1] + c[..., 1, 0],
            c[..., 0, 2] + c[..., 2, 0],
        ),
        (
            c[..., 0, 2] - c[..., 2, 0],
            c[..., 0, 1] + c[..., 1, 0],
            1.0 + 2.0 * c[..., 1, 1] - tr,
            c[..., 1, 2] + c[..., 2, 1],
        ),
        (
            c[..., 1, 0] - c[..., 0, 1],
            c[..., 0, 2] + c[..., 2, 0],
            c[..., 1, 2] + c[..., 2, 1],
            1.0 + 2.0 * c[..., 2, 2] - tr,
        ),
    ]
    for i, comps in enumerate(r):
        mask = pivot == i
        d = 0.5 / np.sqrt(comps[i][mask])
        for j in range(4):
            q[..., j][mask] = comps[j][mask] * d
    return q * np.where(q[..., :1] < 0.0, -1.0, 1.0)


def quat_from_rpy(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> FloatArray:
    """Quaternion of ROS RPY angles, ``q = Rz(yaw) · Ry(pitch) · Rx(roll)``."""
    hr, hp, hy = 0.5 * _f(roll), 0.5 * _f(pitch), 0.5 * _f(yaw)
    cr, sr = np.cos(hr), np.sin(hr)
    cp, sp = np.cos(hp), np.sin(hp)
    cy, sy = np.cos(hy), np.sin(hy)
    return np.stack(
        (
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ),
        axis=-1,
    )


def quat_to_rpy(q: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ROS RPY angles (roll, yaw in (−π, π], pitch in [−π/2, π/2]) of unit quaternions."""
    q = _f(q)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_error(q_true: ArrayLike, q_est: ArrayLike) -> FloatArray:
    """Attitude error as a body-frame rotation vector, log(``q_true⁻¹ ⊗ q_est``).

    For small errors its components are the small angles (rad) by which the estimated body
    frame is rotated from the true one, about the true body axes: ``[0]`` is the roll error.
    """
    return quat_to_rotvec(quat_multiply(quat_conjugate(q_true), q_est))


def wrap_angle(angle: ArrayLike) -> FloatArray:
    """Angle wrapped into [−π, π)."""
    return (_f(angle) + math.pi) % (2.0 * math.pi) - math.pi


def unwrap_about(angle: ArrayLike, reference: ArrayLike) -> FloatArray:
    """The branch of a wrapped ``angle`` nearest to a continuous ``reference`` (rad).

    Valid while the true angle stays within π of the reference.
    """
    ref = _f(reference)
    return ref + wrap_angle(_f(angle) - ref)


def mounting_dcm(rpy_deg: ArrayLike) -> FloatArray | None:
    """``C`` of a sensor mounting body ← sensor from ROS RPY in degrees (None: identity).

    ``v_body = C · v_sensor``; a zero mounting is None, so that a caller can skip the
    product and keep its numbers to the bit.
    """
    angles = np.radians(_f(rpy_deg))
    if not np.any(angles):
        return None
    return quat_to_dcm(quat_from_rpy(*angles))
