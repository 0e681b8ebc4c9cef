r"""Flight profiles: the truth motion of a rolling vehicle and its exact IMU increments.

The profile's parameters, its motion laws and the truth stream; the ideal IMU inputs and
their quadrature over each sample are :mod:`rollsf_ros.models.sensed_increments`. Theory,
conventions and references: docs/models.md, "Flight profiles".
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import OdeSolution, solve_ivp

from rollsf_ros.models.checks import check_range
from rollsf_ros.models.gravity import GRAVITY_MODELS, GravityModel
from rollsf_ros.models.rotation import (
    quat_from_rpy,
    quat_multiply,
    quat_to_rpy,
    unwrap_about,
)
from rollsf_ros.models.sensed_increments import (
    Kinematics,
    gauss_legendre_increments,
    quadrature_nodes,
    sensed,
    sensed_array,
)
from rollsf_ros.models.units import DEG, G0

FloatArray = NDArray[np.float64]

PROFILES = ('spin', 'spin_decay', 'level_cruise', 'spin_cone', 'ballistic')
SPIN_RAMPS = ('linear', 'exponential', 'hold_ramp')
SEA_LEVEL_DENSITY = 1.225
"""Air density at h = 0, kg/m³ (US Standard Atmosphere 1976)."""
DENSITY_SCALE_HEIGHT = 9200.0
"""Scale height of the exponential density fit, m (fits US SA 1976 over 0–10 km)."""
_MAX_SAMPLES = 100_000_000


@dataclass(frozen=True, kw_only=True)
class FlightProfile:
    """Parameters of a truth flight (human units where the name says so).

    Attributes:
        profile: one of ``'spin'``, ``'spin_decay'``, ``'level_cruise'``, ``'spin_cone'``,
            ``'ballistic'`` (see the module docstring).
        rate_hz: IMU sample rate, (0, 1e5] Hz.
        duration_s: flight duration, (0, 7200] s; ``round(duration_s·rate_hz)`` samples.
        spin_rate_dps: roll (spin) rate about body x at t = 0, [0, 180·rate_hz) °/s (less
            than half a turn per sample, so that roll can be unwrapped sample to sample).
        spin_rate_end_dps: spin rate at the end of the flight for a ramp (required by
            ``spin_decay``, optional for ``level_cruise`` and ``ballistic``, not allowed
            for ``spin`` and ``spin_cone``), same range; ``None``: constant spin.
        spin_ramp: ``'linear'``, ``'exponential'`` (ω = ω0·(ω1/ω0)^(t/T), rates > 0) or
            ``'hold_ramp'`` (ω0 held for ``spin_hold_s``, then linear to ω1 at the end).
        spin_hold_s: the hold of ``'hold_ramp'``, [0, duration) s.
        initial_roll_deg: roll angle φ0 at t = 0, finite °.
        heading_deg: heading of flight (and of the cone axis), clockwise from North, °.
        speed_mps: ``level_cruise`` ground speed, [0, 3000] m/s.
        altitude_m: initial up coordinate of the body, [−1000, 50000] m.
        cone_half_angle_deg: ``spin_cone`` half angle β, [0, 45] °.
        cone_rate_hz: ``spin_cone`` coning rate ωc, [0, 100] Hz, with ωs − ωc·cos β > 0.
        launch_speed_mps: ``ballistic`` initial speed, (0, 3000] m/s (unused otherwise).
        elevation_deg: ``ballistic`` launch elevation (initial flight-path angle), [0, 85] °.
        ballistic_coefficient_kg_m2: ``ballistic`` β_c = m/(C_D·A), (0, inf] kg/m²
            (``inf``: no drag).
        maneuver_g: ``ballistic`` weave: peak lift acceleration, [0, 200] g (0: none; not
            allowed for other profiles).
        maneuver_start_s: weave start, [0, 7200] s (the part of the weave inside the flight
            is flown).
        maneuver_duration_s: weave length, [0, 7200] s.
        maneuver_period_s: weave period P, (0, 3600] s.
        gravity_model: ``'wgs84'`` or ``'constant'`` (:class:`GravityModel`).
        gravity_mps2: the ``'constant'`` model's g, (0, 100] m/s².
        latitude_deg: reference latitude of the local frame, [−90, 90] °.
        earth_rate: include the Earth rate in the gyro input and Coriolis in the specific
            force (the strapdown must then run with ``earth_rate=True``).
    """

    profile: str = 'level_cruise'
    rate_hz: float = 1000.0
    duration_s: float = 60.0
    spin_rate_dps: float = 3600.0
    spin_rate_end_dps: float | None = None
    spin_ramp: str = 'linear'
    spin_hold_s: float = 0.0
    initial_roll_deg: float = 0.0
    heading_deg: float = 0.0
    speed_mps: float = 300.0
    altitude_m: float = 0.0
    cone_half_angle_deg: float = 5.0
    cone_rate_hz: float = 1.0
    launch_speed_mps: float = 600.0
    elevation_deg: float = 50.0
    ballistic_coefficient_kg_m2: float = 5000.0
    maneuver_g: float = 0.0
    maneuver_start_s: float = 0.0
    maneuver_duration_s: float = 0.0
    maneuver_period_s: float = 1.0
    gravity_model: str = 'wgs84'
    gravity_mps2: float = G0
    latitude_deg: float = 45.0
    earth_rate: bool = False

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every parameter.

        Raises:
            ValueError: naming the first bad parameter and its allowed range.
        """
        if self.profile not in PROFILES:
            msg = f'profile must be one of {PROFILES}, got {self.profile!r}'
            raise ValueError(msg)
        rate, dur = self._check_sampling()
        w0 = self._check_spin(rate, dur)
        check_range('initial_roll_deg', self.initial_roll_deg)
        check_range('heading_deg', self.heading_deg)
        check_range('speed_mps', self.speed_mps, 0.0, 3000.0, unit='m/s')
        check_range('altitude_m', self.altitude_m, -1000.0, 50000.0, unit='m')
        self._check_cone(w0)
        self._check_ballistic()
        self._check_gravity()

    def _check_sampling(self) -> tuple[float, float]:
        """Check the rate and the duration; return them."""
        rate = check_range('rate_hz', self.rate_hz, 0.0, 1e5, lo_open=True, unit='Hz')
        dur = check_range('duration_s', self.duration_s, 0.0, 7200.0, lo_open=True, unit='s')
        n = round(dur * rate)
        if not 1 <= n <= _MAX_SAMPLES:
            msg = (
                f'duration_s * rate_hz must give 1 to {_MAX_SAMPLES} samples, '
                f'got {dur} s at {rate} Hz'
            )
            raise ValueError(msg)
        return rate, dur

    def _check_spin(self, rate: float, dur: float) -> float:
        """Check the spin rates and their ramp; return the initial spin rate, °/s."""
        nyquist = 180.0 * rate
        w0 = check_range(
            'spin_rate_dps', self.spin_rate_dps, 0.0, nyquist, hi_open=True, unit='deg/s'
        )
        if self.spin_ramp not in SPIN_RAMPS:
            msg = f'spin_ramp must be one of {SPIN_RAMPS}, got {self.spin_ramp!r}'
            raise ValueError(msg)
        if self.spin_ramp == 'hold_ramp':
            check_range('spin_hold_s', self.spin_hold_s, 0.0, dur, hi_open=True, unit='s')
        if self.spin_rate_end_dps is None:
            if self.profile == 'spin_decay':
                msg = "spin_rate_end_dps is required by profile 'spin_decay', got None"
                raise ValueError(msg)
        else:
            if self.profile in ('spin', 'spin_cone'):
                msg = (
                    f'spin_rate_end_dps must be None for profile {self.profile!r} '
                    f'(constant spin), got {self.spin_rate_end_dps!r}'
                )
                raise ValueError(msg)
            w1 = check_range(
                'spin_rate_end_dps',
                self.spin_rate_end_dps,
                0.0,
                nyquist,
                hi_open=True,
                unit='deg/s',
            )
            if self.spin_ramp == 'exponential' and (w0 <= 0.0 or w1 <= 0.0):
                msg = (
                    'spin_rate_dps and spin_rate_end_dps must be > 0 for an exponential '
                    f'spin_ramp, got {self.spin_rate_dps!r} and {self.spin_rate_end_dps!r}'
                )
                raise ValueError(msg)
        return w0

    def _check_cone(self, w0: float) -> None:
        """Check the coning motion against the initial spin rate ``w0``, °/s."""
        beta = check_range('cone_half_angle_deg', self.cone_half_angle_deg, 0.0, 45.0, unit='deg')
        wc = check_range('cone_rate_hz', self.cone_rate_hz, 0.0, 100.0, unit='Hz')
        if self.profile == 'spin_cone' and not w0 - 360.0 * wc * math.cos(beta * DEG) > 0.0:
            msg = (
                'spin_rate_dps must exceed 360*cone_rate_hz*cos(cone_half_angle_deg) for '
                f"profile 'spin_cone', got {self.spin_rate_dps!r} with cone_rate_hz "
                f'{self.cone_rate_hz!r}'
            )
            raise ValueError(msg)

    def _check_ballistic(self) -> None:
        """Check the launch, the drag and the weave (``'ballistic'`` only)."""
        v0 = check_range('launch_speed_mps', self.launch_speed_mps, 0.0, 3000.0, unit='m/s')
        if self.profile == 'ballistic' and v0 <= 0.0:
            msg = f"launch_speed_mps must be > 0 m/s for profile 'ballistic', got {v0!r}"
            raise ValueError(msg)
        check_range('elevation_deg', self.elevation_deg, 0.0, 85.0, unit='deg')
        check_range(
            'ballistic_coefficient_kg_m2',
            self.ballistic_coefficient_kg_m2,
            0.0,
            math.inf,
            lo_open=True,
            unit='kg/m^2',
            allow_inf=True,
        )
        lift = check_range('maneuver_g', self.maneuver_g, 0.0, 200.0, unit='g')
        if lift > 0.0 and self.profile != 'ballistic':
            msg = (
                f'maneuver_g must be 0 for profile {self.profile!r} (the weave is '
                f"'ballistic' only), got {lift!r}"
            )
            raise ValueError(msg)
        check_range('maneuver_start_s', self.maneuver_start_s, 0.0, 7200.0, unit='s')
        check_range('maneuver_duration_s', self.maneuver_duration_s, 0.0, 7200.0, unit='s')
        check_range(
            'maneuver_period_s', self.maneuver_period_s, 0.0, 3600.0, lo_open=True, unit='s'
        )

    def _check_gravity(self) -> None:
        """Check the gravity model, the latitude and the Earth-rate switch."""
        if self.gravity_model not in GRAVITY_MODELS:
            msg = f'gravity_model must be one of {GRAVITY_MODELS}, got {self.gravity_model!r}'
            raise ValueError(msg)
        check_range('gravity_mps2', self.gravity_mps2, 0.0, 100.0, lo_open=True, unit='m/s^2')
        check_range('latitude_deg', self.latitude_deg, -90.0, 90.0, unit='deg')
        if not isinstance(self.earth_rate, bool | np.bool_):
            msg = f'earth_rate must be a bool, got {self.earth_rate!r}'
            raise ValueError(msg)

    @property
    def n_samples(self) -> int:
        """Number of sample intervals N (the truth has N + 1 rows)."""
        return round(self.duration_s * self.rate_hz)

    @property
    def dt(self) -> float:
        """Sample interval, s."""
        return 1.0 / self.rate_hz

    @property
    def gravity(self) -> GravityModel:
        """The gravity model shared by the truth and the strapdown."""
        return GravityModel(
            model=self.gravity_model, latitude_deg=self.latitude_deg, g_mps2=self.gravity_mps2
        )


