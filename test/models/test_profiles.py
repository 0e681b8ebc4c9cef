"""Tests of the flight-profile truth: closed forms, kinematic consistency, validation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.profiles import PROFILES, FlightProfile, Truth, TruthStream, make_truth
from rollsf_ros.models.rotation import (
    quat_conjugate,
    quat_multiply,
    quat_rotate,
    quat_to_rpy,
    wrap_angle,
)
from rollsf_ros.models.sensed_increments import gauss_legendre_increments, quadrature_nodes
from rollsf_ros.models.units import DEG

G = 9.80665


def _profile(name: str, **kw: object) -> FlightProfile:
    if name == 'spin_decay':
        kw.setdefault('spin_rate_end_dps', 1800.0)
    return FlightProfile(profile=name, **kw)  # type: ignore[arg-type]


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ('kw', 'name'),
    [
        ({'profile': 'loop'}, 'profile'),
        ({'rate_hz': 0.0}, 'rate_hz'),
        ({'rate_hz': -100.0}, 'rate_hz'),
        ({'rate_hz': math.nan}, 'rate_hz'),
        ({'duration_s': 0.0}, 'duration_s'),
        ({'duration_s': -1.0}, 'duration_s'),
        ({'duration_s': math.inf}, 'duration_s'),
        ({'duration_s': 1e-5}, 'duration_s'),  # less than one sample
        ({'spin_rate_dps': -3600.0}, 'spin_rate_dps'),
        ({'spin_rate_dps': math.nan}, 'spin_rate_dps'),
        ({'spin_rate_dps': 200000.0}, 'spin_rate_dps'),  # > half a turn per sample
        ({'spin_rate_dps': 'fast'}, 'spin_rate_dps'),
        ({'profile': 'spin_decay'}, 'spin_rate_end_dps'),  # required
        ({'profile': 'spin', 'spin_rate_end_dps': 100.0}, 'spin_rate_end_dps'),
        ({'profile': 'spin_decay', 'spin_rate_end_dps': -1.0}, 'spin_rate_end_dps'),
        (
            {'profile': 'spin_decay', 'spin_rate_end_dps': 0.0, 'spin_ramp': 'exponential'},
            'spin_rate_end_dps',
        ),
        ({'spin_ramp': 'cubic'}, 'spin_ramp'),
        ({'initial_roll_deg': math.nan}, 'initial_roll_deg'),
        ({'heading_deg': math.inf}, 'heading_deg'),
        ({'speed_mps': -1.0}, 'speed_mps'),
        ({'altitude_m': math.nan}, 'altitude_m'),
        ({'cone_half_angle_deg': 60.0}, 'cone_half_angle_deg'),
        ({'cone_rate_hz': -1.0}, 'cone_rate_hz'),
        ({'profile': 'spin_cone', 'spin_rate_dps': 300.0, 'cone_rate_hz': 1.0}, 'spin_rate_dps'),
        ({'profile': 'ballistic', 'launch_speed_mps': 0.0}, 'launch_speed_mps'),
        ({'launch_speed_mps': -1.0}, 'launch_speed_mps'),
        ({'elevation_deg': 90.0}, 'elevation_deg'),
        ({'ballistic_coefficient_kg_m2': 0.0}, 'ballistic_coefficient_kg_m2'),
        ({'ballistic_coefficient_kg_m2': math.nan}, 'ballistic_coefficient_kg_m2'),
        ({'maneuver_g': -5.0}, 'maneuver_g'),
        ({'maneuver_g': 50.0}, 'maneuver_g'),  # level_cruise: the weave is ballistic only
        ({'maneuver_start_s': math.nan}, 'maneuver_start_s'),
        ({'maneuver_duration_s': -1.0}, 'maneuver_duration_s'),
        ({'maneuver_period_s': 0.0}, 'maneuver_period_s'),
        ({'gravity_model': 'egm2008'}, 'gravity_model'),
        ({'gravity_mps2': -9.8}, 'gravity_mps2'),
        ({'latitude_deg': 91.0}, 'latitude_deg'),
        ({'earth_rate': 'yes'}, 'earth_rate'),
    ],
)
def test_bad_parameters_raise_naming_the_parameter(kw: dict[str, object], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        FlightProfile(**kw)  # type: ignore[arg-type]


def test_gravity_model_validation() -> None:
    with pytest.raises(ValueError, match='latitude_deg'):
        GravityModel(latitude_deg=math.nan)
    with pytest.raises(ValueError, match='model'):
        GravityModel(model='flat')
    with pytest.raises(ValueError, match='g_mps2'):
        GravityModel(model='constant', g_mps2=0.0)


# ---------------------------------------------------------------- gravity


def test_wgs84_normal_gravity_reference_values() -> None:
    # WGS-84 normal gravity on the ellipsoid (NIMA TR8350.2): equator 9.7803253359, pole
    # 9.8321849378; tolerance: the last published digit
    for lat, g_ref in [(0.0, 9.7803253359), (90.0, 9.8321849378), (-90.0, 9.8321849378)]:
        assert abs(GravityModel(latitude_deg=lat).magnitude(0.0) - g_ref) < 2e-10
    # free-air gradient ≈ −3.086e-6 s⁻² (Groves sect. 2.4): 1 % agreement is a sanity bound
    grav = GravityModel(latitude_deg=45.0)
    gradient = (grav.magnitude(1000.0) - grav.magnitude(0.0)) / 1000.0
    assert abs(gradient + 3.086e-6) < 0.03e-6


def test_gravity_vector_and_earth_rate_in_enu() -> None:
    grav = GravityModel(model='constant', g_mps2=9.8, latitude_deg=30.0)
    assert np.array_equal(grav.gravity_n(np.array([0.0, 100.0])), [[0, 0, -9.8], [0, 0, -9.8]])
    w = grav.earth_rate_n
    assert abs(np.linalg.norm(w) - 7.292115e-5) < 1e-18
    assert w[0] == 0.0
    assert abs(w[2] / w[1] - math.tan(30.0 * DEG)) < 1e-14


# ---------------------------------------------------------------- structure


@pytest.mark.parametrize('name', PROFILES)
def test_truth_shapes_and_alignment(name: str) -> None:
    p = _profile(name, duration_s=0.5)
    tr = make_truth(p)
    n1 = p.n_samples + 1
    assert isinstance(tr, Truth)
    assert tr.profile == name
    assert tr.n_samples == 500
    assert tr.t.shape == (n1,)
    assert tr.t[-1] == 500 * tr.dt
    for a, cols in [
        (tr.quat_nb, 4),
        (tr.omega_b, 3),
        (tr.specific_force_b, 3),
        (tr.vel_n, 3),
        (tr.pos_n, 3),
        (tr.delta_theta, 3),
        (tr.delta_v, 3),
    ]:
        assert a.shape == (n1, cols)
        assert np.all(np.isfinite(a))
    assert tr.roll.shape == (n1,)
    assert tr.lateral_accel.shape == (n1,)
    assert not tr.delta_theta[0].any()
    assert not tr.delta_v[0].any()
    # unwrapped roll: the Euler roll mod 2π, continuous, and moving like the x increment
    euler_roll, _, _ = quat_to_rpy(tr.quat_nb)
    assert np.abs(wrap_angle(tr.roll - euler_roll)).max() < 1e-9
    assert np.abs(np.diff(tr.roll) - tr.delta_theta[1:, 0]).max() < 0.1
    assert np.array_equal(
        tr.lateral_accel, np.hypot(tr.specific_force_b[:, 1], tr.specific_force_b[:, 2])
    )


def test_quadrature_node_count() -> None:
    # 5400 °/s at 1 kHz: ωh = 0.094, 4 nodes give a 4e-18 remainder bound
    assert quadrature_nodes(5400.0 * DEG, 1e-3) == 4
    # coarse sampling needs more nodes, capped at 16
    assert quadrature_nodes(5400.0 * DEG, 1e-2) > 4
    assert quadrature_nodes(1e6, 1.0) == 16


# ---------------------------------------------------------------- closed forms


def _spin_increments_closed_form(
    w: float, phi0: float, t: np.ndarray, g: float
) -> tuple[np.ndarray, np.ndarray]:
    """∫ω_b and ∫f_b of a stationary body spinning at w about x (f_b = [0, g sinφ, g cosφ]).

    Product-to-sum forms keep the differences of nearly equal cosines accurate.
    """
    h = np.diff(t)
    mid = phi0 + w * (t[:-1] + 0.5 * h)
    s = np.sin(0.5 * w * h)
    dth = np.zeros((t.size, 3))
    dth[1:, 0] = w * h
    dv = np.zeros((t.size, 3))
    dv[1:, 1] = 2.0 * g / w * np.sin(mid) * s
    dv[1:, 2] = 2.0 * g / w * np.cos(mid) * s
    return dth, dv


def test_spin_increments_match_closed_form_at_5400_dps() -> None:
    w = 5400.0 * DEG
    p = _profile('spin', spin_rate_dps=5400.0, initial_roll_deg=30.0, gravity_model='constant')
    tr = make_truth(p)
    dth, dv = _spin_increments_closed_form(w, 30.0 * DEG, tr.t, G)
    scale = G * tr.dt
    # first second (φ < 95 rad, ulp(φ) = 1.4e-14): the quadrature itself, ≤ 1e-13 relative
    first = slice(0, 1001)
    assert np.abs(tr.delta_theta[first] - dth[first]).max() < 1e-13 * w * tr.dt
    assert np.abs(tr.delta_v[first] - dv[first]).max() < 1e-13 * scale
    # whole 60 s: φ reaches 5655 rad, whose ulp (9e-13) dominates both sides of the check
    assert np.abs(tr.delta_v - dv).max() < 2e-12 * scale
    assert np.abs(tr.delta_theta - dth).max() < 1e-13 * w * tr.dt
    # the stationary body feels exactly 1 g, all of it lateral
    assert np.abs(tr.lateral_accel - G).max() < 1e-13


def test_spin_cone_increments_match_savage_closed_form() -> None:
    # Savage 2009 eq. 4: ∫ω_b = [ωs t, K(cos φ − cos φ0), −K(sin φ − sin φ0)]
    p = _profile('spin_cone', spin_rate_dps=5400.0, cone_half_angle_deg=10.0, cone_rate_hz=2.0)
    tr = make_truth(p)
    ws, wc, beta = 5400.0 * DEG, 4.0 * math.pi, 10.0 * DEG
    lam = ws - wc * math.cos(beta)
    k = wc * math.sin(beta) / lam
    h = np.diff(tr.t)  # the sample intervals as the float64 grid has them
    mid = lam * (tr.t[:-1] + 0.5 * h)
    s = np.sin(0.5 * lam * h)
    ref = np.zeros((tr.t.size, 3))
    ref[1:, 0] = ws * h
    ref[1:, 1] = -2.0 * k * np.sin(mid) * s  # K (cos φ_k − cos φ_{k-1})
    ref[1:, 2] = -2.0 * k * np.cos(mid) * s  # −K (sin φ_k − sin φ_{k-1})
    # quadrature to 1e-13 of |ω|h; the 60 s phase rounding (ulp ≈ 9e-13 rad on the
    # lateral terms of size K·λh ≈ 2e-3 rad) is far below that
    assert np.abs(tr.delta_theta - ref).max() < 1e-13 * ws * tr.dt
    # the attitude is a cone about the heading axis (North, heading 0): nose 10° off it
    nose = quat_rotate(tr.quat_nb, [1.0, 0.0, 0.0])
    assert np.abs(np.arccos(np.clip(nose[:, 1], -1, 1)) - beta).max() < 1e-12


def test_spin_decay_roll_and_increments() -> None:
    for ramp in ('linear', 'exponential'):
        p = _profile('spin_decay', spin_rate_dps=5400.0, spin_rate_end_dps=1800.0, spin_ramp=ramp)
        tr = make_truth(p)
        t, big_t = tr.t, p.n_samples * p.dt
        w0, w1 = 5400.0 * DEG, 1800.0 * DEG
        if ramp == 'linear':
            roll = w0 * t + 0.5 * (w1 - w0) * t**2 / big_t
        else:
            lam = math.log(w1 / w0) / big_t
            roll = w0 * np.expm1(lam * t) / lam
        assert np.abs(tr.roll - roll).max() < 1e-9  # 3e3 rad of roll, ulp 5e-13
        assert abs(tr.omega_b[-1, 0] - w1) < 1e-12
        # increments sum to the roll angle (the telescoping of exact integrals)
        assert np.abs(np.cumsum(tr.delta_theta[:, 0]) - roll).max() < 1e-9


def test_ballistic_vacuum_matches_parabola() -> None:
    # β_c = inf and constant g: x = V0 cos γ0 t, h = V0 sin γ0 t − g t²/2, tan γ = ḣ/ẋ
    p = _profile(
        'ballistic',
        ballistic_coefficient_kg_m2=math.inf,
        gravity_model='constant',
        launch_speed_mps=600.0,
        elevation_deg=60.0,
        heading_deg=90.0,  # due East
        spin_rate_dps=0.0,
    )
    tr = make_truth(p)
    t = tr.t
    v0, g0 = 600.0, 60.0 * DEG
    x = v0 * math.cos(g0) * t
    up = v0 * math.sin(g0) * t - 0.5 * G * t * t
    # DOP853 at rtol 1e-12 over a 20 km arc: well under a micrometre
    assert np.abs(tr.pos_n[:, 0] - x).max() < 1e-6
    assert np.abs(tr.pos_n[:, 1]).max() < 1e-9
    assert np.abs(tr.pos_n[:, 2] - up).max() < 1e-6
    assert np.abs(tr.vel_n[:, 2] - (v0 * math.sin(g0) - G * t)).max() < 1e-8
    # in vacuum the specific force is zero
    assert np.abs(tr.specific_force_b).max() < 1e-9
    # velocity-aligned: pitch = −γ
    _, pitch, yaw = quat_to_rpy(tr.quat_nb)
    gamma = np.arctan2(tr.vel_n[:, 2], tr.vel_n[:, 0])
    assert np.abs(pitch + gamma).max() < 1e-12
    assert np.abs(yaw).max() < 1e-15


def test_ballistic_with_drag_decelerates_along_the_nose() -> None:
    tr = make_truth(_profile('ballistic', ballistic_coefficient_kg_m2=2000.0, duration_s=5.0))
    # drag is the only aerodynamic force: along −x body, ρV²/(2β) = 1.225·600²/4000 ≈ 110 m/s²
    f = tr.specific_force_b
    assert np.abs(f[:, 1:]).max() < 1e-9
    assert abs(f[0, 0] + 1.225 * 600.0**2 / 4000.0) < 1e-9


def _weave(**kw: object) -> FlightProfile:
    base: dict[str, object] = {
        'launch_speed_mps': 600.0,
        'elevation_deg': 50.0,
        'duration_s': 12.0,
        'maneuver_g': 50.0,
        'maneuver_start_s': 4.0,
        'maneuver_duration_s': 4.0,
        'maneuver_period_s': 1.0,
    }
    return _profile('ballistic', **{**base, **kw})


def test_weave_loads_the_body_with_the_commanded_lift() -> None:
    tr = make_truth(_weave())
    t = tr.t
    # normal to the velocity the specific force is the lift alone (gravity is in free fall
    # with the body): |f_yz| = 50 g·|sin(2π(t − 4))| inside the weave, 0 outside
    lift = np.where(
        (t >= 4.0) & (t <= 8.0), 50.0 * G * np.abs(np.sin(2.0 * math.pi * (t - 4.0))), 0.0
    )
    assert np.abs(tr.lateral_accel - lift).max() < 1e-8 * 50.0 * G
    assert tr.lateral_accel.max() > 49.99 * G
    # the flight path oscillates and comes back: four whole periods of zero-mean lift
    gamma = np.arctan2(tr.vel_n[:, 2], np.hypot(tr.vel_n[:, 0], tr.vel_n[:, 1]))
    plain = make_truth(_weave(maneuver_g=0.0))
    gamma0 = np.arctan2(plain.vel_n[:, 2], np.hypot(plain.vel_n[:, 0], plain.vel_n[:, 1]))
    inside = (t > 4.0) & (t < 8.0)
    assert np.abs(gamma - gamma0)[inside].max() > 10.0 * DEG  # 50 g at ≈500 m/s: ≈17°
    # the increments integrate the smooth pieces: against the trapezoid of the
    # instantaneous rates they differ by h³|ω̈|/12 (≈1e-6 rad at 50 g: the pitch rate
    # γ̇ ≈ 2.3 rad/s swinging at 1 Hz, resolved at the spin; measured 4.6e-7), not by a kink
    trap = 0.5 * (tr.omega_b[1:] + tr.omega_b[:-1]) * tr.dt
    assert np.abs(tr.delta_theta[1:] - trap).max() < 2e-6


def test_weave_past_the_vertical_is_refused() -> None:
    # 50 g for a 4 s half-period would turn the path by ≈130°
    with pytest.raises(ValueError, match='maneuver_g or maneuver_period_s'):
        make_truth(_weave(maneuver_period_s=8.0))


# ---------------------------------------------------------------- kinematic consistency


def _central_derivative(y: np.ndarray, h: float) -> np.ndarray:
    """Fourth-order central difference at the interior points 2..-3."""
    return (y[:-4] - 8.0 * y[1:-3] + 8.0 * y[3:-1] - y[4:]) / (12.0 * h)


@pytest.mark.parametrize('name', PROFILES)
@pytest.mark.parametrize('earth_rate', [False, True])
def test_body_rate_and_specific_force_are_consistent(name: str, earth_rate: bool) -> None:
    # sampled at 100 kHz: the 4th-order difference truncation (h⁴ω⁵/30 ≈ 3e-12 rad/s at
    # 5400 °/s) and its round-off (1e-16/h ≈ 1e-11) stay far below the thresholds, while a
    # missing Earth-rate (7e-5 rad/s) or Coriolis (~1e-2 m/s²) term would exceed them
    p = _profile(name, rate_hz=1e5, duration_s=0.02, spin_rate_dps=5400.0, earth_rate=earth_rate)
    tr = make_truth(p)
    h = tr.dt
    grav = tr.gravity
    w_ie = grav.earth_rate_n if earth_rate else np.zeros(3)
    q = tr.quat_nb
    inner = slice(2, -2)
    # q̇ = ½ q⊗ω_nb, with ω_nb = ω_ib − C_bn Ω_ie
    qdot = _central_derivative(q, h)
    w_nb = 2.0 * quat_multiply(quat_conjugate(q[inner]), qdot)[:, 1:]
    w_ib = w_nb + quat_rotate(quat_conjugate(q[inner]), w_ie)
    assert np.abs(w_ib - tr.omega_b[inner]).max() < 1e-9
    # f_n = v̇ − g_n + 2Ω×v (round-off of |v| ≤ 600 m/s over h: ~1e-8 m/s²), and ṗ = v
    acc = _central_derivative(tr.vel_n, h)
    f_n = acc - grav.gravity_n(tr.pos_n[inner, 2]) + 2.0 * np.cross(w_ie, tr.vel_n[inner])
    f_n_truth = quat_rotate(q[inner], tr.specific_force_b[inner])
    assert np.abs(f_n - f_n_truth).max() < 1e-7
    assert np.abs(_central_derivative(tr.pos_n, h) - tr.vel_n[inner]).max() < 1e-8
    # increments are the integrals of the instantaneous values: the trapezoid differs by
    # h³|ω̈|/12 ≈ 3e-13 rad on the spin-cone
    trap = 0.5 * (tr.omega_b[1:] + tr.omega_b[:-1]) * h
    assert np.abs(tr.delta_theta[1:] - trap).max() < 1e-11


def test_gauss_legendre_increments_polynomial_exactness() -> None:
    # n nodes integrate degree 2n − 1 exactly
    t = np.linspace(0.0, 1.0, 11)
    inc = gauss_legendre_increments(lambda x: np.stack((x**7, x**3), axis=1), t, 4)
    ref = np.diff(np.stack((t**8 / 8, t**4 / 4), axis=1), axis=0)
    assert np.abs(inc[1:] - ref).max() < 1e-16
    assert not inc[0].any()


def test_make_truth_is_deterministic() -> None:
    p = _profile('ballistic', duration_s=2.0)
    a, b = make_truth(p), make_truth(p)
    assert np.array_equal(a.delta_v, b.delta_v)
    assert np.array_equal(a.quat_nb, b.quat_nb)


TRUTH_ROWS = ('t', 'quat_nb', 'omega_b', 'specific_force_b', 'vel_n', 'pos_n', 'roll',
              'delta_theta', 'delta_v', 'lateral_accel')


@pytest.mark.parametrize('name', PROFILES)
def test_truth_in_windows_equals_the_whole_flight_bit_for_bit(name: str) -> None:
    extra: dict[str, object] = {'spin_rate_end_dps': 900.0, 'spin_ramp': 'exponential'} \
        if name == 'spin_decay' else {}
    if name == 'ballistic':  # a weave: its kinks are on ODE piece boundaries
        extra = {'maneuver_g': 5.0, 'maneuver_start_s': 0.4, 'maneuver_duration_s': 1.0}
    p = _profile(name, duration_s=2.0, **extra)
    whole = make_truth(p)
    stream = TruthStream(p)
    edges = [0, 1, 2, 3, 10, 999, 1000, 1733, stream.rows_total]  # 1-row windows too
    parts = [stream.rows(a, b) for a, b in itertools.pairwise(edges)]
    for field in TRUTH_ROWS:
        joined = np.concatenate([getattr(part, field) for part in parts])
        assert joined.tobytes() == getattr(whole, field).tobytes(), field
