"""The error figures of one sensor triad: what each may be, in SI, from datasheet units.

Per axis, the terms of IEEE Std 952-1997 (gyros) and IEEE Std 1293-1998 (accelerometers),
as in Titterton & Weston (2004) ch. 4 and Groves (2013) sect. 4.4: turn-on bias, Gauss–Markov
bias instability, angle (velocity) and rate random walk, scale-factor error, misalignment,
range and output quantisation. Every field of :class:`SensorErrors` is SI; the datasheet
units live only in its constructors :meth:`SensorErrors.gyro` and :meth:`SensorErrors.accel`,
converted there once. Theory and conventions: docs/models.md, "IMU error model".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from rollsf_ros.models.allan import (
    bias_instability_from_gm_sigma,
    gm_sigma_from_bias_instability,
)
from rollsf_ros.models.checks import check_range
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0, MILLI_G, PPM, SQRT_HOUR

__all__ = [
    'AXES',
    'Matrix3',
    'PerAxis',
    'SensorErrors',
    'SensorKind',
    'Vector3',
    'checked_scalar',
]

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]
SensorKind = Literal['gyro', 'accel']
PerAxis = float | Sequence[float]

AXES = ('x', 'y', 'z')
_INF = math.inf
_ZERO3: Vector3 = (0.0, 0.0, 0.0)
_ZERO33: Matrix3 = (_ZERO3, _ZERO3, _ZERO3)
_MAX_SMALL_ERROR = 0.1
"""Largest scale-factor error (fraction) or misalignment (rad) this first-order model takes."""

# SI unit of each quantity, per sensor kind, for error messages.
_SI_UNIT: dict[str, dict[str, str]] = {
    'gyro': {'rate': 'rad/s', 'inc': 'rad', 'rw': 'rad/√s', 'rrw': 'rad/s/√s'},
    'accel': {'rate': 'm/s²', 'inc': 'm/s', 'rw': 'm/s/√s', 'rrw': 'm/s²/√s'},
}


@dataclass(frozen=True)
class _Rule:
    """Allowed range of one field (SI), and its SI unit key in ``_SI_UNIT`` (or a unit)."""

    low: float
    high: float
    low_open: bool = False
    allow_inf: bool = False
    unit: str = ''

    def check(self, name: str, value: object, factor: float, unit: str) -> float:
        """``value`` in the caller's unit (value_si = value·factor) checked; returned in SI."""
        low, high = self.low / factor, self.high / factor
        v = check_range(name, value, low, high, lo_open=self.low_open, unit=unit,
                        allow_inf=self.allow_inf)
        return v * factor


_RULES: dict[str, _Rule] = {
    'turn_on_bias': _Rule(-_INF, _INF, unit='rate'),
    'turn_on_bias_sigma': _Rule(0.0, _INF, unit='rate'),
    'bias_instability_sigma': _Rule(0.0, _INF, unit='rate'),
    'bias_correlation_time': _Rule(0.0, _INF, low_open=True, allow_inf=True, unit='s'),
    'random_walk': _Rule(0.0, _INF, unit='rw'),
    'rate_random_walk': _Rule(0.0, _INF, unit='rrw'),
    'scale_factor_error': _Rule(-_MAX_SMALL_ERROR, _MAX_SMALL_ERROR),
    'scale_factor_error_sigma': _Rule(0.0, _MAX_SMALL_ERROR),
    'misalignment': _Rule(-_MAX_SMALL_ERROR, _MAX_SMALL_ERROR, unit='rad'),
    'misalignment_sigma': _Rule(0.0, _MAX_SMALL_ERROR, unit='rad'),
    'measurement_range': _Rule(0.0, _INF, low_open=True, allow_inf=True, unit='rate'),
    'quantization': _Rule(0.0, _INF, unit='inc'),
}


def _si_unit(kind: str, rule: _Rule) -> str:
    return _SI_UNIT.get(kind, _SI_UNIT['gyro']).get(rule.unit, rule.unit)


