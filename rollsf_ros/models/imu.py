"""Strapdown IMU error model: a gyro triad and an accelerometer triad.

Theory, conventions and references: docs/models.md, "IMU error model".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

from rollsf_ros.models.allan import (
    bias_instability_from_gm_sigma,
    gm_sigma_from_bias_instability,
)
from rollsf_ros.models.checks import check_range
from rollsf_ros.models.g_sensitivity import g_sensitive_rate
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, G0, PPM

SQRT_HOUR = 60.0
"""√(1 h) in √s: a density per √h divided by this is a density per √s."""
MILLI_G = 1e-3 * G0
"""One mg in m/s²."""

Vector3 = tuple[float, float, float]
Matrix3 = tuple[Vector3, Vector3, Vector3]
SensorKind = Literal['gyro', 'accel']
PerAxis = float | Sequence[float]
FloatArray = NDArray[np.float64]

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


def _checked_scalar(kind: str, field: str, name: str, value: Any, factor: float = 1.0) -> float:
    rule = _RULES[field]
    return rule.check(f'{kind} {name}', value, factor, _si_unit(kind, rule))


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
        s = _checked_scalar(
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
        k: SensorKind = 'gyro'
        b = _checked_axes(
            k,
            'bias_instability_sigma',
            'bias_instability_dph',
            bias_instability_dph,
            DEG_PER_HOUR,
            '°/h',
        )
        return cls(
            kind=k,
            turn_on_bias=_checked_axes(
                k, 'turn_on_bias', 'bias_dph', bias_dph, DEG_PER_HOUR, '°/h'
            ),
            turn_on_bias_sigma=_checked_axes(
                k, 'turn_on_bias_sigma', 'bias_sigma_dph', bias_sigma_dph, DEG_PER_HOUR, '°/h'
            ),
            bias_instability_sigma=_gm_sigmas(b),
            bias_correlation_time=_checked_axes(
                k,
                'bias_correlation_time',
                'bias_correlation_time_s',
                bias_correlation_time_s,
                1.0,
                's',
            ),
            random_walk=_checked_axes(
                k, 'random_walk', 'arw_deg_per_sqrth', arw_deg_per_sqrth, DEG / SQRT_HOUR, '°/√h'
            ),
            rate_random_walk=_checked_axes(
                k,
                'rate_random_walk',
                'rrw_dph_per_sqrth',
                rrw_dph_per_sqrth,
                DEG_PER_HOUR / SQRT_HOUR,
                '°/h/√h',
            ),
            scale_factor_error=_checked_axes(
                k, 'scale_factor_error', 'sf_error_ppm', sf_error_ppm, PPM, 'ppm'
            ),
            scale_factor_error_sigma=_checked_axes(
                k, 'scale_factor_error_sigma', 'sf_error_sigma_ppm', sf_error_sigma_ppm, PPM, 'ppm'
            ),
            misalignment=_checked_misalignment(k, 'misalignment_rad', misalignment_rad),
            misalignment_sigma=_checked_scalar(
                k, 'misalignment_sigma', 'misalignment_sigma_rad', misalignment_sigma_rad
            ),
            measurement_range=_checked_axes(
                k, 'measurement_range', 'range_dps', range_dps, DEG, '°/s'
            ),
            quantization=_checked_axes(
                k, 'quantization', 'quantization_rad', quantization_rad, 1.0, 'rad'
            ),
        )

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
        k: SensorKind = 'accel'
        b = _checked_axes(
            k, 'bias_instability_sigma', 'bias_instability_mg', bias_instability_mg, MILLI_G, 'mg'
        )
        return cls(
            kind=k,
            turn_on_bias=_checked_axes(k, 'turn_on_bias', 'bias_mg', bias_mg, MILLI_G, 'mg'),
            turn_on_bias_sigma=_checked_axes(
                k, 'turn_on_bias_sigma', 'bias_sigma_mg', bias_sigma_mg, MILLI_G, 'mg'
            ),
            bias_instability_sigma=_gm_sigmas(b),
            bias_correlation_time=_checked_axes(
                k,
                'bias_correlation_time',
                'bias_correlation_time_s',
                bias_correlation_time_s,
                1.0,
                's',
            ),
            random_walk=_checked_axes(
                k, 'random_walk', 'vrw_mps_per_sqrth', vrw_mps_per_sqrth, 1.0 / SQRT_HOUR, 'm/s/√h'
            ),
            rate_random_walk=_checked_axes(
                k,
                'rate_random_walk',
                'rrw_mg_per_sqrth',
                rrw_mg_per_sqrth,
                MILLI_G / SQRT_HOUR,
                'mg/√h',
            ),
            scale_factor_error=_checked_axes(
                k, 'scale_factor_error', 'sf_error_ppm', sf_error_ppm, PPM, 'ppm'
            ),
            scale_factor_error_sigma=_checked_axes(
                k, 'scale_factor_error_sigma', 'sf_error_sigma_ppm', sf_error_sigma_ppm, PPM, 'ppm'
            ),
            misalignment=_checked_misalignment(k, 'misalignment_rad', misalignment_rad),
            misalignment_sigma=_checked_scalar(
                k, 'misalignment_sigma', 'misalignment_sigma_rad', misalignment_sigma_rad
            ),
            measurement_range=_checked_axes(k, 'measurement_range', 'range_g', range_g, G0, 'g'),
            quantization=_checked_axes(
                k, 'quantization', 'quantization_mps', quantization_mps, 1.0, 'm/s'
            ),
        )

    @property
    def bias_instability(self) -> Vector3:
        """IEEE 952 bias instability B equivalent to the GM σ (σ_GM / 1.076), SI."""
        b = [bias_instability_from_gm_sigma(s) for s in self.bias_instability_sigma]
        return (b[0], b[1], b[2])


def _gm_sigmas(bias_instability: Vector3) -> Vector3:
    s = [gm_sigma_from_bias_instability(b) for b in bias_instability]
    return (s[0], s[1], s[2])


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
        sf = _checked_scalar(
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
class DrawnErrors:
    """The error values of one triad for this run (fixed part + random draw), SI.

    Attributes:
        turn_on_bias: Turn-on bias per axis, rad/s | m/s², shape (3,).
        scale_factor_error: Scale-factor error per axis, fraction, shape (3,).
        misalignment: Cross-coupling matrix, rad, zero diagonal, shape (3, 3).
        initial_gm_bias: Gauss–Markov bias at t[0], rad/s | m/s², shape (3,).
    """

    turn_on_bias: FloatArray
    scale_factor_error: FloatArray
    misalignment: FloatArray
    initial_gm_bias: FloatArray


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


_NOISE_TERMS = ('random_walk', 'bias_instability', 'rate_random_walk')
"""Noise sources of a triad; each (term, axis) has its own random stream."""


class _Triad:
    """One sensor triad: its drawn errors and its state (GM, RRW, quantiser remainder).

    The run's errors are drawn from ``rng``; the noise comes from ``streams``, one
    generator per (term, axis) in the order of ``_NOISE_TERMS`` × x, y, z, so that each
    stream is read sequentially (chunked == one-shot) and a zero term draws nothing without
    shifting the others.
    """

    def __init__(
        self,
        errors: SensorErrors,
        rng: np.random.Generator,
        streams: Sequence[np.random.Generator],
        dt: float,
    ) -> None:
        e = errors
        # Always drawn, in this order, so the stream does not depend on which figures are 0.
        bias = np.add(e.turn_on_bias, np.multiply(e.turn_on_bias_sigma, rng.standard_normal(3)))
        sf = np.add(
            e.scale_factor_error, np.multiply(e.scale_factor_error_sigma, rng.standard_normal(3))
        )
        mis = np.add(e.misalignment, e.misalignment_sigma * rng.standard_normal((3, 3)))
        np.fill_diagonal(mis, 0.0)
        sigma_gm = np.asarray(e.bias_instability_sigma)
        gm0 = sigma_gm * rng.standard_normal(3)
        self.drawn = DrawnErrors(bias, sf, mis, gm0.copy())
        self.dt = dt
        self._bias_increment = bias * dt
        self._coupling = np.diag(sf) + mis

        tau = np.asarray(e.bias_correlation_time)
        self._gm_phi = np.exp(-dt / tau)
        # σ·√(1 − φ²), with 1 − e^(−2dt/T) formed without cancellation.
        self._gm_drive = sigma_gm * np.sqrt(-np.expm1(-2.0 * dt / tau))
        self._gm_state = gm0
        self._rrw_state = np.zeros(3)
        steps = {
            'random_walk': np.asarray(e.random_walk) * math.sqrt(dt),
            'bias_instability': self._gm_drive,
            'rate_random_walk': np.asarray(e.rate_random_walk) * math.sqrt(dt),
        }
        # Per axis: (term, step, stream) of the non-zero noise terms.
        self._noise: list[list[tuple[str, float, np.random.Generator]]] = [
            [
                (term, float(steps[term][i]), streams[3 * t + i])
                for t, term in enumerate(_NOISE_TERMS)
                if steps[term][i] > 0.0
            ]
            for i in range(3)
        ]

        self._limit = np.asarray(e.measurement_range) * dt
        self._lsb = np.asarray(e.quantization)
        self._sum_in = np.zeros(3)
        self._sum_count = np.zeros(3)

    def process(self, x: FloatArray, out: FloatArray, saturated: NDArray[np.bool_]) -> None:
        """Measure true increments ``x`` (n, 3) into ``out`` and ``saturated`` (n, 3).

        Works one axis at a time on contiguous 1-D arrays (column slices of (n, 3) arrays
        are strided and several times slower).
        """
        n = x.shape[0]
        xt = np.ascontiguousarray(x.T)
        for i in range(3):
            y = xt[i].copy()
            for j in range(3):
                if self._coupling[i, j] != 0.0:
                    y += self._coupling[i, j] * xt[j]
            if self._bias_increment[i] != 0.0:
                y += self._bias_increment[i]
            for term, step, stream in self._noise[i]:
                drive: FloatArray = step * stream.standard_normal((n,))
                if term == 'random_walk':
                    y += drive
                elif term == 'bias_instability':
                    y += self._gauss_markov(i, drive) * self.dt
                else:
                    # Running sum with the carried state first: np.cumsum adds left to right,
                    # so chunks give the same sums, bit for bit, as the whole record.
                    walk = np.cumsum(np.concatenate(([self._rrw_state[i]], drive)))[1:]
                    self._rrw_state[i] = walk[-1]
                    y += walk * self.dt

            limit = self._limit[i]
            if math.isfinite(limit):
                saturated[:, i] = np.abs(y) > limit
                np.clip(y, -limit, limit, out=y)

            q = self._lsb[i]
            if q > 0.0:
                running = np.cumsum(np.concatenate(([self._sum_in[i]], y)))[1:]
                count = np.rint(running / q)
                y = np.diff(count, prepend=self._sum_count[i]) * q
                self._sum_in[i] = running[-1]
                self._sum_count[i] = count[-1]
            out[:, i] = y

    def _gauss_markov(self, i: int, drive: FloatArray) -> FloatArray:
        """b[k] = φ·b[k-1] + drive[k] on axis i, state carried across calls."""
        phi = self._gm_phi[i]
        # lfilter's state after a sample is φ·b[k]: pass φ·b[last] to continue exactly.
        b: Any = lfilter([1.0], [1.0, -phi], drive, zi=[phi * self._gm_state[i]])[0]
        self._gm_state[i] = b[-1]
        return np.asarray(b, dtype=np.float64)


def _spawn(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """Independent child generators (SeedSequence spawning; does not advance ``rng``)."""
    try:
        return rng.spawn(n)
    except TypeError:
        # A generator built without a SeedSequence: seed the children from its stream.
        seed = np.random.SeedSequence(rng.integers(0, 2**63, size=4).tolist())
        return [np.random.default_rng(s) for s in seed.spawn(n)]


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
        streams = _spawn(rng, 2 * 3 * len(_NOISE_TERMS))
        self._gyro = _Triad(config.gyro, rng, streams[:9], self.dt)
        self._accel = _Triad(config.accel, rng, streams[9:], self.dt)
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
