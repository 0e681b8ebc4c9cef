"""sins_integrator alone: /imu/data (and K) in, the lane's odometry out, by stamps only."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.estimation.estimators import IntervalEstimate, correction_schedule
from rollsf_ros.flight.lane import gravity_model, nav_state
from rollsf_ros.flight.offline import integrate_lane, lane_schedules
from rollsf_ros.flight.prelaunch import initial_state_parameters
from rollsf_ros.flight.vehicle import simulate_vehicle
from rollsf_ros.models.rotation import quat_conjugate, quat_rotate
from rollsf_ros.models.strapdown import integrate
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.node_params import ImuSimulatorParams, SinsIntegratorParams
from rollsf_ros.nodes.base import stamp_ns
from rollsf_ros.nodes.sins_integrator import FORGET_AT, Results, SinsIntegrator
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import IMU_SIMULATOR, SINS_INTEGRATOR

if TYPE_CHECKING:
    from conftest import Bench

DT_NS = 1_000_000
DT = DT_NS * 1e-9  # the node's dt: the first sample's stamp step
N = 1000  # 1 s
OUT_EVERY = 10  # 100 Hz outputs
SF_PPM = 600.0
PERIOD_S = 0.25
IMU = ImuSimulatorParams.of({s.name: s.default for s in IMU_SIMULATOR} | {
    'profile': 'spin',
    'imu_model': 'perfect',
    'duration_s': N * DT,
    'rate_hz': 1000.0,
    'spin_rate_dps': 3600.0,
    'roll_gyro_sf_error_ppm': SF_PPM,
    'heading_deg': 30.0,
})
VEHICLE = simulate_vehicle(IMU)
RATE = VEHICLE.measured.delta_theta / VEHICLE.truth.dt  # what /imu/data carries
FORCE = VEHICLE.measured.delta_v / VEHICLE.truth.dt
SINS: dict[str, Any] = (
    {s.name: s.default for s in SINS_INTEGRATOR}
    | initial_state_parameters(IMU)
    | {'correction_period_s': PERIOD_S, 'use_sim_time': True}
)
LANE = SinsIntegratorParams.of({k: v for k, v in SINS.items() if k != 'use_sim_time'})
K = [1.0 / (1.0 + 600.0 * PPM), 1.0 / (1.0 + 650.0 * PPM), 1.0 / (1.0 + 550.0 * PPM)]
"""The K of intervals 1-3 (each one different, so a K applied to the wrong interval shows)."""


def imu_msg(k: int, rate: Any = None) -> Imu:
    msg = Imu()
    ns = k * DT_NS
    msg.header.stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    msg.header.frame_id = 'base_link'
    msg.orientation_covariance[0] = -1.0
    w = RATE[k] if rate is None else rate
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = (float(v) for v in w)
    f = FORCE[k]
    msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = (
        float(v) for v in f
    )
    return msg


@dataclass
class Lane:
    node: SinsIntegrator
    odom: list[Odometry]
    roll: list[Float64]
    k_pub: Any = None


def lane(bench: Bench, ns: str, **params: Any) -> Lane:
    node: SinsIntegrator = bench.add(SinsIntegrator, namespace=ns, **{**SINS, **params})
    out = Lane(
        node=node,
        odom=bench.collect(Odometry, f'{ns}/sins/odom', qos.SENSOR_STREAM),
        roll=bench.collect(Float64, f'{ns}/sins/roll', qos.SENSOR_STREAM),
    )
    if node.params.use_correction:
        out.k_pub = bench.publisher(Float64, f'{ns}/sf/correction', qos.RESULT)
    return out


def send(bench: Bench, msgs: list[Imu], *lanes: Lane) -> None:
    pub = bench.publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
    bench.wait_matched()
    before = [ln.node.received['/imu/data'] for ln in lanes]
    bench.feed([lambda m=m: pub.publish(m) for m in msgs], lanes[0].node, ['/imu/data'])
    assert bench.spin_until(
        lambda: all(ln.node.received['/imu/data'] == b + len(msgs)
                    for ln, b in zip(lanes, before, strict=True))
    )


def settle(bench: Bench, ln: Lane) -> None:
    """Spin until every odometry and roll message the lane has published is here."""
    n = ln.node.published
    assert bench.spin_until(
        lambda: (
            len(ln.odom) == n[ln.node.resolve('sins/odom')]
            and len(ln.roll) == n[ln.node.resolve('sins/roll')]
        )
    )


def offline(rows: list[int], roll_scale: Any = 1.0) -> Any:
    """The model on the same increments: rate·dt with the node's dt, the given rows only."""
    dth = np.vstack([np.zeros(3), RATE[rows] * DT])
    dv = np.vstack([np.zeros(3), FORCE[rows] * DT])
    return integrate(
        nav_state(LANE),
        dth,
        dv,
        DT,
        gravity=gravity_model(LANE),
        coning=LANE.coning,
        sculling=LANE.sculling,
        roll_scale=roll_scale,
    )