def _checked_axes(
    kind: str, field: str, name: str, value: Any, factor: float = 1.0, unit: str | None = None
) -> Vector3:
    """Validate a scalar or 3-vector against ``_RULES[field]``, return it in SI.

    Args:
        kind: 'gyro' or 'accel' (prefix of messages).
        field: SI field whose rule applies.
        name: Parameter name to show (the SI field or a datasheet-unit argument).
        value: Scalar (all axes) or a sequence of 3, in the unit of ``name``.
        factor: value_SI = value · factor.
        unit: Unit of ``name`` for messages (default: the SI unit).

    Returns:
        The three SI values.

    Raises:
        ValueError: Wrong length, not a number or out of the allowed range.
    """
    rule = _RULES[field]
    shown_unit = _si_unit(kind, rule) if unit is None else unit
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        msg = f'{kind} {name} must be a number or 3 numbers, got {value!r}'
        raise ValueError(msg) from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        msg = f'{kind} {name} must be a number or 3 numbers (x, y, z), got shape {arr.shape}'
        raise ValueError(msg)
    out = [rule.check(f'{kind} {name} ({axis} axis)', v, factor, shown_unit)
           for axis, v in zip(AXES, arr.tolist(), strict=True)]
    return (out[0], out[1], out[2])


def _checked_misalignment(kind: str, name: str, value: Any) -> Matrix3:
    """Validate a 3×3 small-angle matrix (rad) with a zero diagonal."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        msg = f'{kind} {name} must be a 3×3 matrix of angles in rad, got {value!r}'
        raise ValueError(msg) from None
    if arr.shape != (3, 3):
        msg = f'{kind} {name} must be a 3×3 matrix of angles in rad, got shape {arr.shape}'
        raise ValueError(msg)
    if np.any(np.diag(arr) != 0.0):
        msg = (
            f'{kind} {name} must have a zero diagonal (the diagonal is the scale factor), '
            f'got diagonal {np.diag(arr).tolist()}'
        )
        raise ValueError(msg)
    rule = _RULES['misalignment']
    for i in range(3):
        for j in range(3):
            rule.check(f'{kind} {name}[{i}][{j}]', float(arr[i, j]), 1.0, 'rad')
    rows = [(float(r[0]), float(r[1]), float(r[2])) for r in arr]
    return (rows[0], rows[1], rows[2])


def checked_scalar(kind: str, field: str, name: str, value: Any, factor: float = 1.0) -> float:
    """Validate one number against the rule of a :class:`SensorErrors` field, return it in SI.

    Args:
        kind: 'gyro' or 'accel' (prefix of messages).
        field: SI field whose rule applies.
        name: Parameter name to show.
        value: The number, in the unit of ``name``.
        factor: value_SI = value · factor.

    Returns:
        The SI value.

    Raises:
        ValueError: Not a number or out of the field's allowed range.
    """
    rule = _RULES[field]
    return rule.check(f'{kind} {name}', value, factor, _si_unit(kind, rule))
    rule = _RULES[field]


@dataclass(frozen=True)
class _Datasheet:
    """One datasheet argument of a constructor: the SI field it sets, in what unit."""

    argument: str
    field: str
    factor: float = 1.0
    """value_SI = value · factor."""
    unit: str = ''


_GYRO_DATASHEET = (
    _Datasheet('bias_instability_dph', 'bias_instability_sigma', DEG_PER_HOUR, '°/h'),
    _Datasheet('bias_dph', 'turn_on_bias', DEG_PER_HOUR, '°/h'),
    _Datasheet('bias_sigma_dph', 'turn_on_bias_sigma', DEG_PER_HOUR, '°/h'),
    _Datasheet('bias_correlation_time_s', 'bias_correlation_time', 1.0, 's'),
    _Datasheet('arw_deg_per_sqrth', 'random_walk', DEG / SQRT_HOUR, '°/√h'),
    _Datasheet('rrw_dph_per_sqrth', 'rate_random_walk', DEG_PER_HOUR / SQRT_HOUR, '°/h/√h'),
    _Datasheet('sf_error_ppm', 'scale_factor_error', PPM, 'ppm'),
    _Datasheet('sf_error_sigma_ppm', 'scale_factor_error_sigma', PPM, 'ppm'),
    _Datasheet('misalignment_rad', 'misalignment'),
    _Datasheet('misalignment_sigma_rad', 'misalignment_sigma'),
    _Datasheet('range_dps', 'measurement_range', DEG, '°/s'),
    _Datasheet('quantization_rad', 'quantization', 1.0, 'rad'),
)
"""The gyro constructor's arguments, in the order they are checked."""

