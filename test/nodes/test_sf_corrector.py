"""sf_corrector alone: synthetic IMU and ideal-gimbal streams in, K per interval out."""

from __future__ import annotations

import math
import subprocess
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.estimation.estimators import paper_estimates
from rollsf_ros.estimation.filter_config import RollFilterConfig
from rollsf_ros.estimation.filters import kalman_estimates
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.nodes import sf_corrector
from rollsf_ros.nodes.base import stamp_ns
from rollsf_ros.nodes.sf_corrector import SfCorrector
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.topics import INTERVAL_DIAGNOSTICS, KALMAN_DIAGNOSTICS, diagnostic_values

if TYPE_CHECKING:
    from collections.abc import Callable

    from conftest import Bench

DT_NS = 1_000_000  # 1 kHz
LANE = '/paper'
STREAMS = ['/imu/data', '/gimbal/joint_states', '/gimbal/imu']


@dataclass
class Samples:
    """Synthetic sensor samples k = 0..N: the node's three input streams, as arrays.

    The body rolls by θ(t) = ω0·t + A·(1 − cos Ωt); the IMU roll gyro reads the interval
    average (1 + Δ1)·Δθ/dt (none at t0); the ideal GS: encoder = −θ(t), residual rate 0.
    """

    stamps_ns: list[int]
    rate: list[float]  # IMU roll gyro, rad/s (row 0 unused: no interval ends at t0)
    encoder: list[float]
    residual: list[float]
    imu: list[bool] = field(default_factory=list)  # whether the IMU sample is sent
    gimbal: list[bool] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.imu = self.imu or [k > 0 for k in range(len(self.stamps_ns))]
        self.gimbal = self.gimbal or [True] * len(self.stamps_ns)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """What the estimator sees: stamps, roll rate (0 at t0), residual, encoder."""
        t = np.array(self.stamps_ns) * 1e-9
        rate = np.array([r if i else 0.0 for r, i in zip(self.rate, self.imu, strict=True)])
        return t, rate, np.array(self.residual), np.array(self.encoder)


def synthetic(
    duration_s: float,
    sf_ppm: Callable[[float], float],
    spin_dps: float = 3600.0,
    wobble_rad: float = 5.0,
    wobble_hz: float = 0.2,
) -> Samples:
    n = round(duration_s * 1e9 / DT_NS)
    ns = np.arange(n + 1) * DT_NS
    t = ns * 1e-9
    omega0, big_omega = spin_dps * DEG, 2.0 * math.pi * wobble_hz
    theta = omega0 * t + wobble_rad * (1.0 - np.cos(big_omega * t))
    average = np.concatenate(([0.0], np.diff(theta) / (DT_NS * 1e-9)))
    scale = 1.0 + np.array([sf_ppm(tk) for tk in t]) * PPM
    return Samples(
        stamps_ns=ns.tolist(),
        rate=(scale * average).tolist(),
        encoder=(-theta).tolist(),
        residual=[0.0] * (n + 1),
    )


def stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def messages(s: Samples, k: int) -> dict[str, Any]:
    imu = Imu()
    imu.header.stamp = stamp(s.stamps_ns[k])
    imu.header.frame_id = 'base_link'
    imu.orientation_covariance[0] = -1.0
    imu.angular_velocity.x = s.rate[k]
    imu.linear_acceleration.z = 9.81
    joint = JointState(name=['platform_roll'], position=[s.encoder[k]])
    joint.header.stamp = stamp(s.stamps_ns[k])
    gimbal_imu = Imu()
    gimbal_imu.header.stamp = stamp(s.stamps_ns[k])
    gimbal_imu.header.frame_id = 'gimbal_platform'
    gimbal_imu.orientation_covariance[0] = -1.0
    gimbal_imu.angular_velocity.x = s.residual[k]
    return {'/imu/data': imu, '/gimbal/joint_states': joint, '/gimbal/imu': gimbal_imu}


@dataclass
class Outputs:
    node: SfCorrector
    k: list[Float64]
    error: list[Float64]
    diagnostics: list[DiagnosticArray]


