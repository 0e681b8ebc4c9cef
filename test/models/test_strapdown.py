"""Tests of the strapdown mechanization against closed-form and exact-increment truths."""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest

from rollsf_ros.models.gravity import GravityModel
from rollsf_ros.models.profiles import FlightProfile, Truth, make_truth
from rollsf_ros.models.rotation import (
    attitude_error,
    quat_conjugate,
    quat_from_rotvec,
    quat_from_rpy,
    quat_multiply,
    quat_rotate,
    quat_rotate_inverse,
    quat_to_rotvec,
    quat_to_rpy,
    wrap_angle,
)
from rollsf_ros.models.sensed_increments import gauss_legendre_increments
from rollsf_ros.models.strapdown import (
    Navigation,
    NavState,
    Strapdown,
    coning_coefficients,
    integrate,
    jr_inv_coefficient,
)
from rollsf_ros.models.units import DEG, PPM


@cache
def _truth(name: str, **kw: object) -> Truth:
    if name == 'spin_decay':
        kw.setdefault('spin_rate_end_dps', 1800.0)
    return make_truth(FlightProfile(profile=name, **kw))  # type: ignore[arg-type]


def _run(truth: Truth, **kw: object) -> Navigation:
    return integrate(
        NavState.from_truth(truth),
        truth.delta_theta,
        truth.delta_v,
        truth.dt,
        gravity=truth.gravity,
        earth_rate=truth.earth_rate,
        **kw,  # type: ignore[arg-type]
    )


def _pos_error(truth: Truth, nav: Navigation) -> float:
    return float(np.abs(nav.pos_n - truth.pos_n).max())


def _att_error(truth: Truth, nav: Navigation) -> np.ndarray:
    return np.asarray(np.abs(attitude_error(truth.quat_nb, nav.quat_nb)).max(axis=0))


# ---------------------------------------------------------------- attitude: pure spin


@pytest.mark.parametrize('rate_dps', [1800.0, 3600.0, 5400.0])
def test_pure_spin_perfect_imu(rate_dps: float) -> None:
    tr = _truth('spin', spin_rate_dps=rate_dps, initial_roll_deg=10.0)
    nav = _run(tr)
    # the rotation vector and quaternion exponential are exact for a fixed-axis rate; what
    # is left is float64 round-off over 60000 steps of up to 5655 rad of roll (~1e-12)
    assert np.abs(nav.roll - tr.roll).max() < 1e-9
    _, pitch, yaw = quat_to_rpy(nav.quat_nb)
    _, pitch_t, yaw_t = quat_to_rpy(tr.quat_nb)
    assert np.abs(pitch - pitch_t).max() < 1e-9
    assert np.abs(wrap_angle(yaw - yaw_t)).max() < 1e-9
    err = _att_error(tr, nav)
    assert err[0] < 1e-9
    assert err[1] < 1e-9
    assert err[2] < 1e-9
    # and the unwrapped roll really is unwrapped: 60 s × rate
    assert abs(nav.roll[-1] - nav.roll[0] - rate_dps * DEG * 60.0) < 1e-9


def _first_order_quaternion_roll(delta_theta: np.ndarray) -> float:
    """Test-local integrator q += q̇·h = ½ q⊗[0, Δθ], renormalised; returns the roll angle."""
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for d in delta_theta:
        q = q + 0.5 * quat_multiply(q, np.array([0.0, d[0], d[1], d[2]]))
        q /= np.linalg.norm(q)
    return 2.0 * math.atan2(q[1], q[0])


def test_first_order_quaternion_step_shows_the_sf_like_error() -> None:
    # regression for the exact exponential: one first-order step turns by 2·atan(ωh/2), an
    # SF error of −(ωh)²/12 + O((ωh)⁴): −740 ppm at 5400 °/s and 1 kHz
    w, h, n = 5400.0 * DEG, 1e-3, 60  # 60 steps: 5.65 rad, so 2·atan2 needs no unwrapping
    dth = np.tile([w * h, 0.0, 0.0], (n, 1))
    sf = _first_order_quaternion_roll(dth) / (w * h * n) - 1.0
    expected = -((w * h) ** 2) / 12.0
    assert abs(expected / PPM + 740.2) < 0.1
    x = w * h
    assert abs(sf - (2.0 * math.atan(0.5 * x) / x - 1.0)) < 1e-13  # round-off of 60 steps
    assert abs(sf / expected - 1.0) < 2e-3  # the next term, +(ωh)⁴/80, is 1.3e-3 of it
    # the exact exponential of this module has no such error
    tr = _truth('spin', spin_rate_dps=5400.0, duration_s=0.3)
    nav = _run(tr)
    assert abs(nav.roll[-1] / tr.roll[-1] - 1.0) < 1e-13