_ACCEL_DATASHEET = (
    _Datasheet('bias_instability_mg', 'bias_instability_sigma', MILLI_G, 'mg'),
    _Datasheet('bias_mg', 'turn_on_bias', MILLI_G, 'mg'),
    _Datasheet('bias_sigma_mg', 'turn_on_bias_sigma', MILLI_G, 'mg'),
    _Datasheet('bias_correlation_time_s', 'bias_correlation_time', 1.0, 's'),
    _Datasheet('vrw_mps_per_sqrth', 'random_walk', 1.0 / SQRT_HOUR, 'm/s/√h'),
    _Datasheet('rrw_mg_per_sqrth', 'rate_random_walk', MILLI_G / SQRT_HOUR, 'mg/√h'),
    _Datasheet('sf_error_ppm', 'scale_factor_error', PPM, 'ppm'),
    _Datasheet('sf_error_sigma_ppm', 'scale_factor_error_sigma', PPM, 'ppm'),
    _Datasheet('misalignment_rad', 'misalignment'),
    _Datasheet('misalignment_sigma_rad', 'misalignment_sigma'),
    _Datasheet('range_g', 'measurement_range', G0, 'g'),
    _Datasheet('quantization_mps', 'quantization', 1.0, 'm/s'),
)
"""The accelerometer constructor's arguments, in the order they are checked."""


def _si_figures(
    kind: SensorKind, datasheet: Sequence[_Datasheet], given: Mapping[str, Any]
) -> dict[str, Any]:
    """The SI fields of a triad from its datasheet arguments, each checked in turn.

    The bias instability B becomes the Gauss–Markov σ (σ_GM = 1.076·B).

    Raises:
        ValueError: An argument is NaN or out of range; the message names it.
    """
    si: dict[str, Any] = {}
    for d in datasheet:
        value = given[d.argument]
        if d.field == 'misalignment':
            si[d.field] = _checked_misalignment(kind, d.argument, value)
        elif d.field == 'misalignment_sigma':
            si[d.field] = checked_scalar(kind, d.field, d.argument, value)
        else:
            si[d.field] = _checked_axes(kind, d.field, d.argument, value, d.factor, d.unit)
    si['bias_instability_sigma'] = _gm_sigmas(si['bias_instability_sigma'])
    return si