def pose(odom: list[Odometry]) -> tuple[np.ndarray, np.ndarray]:
    q = np.array(
        [
            [
                m.pose.pose.orientation.w,
                m.pose.pose.orientation.x,
                m.pose.pose.orientation.y,
                m.pose.pose.orientation.z,
            ]
            for m in odom
        ]
    )
    p = np.array(
        [[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in odom]
    )
    return q, p


def assert_lane_is(ln: Lane, rows: list[int], nav: Any, scale: Any = None) -> None:
    """The lane's outputs are the offline solution at the output stamps (1e-12: the same
    kernel on the same increments, so only rounding could differ)."""
    at = [i + 1 for i, k in enumerate(rows) if k % OUT_EVERY == 0]  # nav row of each output
    stamps = [rows[i - 1] * DT_NS for i in at]
    assert [stamp_ns(m.header.stamp) for m in ln.odom] == stamps
    assert {(m.header.frame_id, m.child_frame_id) for m in ln.odom} == {('odom', 'base_link')}
    q, p = pose(ln.odom)
    assert np.abs(q - nav.quat_nb[at]).max() < 1e-12
    assert np.abs(p - nav.pos_n[at]).max() < 1e-12
    assert np.abs(np.array([m.data for m in ln.roll]) - nav.roll[at]).max() < 1e-12
    # REP-105: twist in the body frame (rotating 1e-3 m/s velocities: 1e-12 m/s)
    v_b = quat_rotate(quat_conjugate(nav.quat_nb[at]), nav.vel_n[at])
    twist = np.array(
        [[m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z] for m in ln.odom]
    )
    assert np.abs(twist - v_b).max() < 1e-12
    rate = RATE[[rows[i - 1] for i in at]].copy()
    if scale is not None:
        rate[:, 0] *= np.asarray(scale)[at]  # the lane's corrected roll rate
    angular = np.array(
        [
            [m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z]
            for m in ln.odom
        ]
    )
    assert np.abs(angular - rate).max() < 1e-12


def test_raw_lane_is_the_strapdown_model(bench: Bench) -> None:
    raw = lane(bench, '/raw', use_correction=False)
    send(bench, [imu_msg(k) for k in range(1, N + 1)], raw)
    settle(bench, raw)
    rows = list(range(1, N + 1))
    nav = offline(rows)
    assert len(raw.odom) == N // OUT_EVERY
    assert_lane_is(raw, rows, nav)
    assert raw.node.subscribed == ('/imu/data',)
    assert not raw.node.rejected
    # the physics: a perfect IMU but for the roll SF error drifts by Δ1·ω·t (eq. 4):
    # 600 ppm of 10 turns, 0.0377 rad (1e-9 rad: the strapdown is exact for a pure spin)
    truth = VEHICLE.truth
    assert raw.roll[-1].data - truth.roll[N] == pytest.approx(
        SF_PPM * PPM * 3600.0 * DEG * N * DT, abs=1e-9
    )


def corrected_schedule() -> np.ndarray:
    t = np.arange(N + 1) * DT_NS * 1e-9
    ends = [PERIOD_S * i for i in (1, 2, 3)]
    estimates = [
        IntervalEstimate(
            index=i + 1,
            t_start=e - PERIOD_S,
            t_end=e,
            samples=250,
            sins_increment=0.0,
            gs_increment=0.0,
            roll_difference=0.0,
            sf_error=0.0,
            correction=k,
            accepted=True,
            reason='',
        )
        for i, (e, k) in enumerate(zip(ends, K, strict=True))
    ]
    return correction_schedule(t, estimates)


def test_a_corrected_lane_waits_for_k_and_is_deterministic(bench: Bench) -> None:
    late = lane(bench, '/late')
    early = lane(bench, '/early')
    bench.wait_matched()
    for k in K:  # the early lane knows every K before its first sample
        early.k_pub.publish(Float64(data=k))
    assert bench.spin_until(lambda: len(early.node.corrections) == len(K))
    send(bench, [imu_msg(k) for k in range(1, N + 1)], late, early)
    settle(bench, late)
    # (0, t1] needs no K; after t1 nothing is integrated until K1 arrives
    per_interval = round(PERIOD_S / (OUT_EVERY * DT))
    assert len(late.odom) == per_interval
    for i, k in enumerate(K, start=2):
        late.k_pub.publish(Float64(data=k))
        assert bench.spin_until(lambda i=i: len(late.odom) == min(i, 4) * per_interval)
    settle(bench, late)
    settle(bench, early)
    # (t3, t4] is integrated with K3: the lane is complete
    assert len(late.odom) == len(early.odom) == N // OUT_EVERY
    rows = list(range(1, N + 1))
    scale = corrected_schedule()
    nav = offline(rows, roll_scale=scale)
    assert_lane_is(late, rows, nav, scale)
    assert_lane_is(early, rows, nav, scale)
    # determinism: K late or early, the same odometry bit for bit
    assert [m.pose.pose for m in late.odom] == [m.pose.pose for m in early.odom]
    assert [m.data for m in late.roll] == [m.data for m in early.roll]
    assert late.node.subscribed == ('/imu/data', '/late/sf/correction')


BIAS = [2e-3, -1e-3, 5e-4]
"""The bias of intervals 1-3, rad/s (each different: one applied to the wrong interval shows)."""
ROLL_CORRECTION = [-0.02, 0.01, 0.003]
"""The roll corrections of intervals 1-3, rad."""


def test_bias_and_roll_corrections_are_applied_by_stamp(bench: Bench) -> None:
    # Two lanes: one knows every result before its first sample, the other gets them one
    # interval at a time, the three topics in a different order each time.
    params = {'use_bias': True, 'use_roll_aiding': True}
    late, early = lane(bench, '/late', **params), lane(bench, '/early', **params)
    pubs = {
        ns: [
            ln.k_pub,
            bench.publisher(Float64, f'{ns}/sf/bias', qos.RESULT),
            bench.publisher(Float64, f'{ns}/sf/roll_correction', qos.RESULT),
        ]
        for ln, ns in ((late, '/late'), (early, '/early'))
    }
    bench.wait_matched()
    results = list(zip(K, BIAS, ROLL_CORRECTION, strict=True))
    for values in results:
        for pub, v in zip(pubs['/early'], values, strict=True):
            pub.publish(Float64(data=v))
    assert bench.spin_until(lambda: len(early.node.roll_corrections) == len(K))
    send(bench, [imu_msg(k) for k in range(1, N + 1)], late, early)
    per_interval = round(PERIOD_S / (OUT_EVERY * DT))
    for i, values in enumerate(results):
        order = [(0, 1, 2), (2, 1, 0), (1, 2, 0)][i]
        for j in order[:2]:  # two of three: the lane must still wait
            pubs['/late'][j].publish(Float64(data=values[j]))
        settle(bench, late)
        assert len(late.odom) == (i + 1) * per_interval
        pubs['/late'][order[2]].publish(Float64(data=values[order[2]]))
        assert bench.spin_until(lambda i=i: len(late.odom) == min(i + 2, 4) * per_interval)
    settle(bench, late)
    settle(bench, early)
    # the model: K and bias for (t_i, t_i+1], the roll correction after the sample at t_i
    t = np.arange(N + 1, dtype=np.float64) * DT
    estimates = [
        IntervalEstimate(
            index=i + 1,
            t_start=PERIOD_S * i,
            t_end=PERIOD_S * (i + 1),
            samples=250,
            sins_increment=0.0,
            gs_increment=0.0,
            roll_difference=0.0,
            sf_error=0.0,
            correction=k,
            accepted=True,
            reason='',
            bias=b,
            roll_correction=r,
        )
        for i, (k, b, r) in enumerate(results)
    ]
    k_, b_, aids = lane_schedules(t, estimates)
    rows = list(range(1, N + 1))
    nav = integrate_lane(
        nav_state(LANE),
        np.vstack([np.zeros(3), RATE[rows] * DT]),
        np.vstack([np.zeros(3), FORCE[rows] * DT]),
        DT,
        LANE,
        k_,
        b_,
        aids,
    )
    at = [k for k in rows if k % OUT_EVERY == 0]
    for ln in (late, early):
        assert np.array_equal([m.data for m in ln.roll], nav.roll[at])
        q, _ = pose(ln.odom)
        assert np.array_equal(q, nav.quat_nb[at])
        # the twist is the rate the lane integrates: K·ω_x − bias
        w = np.array([m.twist.twist.angular.x for m in ln.odom])
        assert np.array_equal(w, k_[at] * RATE[at, 0] - b_[at])
    # the roll jumps by the correction right after t_i (and by the step's spin otherwise)
    roll = np.array([m.data for m in late.roll])
    spin = 3600.0 * DEG * OUT_EVERY * DT
    steps = np.diff(roll) - spin
    jumps = [i * per_interval - 1 for i in (1, 2, 3)]  # from the output at t_i to the next
    # 5e-4 rad: a 10 ms step drifts 3.8e-4 rad before the first K (600 ppm of 0.63 rad),
    # < 1e-4 after (K within 100 ppm, biases ≤ 2e-3 rad/s)
    assert steps[jumps] == pytest.approx(ROLL_CORRECTION, abs=5e-4)
    assert np.abs(np.delete(steps, jumps)).max() < 5e-4
    assert late.node.subscribed == (
        '/imu/data',
        '/late/sf/correction',
        '/late/sf/bias',
        '/late/sf/roll_correction',
        '/late/sf/interval_end',
    )


def test_an_aided_lane_checks_the_correctors_period(bench: Bench) -> None:
    # The integrator counts results at its correction_period_s (0.25 s here): results that
    # end at another period (a corrector at 0.1 s) stop it with an error, not a drift.
    ok = lane(bench, '/ok', use_bias=True, use_roll_aiding=True)
    ends = bench.publisher(Float64, '/ok/sf/interval_end', qos.RESULT)
    bench.wait_matched()
    for n in (1, 2, 3):
        ends.publish(Float64(data=n * PERIOD_S + 0.4 * DT))  # its own stamps: accepted
    assert bench.spin_until(lambda: len(ok.node.interval_ends) == 3)
    bad = lane(bench, '/bad', use_bias=True, use_roll_aiding=True)
    wrong = bench.publisher(Float64, '/bad/sf/interval_end', qos.RESULT)
    bench.wait_matched()
    wrong.publish(Float64(data=0.1))
    with pytest.raises(ParameterError, match='aiding_period_s'):
        bench.spin_until(lambda: len(bad.node.interval_ends) == 1)


def test_a_corrected_lane_without_k_flushes_at_the_end(bench: Bench) -> None:
    ln = lane(bench, '/paper')
    send(bench, [imu_msg(k) for k in range(1, N + 1)], ln)
    settle(bench, ln)
    assert len(ln.odom) == round(PERIOD_S / (OUT_EVERY * DT))
    ln.node.finish()
    settle(bench, ln)
    assert len(ln.odom) == N // OUT_EVERY
    # every sample after t1 lacked its K: counted, and integrated with K = 1
    assert ln.node.rejected == {'correction_overdue': N - round(PERIOD_S / DT)}
    rows = list(range(1, N + 1))
    assert_lane_is(ln, rows, offline(rows))


def test_each_run_of_overdue_intervals_is_logged(bench: Bench,
                                                 capfd: pytest.CaptureFixture[str]) -> None:
    # A corrector late with its first K and dead after its second: both are in the log (the
    # second is the one that matters), once each; /diagnostics has one WARN per overdue interval.
    ln = lane(bench, '/paper', correction_wait_s=0.1)
    diagnostics = bench.collect(DiagnosticArray, '/diagnostics', qos.RESULT)
    send(bench, [imu_msg(k) for k in range(1, 451)], ln)  # K1 overdue from 0.35 s on
    for k in K[:2]:
        ln.k_pub.publish(Float64(data=k))
    assert bench.spin_until(lambda: len(ln.node.corrections) == 2)
    send(bench, [imu_msg(k) for k in range(451, N + 1)], ln)  # K3 overdue from 0.85 s on
    settle(bench, ln)
    logged = re.findall(r'K of interval (\d) overdue .*going on with K = (\S+)',
                        capfd.readouterr().err)
    assert logged == [('1', '1.0'), ('3', repr(K[1]))]
    def overdue() -> list[str]:
        return [s.values[0].value for d in diagnostics for s in d.status
                if s.level == DiagnosticStatus.WARN and 'overdue' in s.message]

    assert bench.spin_until(lambda: len(overdue()) == 2)
    assert overdue() == ['1', '3']


def test_bad_samples_are_counted_reported_and_bridged(bench: Bench) -> None:
    raw = lane(bench, '/raw', use_correction=False)
    diagnostics = bench.collect(DiagnosticArray, '/diagnostics', qos.RESULT)
    nan = 105
    gap = [300, 301, 302]  # 4 ms between samples 299 and 303
    msgs = []
    for k in range(1, N + 1):
        if k in gap:
            continue
        msgs.append(imu_msg(k, rate=(math.nan, 0.0, 0.0)) if k == nan else imu_msg(k))
        if k == 205:
            msgs.append(imu_msg(150))  # sample 150 once more: its stamp goes backwards
    send(bench, msgs, raw)
    settle(bench, raw)
    assert bench.spin_until(lambda: len(diagnostics) == 4, timeout_s=3), (
        raw.node.rejected,
        [d.status[0].message for d in diagnostics],
    )
    assert raw.node.rejected == {'nonfinite': 1, 'stamp_backwards': 1, 'gap': 2}
    # in stamp order: a gap is said once the period is known (its first fit, 256 samples)
    diagnostics.sort(key=lambda d: stamp_ns(d.header.stamp))
    st = [d.status[0] for d in diagnostics]
    assert {s.level for s in st} == {DiagnosticStatus.WARN}
    assert {s.name for s in st} == {'/raw/sins_integrator'}
    assert [s.message for s in st] == [
        'nonfinite at 0.105000 s: sample skipped',
        'gap at 0.106000 s: 1 samples bridged',
        'stamp_backwards at 0.150000 s: sample skipped',
        'gap at 0.303000 s: 3 samples bridged',
    ]
    assert [stamp_ns(d.header.stamp) for d in diagnostics] == [
        105 * DT_NS,
        106 * DT_NS,
        150 * DT_NS,
        303 * DT_NS,
    ]
    # The lost samples are bridged on the grid (the NaN one too): a pure spin's rate is
    # constant, so the bridge gives back the 4 × 3.6° exactly and the roll is that of the
    # lane without losses to rounding; the specific force turns with the body, so the
    # bridge's chord leaves a trace in the position (stated bound: 1 µm after 1 s).
    rows = list(range(1, N + 1))
    nav = offline(rows)
    at = [k for k in rows if k % OUT_EVERY == 0]
    assert [stamp_ns(m.header.stamp) for m in raw.odom] == [k * DT_NS for k in at]
    assert np.abs(np.array([m.data for m in raw.roll]) - nav.roll[at]).max() < 1e-12
    _, p = pose(raw.odom)
    assert np.abs(p - nav.pos_n[at]).max() < 1e-6


def test_a_bad_first_sample_does_not_set_the_sample_interval(bench: Bench) -> None:
    # dt comes from the fit of the good samples' stamps, not from t0 to the first (2 ms)
    raw = lane(bench, '/raw', use_correction=False)
    # (300 samples: the period is first fitted over MIN_FIT_SAMPLES, 256)
    send(bench, [imu_msg(1, rate=(math.nan, 0.0, 0.0))] + [imu_msg(k) for k in range(2, 301)], raw)
    settle(bench, raw)
    assert raw.node.timebase.period_ns == DT_NS
    assert raw.node.rejected == {'nonfinite': 1}
    rows = list(range(2, 301))
    assert_lane_is(raw, rows, offline(rows))


@pytest.mark.parametrize(
    ('params', 'text'),
    [
        (
            {'initial_attitude': [1.0, 0.0]},
            'sins_integrator.initial_attitude: expected a list of 4 doubles, got 2: [1.0, 0.0]',
        ),
        (
            {'initial_attitude': [0.0, 0.0, 0.0, 0.0]},
            'sins_integrator.initial_attitude = [0.0, 0.0, 0.0, 0.0] is not a unit quaternion',
        ),
        (
            {'initial_velocity': [0.0, math.nan, 0.0]},
            'sins_integrator.initial_velocity = [0.0, nan, 0.0] holds a value that is not finite',
        ),
        ({'initial_roll': math.inf}, 'sins_integrator.initial_roll must be a finite number'),
        (
            {'correction_period_s': 0.0},
            'sins_integrator.correction_period_s must be in [0.01, 3600] s, got 0.0',
        ),
        (
            {'output_rate_hz': 0.5},
            'sins_integrator.output_rate_hz must be in [1, 1000] Hz, got 0.5',
        ),
        ({'use_correction': 1}, 'sins_integrator.use_correction: expected a bool, got 1'),
        ({'gravity_model': 'flat'}, "sins_integrator.gravity_model = 'flat' is not allowed"),
    ],
)
def test_bad_parameters_are_rejected_by_name(
    bench: Bench, params: dict[str, Any], text: str
) -> None:
    with pytest.raises(ParameterError) as err:
        bench.add(SinsIntegrator, namespace='/raw', **params)
    assert text in str(err.value)


def test_results_forget_what_no_later_sample_needs() -> None:
    """Indexed as every value received; the forgotten ones go at once, the last one stays."""
    values = Results()
    for k in range(3 * FORGET_AT):
        values.append(float(k))
    values.forget(FORGET_AT - 1)  # too few to be worth a deletion yet
    assert values[0] == 0.0
    values.forget(2 * FORGET_AT)
    assert len(values) == 3 * FORGET_AT
    assert values[2 * FORGET_AT] == 2 * FORGET_AT
    assert values[-1] == 3 * FORGET_AT - 1
    with pytest.raises(IndexError, match='forgotten'):
        values[2 * FORGET_AT - 1]
    values.forget(10**9)
    assert len(values) == 3 * FORGET_AT
    assert values[-1] == 3 * FORGET_AT - 1
