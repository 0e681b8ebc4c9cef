"""player alone: a small bag in, every recorded message out as recorded, paced or lockstep."""

from __future__ import annotations

import os
import struct
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from hostile import SOURCE, derive_bag
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, jazzy_typestore, read_raw
from rollsf_ros.nodes import player as player_module
from rollsf_ros.nodes.base import stamp_ns
from rollsf_ros.nodes.player import Player
from rollsf_ros.param_spec import ParameterError

if TYPE_CHECKING:
    from pathlib import Path

    from conftest import Bench

DT_NS = 1_000_000  # 1 kHz
N = 300  # samples: 0.3 s of flight
LATENCY_NS = 200_000  # log time = stamp + 0.2 ms, as a recorder on a real vehicle logs it
IMU = 'sensor_msgs/msg/Imu'
JOINT = 'sensor_msgs/msg/JointState'


def _cdr(msgtype: str, **fields: Any) -> bytes:
    """A message of the Jazzy typestore, serialized (CDR, little endian)."""
    store = jazzy_typestore()
    cls = store.types[msgtype]
    return bytes(store.serialize_cdr(cls(**fields), msgtype))


def _imu(ns: int, rate_x: float) -> bytes:
    store = jazzy_typestore()
    t = store.types
    return _cdr(
        IMU,
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id='base_link',
        ),
        orientation=t['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0] + [0.0] * 8),
        angular_velocity=t['geometry_msgs/msg/Vector3'](x=rate_x, y=0.0, z=0.0),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=t['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=9.8),
        linear_acceleration_covariance=np.zeros(9),
    )


def _joint(ns: int, angle: float) -> bytes:
    t = jazzy_typestore().types
    return _cdr(
        JOINT,
        header=t['std_msgs/msg/Header'](
            stamp=t['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id='',
        ),
        name=['platform_roll'],
        position=np.array([angle]),
        velocity=np.array([], float),
        effort=np.array([], float),
    )


def write_flight(path: Path, *, extra: bool = True) -> dict[str, list[int]]:
    """A small recorded flight: stamps per topic (gimbal from t0, IMU from t1)."""
    stamps: dict[str, list[int]] = {'/imu/data': [], '/gimbal/joint_states': [], '/gimbal/imu': []}
    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', IMU, qos.SENSOR_STREAM)
        bag.add_topic('/gimbal/joint_states', JOINT, qos.SENSOR_STREAM)
        bag.add_topic('/gimbal/imu', IMU, qos.SENSOR_STREAM)
        if extra:  # not a topic of the graph: never played
            bag.add_topic('/camera/exposure', 'std_msgs/msg/Float64', qos.SENSOR_STREAM)
        for k in range(N + 1):
            ns = 5 * 10**9 + k * DT_NS  # a flight that does not start at 0
            log = ns + LATENCY_NS
            bag.write('/gimbal/joint_states', log, _joint(ns, -0.0628 * k))
            stamps['/gimbal/joint_states'].append(ns)
            bag.write('/gimbal/imu', log, _imu(ns, 1e-4 * k))
            stamps['/gimbal/imu'].append(ns)
            if k:
                bag.write('/imu/data', log, _imu(ns, 62.8 + 1e-3 * k))
                stamps['/imu/data'].append(ns)
            if extra and k % 10 == 0:
                bag.write('/camera/exposure', log, _cdr('std_msgs/msg/Float64', data=0.01))
    return stamps


@pytest.fixture
def flight(tmp_path: Path) -> tuple[Path, dict[str, list[int]]]:
    path = tmp_path / 'flight'
    return path, write_flight(path)


def test_lockstep_plays_every_message_as_recorded_within_the_credit(
    bench: Bench, flight: tuple[Path, dict[str, list[int]]]
) -> None:
    path, stamps = flight
    player: Player = bench.add(Player, bag=str(path))
    player.credit = lambda: 0  # hold until discovery is complete
    got = {
        '/imu/data': bench.collect(Imu, '/imu/data', qos.SENSOR_STREAM),
        '/gimbal/joint_states': bench.collect(
            JointState, '/gimbal/joint_states', qos.SENSOR_STREAM
        ),
        '/gimbal/imu': bench.collect(Imu, '/gimbal/imu', qos.SENSOR_STREAM),
    }
    clock = bench.collect(Clock, '/clock', qos.CLOCK)
    bench.wait_matched()
    assert player.topics == ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
    # One tick with a credit of 7 publishes at most 7 messages on any topic.
    player.credit = lambda: 7
    player._tick()  # one tick, directly
    assert max(player.published.values()) == 7
    player.credit = lambda: 64
    assert bench.spin_until(lambda: player.done.done())
    total = sum(len(v) for v in stamps.values())
    assert bench.spin_until(lambda: sum(len(v) for v in got.values()) == total)
    for topic, msgs in got.items():
        # reliable topics: every message, in order, with the recorded stamp
        assert [stamp_ns(m.header.stamp) for m in msgs] == stamps[topic], topic
        assert player.published[topic] == len(stamps[topic])
    assert [m.position[0] for m in got['/gimbal/joint_states']][-1] == pytest.approx(-0.0628 * N)
    assert got['/imu/data'][0].angular_velocity.x == pytest.approx(62.8 + 1e-3)
    assert '/camera/exposure' not in player.published
    assert player.sim_time == pytest.approx(N * DT_NS * 1e-9)
    assert player.duration == pytest.approx(N * DT_NS * 1e-9)
    # /clock: the playback (log) time, every 10 ms of bag time, best effort (may drop)
    assert bench.spin_until(lambda: len(clock) > 0)
    ticks = [stamp_ns(m.clock) for m in clock]
    assert ticks == sorted(ticks)
    assert ticks[0] == stamps['/gimbal/joint_states'][0] + LATENCY_NS
    assert all(t - LATENCY_NS - 5 * 10**9 <= N * DT_NS for t in ticks)
    assert player.clock_published == N // 10 + 1
    assert '/clock' not in player.published  # best effort: not in the credit window


def test_stand_alone_paces_by_rate(
    bench: Bench, flight: tuple[Path, dict[str, list[int]]], monkeypatch: pytest.MonkeyPatch
) -> None:
    path, _ = flight
    player: Player = bench.add(Player, bag=str(path), rate=2.0, start_delay_s=0.0)
    now = [100.0]
    monkeypatch.setattr(player_module.time, 'monotonic', lambda: now[0])
    player._tick()  # first tick: the playback starts now
    first = player.next_index
    # At rate 2, 0.05 s of wall time is 0.1 s of bag time: the messages logged up to
    # t0 + 0.1 s (t0 itself included), three topics (IMU from the second sample).
    now[0] += 0.05
    player._tick()
    assert first == 2  # the two gimbal messages logged at t0
    assert player.next_index == 2 + 3 * 100
    assert player.sim_time == pytest.approx(0.1)
    # Far behind: at most MAX_PER_TICK messages a topic in a tick, so callbacks interleave.
    monkeypatch.setattr(player_module, 'MAX_PER_TICK', 50)
    before = dict(player.published)
    now[0] += 10.0
    player._tick()
    assert {t: n - before[t] for t, n in player.published.items()} == dict.fromkeys(
        player.topics, 50
    )
    while not player.finished:
        player._tick()
    assert player.done.done()
    assert player.next_index == player.count == 3 * N + 2


def test_partial_bag_is_refused_unless_allowed(bench: Bench, tmp_path: Path) -> None:
    path = tmp_path / 'flight'
    write_flight(path, extra=False)
    mcap = path / 'flight.mcap'
    os.truncate(mcap, mcap.stat().st_size * 2 // 3)
    with pytest.raises(
        ParameterError, match=r'player: .*flight\.mcap: truncated .* could be read'
    ):
        bench.add(Player, bag=str(path))
    player: Player = bench.add(Player, bag=str(path), allow_partial=True)
    assert player.partial
    assert 0 < player.count <= 3 * N + 2  # the summary is lost; the one chunk may survive


@pytest.mark.parametrize(
    ('params', 'needle'),
    [
        ({}, 'player.bag: give the bag'),
        ({'bag': '/nonexistent/bag'}, 'no such bag'),
        ({'topics': ['/truth/odom']}, 'none of the topics /truth/odom is in the bag'),
        ({'rate': 0.0}, 'player.rate'),
    ],
)
def test_bad_parameters_are_named(
    bench: Bench, flight: tuple[Path, dict[str, list[int]]], params: dict[str, Any], needle: str
) -> None:
    path, _ = flight
    given = params if 'bag' in params or not params else {'bag': str(path), **params}
    with pytest.raises(ParameterError, match=needle):
        bench.add(Player, **given)


def test_wrong_type_is_refused(bench: Bench, tmp_path: Path) -> None:
    path = tmp_path / 'bag'
    with BagWriter(path) as bag:
        bag.add_topic('/imu/data', 'std_msgs/msg/Float64', qos.SENSOR_STREAM)
        bag.write('/imu/data', 1, _cdr('std_msgs/msg/Float64', data=1.0))
    with pytest.raises(
        ParameterError, match='/imu/data is std_msgs/msg/Float64, expected sensor_msgs/msg/Imu'
    ):
        bench.add(Player, bag=str(path))


def test_a_bad_time_refuses_the_player_only_on_a_topic_it_plays(
    bench: Bench, tmp_path: Path
) -> None:
    def late_nanosec(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
        if topic == '/gimbal/joint_states' and i == 6000:  # in a late chunk
            data = data[:4] + struct.pack('<iI', 3, 10**9) + data[12:]
        return log_ns, data

    bag = derive_bag(tmp_path / 'bag', late_nanosec)
    # Refused while the node is built: before its first message, though the fault is late.
    with pytest.raises(ParameterError, match='/gimbal/joint_states message 6001 of 7001'):
        bench.add(Player, bag=str(bag))
    # A topic it does not play is not read, so not screened either.
    player: Player = bench.add(Player, bag=str(bag), topics=['/imu/data'])
    assert player.topics == ('/imu/data',)
    assert player.count == 7000
    # allow_partial: the message is left out, as read_raw leaves it out.
    skipping: Player = bench.add(Player, bag=str(bag), allow_partial=True)
    raw = read_raw(bag, list(skipping.topics), allow_partial=True)
    assert skipping.count == len(raw.messages) == len(
        read_raw(SOURCE, list(skipping.topics)).messages) - 1
