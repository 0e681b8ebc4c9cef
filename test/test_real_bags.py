"""The CLI on real bags from other people's drivers: `rollsf report` and `rollsf replay`.

The bags (``../shared/realbags``, robot_localization's test bags) are ROS 1; the sqlite3
conversion is made here with rosbags' own converter.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.convert import convert
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, read_bag, read_raw
from rollsf_ros.cli import main
from rollsf_ros.estimation.clock import measure_clock
from rollsf_ros.models.rotation import mounting_dcm

REMAP = {'test1.bag': [], 'test3.bag': ['--remap', '/ardrone/imu:=/imu/data']}
IMU_COUNT = {'test1.bag': 11865, 'test3.bag': 25217}
IMU_TOPIC = {'test1.bag': '/imu/data', 'test3.bag': '/ardrone/imu'}


@pytest.mark.parametrize('name', sorted(REMAP))
def test_report_and_raw_replay(name: str, real_bags: Path, tmp_path: Path) -> None:
    bag = real_bags / name
    assert main(['report', str(bag), *REMAP[name], '--out', str(tmp_path / 'report')]) == 0
    report = json.loads((tmp_path / 'report' / 'report.json').read_text(encoding='utf-8'))
    assert report['streams']['/imu/data']['count'] == IMU_COUNT[name]
    out = tmp_path / 'replay'
    code = main(['replay', str(bag), *REMAP[name], '--lanes', 'raw', '--out', str(out),
                 '--no-progress'])
    assert code == 0
    replayed = json.loads((out / 'report.json').read_text(encoding='utf-8'))
    assert replayed['streams']['/imu/data']['count'] == IMU_COUNT[name]
    assert replayed['streams']['/raw/sins/odom']['count'] > 0
    # the raw lane's attitude at every odometry message against the reference below
    stamps, reference = _reference_attitude(bag, IMU_TOPIC[name])
    odom = read_bag(out, ['/raw/sins/odom'])['/raw/sins/odom']
    at = np.searchsorted(stamps, odom['stamp_ns'])
    assert np.array_equal(stamps[at], odom['stamp_ns'])
    lane = np.asarray(odom['orientation'])
    first_lane, first_ref = _conj(lane[0]), _conj(reference[at[0]])
    errors = [_angle_deg(_qmul(first_lane, q), _qmul(first_ref, reference[i]))
              for q, i in zip(lane, at, strict=True)]
    turned = _angle_deg(_qmul(first_ref, reference[at[-1]]), np.array([1.0, 0.0, 0.0, 0.0]))
    print(f'{name}: body rotation first→last odometry {turned:.3f}°, lane − reference '
          f'{errors[-1]:.4f}° (max {max(errors):.4f}° over {len(errors)} messages)')
    assert turned > 5.0
    assert max(errors) < 0.15


def test_one_remap_serves_a_bag_already_on_the_contract(real_bags: Path, tmp_path: Path
                                                         ) -> None:
    """test3's rule on test1, whose IMU is /imu/data already: replayed as without it."""
    bag = real_bags / 'test1.bag'
    for rule, out in ((REMAP['test3.bag'], tmp_path / 'with'), ([], tmp_path / 'without')):
        assert main(['replay', str(bag), *rule, '--lanes', 'raw', '--out', str(out),
                     '--no-progress']) == 0
    with_rule, without = (json.loads((tmp_path / d / 'report.json').read_text(encoding='utf-8'))
                          for d in ('with', 'without'))
    assert with_rule['streams']['/imu/data']['count'] == IMU_COUNT['test1.bag']
    assert with_rule['streams'] == without['streams']


def _reference_attitude(bag: Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """The IMU's attitude after each sample, integrated here over the fitted period.

    rosbags reads the ROS 1 bag; the period is ``np.polyfit`` of stamp against sample
    count over the whole flight, the count from the steps in median steps where the stream
    is regular (every step within 0.3 median steps of a whole number at p99), else one a
    sample; each sample's rate is integrated over that period, holes bridged by holding.
    """
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        rows = []
        for conn, _, raw in reader.messages(conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            w = msg.angular_velocity
            rows.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
                         w.x, w.y, w.z))
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    rates = np.array([r[1:] for r in rows])
    steps = np.diff(stamps)
    median = np.median(steps)
    whole = np.maximum(np.rint(steps / median), 1)
    regular = np.percentile(np.abs(steps / median - whole), 99) <= 0.3
    count = np.r_[0, np.cumsum(whole if regular else np.ones_like(whole))]
    period = np.polyfit(count, (stamps - stamps[0]).astype(np.float64), 1)[0] * 1e-9
    q = np.array([1.0, 0.0, 0.0, 0.0])
    out = np.empty((len(stamps), 4))
    held = np.r_[1, np.diff(count)]  # a sample after a hole: the lost ones held at its rate
    for i in range(len(stamps)):
        q = _qmul(q, _qexp(rates[i] * period * held[i]))
        out[i] = q
    return stamps, out


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