@dataclass(frozen=True, kw_only=True)
class Truth:
    """Truth of a flight: N + 1 rows aligned with ``t`` (row 0 of increments is zeros).

    Attributes:
        t: sample instants ``k·dt``, ``(N+1,)`` s.
        dt: sample interval, s.
        quat_nb: attitude body→ENU, ``(N+1, 4)``.
        omega_b: instantaneous inertial body rate at t[k] (gyro input), ``(N+1, 3)`` rad/s.
        specific_force_b: instantaneous specific force at t[k], body axes, ``(N+1, 3)`` m/s².
        vel_n: velocity in ENU, ``(N+1, 3)`` m/s.
        pos_n: position in ENU (local level), ``(N+1, 3)`` m.
        roll: unwrapped Euler (ROS) roll, ``(N+1,)`` rad.
        delta_theta: exact ``∫ω_b dt`` over (t[k-1], t[k]], ``(N+1, 3)`` rad.
        delta_v: exact ``∫f_b dt`` over (t[k-1], t[k]] in the rotating body axes, ``(N+1, 3)``
            m/s.
        lateral_accel: ``|f_b y,z|``, the gimbal's bearing g-load input, ``(N+1,)`` m/s².
        gravity: the gravity model the truth was made with.
        profile: the profile name.
        earth_rate: whether the Earth rate is in ``omega_b`` and Coriolis in the force.
    """

    t: FloatArray
    dt: float
    quat_nb: FloatArray
    omega_b: FloatArray
    specific_force_b: FloatArray
    vel_n: FloatArray
    pos_n: FloatArray
    roll: FloatArray
    delta_theta: FloatArray
    delta_v: FloatArray
    lateral_accel: FloatArray
    gravity: GravityModel
    profile: str
    earth_rate: bool = False

    @property
    def n_samples(self) -> int:
        """Number of sample intervals N."""
        return int(self.t.shape[0]) - 1


