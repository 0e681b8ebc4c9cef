"""Each stream's clock against the bag's log time in the report (issue 17, from a bag alone).

The shipped paper flight (10 s, 1 kHz sensors) rewritten with the project's own bag writer:
its stamps kept, its log times replaced by a host's receive times (a latency ≥ 0 after each
stamp, the gimbal board's clock running fast against the host's).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, read_bag, read_raw
from rollsf_ros.cli import main
from rollsf_ros.estimation.clock import BATCHED, SAME_CLOCK, measure_clock
from rollsf_ros.report import build_report, format_table

PAPER = Path(__file__).resolve().parents[2] / 'bags' / 'paper_3600'
BOARDS = {'/imu/data': 0.0, '/gimbal/joint_states': 20.0, '/gimbal/imu': 20.0}
"""The stamped sensor streams given receive times, and each board's clock rate, ppm."""


def _stamp(data: bytes) -> int:
    """A header stamp from the CDR bytes (sec, nanosec after the 4-byte encapsulation)."""
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * 1_000_000_000 + nanosec


def received(dst: Path, *, seed: int = 1, step_back_at_s: float | None = None) -> Path:
    """The paper flight with receive times as log times on the streams of ``BOARDS``.

    Each board's stamps run ``BOARDS[topic]`` ppm fast against the host's clock, so its
    message stamped s arrives at t0 + (s − t0)/(1 + r) + 200 µs + an exponential part (mean
    150 µs). With ``step_back_at_s`` the host's clock is set back 2 s at that flight time.
    """
    rng = np.random.default_rng(seed)
    raw = read_raw(PAPER)
    t0 = min(_stamp(d) for t, _, d in raw.messages if t in BOARDS)
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.qos_for_topic(topic))
        for topic, log_ns, data in raw.messages:
            if topic in BOARDS:
                s = _stamp(data)
                true = t0 + (s - t0) / (1.0 + BOARDS[topic] * 1e-6)
                log_ns = round(true + 200e3 + rng.exponential(150e3))
                if step_back_at_s is not None and true - t0 >= step_back_at_s * 1e9:
                    log_ns -= 2_000_000_000
            bag.write(topic, log_ns, bytes(data))
    return dst


@pytest.fixture(scope='module')
def host_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return received(tmp_path_factory.mktemp('clocks') / 'host')


def test_each_board_clock_against_the_log_time(host_bag: Path, tmp_path: Path) -> None:
    assert main(['report', str(host_bag), '--out', str(tmp_path)]) == 0
    streams = json.loads((tmp_path / 'report.json').read_text(encoding='utf-8'))['streams']
    data = read_bag(host_bag, list(BOARDS))
    first_log = min(int(d.log_time_ns.min()) for t, d in read_bag(host_bag).items()
                    if 'stamp_ns' in d.arrays and len(d))
    for topic, rate in BOARDS.items():
        s = streams[topic]
        print(f'{topic}: {s["clock_rate_ppm"]:.3f} ± {s["clock_rate_sigma_ppm"]:.3f} ppm '
              f'(flown {rate}), offset {s["clock_offset_s"] * 1e6:.1f} µs')
        assert abs(s['clock_rate_ppm'] - rate) <= 3.0 * s['clock_rate_sigma_ppm']
        assert 0.0 < s['clock_rate_sigma_ppm'] < 1.0
        # the report's figures are the estimator's on the bag's pairs, offset at the first log
        td = data[topic]
        fit = measure_clock(td['stamp_ns'], td.log_time_ns, at_ns=first_log).fit
        assert fit is not None
        assert s['clock_rate_ppm'] == fit.rate_ppm
        assert s['clock_offset_s'] == fit.offset_s
    # the least latency is 200 µs; the offset is given ≤ 1 ms after t0 (20 ppm × 1 ms: 0)
    assert streams['/imu/data']['clock_offset_s'] == pytest.approx(200e-6, abs=30e-6)
    for topic in ('/gimbal/joint_states', '/gimbal/imu'):
        s, imu = streams[topic], streams['/imu/data']
        assert s['clock_rate_vs_imu_ppm'] == s['clock_rate_ppm'] - imu['clock_rate_ppm']
        assert s['clock_rate_vs_imu_sigma_ppm'] == pytest.approx(
            math.hypot(s['clock_rate_sigma_ppm'], imu['clock_rate_sigma_ppm']), rel=1e-12)
        # (its error against the flown 20 ppm is two estimates' errors: seed 1 puts /imu/data
        # at +2.1σ and the encoder at −2.2σ, so the difference sits at 3.0σ; the σ's honesty
        # is test/estimation/test_clock.py's, over 400 streams)
    assert streams['/imu/data'].get('clock_rate_vs_imu_ppm') is None
    # the lanes' odometry is logged at its stamps: no receive clock, null and said once
    for lane in ('/raw/sins/odom', '/paper/sins/odom'):
        assert streams[lane]['clock_rate_ppm'] is None
        assert streams[lane]['clock_rate_sigma_ppm'] is None
        assert streams[lane]['clock_offset_s'] is None
        assert streams[lane]['clock_note'] == SAME_CLOCK
    text = format_table(build_report(host_bag))
    assert text.count(SAME_CLOCK.split(':')[0]) == 1
    assert "gimbal clock against the IMU's (/gimbal/joint_states)" in text
    assert 'clocks against the log time' in text


def test_shipped_flight_has_no_receive_clock_and_says_why_once_per_reason() -> None:
    report = build_report(PAPER)
    reasons = {s.get('clock_note') for s in report.streams.values()
               if s.get('clock_rate_ppm') is None}
    assert reasons == {BATCHED, SAME_CLOCK}
    for topic in ('/imu/data', '/gimbal/joint_states', '/gimbal/imu'):
        s = report.streams[topic]
        assert s['clock_rate_ppm'] is None
        assert s['clock_note'] == BATCHED
        assert s['clock_rate_vs_imu_ppm'] is None if topic != '/imu/data' else True
    text = format_table(report)
    assert text.count('clock rate not measurable') == len(reasons)


def test_host_clock_set_back_is_said_and_both_sides_estimated(tmp_path: Path) -> None:
    bag = received(tmp_path / 'stepped', step_back_at_s=5.0)
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--out', str(out)]) == 0
    streams = json.loads((out / 'report.json').read_text(encoding='utf-8'))['streams']
    for topic, rate in BOARDS.items():
        s = streams[topic]
        assert len(s['clock_steps_back_s']) == 1
        assert s['clock_steps_back_s'][0] == pytest.approx(2.0, abs=1e-3)
        assert abs(s['clock_rate_ppm'] - rate) <= 3.0 * s['clock_rate_sigma_ppm']
    text = format_table(build_report(bag))
    assert 'log time steps back on /imu/data' in text