HOST_STAMPED = {'test1.bag': ['/husky_velocity_controller/odom'],
                'test3.bag': ['/imu/data', '/ardrone/odometry/raw']}
"""Streams their drivers stamp on the host (ros::Time::now at receipt): rate 0 against it."""


@pytest.mark.parametrize('name', sorted(REMAP))
def test_clocks_against_the_log_time(name: str, real_bags: Path, tmp_path: Path) -> None:
    """Each stream's clock against rosbag record's receive time (issue 17, the bag alone)."""
    bag = real_bags / name
    assert main(['report', str(bag), *REMAP[name], '--out', str(tmp_path)]) == 0
    streams = json.loads((tmp_path / 'report.json').read_text(encoding='utf-8'))['streams']
    for topic in HOST_STAMPED[name]:
        s = streams[topic]
        print(f'{name} {topic}: {s["clock_rate_ppm"]:.3f} ± {s["clock_rate_sigma_ppm"]:.3f} '
              f'ppm, offset {s["clock_offset_s"] * 1e3:.4f} ms')
        assert abs(s['clock_rate_ppm']) <= 3.0 * s['clock_rate_sigma_ppm']
        assert 0.0 <= s['clock_offset_s'] < 5e-3  # the driver's least latency to the recorder
    # the IMU's figures are the estimator's on the pairs rosbags itself reads
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == IMU_TOPIC[name]]
        pairs = []
        for conn, log_ns, raw in reader.messages(conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            pairs.append((msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, log_ns))
    stamp, log = np.array(pairs, dtype=np.int64).T
    clock = measure_clock(stamp, log)
    imu = streams['/imu/data']
    assert clock.fit is not None
    assert imu['clock_rate_ppm'] == clock.fit.rate_ppm
    assert imu['clock_rate_sigma_ppm'] == clock.fit.rate_sigma_ppm
    assert imu['clock_rate_varies'] == clock.rate_varies
    print(f'{name} /imu/data: {imu["clock_rate_ppm"]:.3f} ± {imu["clock_rate_sigma_ppm"]:.3f} '
          f'ppm (halves {imu["clock_rate_halves_ppm"]}), offset '
          f'{imu["clock_offset_s"] * 1e3:.4f} ms')
    if name == 'test1.bag':
        # stamps without jitter (99 % of the steps 33.3203125 ms to the ns): the IMU's count
        # times a period, not host stamps; against the host it runs fast and slows over the
        # flight (a crystal warming)
        steps = np.diff(stamp)
        assert np.mean(np.abs(steps - np.median(steps)) <= 1) > 0.98
        assert imu['clock_rate_ppm'] > 5.0 * imu['clock_rate_sigma_ppm']
        assert imu['clock_rate_varies']
        assert imu['clock_offset_s'] > 0.0


def test_sqlite3_replay(real_bags: Path, tmp_path: Path) -> None:
    db3 = tmp_path / 'test1_sqlite3'
    convert([real_bags / 'test1.bag'], db3, 'sqlite3', 9, None, 'none', None, None,
            [], [], [], [])
    out = tmp_path / 'replay'
    assert main(['replay', str(db3), '--lanes', 'raw', '--out', str(out), '--no-progress']) == 0
    replayed = json.loads((out / 'report.json').read_text(encoding='utf-8'))
    assert replayed['streams']['/imu/data']['count'] == IMU_COUNT['test1.bag']


def test_replay_with_a_corrected_lane_needs_the_gimbal(real_bags: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['replay', str(real_bags / 'test1.bag'), '--out', str(tmp_path / 'r'),
                 '--no-progress'])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert '/gimbal/joint_states' in err[0]
    assert '--lanes raw' in err[0]
    assert not (tmp_path / 'r').exists()


@pytest.mark.parametrize('command', ['report', 'replay'])
def test_an_imu_of_another_name_is_named_with_its_remap(
        command: str, real_bags: Path, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = [command, str(real_bags / 'test3.bag'), '--out', str(tmp_path / 'r')]
    code = main([*argv, '--lanes', 'raw', '--no-progress'] if command == 'replay' else argv)
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].endswith('maps onto the contract with --remap /ardrone/imu:=/imu/data')
    assert not (tmp_path / 'r').exists()


# -- a simulated flight with a real driver's habits, against the truth ---------------------

DRIVER_PERIOD_S = 0.01 * (1 + 50e-6)  # a 100 Hz IMU whose crystal is 50 ppm slow
DRIVER_SAMPLES = 6000
EPOCH_NS = 1_432_235_498_000_000_000


def _rates(t: np.ndarray) -> np.ndarray:
    """Antiderivative of the body rates ω(t), rad: a ground robot like the Xsens bag's,
    turning and rocking (up to 0.1 rad/s on each axis; it turns 100° in the minute).

    In `stamps` mode the attitude at a message is off by ω × that stamp's jitter (telescoped:
    the jitter of the steps between cancels), and by ω × the first stamp's 1 ms: this
    motion twice as fast (|ω| ≤ 0.32 rad/s) reaches 0.0525° (docs/realbags.md).
    """
    return np.stack([-0.1 / 0.5 * np.cos(0.5 * t), -0.08 / 0.3 * np.cos(0.3 * t + 1.0),
                     0.03 * t + 0.1 / 0.2 * np.sin(0.2 * t)], axis=1)


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a.tolist()
    w2, x2, y2, z2 = b.tolist()
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _qexp(v: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(v))
    if a == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate(([np.cos(a / 2)], np.sin(a / 2) * v / a))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(2 * np.arccos(min(1.0, abs(float(np.dot(a, b)))))))