class _Motion(Protocol):
    omega_max: float

    def evaluate(self, t: FloatArray) -> Kinematics: ...

    def roll(self, t: FloatArray, quat_nb: FloatArray) -> FloatArray: ...


class _SpinLaw:
    """Spin angle φ(t) and rate φ̇(t) about body x: constant, linear or exponential ramp."""

    def __init__(self, p: FlightProfile) -> None:
        self.phi0 = p.initial_roll_deg * DEG
        self.w0 = p.spin_rate_dps * DEG
        w1 = self.w0 if p.spin_rate_end_dps is None else p.spin_rate_end_dps * DEG
        self.exponential = p.spin_ramp == 'exponential' and w1 != self.w0
        duration = p.n_samples * p.dt
        # linear: φ̇ = w0 + a·(t − hold)⁺ (hold 0 unless hold_ramp); exponential: w0·exp(lam·t)
        self.hold = p.spin_hold_s if p.spin_ramp == 'hold_ramp' else 0.0
        self.a = (w1 - self.w0) / (duration - self.hold)
        self.lam = math.log(w1 / self.w0) / duration if self.exponential else 0.0
        self.omega_max = max(abs(self.w0), abs(w1))

    def angle(self, t: FloatArray) -> FloatArray:
        if self.exponential:
            return self.phi0 + self.w0 * np.expm1(self.lam * t) / self.lam
        ramp = np.maximum(t - self.hold, 0.0)
        return self.phi0 + self.w0 * t + 0.5 * self.a * ramp * ramp

    def rate(self, t: FloatArray) -> FloatArray:
        if self.exponential:
            return self.w0 * np.exp(self.lam * t)
        return self.w0 + self.a * np.maximum(t - self.hold, 0.0)


