"""Leveling: roll and pitch of a vehicle at rest from its own accelerometers.

Theory, the two-position variant and the error figures: docs/models.md, "The pre-launch
phase".
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.rotation import quat_multiply, quat_to_dcm

if TYPE_CHECKING:
    from rollsf_ros.models.sensor_triad import DrawnErrors

__all__ = [
    'level',
    'leveling_sigma',
    'measured_at_rest',
    'specific_force_at_rest',
    'turned_about_x',
    'two_position_level',
]

FloatArray = NDArray[np.float64]


def specific_force_at_rest(quat_nb: ArrayLike, gravity: float) -> FloatArray:
    """What ideal accelerometers read at rest: the reaction to gravity in body axes, m/s².

    Args:
        quat_nb: Attitude body→ENU [w, x, y, z].
        gravity: Gravity magnitude, m/s².
    """
    c_nb = quat_to_dcm(np.asarray(quat_nb, dtype=np.float64))
    out: FloatArray = c_nb.T @ np.array([0.0, 0.0, gravity])
    return out


def measured_at_rest(specific_force: ArrayLike, drawn: DrawnErrors) -> FloatArray:
    """The accelerometer triad's static reading of a specific force, with its own errors.

    (I + diag(s) + M)·f + b_0 + b_GM(t0): the unit's drawn scale factors, misalignments,
    turn-on bias and Gauss–Markov bias at t0 (:class:`rollsf_ros.models.sensor_triad.DrawnErrors`).
    The white noise averages out over the pre-launch (0.05 m/s/√h over 60 s: 8 µg, against
    the 2 mg bias) and is left out.
    """
    f = np.asarray(specific_force, dtype=np.float64)
    coupling = np.diag(drawn.scale_factor_error) + drawn.misalignment
    out: FloatArray = f + coupling @ f + drawn.turn_on_bias + drawn.initial_gm_bias
    return out


def level(specific_force: ArrayLike) -> tuple[float, float]:
    """Roll and pitch (ROS RPY, rad) from a static specific-force reading in FLU.

    At rest f_b = C_bn·(0, 0, g) = g·(−sin θ, cos θ sin φ, cos θ cos φ), so
    φ = atan2(f_y, f_z), θ = atan2(−f_x, √(f_y² + f_z²)) (Groves 2013, §5.6.2).
    """
    f = np.asarray(specific_force, dtype=np.float64)
    roll = math.atan2(float(f[1]), float(f[2]))
    pitch = math.atan2(-float(f[0]), math.hypot(float(f[1]), float(f[2])))
    return roll, pitch


def two_position_level(first: ArrayLike, second: ArrayLike) -> tuple[float, float]:
    """Roll and pitch in the second position of a two-position leveling, rad.

    The vehicle is turned by 180° about its x axis between two static readings: gravity's
    y and z components change sign, the accelerometers' y and z biases do not, so the half
    sum of the two readings is those biases and the second reading less them is leveled.
    What is left: the error of the 180° turn (half of it, in roll), the cross-coupling and
    the bias drift between the two readings; pitch keeps the x bias.

    Args:
        first: Static reading before the turn, m/s², (3,).
        second: Static reading after it (the launch position), m/s², (3,).
    """
    f1 = np.asarray(first, dtype=np.float64)
    f2 = np.asarray(second, dtype=np.float64)
    lateral_bias = 0.5 * (f1[1:] + f2[1:])
    return level(np.concatenate((f2[:1], f2[1:] - lateral_bias)))


def turned_about_x(quat_nb: ArrayLike, angle: float) -> FloatArray:
    """The attitude turned about its own x axis by ``angle`` (rad)."""
    half = 0.5 * angle
    turn = np.array([math.cos(half), math.sin(half), 0.0, 0.0])
    return quat_multiply(np.asarray(quat_nb, dtype=np.float64), turn)


def leveling_sigma(bias_sigma: float, gravity: float, elevation_deg: float
                   ) -> tuple[float, float]:
    """The stated 1σ of leveling: (roll, pitch), rad.

    Roll b/(g·cos E), pitch b/g (first order in b/g), for a per-axis accelerometer bias 1σ
    b (turn-on and in-run together) and a launcher elevation E. The scale factors and
    cross-couplings add (SIIMU02: 0.1 mrad against 2 mg = 2 mrad) less than 0.2 % and are
    left out of the stated figure (not of the draw).
    """
    cos_e = math.cos(math.radians(elevation_deg))
    return bias_sigma / (gravity * cos_e), bias_sigma / gravity