# ---------------------------------------------------------------- attitude: spin-cone


def test_spin_cone_with_and_without_coning_compensation() -> None:
    # Savage's spin-cone, closed-form truth: 3600 °/s spin, 5° cone at 1 Hz, 60 s
    tr = _truth('spin_cone')
    nav_on = _run(tr)
    on = _att_error(tr, nav_on).max()
    off = _att_error(tr, _run(tr, coning=False)).max()
    # with coning: a bounded 1.6e-7 rad error (the second-order residual in the cone angle
    # per sample L = ωc·h = 6.3e-3 rad, oscillating at the cone rate)
    assert on < 5e-7
    # without: the non-commutativity accumulates along the cone axis, ≈7.6e-4 rad in 60 s
    assert off > 10.0 * on
    assert off > 1e-4
    # drift between equal cone phases (1 s and 60 s), in the navigation frame: 5e-8 rad
    err_n = quat_rotate(tr.quat_nb, attitude_error(tr.quat_nb, nav_on.quat_nb))
    assert np.abs(err_n[-1] - err_n[1000]).max() < 2e-7


def _open_loop_coning_error(tr: Truth, extended: bool) -> float:
    """Accumulated nav-frame error of a coning formula, from the exact step rotations.

    Evaluates the formula per sample on the exact increments against log(q_{k-1}⁻¹ q_k), then
    sums the errors in the navigation frame (first order in the error).
    """
    q = tr.quat_nb
    exact = quat_to_rotvec(quat_multiply(quat_conjugate(q[:-1]), q[1:]))
    d = tr.delta_theta[1:]
    prev = np.vstack([d[:1], d[:-1]])
    c = np.cross(prev, d)
    if extended:
        # the closed forms (their ~1e-12 cancellation error is immaterial here)
        a = 0.5 * np.linalg.norm(d, axis=1)
        n = a * a - np.sin(a) ** 2
        cq = np.cos(a) * n / (4.0 * a * np.sin(a) ** 3)
        cp = n / (8.0 * a * a * np.sin(a) ** 2)
        phi = d + cq[:, None] * c + cp[:, None] * np.cross(c, d)
    else:
        phi = d + c / 12.0  # Savage / Miller, one previous sample
    err_n = np.cumsum(quat_rotate(q[:-1], phi - exact), axis=0)
    return float(np.abs(err_n[-1] - err_n[999]).max())  # drift from t = 1 s to the end


def test_extended_coning_terms_remove_the_spin_transverse_drift() -> None:
    # a 3600 °/s spin with a slow rotation about a nav-fixed axis: the 1/12 form leaves
    # (θ²/24)·B×L per sample, coherent in the nav frame; the θ-dependent terms remove it
    for tr in (
        _truth('ballistic'),  # pitch-over, ≈0.01 rad/s; measured 1.7e-5 → 7e-10 rad
        _truth('spin_cone', cone_rate_hz=0.05),  # slow coning; measured 2.8e-7 → 1.4e-9 rad
    ):
        savage = _open_loop_coning_error(tr, extended=False)
        extended = _open_loop_coning_error(tr, extended=True)
        assert savage > 1e-7
        assert extended < 0.02 * savage


def test_coefficient_series_match_closed_forms() -> None:
    for t in (0.05, 0.2999999, 0.3000001, 1.0, 2.5):
        a = 0.5 * t
        n = a * a - math.sin(a) ** 2
        q_ref = math.cos(a) * n / (4.0 * a * math.sin(a) ** 3)
        p_ref = n / (8.0 * a * a * math.sin(a) ** 2)
        c_ref = 1.0 / t**2 - (1.0 + math.cos(t)) / (2.0 * t * math.sin(t))
        q, p = coning_coefficients(t)
        # the closed forms lose ~1e-12 to cancellation below 0.3, hence the tolerance
        assert abs(q - q_ref) < 1e-11
        assert abs(p - p_ref) < 1e-11
        assert abs(jr_inv_coefficient(t) - c_ref) < 1e-11
    assert coning_coefficients(0.0) == (1.0 / 12.0, 1.0 / 24.0)
    assert jr_inv_coefficient(0.0) == 1.0 / 12.0


# ---------------------------------------------------------------- velocity and position