def _heading_axes(p: FlightProfile) -> tuple[float, FloatArray]:
    """ROS yaw and the horizontal unit vector (ENU) of ``heading_deg``."""
    hdg = p.heading_deg * DEG
    return math.pi / 2.0 - hdg, np.array([math.sin(hdg), math.cos(hdg), 0.0])


class _LevelMotion:
    """``spin``, ``spin_decay``, ``level_cruise``: level, constant heading and speed."""

    def __init__(self, p: FlightProfile, speed: float) -> None:
        self.spin = _SpinLaw(p)
        self.yaw, d = _heading_axes(p)
        self.vel = speed * d
        self.pos0 = np.array([0.0, 0.0, p.altitude_m])
        self.omega_max = self.spin.omega_max

    def evaluate(self, t: FloatArray) -> Kinematics:
        m = t.shape[0]
        omega = np.zeros((m, 3))
        omega[:, 0] = self.spin.rate(t)
        return Kinematics(
            quat_nb=quat_from_rpy(self.spin.angle(t), 0.0, self.yaw),
            omega_nb_b=omega,
            pos_n=self.pos0 + t[:, None] * self.vel,
            vel_n=np.broadcast_to(self.vel, (m, 3)).copy(),
            acc_n=np.zeros((m, 3)),
        )

    def roll(self, t: FloatArray, quat_nb: FloatArray) -> FloatArray:
        return self.spin.angle(t)