def _write_driver_bag(path: Path, seed: int) -> tuple[dict[int, np.ndarray], dict[str, int]]:
    """A sqlite3 bag of /imu/data with host stamps: 589 µs jitter, a first step 10 % short,
    1 % of the samples lost and a burst of 8, identical repeats and stale backward ones.

    Returns:
        The truth-driven attitude after each sample, by its stamp; what was done to it.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(DRIVER_SAMPLES)
    t_end = (k + 1) * DRIVER_PERIOD_S  # sample k averages ω over (t_end − T, t_end]
    rate = (_rates(t_end) - _rates(t_end - DRIVER_PERIOD_S)) / DRIVER_PERIOD_S
    stamps = (EPOCH_NS + np.rint((t_end + 0.002 + rng.normal(0.0, 589e-6, k.size)) * 1e9)
              ).astype(np.int64)
    stamps[0] = stamps[1] - round(0.9 * DRIVER_PERIOD_S * 1e9)  # the first step 10 % short
    truth: dict[int, np.ndarray] = {}
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for i in k:  # the truth-driven integration: each sample over its true interval
        q = _qmul(q, _qexp(rate[i] * DRIVER_PERIOD_S))
        truth[int(stamps[i])] = q
    lost = rng.random(k.size) < 0.01
    lost[3000:3008] = True
    lost[:2] = lost[-1] = False
    store = get_typestore(Stores.ROS2_JAZZY)
    Imu, Header = store.types['sensor_msgs/msg/Imu'], store.types['std_msgs/msg/Header']
    Time, Vector3 = store.types['builtin_interfaces/msg/Time'], store.types[
        'geometry_msgs/msg/Vector3']
    Quaternion = store.types['geometry_msgs/msg/Quaternion']
    cov = np.zeros(9)

    def cdr(i: int) -> bytes:
        sec, nsec = divmod(int(stamps[i]), 10**9)
        msg = Imu(header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id='imu'),
                  orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                  orientation_covariance=np.r_[-1.0, np.zeros(8)],
                  angular_velocity=Vector3(x=rate[i, 0], y=rate[i, 1], z=rate[i, 2]),
                  angular_velocity_covariance=cov,
                  linear_acceleration=Vector3(x=0.0, y=0.0, z=9.81),
                  linear_acceleration_covariance=cov)
        return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))

    done = {'lost': int(lost.sum()), 'repeated': 0, 'backwards': 0}
    with Writer2(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection('/imu/data', 'sensor_msgs/msg/Imu', typestore=store)
        for i in k[~lost].tolist():
            data = cdr(i)
            writer.write(conn, int(stamps[i]) + 300_000, data)
            if i % 397 == 5:  # the driver sends the same message again
                writer.write(conn, int(stamps[i]) + 400_000, data)
                done['repeated'] += 1
            elif i % 811 == 7 and not lost[i - 3]:  # a stale message, three samples old
                writer.write(conn, int(stamps[i]) + 500_000, cdr(i - 3))
                done['backwards'] += 1
    return truth, done


@pytest.mark.parametrize('mode', ['fitted', 'stamps'])
def test_driver_habits_against_the_truth(mode: str, tmp_path: Path) -> None:
    """The raw lane within 0.05° of the truth-driven integration at every odometry message."""
    bag = tmp_path / 'driver'
    truth, done = _write_driver_bag(bag, seed=1)
    assert main(['report', str(bag), '--out', str(tmp_path / 'report')]) == 0
    report = json.loads((tmp_path / 'report' / 'report.json').read_text(encoding='utf-8'))
    imu = report['streams']['/imu/data']
    assert imu['regular']
    assert imu['gaps']['missing_samples'] == done['lost']
    assert imu['stamps_dropped'] == {'repeated': done['repeated'], 'merged': done['repeated'],
                                     'backwards': done['backwards']}
    assert imu['period_s'] == pytest.approx(DRIVER_PERIOD_S, rel=2e-6)
    out = tmp_path / 'replay'
    assert main(['replay', str(bag), '--lanes', 'raw', '--out', str(out), '--no-progress',
                 '--set', f'sins_integrator.imu_time_base={mode}']) == 0
    odom = read_bag(out, ['/raw/sins/odom'])['/raw/sins/odom']
    assert len(odom) > 5000
    # at every message stamped by a sample (not by one bridged over a hole)
    errors = [_angle_deg(np.asarray(q), truth[int(ns)])
              for ns, q in zip(odom['stamp_ns'], odom['orientation'], strict=True)
              if int(ns) in truth]
    assert len(errors) > len(odom) - done['lost']
    print(f'{mode}: max |attitude − truth| {max(errors):.4f}° over {len(errors)} messages')
    assert max(errors) < 0.05, (mode, max(errors))


def test_an_imu_mounted_with_z_along_the_spin_axis(tmp_path: Path) -> None:
    """The same flight recorded by an IMU whose z is the body's x replays to the same K."""
    source = Path(__file__).resolve().parents[1] / 'bags' / 'gimbal_friction'
    store = get_typestore(Stores.ROS2_JAZZY)
    c = mounting_dcm([0.0, 90.0, 0.0])  # body ← IMU: IMU z along body x
    assert c is not None
    raw = read_raw(source)
    turned = tmp_path / 'z_up'
    with BagWriter(turned) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            if topic == '/imu/data':
                msg: Any = store.deserialize_cdr(data, 'sensor_msgs/msg/Imu')
                for field in ('angular_velocity', 'linear_acceleration'):
                    v = getattr(msg, field)
                    v.x, v.y, v.z = (c.T @ np.array([v.x, v.y, v.z])).tolist()
                data = bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))
            bag.write(topic, log_ns, data)
    common = ['--lanes', 'raw', 'paper', '--set', 'sf_corrector.period_s=2.0', '--no-progress']
    assert main(['replay', str(source), '--out', str(tmp_path / 'x'), *common]) == 0
    assert main(['replay', str(turned), '--out', str(tmp_path / 'z'), *common,
                 '--set', '/**.imu_mounting_rpy_deg=[0.0, 90.0, 0.0]']) == 0
    topics = ['/paper/sf/correction', '/raw/sins/roll', '/paper/sins/roll']
    x, z = read_bag(tmp_path / 'x', topics), read_bag(tmp_path / 'z', topics)
    assert len(x['/paper/sf/correction']) == 3
    k_x, k_z = x['/paper/sf/correction']['data'], z['/paper/sf/correction']['data']
    assert np.abs(k_x - k_z).max() < 1e-9
    for topic in topics[1:]:
        assert np.abs(x[topic]['data'] - z[topic]['data']).max() < 1e-6
    report = json.loads((tmp_path / 'z' / 'report.json').read_text(encoding='utf-8'))
    assert report['mean_spin_rate_dps'] == pytest.approx(
        json.loads((tmp_path / 'x' / 'report.json').read_text(encoding='utf-8'))[
            'mean_spin_rate_dps'], rel=1e-9)