@pytest.mark.parametrize('gravity_model', ['constant', 'wgs84'])
@pytest.mark.parametrize('name', ['spin', 'level_cruise'])
def test_stationary_and_level_cruise_position(name: str, gravity_model: str) -> None:
    tr = _truth(name, spin_rate_dps=3600.0, gravity_model=gravity_model, altitude_m=1000.0)
    nav = _run(tr)
    # J_r⁻¹ is exact for a constant rate with constant nav-frame force: only round-off
    # (~1e-8 m) is left; the requirement is 1 mm after 60 s
    assert _pos_error(tr, nav) < 1e-3
    assert np.abs(nav.vel_n - tr.vel_n).max() < 1e-6


def test_classic_velocity_algorithm_accumulates_metres_in_level_flight() -> None:
    # why J_r⁻¹: the classic Δv + ½Δθ×Δv + (1/12)(Δθ_{k-1}×Δv + Δv_{k-1}×Δθ), applied
    # open loop with the exact attitude, loses (ωh)²/12·g laterally every sample
    tr = _truth('level_cruise', spin_rate_dps=3600.0, gravity_model='constant')
    d, u = tr.delta_theta[1:], tr.delta_v[1:]
    dp, up = np.vstack([d[:1], d[:-1]]), np.vstack([u[:1], u[:-1]])
    classic = u + 0.5 * np.cross(d, u) + (np.cross(dp, u) + np.cross(up, d)) / 12.0
    dv_n = quat_rotate(tr.quat_nb[:-1], classic)
    dv_n[:, 2] -= tr.gravity.magnitude(0.0) * tr.dt
    vel = tr.vel_n[0] + np.cumsum(dv_n, axis=0)
    pos_err = np.cumsum(vel - tr.vel_n[1:], axis=0) * tr.dt
    # ½·(ωh)²/12·g·T² = 11.6 m for 60 s at 3600 °/s, 1 kHz
    assert np.abs(pos_err).max() > 5.0
    assert _pos_error(tr, _run(tr)) < 1e-3


def _spin_rock_truth(
    spin: float, rock: float, rock_hz: float, lever: tuple[float, float, float], seconds: float
) -> tuple[NavState, np.ndarray, np.ndarray, np.ndarray, float, GravityModel]:
    """Savage's spin-rock (2009, eqs. 6–12) about the body x axis, with a lever arm.

    The body rotates about the fixed x axis (East) by γ = a·t + b·sin(Ωt); the IMU sits at
    ``lever`` (body) from the rotation centre, so r_n = Rx(γ)·l, and
    ``f_b = γ̈ x×l + γ̇² x×(x×l) − C_bn g_n``. Increments by Gauss–Legendre (10 nodes).
    """
    grav = GravityModel(model='constant')
    g = grav.magnitude(0.0)
    om = 2.0 * math.pi * rock_hz
    arm = np.asarray(lever, dtype=np.float64)
    x = np.array([1.0, 0.0, 0.0])
    x_l, x_x_l = np.cross(x, arm), np.cross(x, np.cross(x, arm))

    def gamma(t: np.ndarray) -> np.ndarray:
        return spin * t + rock * np.sin(om * t)

    def gamma_dot(t: np.ndarray) -> np.ndarray:
        return spin + rock * om * np.cos(om * t)

    def rate(t: np.ndarray) -> np.ndarray:
        out = np.zeros((t.size, 3))
        out[:, 0] = gamma_dot(t)
        return out

    def force(t: np.ndarray) -> np.ndarray:
        gdd = -rock * om * om * np.sin(om * t)
        out = gdd[:, None] * x_l + (gamma_dot(t) ** 2)[:, None] * x_x_l
        out[:, 1] += g * np.sin(gamma(t))  # −C_bn g_n with g_n = [0, 0, −g]
        out[:, 2] += g * np.cos(gamma(t))
        return out

    dt = 1e-3
    t = np.arange(round(seconds / dt) + 1) * dt
    q = quat_from_rpy(gamma(t), 0.0, 0.0)
    pos = quat_rotate(q, arm)
    vel = quat_rotate(q, gamma_dot(t)[:, None] * x_l)
    init = NavState(t=0.0, quat_nb=q[0], vel_n=vel[0], pos_n=pos[0], roll_unwrapped=0.0)
    dth = gauss_legendre_increments(rate, t, 10)
    dv = gauss_legendre_increments(force, t, 10)
    return init, dth, dv, vel, dt, grav