def run(bench: Bench, s: Samples, order: str = 'interleaved', **params: Any) -> Outputs:
    """Feed the samples to an sf_corrector in /paper and collect its results.

    order: 'interleaved' (per sample: IMU, encoder, residual), 'gimbal_first' (the whole
    gimbal streams, then the IMU) or 'imu_first'.
    """
    node: SfCorrector = bench.add(
        SfCorrector, namespace=LANE, **{'period_s': 5.0, 'use_sim_time': True, **params}
    )
    pubs = {
        t: bench.publisher(JointState if 'joint' in t else Imu, t, qos.SENSOR_STREAM)
        for t in STREAMS
    }
    out = Outputs(
        node=node,
        k=bench.collect(Float64, f'{LANE}/sf/correction', qos.RESULT),
        error=bench.collect(Float64, f'{LANE}/sf/error', qos.RESULT),
        diagnostics=bench.collect(DiagnosticArray, '/diagnostics', qos.RESULT),
    )
    bench.wait_matched()
    imu_sends, gimbal_sends = [], []
    both = []
    for k in range(len(s.stamps_ns)):
        msgs = messages(s, k)
        one = [
            (pubs[t], msgs[t]) for t in STREAMS if (s.imu[k] if t == '/imu/data' else s.gimbal[k])
        ]
        both.extend(one)
        imu_sends.extend(x for x in one if x[0] is pubs['/imu/data'])
        gimbal_sends.extend(x for x in one if x[0] is not pubs['/imu/data'])
    sends = {
        'interleaved': both,
        'gimbal_first': gimbal_sends + imu_sends,
        'imu_first': imu_sends + gimbal_sends,
    }[order]
    bench.feed([lambda p=p, m=m: p.publish(m) for p, m in sends], node, STREAMS, chunk=500)
    node.finish()
    n = node.intervals
    assert bench.spin_until(lambda: len(out.k) == len(out.error) == len(out.diagnostics) == n)
    return out


def status(out: Outputs) -> list[DiagnosticStatus]:
    return [d.status[0] for d in out.diagnostics]


def offline(s: Samples, period_s: float) -> list[Any]:
    t, rate, residual, encoder = s.arrays()
    return paper_estimates(
        t,
        rate,
        residual,
        encoder,
        period_s,
        'paper',
        dt=t[1] - t[0],
        residual_rate_limit=300.0 * DEG,
    )


def test_k_per_interval_is_the_paper_estimate(bench: Bench) -> None:
    s = synthetic(12.0, lambda t: 600.0)
    out = run(bench, s)
    expected = offline(s, 5.0)
    assert len(expected) == 2  # 12 s at Δt = 5 s: two complete intervals
    assert len(out.k) == len(out.error) == len(out.diagnostics) == 2
    # the node is the model: same K and Δ1 (1e-12: the same sums, rounding aside)
    assert [m.data for m in out.k] == pytest.approx(
        [e.correction for e in expected], abs=1e-12, rel=0
    )
    assert [m.data for m in out.error] == pytest.approx(
        [e.sf_error for e in expected], abs=1e-12, rel=0
    )
    # and the physics: with an ideal GS, K = G/B = 1/(1 + Δ1) exactly (1e-10: double
    # rounding of 5000-sample sums of 0.06 rad increments)
    assert [m.data for m in out.k] == pytest.approx(
        [1.0 / (1.0 + 600.0 * PPM)] * 2, abs=1e-10, rel=0
    )
    assert [m.data for m in out.error] == pytest.approx(
        [600.0 * PPM / (1.0 + 600.0 * PPM)] * 2, abs=1e-10, rel=0
    )
    for i, st in enumerate(status(out), start=1):
        assert st.level == DiagnosticStatus.OK
        assert st.name == f'{LANE}/sf_corrector'
        assert st.message == f'interval {i} accepted'
        values = {v.key: v.value for v in st.values}
        assert values['interval'] == str(i)
        assert float(values['t_end']) == pytest.approx(5.0 * i, abs=1e-9)
    assert [stamp_ns(d.header.stamp) for d in out.diagnostics] == [5_000_000_000, 10_000_000_000]
    assert out.node.received == {
        '/imu/data': 12_000,
        '/gimbal/joint_states': 12_001,
        '/gimbal/imu': 12_001,
    }
    assert not out.node.rejected