class _SpinConeMotion:
    """Savage's spin-cone (RTO-EN-SET-116, eqs. 1–4), cone axis along the heading."""

    def __init__(self, p: FlightProfile) -> None:
        self.phi0 = p.initial_roll_deg * DEG
        self.ws = p.spin_rate_dps * DEG
        self.wc = 2.0 * math.pi * p.cone_rate_hz
        self.beta = p.cone_half_angle_deg * DEG
        self.phi_rate = self.ws - self.wc * math.cos(self.beta)
        self.k = self.wc * math.sin(self.beta) / self.phi_rate
        self.yaw, _ = _heading_axes(p)
        self.pos0 = np.array([0.0, 0.0, p.altitude_m])
        self.omega_max = self.ws + 2.0 * self.wc

    def phi(self, t: FloatArray) -> FloatArray:
        return self.phi0 + self.phi_rate * t

    def evaluate(self, t: FloatArray) -> Kinematics:
        m = t.shape[0]
        phi = self.phi(t)
        # q = [Rz(yaw) Rx(ωc t)] ⊗ [Ry(−β) Rx(φ)], each bracket a ROS RPY triple
        q = quat_multiply(
            quat_from_rpy(self.wc * t, 0.0, self.yaw), quat_from_rpy(phi, -self.beta, 0.0)
        )
        a = self.wc * math.sin(self.beta)
        omega = np.empty((m, 3))
        omega[:, 0] = self.ws
        omega[:, 1] = -a * np.sin(phi)
        omega[:, 2] = -a * np.cos(phi)
        return Kinematics(
            quat_nb=q,
            omega_nb_b=omega,
            pos_n=np.broadcast_to(self.pos0, (m, 3)).copy(),
            vel_n=np.zeros((m, 3)),
            acc_n=np.zeros((m, 3)),
        )

    def roll(self, t: FloatArray, quat_nb: FloatArray) -> FloatArray:
        # Euler roll ≈ ωc t + φ (exact for β = 0; the β-dependent wobble is < π for β ≤ 45°)
        roll, _, _ = quat_to_rpy(quat_nb)
        return unwrap_about(roll, self.phi(t) + self.wc * t)