@pytest.mark.parametrize(
    ('spin_dps', 'min_gain'),
    [
        (0.0, 100.0),  # pure rock: classic sculling, rectified Δv along body z
        (3600.0, 10.0),  # spin-rock: 3600 °/s spin, same rock, centripetal 25 g at the IMU
    ],
)
def test_sculling_compensation_reduces_velocity_error(spin_dps: float, min_gain: float) -> None:
    # 1° rock at 10 Hz, IMU 5 cm off the axis in y and z, 10 s at 1 kHz
    init, dth, dv, vel, dt, grav = _spin_rock_truth(
        spin_dps * DEG, 1.0 * DEG, 10.0, (0.0, 0.05, 0.05), 10.0
    )
    on = integrate(init, dth, dv, dt, gravity=grav, sculling=True)
    off = integrate(init, dth, dv, dt, gravity=grav, sculling=False)
    err_on = np.abs(on.vel_n - vel).max()
    err_off = np.abs(off.vel_n - vel).max()
    # measured gains: ≈1000× (pure rock), ≈30× (spin-rock); thresholds a factor 3 below
    assert err_off > min_gain * err_on
    assert err_on < 1e-3  # m/s after 10 s


@pytest.mark.parametrize('earth_rate', [False, True])
def test_ballistic_perfect_imu(earth_rate: bool) -> None:
    tr = _truth('ballistic', earth_rate=earth_rate)
    nav = _run(tr)
    # 60 s arc, 600 m/s launch, 3600 °/s spin, drag, WGS-84 g(h): the fourth-order sculling
    # and trapezoid residuals measure 6e-5 m, 1.7e-6 m/s, 1.1e-8 rad
    assert _pos_error(tr, nav) < 1e-3
    assert np.abs(nav.vel_n - tr.vel_n).max() < 2e-5
    assert _att_error(tr, nav).max() < 1e-7
    assert np.abs(nav.roll - tr.roll).max() < 1e-8


def test_ballistic_weave_perfect_imu() -> None:
    # 50 g weave at 1 Hz (pitch rate up to ≈2.3 rad/s swinging across the spin): the
    # strapdown's coning and sculling keep a perfect IMU on the truth (measured after 12 s:
    # 2.3e-7 rad, 2.9 mm)
    tr = _truth(
        'ballistic',
        duration_s=12.0,
        maneuver_g=50.0,
        maneuver_start_s=4.0,
        maneuver_duration_s=4.0,
        maneuver_period_s=1.0,
    )
    nav = _run(tr)
    assert _att_error(tr, nav).max() < 1e-6
    assert _pos_error(tr, nav) < 1e-2


@pytest.mark.parametrize('ramp', ['linear', 'exponential'])
def test_spin_decay_perfect_imu(ramp: str) -> None:
    tr = _truth('spin_decay', spin_rate_dps=3600.0, spin_rate_end_dps=1800.0, spin_ramp=ramp)
    nav = _run(tr)
    # fixed-axis rate ramp: attitude exact (round-off), the velocity residual is fourth
    # order and rotates with the spin (measured 3e-7 m)
    assert np.abs(nav.roll - tr.roll).max() < 1e-9
    assert _pos_error(tr, nav) < 1e-5


def test_level_cruise_with_earth_rate() -> None:
    tr = _truth('level_cruise', earth_rate=True)
    assert _pos_error(tr, _run(tr)) < 1e-3  # measured 3e-6 m
    # and the Earth rate matters: ignoring it costs metres (Coriolis at 300 m/s ≈ 3e-2 m/s²)
    ignored = integrate(
        NavState.from_truth(tr), tr.delta_theta, tr.delta_v, tr.dt, gravity=tr.gravity
    )
    assert _pos_error(tr, ignored) > 1.0


# ---------------------------------------------------------------- roll correction and aiding


def test_roll_scale_recovers_truth_and_uncorrected_error_matches_paper() -> None:
    tr = _truth('level_cruise', spin_rate_dps=3600.0)
    sf = 600.0 * PPM
    dth = tr.delta_theta.copy()
    dth[:, 0] *= 1.0 + sf
    args = (NavState.from_truth(tr), dth, tr.delta_v, tr.dt)
    fixed = integrate(*args, gravity=tr.gravity, roll_scale=1.0 / (1.0 + sf))
    # exact inverse scale: only round-off of the scaled increments (~1e-12 rad)
    assert np.abs(fixed.roll - tr.roll).max() < 1e-9
    assert _pos_error(tr, fixed) < 1e-3
    raw = integrate(*args, gravity=tr.gravity)
    # METHOD.md Table 2: Δγ_B = Δ1·ω·t = 129.6° at 60 s (600 ppm, 3600 °/s)
    assert abs((raw.roll[-1] - tr.roll[-1]) / DEG - 129.6) < 1e-6


