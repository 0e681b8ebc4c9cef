"""The Kalman lanes in the whole graph, in one process: the issue's targets from the bag alone.

Two shortened flights: the default scenario (3600 °/s, 600 ppm, ideal gimbal) and a
non-ideal gimbal under g-load (`config/high_g.yaml` shortened to 20 s: a ballistic arc that
weaves at 50 g from 8 s to 13 s; bearing friction 2× nominal growing 1 %/g, so that the
residual rate peaks at ≈390 °/s, ≈10 % of the spin, and the ±300 °/s MEMS saturates at
each load peak). Each check reads the recorded bag (`build_report`), as a user of the bag
would, and the lanes' numbers are also the offline chain's, bit for bit.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from rollsf_ros.bag import read_bag
from rollsf_ros.estimation.clock import measure_clock
from rollsf_ros.estimation.filter_estimate import FilterEstimate
from rollsf_ros.flight.offline import sensor_streams, simulate_offline
from rollsf_ros.flight.vehicle import simulate_vehicle
from rollsf_ros.graph import flight_nodes
from rollsf_ros.models.units import PPM
from rollsf_ros.montecarlo.metrics import sf_residual
from rollsf_ros.report import build_report
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph

if TYPE_CHECKING:
    from rollsf_ros.report import Report
    from rollsf_ros.run_config import RunConfig

LANES = '[raw, paper, kalman_aided]'
HIGH_G = Path(__file__).resolve().parents[1] / 'config' / 'high_g.yaml'
REAL_TIMING = Path(__file__).resolve().parents[1] / 'config' / 'real_timing.yaml'
TIMING = [  # config/real_timing.yaml in 12 s: the bursts moved inside the flight
    'imu_simulator.duration_s=12.0',
    'imu_simulator.burst_start_s=7.0',
    'gimbal_simulator.burst_start_s=4.0',
]
SYNCHRONOUS = [  # the same flight on one clock: every stream on the IMU's samples, no loss
    *TIMING,
    'imu_simulator.drop_fraction=0.0',
    'imu_simulator.burst_duration_s=0.0',
    'gimbal_simulator.encoder_rate_hz=0.0',
    'gimbal_simulator.gyro_rate_hz=0.0',
    'gimbal_simulator.stamp_latency_s=0.0',
    'gimbal_simulator.stamp_jitter_s=0.0',
    'gimbal_simulator.drop_fraction=0.0',
    'gimbal_simulator.burst_duration_s=0.0',
    'sf_corrector.gimbal_time_offset_s=0.0',
]
FREE_CLOCKS = Path(__file__).resolve().parents[1] / 'config' / 'free_clocks.yaml'
FREE = [  # config/free_clocks.yaml in 12 s: the bursts and the gimbal link's stall inside it
    *TIMING,
    'gimbal_simulator.stall_start_s=5.0',
]
NOMINAL = ['imu_simulator.duration_s=15.0', f'rollsf.lanes={LANES}']
FRICTION = [
    'imu_simulator.duration_s=20.0',
    'imu_simulator.maneuver_start_s=8.0',
    'imu_simulator.maneuver_duration_s=5.0',
    f'rollsf.lanes={LANES}',
]


def fly(tmp: Path, sets: list[str], path: Path | None = None
        ) -> tuple[RunConfig, Path, Report]:
    config = load_config(path, sets=sets)
    out = tmp / 'bag'
    run = spin_graph(flight_nodes(config, out))
    assert not run.interrupted
    return config, out, build_report(out, published=run.published)


@pytest.fixture(scope='module')
def nominal(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunConfig, Path, Report]:
    return fly(tmp_path_factory.mktemp('nominal'), NOMINAL)


@pytest.fixture(scope='module')
def timing(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunConfig, Path, Report]:
    return fly(tmp_path_factory.mktemp('timing'), TIMING, REAL_TIMING)


@pytest.fixture(scope='module')
def free(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunConfig, Path, Report]:
    return fly(tmp_path_factory.mktemp('free'), FREE, FREE_CLOCKS)


@pytest.fixture(scope='module')
def friction(tmp_path_factory: pytest.TempPathFactory) -> tuple[RunConfig, Path, Report]:
    return fly(tmp_path_factory.mktemp('friction'), FRICTION, HIGH_G)


def test_best_lane_meets_the_targets_in_the_default_scenario(
    nominal: tuple[RunConfig, Path, Report],
) -> None:
    _, _, report = nominal
    assert report.lost_messages == 0
    best, raw, paper = (report.lanes[n] for n in ('kalman_aided', 'raw', 'paper'))
    # the targets: roll ≤ 0.5° after the first correction, rate error ≤ 10 ppm
    assert best.max_roll_error_after_first_deg <= 0.5
    assert abs(best.rate_error_ppm) <= 10.0
    # the raw lane's is the 600 ppm SF error (plus the bias over the spin)
    assert raw.rate_error_ppm == pytest.approx(600.0, abs=20.0)
    # the paper's lane keeps the first interval's roll error (≈ 10.8°), the aided lane not
    assert abs(paper.final_roll_error_deg) > 10.0
    assert abs(best.final_roll_error_deg) < 0.05 * abs(paper.final_roll_error_deg)
    # constant spin: the report says the split of SF and bias is not observable
    assert best.estimate.separable is False
    assert 'not separately observable' in best.estimate.statement


def test_bias_and_roll_corrections_are_on_the_wire(
    nominal: tuple[RunConfig, Path, Report],
) -> None:
    _, out, _ = nominal
    data = read_bag(out)
    # the aided lane corrects every aiding_period_s (0.1 s), the paper lane every 5 s
    n = 150  # 15 s / 0.1 s
    for topic in ('correction', 'error', 'bias', 'roll_correction', 'interval_end'):
        assert len(data[f'/kalman_aided/sf/{topic}']) == n, topic
    assert len(data['/paper/sf/correction']) == 3
    assert '/paper/sf/bias' not in data
    assert '/paper/sf/roll_correction' not in data
    # each result's stamp: the n-th interval ends at n × 0.1 s after the first IMU sample
    ends = data['/kalman_aided/sf/interval_end']['data']
    assert np.allclose(ends, 0.1 * np.arange(1, n + 1), atol=1e-9)
    # anyone can recompute the lane's roll rate: its twist is K·ω_x − bias, the K and bias
    # of interval j on the samples of interval j + 1 (t0 + j·0.1 s, t0 + (j + 1)·0.1 s]
    k = data['/kalman_aided/sf/correction']['data']
    bias = data['/kalman_aided/sf/bias']['data']
    odom = data['/kalman_aided/sins/odom']
    imu = data['/imu/data']
    t = odom['stamp_ns']
    i = np.searchsorted(imu['stamp_ns'], t)
    due = -(-t // 100_000_000) - 1  # results due before the sample
    later = due >= 1
    expected = k[due[later] - 1] * imu['angular_velocity'][i[later], 0] - bias[due[later] - 1]
    assert np.array_equal(odom['angular_velocity'][later, 0], expected)


@pytest.mark.parametrize('flight', ['nominal', 'friction', 'timing', 'free'])
def test_graph_equals_the_offline_chain(flight: str, request: pytest.FixtureRequest) -> None:
    config, out, _ = request.getfixturevalue(flight)
    data = read_bag(out)
    offline = simulate_offline(config)
    dt_ns = round(1e9 / config.nodes['imu_simulator']['rate_hz'])
    for name, lane in offline.lanes.items():
        recorded = data[f'/{name}/sins/roll']['data']
        index = data[f'/{name}/sins/odom']['stamp_ns'] // dt_ns
        assert np.array_equal(recorded, lane.navigation.roll[index]), name
        if name != 'raw':
            assert np.array_equal(
                data[f'/{name}/sf/correction']['data'], [e.correction for e in lane.estimates]
            ), name


def test_non_ideal_gimbal_rejections_are_reported_and_drift_is_removed(
    friction: tuple[RunConfig, Path, Report],
) -> None:
    _, out, report = friction
    assert report.lost_messages == 0
    # the bearings carried 50 g and the platform lagged past the MEMS range at the peaks
    force = read_bag(out)['/truth/imu']['linear_acceleration']
    assert np.hypot(force[:, 1], force[:, 2]).max() > 49.0 * 9.80665
    assert report.saturation['samples'] > 500
    assert report.saturation['max_abs_rate_dps'] >= 300.0
    best = report.lanes['kalman_aided']
    # the weave (8–13 s): its 0.1 s intervals with a saturated sample are rejected, and the
    # report says why; every interval outside it is accepted
    rejected = [iv for iv in best.intervals if not iv.accepted]
    assert len(rejected) > 10
    assert all(iv.reason == 'gimbal_saturation' for iv in rejected)
    assert all(8.0 <= iv.t_end_s <= 13.5 for iv in rejected)
    assert all(iv.filter['skipped'] > 0 for iv in rejected)
    assert any(
        r['node'] == '/kalman_aided/sf_corrector' and 'gimbal_saturation' in r['message']
        for r in report.rejections
    )
    # the target for this gimbal: ≥ 95 % of the raw lane's roll drift removed
    # (measured 99.7 %); the nominal targets hold too from the first correction on
    assert best.drift_removed_pct >= 95.0
    assert best.max_roll_error_after_first_deg <= 0.5
    assert abs(best.rate_error_ppm) <= 10.0


def test_real_timing_meets_the_synchronous_flights_figures(
    timing: tuple[RunConfig, Path, Report],
) -> None:
    # Separate electronics: encoder 2 kHz and platform gyro 500 Hz stamped 310 µs late with
    # 20 µs jitter (the corrector's calibration 50 µs off), 0.1 % lost on every stream and
    # a 50 ms burst on each side. Against the same flight recorded synchronously (the
    # offline chain, which the graph equals bit for bit):
    config, out, report = timing
    assert report.lost_messages == 0
    data = read_bag(out)
    assert len(data['/gimbal/joint_states']) > 1.9 * len(data['/imu/data'])
    sync = simulate_offline(load_config(REAL_TIMING, sets=SYNCHRONOUS))
    real = simulate_offline(config)
    truth = real.vehicle.truth.roll
    # the raw lane: every gap bridged, its roll error within 1 % of the synchronous one
    raw_real = real.lanes['raw'].navigation.roll[-1] - truth[-1]
    raw_sync = sync.lanes['raw'].navigation.roll[-1] - truth[-1]
    assert abs(raw_real - raw_sync) < 0.01 * abs(raw_sync)
    # the paper lane's K per interval within 10 ppm of the synchronous flight's
    k_real = [e.correction for e in real.lanes['paper'].estimates]
    k_sync = [e.correction for e in sync.lanes['paper'].estimates]
    assert len(k_real) == len(k_sync) == 2
    assert all(e.accepted for e in real.lanes['paper'].estimates)
    assert np.max(np.abs(np.subtract(k_real, k_sync))) < 10e-6
    # the best lane: the targets of the synchronous scenario
    best = report.lanes['kalman_aided']
    assert best.max_roll_error_after_first_deg <= 0.5
    assert abs(best.rate_error_ppm) <= 10.0
    # at constant spin the 50 µs left of the offset is not observable: said, prior kept;
    # the drift/SF confound is said too
    last = real.lanes['kalman_aided'].estimates[-1]
    assert not last.time_offset_observed
    said = best.estimate.timing_statement
    assert 'time offset not observable' in said
    assert 'would read as an SF error of r' in said


def test_over_a_link_every_message_is_logged_at_its_receive_time(
        free: tuple[RunConfig, Path, Report]) -> None:
    # host_link delivers each board message at its modelled receive time, /clock stepped to
    # it: the recorder's log time is that receive time to the ns, never before the send
    config, out, report = free
    data = read_bag(out)
    _, streams = sensor_streams(config, simulate_vehicle(config.imu_simulator))
    gimbal = config.nodes['gimbal_simulator']
    for topic, stamp, receive in (
            ('/imu/data', streams.imu_ns, streams.imu_receive_ns),
            ('/gimbal/joint_states', streams.encoder_ns, streams.encoder_receive_ns),
            ('/gimbal/imu', streams.gyro_ns, streams.gyro_receive_ns)):
        assert np.array_equal(data[topic]['stamp_ns'], stamp), topic
        assert np.array_equal(data[topic].log_time_ns, receive), topic
        # the report's clock of each stream is the estimator's on those pairs, and the
        # gimbal's is the +20 ppm flown, within 3σ of its stated 1σ
        fit = measure_clock(stamp, receive).fit
        got = report.streams[topic]
        assert got['clock_rate_ppm'] == fit.rate_ppm, topic
        flown = gimbal['clock_drift_ppm'] if topic != '/imu/data' else 0.0
        assert abs(got['clock_rate_ppm'] - flown) < 3.0 * got['clock_rate_sigma_ppm'], topic
    stalled = (streams.encoder_ns > 5.0e9) & (streams.encoder_ns < 5.03e9)
    assert (streams.encoder_receive_ns[stalled] >= 5.03e9).all()  # the stall held them


def test_a_free_running_gimbal_clock_is_no_longer_an_sf_error() -> None:
    # The offline chain (the graph's, bit for bit: test_graph_equals_the_offline_chain): the
    # aided lane with its gimbal clock measured through the receive times leaves the roll-
    # rate error of the same flight without drift; assumed shared, it leaves the drift.
    def lane(*sets: str) -> tuple[float, float, FilterEstimate]:
        run = simulate_offline(load_config(FREE_CLOCKS, [*FREE, *sets]))
        aided = run.lanes['kalman_aided']
        last = aided.estimates[-1]
        assert isinstance(last, FilterEstimate)
        return sf_residual(run, aided, 1.0) / PPM, last.clock_drift / PPM, last

    measured, drift, last = lane()
    clean, _, _ = lane('gimbal_simulator.clock_drift_ppm=0.0')
    shared, _, _ = lane('/kalman_aided/sf_corrector.gimbal_clock=shared',
                        '/kalman_aided/sf_corrector.gimbal_clock_drift_sigma_ppm=0.0')
    assert abs(drift - 20.0) < 3.0 * last.clock_drift_sigma / PPM  # the +20 ppm flown
    assert last.clock_drift_sigma / PPM < 1.0
    assert abs(measured - clean) < 1.0  # ppm: as if the clocks were one
    assert abs(shared - clean + 20.0) < 2.0  # the drift, read as an SF error