class _BallisticMotion:
    """Planar point-mass arc with drag, velocity-aligned attitude, spin about x."""

    def __init__(self, p: FlightProfile) -> None:
        self.spin = _SpinLaw(p)
        self.yaw, self.d = _heading_axes(p)
        self.g0, self.k1, self.k2 = p.gravity.coefficients
        beta_c = p.ballistic_coefficient_kg_m2
        self.drag_k = 0.0 if math.isinf(beta_c) else SEA_LEVEL_DENSITY / (2.0 * beta_c)
        v0 = p.launch_speed_mps
        y0 = np.array([v0, p.elevation_deg * DEG, 0.0, p.altitude_m])
        duration = p.n_samples * p.dt
        self.lift = p.maneuver_g * G0
        self.lift_start = round(p.maneuver_start_s * p.rate_hz) * p.dt
        self.lift_end = round((p.maneuver_start_s + p.maneuver_duration_s) * p.rate_hz) * p.dt
        self.lift_rate = 2.0 * math.pi / p.maneuver_period_s
        # One solve per smooth piece (before, during, after the weave): the lift's kinks
        # at its ends stay on piece boundaries and a long step cannot skip the weave.
        edges = sorted(
            {
                0.0,
                duration,
                *(e for e in (self.lift_start, self.lift_end) if self.lift and 0.0 < e < duration),
            }
        )
        ts: list[float] = [0.0]
        pieces: list[Any] = []
        for a, b in itertools.pairwise(edges):
            weave = self.lift > 0.0 and a >= self.lift_start and b <= self.lift_end
            sol = solve_ivp(
                self._rhs_scalar,
                (a, b),
                y0,
                method='DOP853',
                rtol=1e-12,
                atol=np.array([1e-10, 1e-13, 1e-9, 1e-9]),
                dense_output=True,
                max_step=0.05 * p.maneuver_period_s if weave else math.inf,
            )
            if not sol.success:  # pragma: no cover - a smooth, non-stiff ODE
                msg = f'ballistic arc integration failed: {sol.message}'
                raise RuntimeError(msg)
            ts += list(sol.sol.ts[1:])
            pieces += sol.sol.interpolants
            y0 = sol.y[:, -1]
        self.sol = OdeSolution(np.array(ts), pieces)
        # the pitch rate γ̇ (a transverse body rate) bounds the quadrature's frequency
        grid = np.linspace(0.0, duration, max(2, round(duration * 100.0)) + 1)
        v, gam, _, h = self.sol(grid)
        if self.lift > 0.0 and not np.all(np.abs(gam) < 85.0 * DEG):
            msg = (
                f'the weave turns the flight path to {np.max(np.abs(gam)) / DEG:.0f}° (limit 85°'
                ', where the velocity-aligned attitude meets the vertical): lower maneuver_g '
                'or maneuver_period_s'
            )
            raise ValueError(msg)
        gam_dot = np.abs(self._lift(grid)) + self.g0 * (1.0 - self.k1 * h + self.k2 * h * h)
        self.omega_max = self.spin.omega_max + 2.0 * float(np.max(gam_dot / v))

    def _lift(self, t: FloatArray) -> FloatArray:
        """Lift acceleration a_L(t) of the weave, m/s² (0 outside it)."""
        if self.lift == 0.0:
            return np.zeros_like(t)
        inside = (t >= self.lift_start) & (t <= self.lift_end)
        return np.where(inside, self.lift * np.sin(self.lift_rate * (t - self.lift_start)), 0.0)

    def _rhs_scalar(self, t: float, y: FloatArray) -> FloatArray:
        v, gam, h = float(y[0]), float(y[1]), float(y[3])
        g = self.g0 * (1.0 - self.k1 * h + self.k2 * h * h)
        drag = self.drag_k * math.exp(-h / DENSITY_SCALE_HEIGHT) * v * v
        lift = float(self._lift(np.array([t]))[0]) if self.lift else 0.0
        return np.array(
            [
                -drag - g * math.sin(gam),
                (lift - g * math.cos(gam)) / v,
                v * math.cos(gam),
                v * math.sin(gam),
            ]
        )

    def evaluate(self, t: FloatArray) -> Kinematics:
        v, gam, s, h = self.sol(t)
        g = self.g0 * (1.0 - self.k1 * h + self.k2 * h * h)
        drag = self.drag_k * np.exp(-h / DENSITY_SCALE_HEIGHT) * v * v
        cg, sg = np.cos(gam), np.sin(gam)
        v_dot = -drag - g * sg
        gam_dot = (self._lift(t) - g * cg) / v
        phi = self.spin.angle(t)
        m = t.shape[0]
        omega = np.empty((m, 3))
        omega[:, 0] = self.spin.rate(t)
        omega[:, 1] = -gam_dot * np.cos(phi)
        omega[:, 2] = gam_dot * np.sin(phi)
        u = np.empty((m, 3))  # velocity direction
        u[:, :2] = cg[:, None] * self.d[:2]
        u[:, 2] = sg
        nrm = np.empty((m, 3))  # d(u)/dγ
        nrm[:, :2] = -sg[:, None] * self.d[:2]
        nrm[:, 2] = cg
        pos = np.empty((m, 3))
        pos[:, :2] = s[:, None] * self.d[:2]
        pos[:, 2] = h
        return Kinematics(
            quat_nb=quat_from_rpy(phi, -gam, self.yaw),
            omega_nb_b=omega,
            pos_n=pos,
            vel_n=v[:, None] * u,
            acc_n=v_dot[:, None] * u + (v * gam_dot)[:, None] * nrm,
        )

    def roll(self, t: FloatArray, quat_nb: FloatArray) -> FloatArray:
        return self.spin.angle(t)