def test_per_sample_roll_scale_and_bias() -> None:
    tr = _truth('spin', spin_rate_dps=3600.0, duration_s=10.0)
    n1 = tr.t.size
    sf = np.where(tr.t < 5.0, 600.0, -300.0) * PPM  # an SF error that changes mid-flight
    bias = 100.0 * DEG / 3600.0  # 100 °/h
    dth = tr.delta_theta.copy()
    dth[:, 0] = dth[:, 0] * (1.0 + sf) + bias * tr.dt
    dth[0] = 0.0
    nav = integrate(
        NavState.from_truth(tr),
        dth,
        tr.delta_v,
        tr.dt,
        gravity=tr.gravity,
        roll_scale=1.0 / (1.0 + sf),
        roll_bias=bias / (1.0 + sf),
    )
    assert nav.roll.shape == (n1,)
    # (Δθ(1+s) + b·dt)/(1+s) − b/(1+s)·dt = Δθ: round-off only
    assert np.abs(nav.roll - tr.roll).max() < 1e-9


def test_aid_roll_shifts_roll_exactly() -> None:
    tr = _truth('level_cruise', spin_rate_dps=3600.0, duration_s=10.0)
    sd = Strapdown(NavState.from_truth(tr), tr.dt, gravity=tr.gravity)
    sd.step(tr.delta_theta[1:5001], tr.delta_v[1:5001])
    before = sd.state
    delta = 0.3 + 2.0 * math.pi  # more than a turn: the unwrapped roll keeps it all
    sd.aid_roll(delta)
    after = sd.state
    assert abs(after.roll_unwrapped - before.roll_unwrapped - delta) < 1e-12
    r0, p0, y0 = quat_to_rpy(before.quat_nb)
    r1, p1, y1 = quat_to_rpy(after.quat_nb)
    assert abs(wrap_angle(r1 - r0 - delta)) < 1e-12
    assert abs(p1 - p0) < 1e-12
    assert abs(wrap_angle(y1 - y0)) < 1e-12
    # aiding back by −delta restores the solution: the rest of the flight matches the truth
    sd.aid_roll(-delta)
    rest = sd.step(tr.delta_theta[5001:], tr.delta_v[5001:])
    assert np.abs(rest.roll - tr.roll[5001:]).max() < 1e-9
    assert np.abs(rest.pos_n - tr.pos_n[5001:]).max() < 1e-3


def test_aid_roll_corrects_an_sf_induced_roll_error() -> None:
    tr = _truth('level_cruise', spin_rate_dps=3600.0, duration_s=10.0)
    sf = 600.0 * PPM
    dth = tr.delta_theta.copy()
    dth[:, 0] *= 1.0 + sf
    sd = Strapdown(NavState.from_truth(tr), tr.dt, gravity=tr.gravity)
    first = sd.step(dth[1:5001], tr.delta_v[1:5001])
    roll_error = first.roll[-1] - tr.roll[5000]
    assert abs(roll_error - sf * 3600.0 * DEG * 5.0) < 1e-9
    sd.aid_roll(-roll_error)
    rest = sd.step(dth[5001:], tr.delta_v[5001:], roll_scale=1.0 / (1.0 + sf))
    assert np.abs(rest.roll - tr.roll[5001:]).max() < 1e-9