def test_the_node_keeps_only_the_latest_estimates(bench: Bench,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """Its memory does not grow with the flight: the intervals are counted, not all kept."""
    monkeypatch.setattr(sf_corrector, 'ESTIMATES_KEPT', 2)
    s = synthetic(3.0, lambda t: 600.0)
    out = run(bench, s, period_s=0.5)
    assert out.node.intervals == len(out.k) == 6
    assert [e.index for e in out.node.estimates] == [5, 6]


ORDER_S = synthetic(3.0, lambda t: 600.0 + 200.0 * t)  # a drifting SF: K differs per interval


@pytest.mark.parametrize('order', ['gimbal_first', 'imu_first'])
def test_k_depends_on_stamps_not_on_arrival_order(bench: Bench, order: str) -> None:
    expected = offline(ORDER_S, 1.0)
    assert len(expected) == 3
    out = run(bench, ORDER_S, order=order, period_s=1.0)
    assert [m.data for m in out.k] == [e.correction for e in expected]
    assert len({m.data for m in out.k}) == 3


def test_k_is_bit_identical_for_interleaved_streams(bench: Bench) -> None:
    expected = offline(ORDER_S, 1.0)
    out = run(bench, ORDER_S, period_s=1.0)
    assert [m.data for m in out.k] == [e.correction for e in expected]


def faulty(fault: str) -> Samples:
    """Three 1 s intervals at 4320 °/s (12 turns each, above the 10-turn minimum); the SF
    error is 600, 900, 1200 ppm in intervals 1, 2, 3; the fault is in interval 2."""
    s = synthetic(
        3.0,
        lambda t: 600.0 + 300.0 * min(math.floor(t - 1e-9), 2),
        spin_dps=4320.0,
        wobble_rad=1.0,
        wobble_hz=0.5,
    )
    k = 1500  # t = 1.5 s, inside interval 2
    if fault == 'nonfinite':
        s.rate[k] = math.nan
    elif fault == 'gimbal_saturation':
        s.residual[k] = 300.0 * DEG  # at the range of the GYPRO4300: saturated
    elif fault == 'gap':
        for j in range(k, k + 3):  # 3 samples lost on every stream: a 4 ms stamp step
            s.imu[j] = s.gimbal[j] = False
    elif fault == 'stamp_backwards':  # sample k - 3 sent again after sample k
        for name in ('stamps_ns', 'rate', 'encoder', 'residual', 'imu', 'gimbal'):
            column = getattr(s, name)
            column.insert(k + 1, column[k - 3])
    return s


def test_a_saturated_interval_is_rejected_and_k_held(bench: Bench) -> None:
    fault = 'gimbal_saturation'
    s = faulty(fault)
    out = run(bench, s, period_s=1.0)
    k_good = [1.0 / (1.0 + 600.0 * PPM), 1.0 / (1.0 + 1200.0 * PPM)]
    # the n-th K is the n-th interval's: interval 2 holds interval 1's K
    assert [m.data for m in out.k] == pytest.approx(
        [k_good[0], k_good[0], k_good[1]], abs=1e-9, rel=0
    )
    assert [e.index for e in out.node.estimates] == [1, 2, 3]
    levels = [st.level for st in status(out)]
    assert levels == [DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.OK]
    warn = status(out)[1]
    assert warn.message == f'interval 2 rejected: {fault}; K held'
    assert {v.key: v.value for v in warn.values}['reason'] == fault
    # the same as the model on the same sample sequence
    expected = offline(s, 1.0)
    assert [m.data for m in out.k] == pytest.approx(
        [e.correction for e in expected], abs=1e-12, rel=0
    )
    assert [e.reason for e in expected] == ['', fault, '']


@pytest.mark.parametrize('fault', ['nonfinite', 'stamp_backwards', 'gap'])
def test_lost_repeated_and_nonfinite_samples_are_bridged_not_rejected(
    bench: Bench, fault: str
) -> None:
    # A NaN roll rate, a sample sent twice, 3 samples lost on every stream: what is missing
    # (≤ 3 ms, far under max_gap_s) is bridged, so interval 2 keeps its estimate. The
    # spin wobbles (4320 ± 180 °/s), so the bridge is not exact: its SF error, from the
    # rate's curvature over 3 ms and the SINS-guided encoder reading, stays below 1e-8.
    s = faulty(fault)
    out = run(bench, s, period_s=1.0)
    k_true = [1.0 / (1.0 + ppm * PPM) for ppm in (600.0, 900.0, 1200.0)]
    assert [m.data for m in out.k] == pytest.approx(k_true, abs=1e-8, rel=0)
    assert [st.level for st in status(out)] == [DiagnosticStatus.OK] * 3
    counted = {'nonfinite': 'nonfinite', 'stamp_backwards': None, 'gap': 'imu_bridged'}[fault]
    if counted:
        assert out.node.rejected[counted] >= 1
    assert out.node.aligner.counters.missing == 0


def test_a_gap_longer_than_a_period_keeps_k_in_step(bench: Bench) -> None:
    # 2.3 s lost on every stream (t = 1.2 … 3.5 s): interval 3, (2, 3] s, has no sample at
    # all. The n-th K must still be the n-th interval's: an integrator counts them
    # (Float64 has no stamp), so a skipped interval would shift every later K.
    s = synthetic(5.0, lambda t: 600.0, spin_dps=4320.0, wobble_rad=1.0)
    for j in range(1200, 3500):
        s.imu[j] = s.gimbal[j] = False
    out = run(bench, s, period_s=1.0)
    assert [e.index for e in out.node.estimates] == [1, 2, 3, 4, 5]
    assert len(out.k) == 5
    levels = [st.level for st in status(out)]
    assert levels == [DiagnosticStatus.OK] + [DiagnosticStatus.WARN] * 3 + [DiagnosticStatus.OK]
    assert [m.data for m in out.k] == pytest.approx(
        [1.0 / (1.0 + 600.0 * PPM)] * 5, abs=1e-9, rel=0
    )


def test_kalman_lane_bridges_lost_gimbal_readings(bench: Bench) -> None:
    # Interval 2 of 3 loses 3 gimbal readings while its IMU samples arrive: the lane still
    # integrates them, and the GS reference at those stamps is bridged (SINS-guided
    # encoder, interpolated platform angle), so the interval keeps its roll correction.
    s = synthetic(3.0, lambda t: 600.0, spin_dps=4320.0, wobble_rad=1.0, wobble_hz=0.5)
    for j in range(1500, 1503):
        s.gimbal[j] = False
    bias = bench.collect(Float64, f'{LANE}/sf/bias', qos.RESULT)
    roll = bench.collect(Float64, f'{LANE}/sf/roll_correction', qos.RESULT)
    # an aided lane publishes at aiding_period_s: here the paper's 1 s, for 3 intervals
    out = run(bench, s, period_s=1.0, aiding_period_s=1.0, method='kalman_aided')
    assert bench.spin_until(lambda: len(bias) == len(roll) == 3)
    assert [e.accepted for e in out.node.estimates] == [True, True, True]
    assert all(m.data != 0.0 for m in roll)
    # the same filter on the complete record: the bridge costs < 2e-9 of K, < 1 µrad of roll
    t, rate, residual, encoder = s.arrays()
    config = RollFilterConfig(period_s=1.0, aid_roll=True, time_offset_sigma_s=1e-4,
                              max_roll_step_deg=0.05)
    expected = kalman_estimates(t, rate, residual, encoder, config, dt=1e-3)
    assert [m.data for m in out.k] == pytest.approx([e.correction for e in expected],
                                                     abs=2e-9, rel=0)
    assert [m.data for m in roll] == pytest.approx([e.roll_correction for e in expected],
                                                   abs=1e-6, rel=0)
    assert out.node.aligner.counters.missing == 0
    values = {v.key: v.value for v in status(out)[2].values}
    # every key of the contract, in its plain-text format, typed back by the report's reader
    assert set(values) == {*INTERVAL_DIAGNOSTICS, *KALMAN_DIAGNOSTICS}
    assert values['separable'] in ('true', 'false')
    assert values['time_offset_observed'] in ('true', 'false')
    assert values['nis_inflation'] == '1.0'  # consistent: nothing inflated
    typed = diagnostic_values(values.items())
    assert typed['interval'] == 3
    assert typed['accepted'] is True
    assert typed['reason'] == ''
    assert typed['effective_sf_sigma'] > 0.0
    assert typed['roll_correction'] == roll[2].data  # floats read back exactly


def test_an_inconsistent_kalman_lane_says_so_on_diagnostics(bench: Bench) -> None:
    # An encoder noisier than the filter assumes (1 mrad of white noise against its count's
    # 0.18 mrad): the NIS is above the gate, the filter inflates its measurement noise,
    # and /diagnostics says so (WARN, the factor as a key-value).
    s = synthetic(2.0, lambda t: 600.0, spin_dps=4320.0, wobble_rad=1.0, wobble_hz=0.5)
    noise = np.random.default_rng(3).normal(0.0, 1e-3, len(s.encoder))
    s.encoder = (np.asarray(s.encoder) + noise).tolist()
    out = run(bench, s, period_s=1.0, method='kalman')  # 1 s intervals (no aiding period)
    st = status(out)
    assert len(st) == 2
    first = {v.key: v.value for v in st[0].values}
    nis = float(first['nis'])
    assert nis > 1.5
    assert float(first['nis_inflation']) == pytest.approx(min(nis, 100.0))
    assert all(x.level == DiagnosticStatus.WARN for x in st)
    assert 'filter inconsistent' in st[0].message
    assert 'measurement noise inflated' in st[0].message


@pytest.mark.parametrize(
    ('params', 'text'),
    [
        (
            {'period_s': 0.0},
            'sf_corrector.period_s must be in [0.01, 3600] s, got 0.0',
        ),
        (
            {'period_s': math.nan},
            'sf_corrector.period_s must be a finite number in [0.01, 3600] s, got nan',
        ),
        (
            {'period_s': 5},
            'sf_corrector.period_s: expected a double, got the integer 5 (write 5.0)',
        ),
        (
            {'method': 'ekf'},
            "sf_corrector.method = 'ekf' is not allowed; allowed: one of "
            "'paper', 'paper_exact', 'kalman', 'kalman_aided'",
        ),
        (
            {'gimbal_gyro_range_dps': -300.0},
            'sf_corrector.gimbal_gyro_range_dps must be in [1, 100000] °/s, got -300.0',
        ),
    ],
)
def test_bad_parameters_are_rejected_by_name(
    bench: Bench, params: dict[str, Any], text: str
) -> None:
    with pytest.raises(ParameterError) as err:
        bench.add(SfCorrector, namespace=LANE, **params)
    assert text in str(err.value)


WARM_UP_CHECK = '''
import sys
from rollsf_ros.estimation.estimators import _interval_kernel
from rollsf_ros.estimation.filter_kernel import filter_samples
from rollsf_ros.run_config import load_config
from rollsf_ros.flight.lane import load_estimator_kernels
from rollsf_ros.flight.offline import simulate_offline

config = load_config(sets=['imu_simulator.duration_s=1.0',
                           'rollsf.lanes=[paper, kalman_aided]'])
def loaded():
    return len(_interval_kernel.signatures), len(filter_samples.signatures)
print(*loaded())
for lane in config.lanes:
    load_estimator_kernels(config.corrector(lane))
print(*loaded())
simulate_offline(config)
print(*loaded())
'''


def test_the_estimator_kernels_are_loaded_before_the_flight() -> None:
    # A fresh process: the corrector's warm-up loads both kernels with the types the
    # flight's estimator calls them with, so the flight's first interval loads nothing.
    out = subprocess.run([sys.executable, '-c', WARM_UP_CHECK], capture_output=True,
                         text=True, check=True, timeout=120).stdout.split('\n')
    assert out[:3] == ['0 0', '1 1', '1 1'], out
