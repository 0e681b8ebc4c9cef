"""A recorded flight on real electronics, under topic names of its own, through every lane.

The shipped paper flight (10 s at 3600 °/s, every stream at 1 kHz on the IMU's stamps) is
rewritten as a real vehicle would have recorded it: its own topic names, the gimbal's
stamps 310 µs late, its gyro at 500 Hz, a 30 ms burst lost on the gimbal and one IMU sample
in 500 lost. `rollsf replay --remap` maps it onto the contract (as `ros2 bag play --remap`
does), and `rollsf report --remap` finds the timing and the gaps.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, jazzy_typestore, read_bag, read_raw
from rollsf_ros.cli import main
from rollsf_ros.flight.simulators import imu_config
from rollsf_ros.models.units import DEG
from rollsf_ros.report.build import build_report
from rollsf_ros.run_config import load_config

PAPER = Path(__file__).resolve().parents[1] / 'bags' / 'paper_3600'
NAMES = {'/imu/data': '/vehicle/imu', '/gimbal/joint_states': '/gs/encoder',
         '/gimbal/imu': '/gs/gyro', '/truth/imu': '/sim/imu', '/truth/odom': '/sim/odom',
         '/truth/roll': '/sim/roll'}
REMAPS = [a for old, new in NAMES.items() for a in ('--remap', f'{new}:={old}')]
LATE_NS = 310_000
BURST_NS = (4_000_000_000, 4_030_000_000)


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def real_vehicle(dst: Path) -> Path:
    """The paper flight as separate electronics would have recorded it."""
    raw = read_raw(PAPER)
    store = jazzy_typestore()
    count: dict[str, int] = {}
    previous = 0.0
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            if topic in NAMES:
                bag.add_topic(NAMES[topic], msgtype, qos.qos_for_topic(topic))
        for topic, log_ns, data in raw.messages:
            if topic not in NAMES:
                continue  # the lanes, /clock and the mirrors: the replay makes its own
            i = count[topic] = count.get(topic, -1) + 1
            if topic == '/imu/data' and i % 500 == 250:  # LOST_IMU
                continue
            if topic.startswith('/gimbal/'):
                msgtype = raw.types[topic]
                msg: Any = store.deserialize_cdr(data, msgtype)
                ns = _stamp(msg)
                if topic == '/gimbal/imu':
                    rate = float(msg.angular_velocity.x)
                    if i % 2:
                        previous = rate  # every other sample: a 500 Hz gyro ...
                        continue
                    if i > 0:  # ... averages over its own 2 ms: the two 1 kHz samples
                        msg.angular_velocity.x = 0.5 * (rate + previous)
                if BURST_NS[0] <= ns < BURST_NS[1]:
                    continue
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns + LATE_NS,
                                                                         1_000_000_000)
                data = store.serialize_cdr(msg, msgtype)
                log_ns += LATE_NS
            bag.write(NAMES[topic], log_ns, bytes(data))
    return dst


LOST_IMU = 20
"""IMU samples `real_vehicle` leaves out: one in 500 of the 10 000."""


def bridging_bound_deg() -> float:
    """4σ of what bridging the lost IMU samples moves the raw lane's roll by, °.

    A lost sample's increment is bridged by the next sample's rate over both periods, so
    each bridge is off by (ω₂ − ω₁)·dt: at constant spin the difference of two samples'
    white rate noise, √2 × the ARW over one sample (0.5 °/√h at 1 kHz: 2.6e-4°). 20
    independent bridges: 1σ = 1.6e-3°; a sample dropped instead would move it by 3.6°.
    """
    imu = load_config().imu_simulator
    gyro = imu_config(imu).gyro
    per_sample = gyro.random_walk[0] * math.sqrt(1.0 / imu.rate_hz)
    return 4.0 * math.sqrt(2.0 * LOST_IMU) * per_sample / DEG


@pytest.fixture(scope='module')
def vehicle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return real_vehicle(tmp_path_factory.mktemp('vehicle') / 'bag')


def test_a_bag_without_the_contract_names_is_refused_with_the_fix(vehicle: Path,
                                                                  tmp_path: Path,
                                                                  capfd: pytest.CaptureFixture[str]
                                                                  ) -> None:
    code = main(['replay', str(vehicle), '--out', str(tmp_path / 'out'), '--no-progress'])
    assert code == 2
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert '/imu/data' in err[0]
    assert not (tmp_path / 'out').exists()


def test_remapped_real_timing_replays_through_every_lane(vehicle: Path, tmp_path: Path,
                                                          capfd: pytest.CaptureFixture[str]
                                                          ) -> None:
    out = tmp_path / 'replay'
    code = main(['replay', str(vehicle), *REMAPS, '--lanes', 'raw', 'paper', 'kalman_aided',
                 '--set', 'sf_corrector.gimbal_time_offset_s=0.00031', '--out', str(out),
                 '--no-progress'])
    assert code == 0, capfd.readouterr().err
    data = read_bag(out)
    report = json.loads((out / 'report.json').read_text())
    # every lane produced its outputs over the whole flight, and both corrected lanes
    # accepted their interval (the burst and the lost samples bridged, not rejected)
    for lane in ('raw', 'paper', 'kalman_aided'):
        assert len(data[f'/{lane}/sins/odom']) >= 99, lane
    assert [iv['accepted'] for iv in report['lanes']['paper']['intervals']] == [True, True]
    aided = [iv['accepted'] for iv in report['lanes']['kalman_aided']['intervals']]
    assert len(aided) >= 99  # every 0.1 s
    assert all(aided)
    # the lanes integrated the lost IMU samples: the raw lane's roll error is the
    # synchronous flight's (its report from the shipped bag), to what the bridges cost
    raw = report['lanes']['raw']
    synchronous = build_report(PAPER).lanes['raw'].final_roll_error_deg
    assert abs(raw['final_roll_error_deg'] - synchronous) <= bridging_bound_deg()
    best = report['lanes']['kalman_aided']
    assert abs(best['final_roll_error_deg']) < 0.5


def test_report_finds_the_timing_and_the_gaps(vehicle: Path,
                                              capfd: pytest.CaptureFixture[str]) -> None:
    code = main(['report', str(vehicle), *REMAPS])
    text = capfd.readouterr().out
    assert code == 0
    streams = json.loads((vehicle / 'report.json').read_text())['streams']
    gyro, encoder, imu = (streams[t] for t in ('/gimbal/imu', '/gimbal/joint_states',
                                               '/imu/data'))
    assert gyro['rate_hz'] == pytest.approx(500.0, rel=0.01)
    assert encoder['rate_hz'] == pytest.approx(1000.0, rel=0.01)
    assert encoder['offset_s'] == pytest.approx(310e-6, abs=2e-6)
    assert imu['gaps']['count'] == LOST_IMU  # one sample in 500 of 10 000
    assert encoder['gaps']['count'] == 1  # the 30 ms burst
    assert '/gimbal/imu' in text