def test_aid_roll_corrects_about_the_axis_the_error_grew_on() -> None:
    # 600 ppm on the roll gyro during a 50 g weave that swings the roll axis by ±17°: the
    # roll-channel error (what the gimbal measures, 10.8° after 5 s) accumulated about the
    # body x axis of each moment, and undoing it about today's body x leaves a tilt error
    tr = _truth('ballistic', duration_s=8.0, maneuver_g=50.0, maneuver_start_s=1.0,
                maneuver_duration_s=4.0, maneuver_period_s=1.0)
    sf = 600.0 * PPM
    dth = tr.delta_theta.copy()
    dth[:, 0] *= 1.0 + sf
    sd = Strapdown(NavState.from_truth(tr), tr.dt, gravity=tr.gravity)
    first = sd.step(dth[1:5001], tr.delta_v[1:5001])
    channel_error = sf * float(np.sum(tr.delta_theta[1:5001, 0]))
    assert np.linalg.norm(attitude_error(tr.quat_nb[5000], first.quat_nb[-1])) > 10.0 * DEG
    half = -0.5 * channel_error
    about_body_x = quat_multiply(first.quat_nb[-1], [math.cos(half), math.sin(half), 0.0, 0.0])
    sd.aid_roll(-channel_error)
    rest = sd.step(dth[5001:], tr.delta_v[5001:], roll_scale=1.0 / (1.0 + sf))
    # measured: 2.0° left by a body-x rotation, 0.013° by the swept-axis one (the error
    # grew while the axis turned: second-order terms of the non-commuting rotations)
    assert np.linalg.norm(attitude_error(tr.quat_nb[5000], about_body_x)) > 1.0 * DEG
    assert np.linalg.norm(attitude_error(tr.quat_nb[5001:], rest.quat_nb), axis=1).max() < (
        0.05 * DEG)


# ---------------------------------------------------------------- API behaviour


def test_batched_steps_are_bit_identical_to_integrate() -> None:
    tr = _truth('spin_cone', duration_s=2.0)
    whole = _run(tr, roll_scale=0.9999)
    sd = Strapdown(NavState.from_truth(tr), tr.dt, gravity=tr.gravity)
    parts = [
        sd.step(tr.delta_theta[i : i + 10], tr.delta_v[i : i + 10], roll_scale=0.9999)
        for i in range(1, tr.t.size, 10)
    ]
    for field in ('t', 'quat_nb', 'vel_n', 'pos_n', 'roll'):
        got = np.concatenate([getattr(p, field) for p in parts])
        assert np.array_equal(got, getattr(whole, field)[1:]), field
    assert np.array_equal(whole.t, tr.t)
    state = sd.state
    assert state.t == tr.t[-1]
    assert np.array_equal(state.quat_nb, whole.quat_nb[-1])


def test_navstate_from_truth_and_initial_row() -> None:
    tr = _truth('ballistic', duration_s=1.0)
    s = NavState.from_truth(tr, 500)
    assert s.t == tr.t[500]
    assert s.roll_unwrapped == tr.roll[500]
    nav = integrate(s, tr.delta_theta[500:] * 1.0, tr.delta_v[500:], tr.dt, gravity=tr.gravity)
    assert nav.t[0] == s.t
    assert np.array_equal(nav.pos_n[0], s.pos_n)
    assert nav.roll[0] == s.roll_unwrapped


def test_bad_inputs_raise() -> None:
    tr = _truth('spin', duration_s=0.1)
    init = NavState.from_truth(tr)
    with pytest.raises(ValueError, match='dt'):
        Strapdown(init, 0.0, gravity=tr.gravity)
    with pytest.raises(ValueError, match='dt'):
        Strapdown(init, math.nan, gravity=tr.gravity)
    sd = Strapdown(init, tr.dt, gravity=tr.gravity)
    with pytest.raises(ValueError, match='shape'):
        sd.step(np.zeros((5, 2)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match='roll_scale'):
        sd.step(np.zeros((5, 3)), np.zeros((5, 3)), roll_scale=np.ones(4))
    with pytest.raises(ValueError, match='quat_nb'):
        Strapdown(
            NavState(
                t=0.0,
                quat_nb=np.zeros(4),
                vel_n=np.zeros(3),
                pos_n=np.zeros(3),
                roll_unwrapped=0.0,
            ),
            tr.dt,
            gravity=tr.gravity,
        )
    with pytest.raises(ValueError, match='delta_roll'):
        sd.aid_roll(math.inf)


def test_nav_frame_rotation_is_exact_for_a_stationary_earth_fixed_body() -> None:
    # a body at rest on the rotating Earth: the gyros see C_bn Ω_ie, the nav-frame rotation
    # must cancel it exactly (attitude) and Coriolis is zero (v = 0)
    tr = _truth('spin', spin_rate_dps=0.0, earth_rate=True)
    nav = _run(tr)
    assert _att_error(tr, nav).max() < 1e-12  # round-off only (measured 6e-19)
    assert _pos_error(tr, nav) < 1e-9  # round-off only (measured 7e-12 m)
    # consistency of the test helpers with the module's rotation convention
    q = quat_from_rotvec([0.0, 0.0, 0.1])
    assert np.allclose(quat_rotate_inverse(q, quat_rotate(q, [1.0, 2.0, 3.0])), [1, 2, 3])