@dataclass(frozen=True, kw_only=True)
class SensorErrors:
    """Error figures of one sensor triad, SI units (per axis x, y, z unless noted).

    A scalar given for a per-axis field applies to all three axes. Build from datasheet
    units with :meth:`gyro` or :meth:`accel`. Where a field has a fixed part and a ``_sigma``,
    the run's value is ``fixed + sigma·N(0, 1)``, drawn once when the model is built.

    Attributes:
        kind: 'gyro' (rates in rad/s, increments in rad) or 'accel' (m/s², m/s).
        turn_on_bias: Fixed (known) part of the turn-on bias, rad/s | m/s².
        turn_on_bias_sigma: 1σ of the random turn-on bias (bias repeatability).
        bias_instability_sigma: σ of the first-order Gauss–Markov in-run bias.
        bias_correlation_time: Correlation time T_c of the GM bias, s (> 0; inf = constant).
        random_walk: ARW (rad/√s) | VRW (m/s/√s): density of the white rate noise.
        rate_random_walk: RRW, rad/s/√s | m/s²/√s.
        scale_factor_error: Fixed part of the scale-factor error, fraction.
        scale_factor_error_sigma: 1σ of the random scale-factor error, fraction.
        misalignment: Fixed cross-coupling matrix, rad, zero diagonal; ``[i][j]`` couples the
            true j input into the i sensor.
        misalignment_sigma: 1σ of each random off-diagonal element, rad (one value).
        measurement_range: ± limit of the average rate, rad/s | m/s² (inf = none).
        quantization: LSB of the output increment, rad | m/s (0 = none).
    """

    kind: SensorKind
    turn_on_bias: Vector3 = _ZERO3
    turn_on_bias_sigma: Vector3 = _ZERO3
    bias_instability_sigma: Vector3 = _ZERO3
    bias_correlation_time: Vector3 = (100.0, 100.0, 100.0)
    random_walk: Vector3 = _ZERO3
    rate_random_walk: Vector3 = _ZERO3
    scale_factor_error: Vector3 = _ZERO3
    scale_factor_error_sigma: Vector3 = _ZERO3
    misalignment: Matrix3 = _ZERO33
    misalignment_sigma: float = 0.0
    measurement_range: Vector3 = (_INF, _INF, _INF)
    quantization: Vector3 = _ZERO3

    def __post_init__(self) -> None:
        """Validate every field and store per-axis values as 3-tuples of float.

        Raises:
            ValueError: A field is NaN, of the wrong shape or out of its allowed range.
        """
        if self.kind not in ('gyro', 'accel'):
            msg = f"kind must be 'gyro' or 'accel', got {self.kind!r}"
            raise ValueError(msg)
        for f in dataclasses.fields(self):
            if f.name in ('kind', 'misalignment', 'misalignment_sigma'):
                continue
            v = _checked_axes(self.kind, f.name, f.name, getattr(self, f.name))
            object.__setattr__(self, f.name, v)
        m = _checked_misalignment(self.kind, 'misalignment', self.misalignment)
        object.__setattr__(self, 'misalignment', m)
        s = checked_scalar(
            self.kind, 'misalignment_sigma', 'misalignment_sigma', self.misalignment_sigma
        )
        object.__setattr__(self, 'misalignment_sigma', s)

    @classmethod
    def gyro(
        cls,
        *,
        bias_dph: PerAxis = 0.0,
        bias_sigma_dph: PerAxis = 0.0,
        bias_instability_dph: PerAxis = 0.0,
        bias_correlation_time_s: PerAxis = 100.0,
        arw_deg_per_sqrth: PerAxis = 0.0,
        rrw_dph_per_sqrth: PerAxis = 0.0,
        sf_error_ppm: PerAxis = 0.0,
        sf_error_sigma_ppm: PerAxis = 0.0,
        misalignment_rad: ArrayLike = _ZERO33,
        misalignment_sigma_rad: float = 0.0,
        range_dps: PerAxis = _INF,
        quantization_rad: PerAxis = 0.0,
    ) -> SensorErrors:
        """A gyro triad from datasheet units (converted here, once).

        Args:
            bias_dph: Fixed turn-on bias, °/h.
            bias_sigma_dph: 1σ turn-on bias (repeatability), °/h.
            bias_instability_dph: IEEE 952 bias instability B, °/h (GM σ = 1.076·B).
            bias_correlation_time_s: GM correlation time, s (Allan peak at 1.89× this).
            arw_deg_per_sqrth: Angle random walk, °/√h.
            rrw_dph_per_sqrth: Rate random walk, °/h/√h.
            sf_error_ppm: Fixed scale-factor error, ppm.
            sf_error_sigma_ppm: 1σ scale-factor error, ppm.
            misalignment_rad: Fixed 3×3 cross-coupling, rad, zero diagonal.
            misalignment_sigma_rad: 1σ of each off-diagonal element, rad.
            range_dps: ± range, °/s (inf = none).
            quantization_rad: Angle-increment LSB, rad (0 = none).

        Returns:
            The SI :class:`SensorErrors`.

        Raises:
            ValueError: An argument is NaN or out of range; the message names it.
        """
        given = {
            'bias_dph': bias_dph, 'bias_sigma_dph': bias_sigma_dph,
            'bias_instability_dph': bias_instability_dph,
            'bias_correlation_time_s': bias_correlation_time_s,
            'arw_deg_per_sqrth': arw_deg_per_sqrth, 'rrw_dph_per_sqrth': rrw_dph_per_sqrth,
            'sf_error_ppm': sf_error_ppm, 'sf_error_sigma_ppm': sf_error_sigma_ppm,
            'misalignment_rad': misalignment_rad,
            'misalignment_sigma_rad': misalignment_sigma_rad,
            'range_dps': range_dps, 'quantization_rad': quantization_rad,
        }
        return cls(kind='gyro', **_si_figures('gyro', _GYRO_DATASHEET, given))

    @classmethod
    def accel(
        cls,
        *,
        bias_mg: PerAxis = 0.0,
        bias_sigma_mg: PerAxis = 0.0,
        bias_instability_mg: PerAxis = 0.0,
        bias_correlation_time_s: PerAxis = 100.0,
        vrw_mps_per_sqrth: PerAxis = 0.0,
        rrw_mg_per_sqrth: PerAxis = 0.0,
        sf_error_ppm: PerAxis = 0.0,
        sf_error_sigma_ppm: PerAxis = 0.0,
        misalignment_rad: ArrayLike = _ZERO33,
        misalignment_sigma_rad: float = 0.0,
        range_g: PerAxis = _INF,
        quantization_mps: PerAxis = 0.0,
    ) -> SensorErrors:
        """An accelerometer triad from datasheet units (converted here, once).

        Args:
            bias_mg: Fixed turn-on bias, mg (1 mg = 9.80665e-3 m/s²).
            bias_sigma_mg: 1σ turn-on bias (repeatability), mg.
            bias_instability_mg: IEEE 1293 bias instability B, mg (GM σ = 1.076·B).
            bias_correlation_time_s: GM correlation time, s.
            vrw_mps_per_sqrth: Velocity random walk, m/s/√h.
            rrw_mg_per_sqrth: Acceleration (rate) random walk, mg/√h.
            sf_error_ppm: Fixed scale-factor error, ppm.
            sf_error_sigma_ppm: 1σ scale-factor error, ppm.
            misalignment_rad: Fixed 3×3 cross-coupling, rad, zero diagonal.
            misalignment_sigma_rad: 1σ of each off-diagonal element, rad.
            range_g: ± range, g (inf = none).
            quantization_mps: Velocity-increment LSB, m/s (0 = none).

        Returns:
            The SI :class:`SensorErrors`.

        Raises:
            ValueError: An argument is NaN or out of range; the message names it.
        """
        given = {
            'bias_mg': bias_mg, 'bias_sigma_mg': bias_sigma_mg,
            'bias_instability_mg': bias_instability_mg,
            'bias_correlation_time_s': bias_correlation_time_s,
            'vrw_mps_per_sqrth': vrw_mps_per_sqrth, 'rrw_mg_per_sqrth': rrw_mg_per_sqrth,
            'sf_error_ppm': sf_error_ppm, 'sf_error_sigma_ppm': sf_error_sigma_ppm,
            'misalignment_rad': misalignment_rad,
            'misalignment_sigma_rad': misalignment_sigma_rad,
            'range_g': range_g, 'quantization_mps': quantization_mps,
        }
        return cls(kind='accel', **_si_figures('accel', _ACCEL_DATASHEET, given))

    @property
    def bias_instability(self) -> Vector3:
        """IEEE 952 bias instability B equivalent to the GM σ (σ_GM / 1.076), SI."""
        b = [bias_instability_from_gm_sigma(s) for s in self.bias_instability_sigma]
        return (b[0], b[1], b[2])


def _gm_sigmas(bias_instability: Vector3) -> Vector3:
    s = [gm_sigma_from_bias_instability(b) for b in bias_instability]
    return (s[0], s[1], s[2])