def test_the_gimbal_joint_by_name(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    """Picked by name, the same K as the first joint; a name the bag lacks: one line, exit 2."""
    source = Path(__file__).resolve().parents[1] / 'bags' / 'gimbal_friction'
    common = ['--lanes', 'raw', 'paper', '--set', 'sf_corrector.period_s=2.0', '--no-progress']
    assert main(['replay', str(source), '--out', str(tmp_path / 'first'), *common]) == 0
    assert main(['replay', str(source), '--out', str(tmp_path / 'named'), *common,
                 '--set', 'sf_corrector.gimbal_joint_name=platform_roll']) == 0
    k = [read_bag(tmp_path / run, ['/paper/sf/correction'])['/paper/sf/correction']['data']
         for run in ('first', 'named')]
    assert len(k[0]) == 3
    assert np.array_equal(k[0], k[1])
    capfd.readouterr()
    code = main(['replay', str(source), '--out', str(tmp_path / 'wrong'), *common,
                 '--set', 'sf_corrector.gimbal_joint_name=roll_joint'])
    err = [line for line in capfd.readouterr().err.splitlines() if line.strip()]
    assert code == 2
    assert err == [f"rollsf: error: {source}: /gimbal/joint_states has no joint 'roll_joint' "
                   "(its first message has: platform_roll): set sf_corrector.gimbal_joint_name "
                   'to one of them']
    assert not (tmp_path / 'wrong').exists()