def _motion(p: FlightProfile) -> _Motion:
    if p.profile in ('spin', 'spin_decay'):
        return _LevelMotion(p, 0.0)
    if p.profile == 'level_cruise':
        return _LevelMotion(p, p.speed_mps)
    if p.profile == 'spin_cone':
        return _SpinConeMotion(p)
    return _BallisticMotion(p)



class TruthStream:
    """The truth of a flight, generated a window of rows at a time.

    Every row is a function of its own instant (and of the interval before it), so any
    windows give, row for row, the numbers of one window over the whole flight (bit for
    bit: the same arithmetic on the same instants ``k·dt``).

    Args:
        profile: the flight parameters (validated on construction).
    """

    def __init__(self, profile: FlightProfile) -> None:
        self.profile = profile
        self._motion = _motion(profile)
        self.gravity = profile.gravity
        self.earth_rate = bool(profile.earth_rate)
        self.dt = profile.dt
        self.rows_total = profile.n_samples + 1
        self._nodes = quadrature_nodes(self._motion.omega_max, self.dt)

    def _integrand(self, tn: FloatArray) -> FloatArray:
        return sensed_array(self._motion.evaluate(tn), self.gravity, self.earth_rate)

    def increments(self, start: int, stop: int) -> FloatArray:
        """Exact ``[∫ω_b dt, ∫f_b dt]`` over the intervals ending at rows start … stop − 1.

        Returns:
            ``(stop − start, 6)``; row 0 of the flight (the empty interval) is zeros.
        """
        first = max(start - 1, 0)
        if stop - first < 2:  # row 0 alone
            return np.zeros((stop - start, 6))
        t = np.arange(first, stop, dtype=np.float64) * self.dt
        inc = gauss_legendre_increments(self._integrand, t, self._nodes)
        return inc[start - first:]

    def rows(self, start: int, stop: int) -> Truth:
        """Rows start … stop − 1 of the flight's truth (``0 <= start < stop <= rows_total``).

        Returns:
            A :class:`Truth` of those rows (``t[0]`` is ``start·dt``).
        """
        t = np.arange(start, stop, dtype=np.float64) * self.dt
        kin = self._motion.evaluate(t)
        omega_b, f_b = sensed(kin, self.gravity, self.earth_rate)
        inc = self.increments(start, stop)
        return Truth(
            t=t,
            dt=self.dt,
            quat_nb=kin.quat_nb,
            omega_b=omega_b,
            specific_force_b=f_b,
            vel_n=kin.vel_n,
            pos_n=kin.pos_n,
            roll=self._motion.roll(t, kin.quat_nb),
            delta_theta=np.ascontiguousarray(inc[:, :3]),
            delta_v=np.ascontiguousarray(inc[:, 3:]),
            lateral_accel=np.hypot(f_b[:, 1], f_b[:, 2]),
            gravity=self.gravity,
            profile=self.profile.profile,
            earth_rate=self.earth_rate,
        )


def make_truth(profile: FlightProfile) -> Truth:
    """Generate the truth of a flight profile, with exact IMU increments.

    Args:
        profile: the flight parameters (validated on construction).

    Returns:
        The :class:`Truth`, N + 1 rows at ``t = k/rate_hz``.
    """
    stream = TruthStream(profile)
    return stream.rows(0, stream.rows_total)
