"""The whole graph in one process: a short flight, every lane, recorded, read back twice."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from rosbags.highlevel import AnyReader

from rollsf_ros.bag import read_bag
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.graph import flight_nodes
from rollsf_ros.models.units import PPM
from rollsf_ros.report import build_report
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph
from rollsf_ros.topics import run_topics

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.runner import GraphRun

DURATION_S = 12.0
LANES = ('raw', 'paper', 'kalman_aided')  # the default lanes (config/flight.yaml)
SF_PPM = 600.0


@pytest.fixture(scope='module')
def flight(tmp_path_factory: pytest.TempPathFactory) -> tuple[GraphRun, Path]:
    out = tmp_path_factory.mktemp('run') / 'bag'
    config = load_config(sets=[f'imu_simulator.duration_s={DURATION_S}'])
    run = spin_graph(flight_nodes(config, out))
    return run, out


def test_nothing_is_lost(flight: tuple[GraphRun, Path]) -> None:
    run, _ = flight
    assert not run.interrupted
    samples = round(DURATION_S * 1000)
    assert run.published['/imu/data'] == samples
    assert run.published['/truth/imu'] == samples + 1
    assert run.published['/gimbal/joint_states'] == samples + 1
    assert run.published['/paper/sf/correction'] == round(DURATION_S / 5.0)
    # every subscription received everything published on its topic
    for (node, topic), count in run.received.items():
        assert count == run.published[topic], (node, topic)
    recorded = {t: n for (node, t), n in run.received.items() if node == '/recorder'}
    assert set(recorded) == set(run_topics(LANES))


def test_paper_lane_beats_raw_and_k_is_within_budget(flight: tuple[GraphRun, Path]) -> None:
    run, out = flight
    report = build_report(out, published=run.published)
    raw, paper = report.lanes['raw'], report.lanes['paper']
    assert report.lost_messages == 0
    # raw lane drifts as Δ1·ω·t (eq. 4): 600 ppm · 3600 °/s · 12 s = 25.9°
    assert raw.final_roll_error_deg == pytest.approx(SF_PPM * PPM * 3600.0 * DURATION_S, rel=0.05)
    assert abs(paper.final_roll_error_deg) < 0.6 * abs(raw.final_roll_error_deg)
    # K within the corrected error budget (eq. 7, ≈43 ppm at 3600 °/s) of 1/(1 + Δ1)
    target = 1.0 / (1.0 + report.true_sf_error_ppm * PPM)
    assert abs(paper.final_correction - target) < 43e-6
    assert abs(paper.residual_sf_error_ppm) < 43.0


def test_bag_reads_back_with_two_independent_readers(flight: tuple[GraphRun, Path]) -> None:
    run, out = flight
    meta = yaml.safe_load((out / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['storage_identifier'] == 'mcap'
    # zstd lives in the MCAP chunks; rosbag2 then writes '' here (else `ros2 bag play` fails)
    assert meta['compression_format'] == ''
    expected = run_topics(LANES)
    (mcap_file,) = out.glob('*.mcap')
    counts: dict[str, int] = {}
    for msg in read_ros2_messages(str(mcap_file)):
        counts[msg.channel.topic] = counts.get(msg.channel.topic, 0) + 1
    with mcap_file.open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
    for channel in summary.channels.values():
        assert 'offered_qos_profiles' in channel.metadata, channel.topic
    with AnyReader([out]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        rosbags_counts = {c.topic: c.msgcount for c in reader.connections}
    assert types == expected
    for topic in expected:
        assert counts[topic] == rosbags_counts[topic] == run.published[topic], topic


def test_imu_stream_is_what_the_contract_says(flight: tuple[GraphRun, Path]) -> None:
    _, out = flight
    report_imu = {}
    mcap_file = next(out.glob('*.mcap'))
    for msg in read_ros2_messages(str(mcap_file), topics=['/imu/data', '/truth/imu']):
        report_imu.setdefault(msg.channel.topic, []).append(msg.ros_msg)
    first = report_imu['/imu/data'][0]
    assert first.header.frame_id == 'base_link'
    assert first.orientation_covariance[0] == -1.0
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (0, 1_000_000)
    truth = report_imu['/truth/imu']
    assert (truth[0].header.stamp.sec, truth[0].header.stamp.nanosec) == (0, 0)
    rates = np.array([m.angular_velocity.x for m in truth])
    assert rates == pytest.approx(math.radians(3600.0), rel=1e-9)


LANES_YAML = """
rollsf:
  ros__parameters:
    lanes: [raw, paper, paper_1s, kalman_aided, nocone]
/paper_1s/sf_corrector:
  ros__parameters:
    method: paper
    period_s: 1.0
/nocone/sins_integrator:
  ros__parameters:
    use_correction: false
    coning: false
"""


def test_two_lanes_of_one_method_run_side_by_side_as_offline(tmp_path: Path) -> None:
    # The example: the paper at Δt = 5 s beside Δt = 1 s, in one graph.
    path = tmp_path / 'lanes.yaml'
    path.write_text(LANES_YAML, encoding='utf-8')
    config = load_config(path, ['imu_simulator.duration_s=6.0'])
    specs = {s.fqn: s for s in flight_nodes(config, tmp_path / 'bag')}
    assert specs['/paper_1s/sf_corrector'].parameters['method'] == 'paper'
    assert specs['/paper_1s/sf_corrector'].parameters['period_s'] == 1.0
    assert specs['/paper_1s/sins_integrator'].parameters['correction_period_s'] == 1.0
    assert specs['/paper/sf_corrector'].parameters['period_s'] == 5.0
    assert '/raw/sf_corrector' not in specs
    assert '/nocone/sf_corrector' not in specs  # a lane without correction, by its setting
    assert specs['/nocone/sins_integrator'].parameters['coning'] is False
    run = spin_graph(list(specs.values()))
    assert not run.interrupted
    assert run.published['/paper_1s/sf/correction'] == 6
    assert run.published['/paper/sf/correction'] == 1
    data = read_bag(tmp_path / 'bag')
    offline = simulate_offline(config)
    assert set(offline.lanes) == set(config.lanes)
    # graph = offline, bit for bit, lane by lane
    for name, lane in offline.lanes.items():
        index = data[f'/{name}/sins/odom']['stamp_ns'] // 1_000_000
        assert np.array_equal(data[f'/{name}/sins/roll']['data'], lane.navigation.roll[index])
        if config.method(name) is not None:
            assert np.array_equal(data[f'/{name}/sf/correction']['data'],
                                  [e.correction for e in lane.estimates]), name
    # the report knows an uncorrected lane by its topics, not by its name
    report = build_report(tmp_path / 'bag', published=run.published)
    assert set(report.lanes) == set(config.lanes)
    assert math.isfinite(report.lanes['nocone'].max_roll_error_after_first_deg)
    assert math.isfinite(report.lanes['raw'].max_roll_error_after_first_deg)
    # the 1 s lane corrects more often than the 5 s one: its K differ from the first second
    assert len(offline.lanes['paper_1s'].estimates) == 6
    assert offline.lanes['paper_1s'].estimates[0].t_end == pytest.approx(1.0)
