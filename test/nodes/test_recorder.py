"""Recorder node: real publishers, a real bag, read back by two independent readers."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from nav_msgs.msg import Odometry
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag import COMPRESSIONS, BagError, read_bag
from rollsf_ros.nodes.base import Closable, Discovering, Failing, Finishable, GraphNode, Source
from rollsf_ros.nodes.recorder import Recorder, default_output_dir
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import RECORDER

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.context import Context
    from rclpy.executors import Executor

ROOT = Path(__file__).resolve().parents[2]
SPIN_TIMEOUT_S = 10.0
"""Bound on every wait for the graph (discovery, delivery); generous for a loaded 2-core CI."""

# topic: (message class, offered QoS)
TOPICS: dict[str, tuple[type, Any]] = {
    '/imu/data': (Imu, qos.SENSOR_STREAM),
    '/gimbal/encoder_angle': (Float64, qos.SENSOR_STREAM),
    '/gimbal/joint_states': (JointState, qos.SENSOR_STREAM),
    '/truth/odom': (Odometry, qos.SENSOR_STREAM),
    '/clock': (Clock, qos.CLOCK_SOURCE),
    '/paper/sf/correction': (Float64, qos.RESULT),
    '/diagnostics': (DiagnosticArray, qos.RESULT),
}
TYPE_NAMES = {
    Imu: 'sensor_msgs/msg/Imu',
    Float64: 'std_msgs/msg/Float64',
    JointState: 'sensor_msgs/msg/JointState',
    Odometry: 'nav_msgs/msg/Odometry',
    Clock: 'rosgraph_msgs/msg/Clock',
    DiagnosticArray: 'diagnostic_msgs/msg/DiagnosticArray',
}


def spin_until(
    executor: Executor, done: Callable[[], bool], timeout_s: float = SPIN_TIMEOUT_S
) -> bool:
    """Spin until ``done()`` or the timeout; never unbounded."""
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def stamp(t_ns: int) -> Time:
    return Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def make_messages(k: int, t_ns: int, rng: np.random.Generator) -> dict[str, Any]:
    """One step of a 10 Hz roll: every topic's message, with seeded random values."""
    roll_rate = 2 * math.pi * 10.0
    imu = Imu()
    imu.header.stamp = stamp(t_ns)
    imu.header.frame_id = 'base_link'
    half = 0.5 * roll_rate * t_ns * 1e-9
    imu.orientation.w, imu.orientation.x = math.cos(half), math.sin(half)
    gyro = rng.normal(0.0, 1e-3, 3) + np.array([roll_rate, 0.0, 0.0])
    accel = rng.normal(0.0, 1e-2, 3) + np.array([0.0, 0.0, 9.80665])
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = gyro.tolist()
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (
        accel.tolist()
    )
    encoder = Float64(data=float(rng.normal()))
    joints = JointState()
    joints.header.stamp = stamp(t_ns)
    joints.name = ['gimbal_roll']
    joints.position = [float(rng.uniform(-math.pi, math.pi))]
    joints.velocity = [float(rng.normal())]
    odom = Odometry()
    odom.header.stamp = stamp(t_ns)
    odom.header.frame_id = 'map'
    odom.child_frame_id = 'base_link'
    p = rng.normal(size=3) * 100
    odom.pose.pose.position.x, odom.pose.pose.position.y, odom.pose.pose.position.z = p.tolist()
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    o = odom.pose.pose.orientation
    o.w, o.x, o.y, o.z = q.tolist()
    v, w = rng.normal(size=3), rng.normal(size=3)
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = v.tolist()
    odom.twist.twist.angular.x, odom.twist.twist.angular.y, odom.twist.twist.angular.z = w.tolist()
    out: dict[str, Any] = {
        '/imu/data': imu,
        '/gimbal/encoder_angle': encoder,
        '/gimbal/joint_states': joints,
        '/truth/odom': odom,
    }
    if k % 10 == 0:
        out['/paper/sf/correction'] = Float64(data=1.0 + float(rng.normal(0, 1e-3)))
        diag = DiagnosticArray()
        diag.header.stamp = stamp(t_ns)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name='sf_corrector', message='ok')
        status.values = [KeyValue(key='step', value=str(k))]
        diag.status = [status]
        out['/diagnostics'] = diag
    return out


def values_of(topic: str, msg: Any) -> list[float]:
    """The numbers a test compares, from an rclpy, mcap_ros2 or rosbags message."""
    if topic == '/imu/data':
        o, g, a = msg.orientation, msg.angular_velocity, msg.linear_acceleration
        return [o.w, o.x, o.y, o.z, g.x, g.y, g.z, a.x, a.y, a.z]
    if topic == '/gimbal/joint_states':
        return [msg.position[0], msg.velocity[0]]
    if topic == '/truth/odom':
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        return [p.x, p.y, p.z, o.w, o.x, o.y, o.z, v.x, v.y, v.z, w.x, w.y, w.z]
    if topic == '/clock':
        return [msg.clock.sec * 1e9 + msg.clock.nanosec]
    if topic == '/diagnostics':
        return [float(msg.status[0].values[0].value)]
    return [msg.data]


def array_values(topic: str, data: Any) -> np.ndarray:
    """The same numbers from read_bag's arrays."""
    if topic == '/imu/data':
        return np.hstack(
            [data['orientation'], data['angular_velocity'], data['linear_acceleration']]
        )
    if topic == '/gimbal/joint_states':
        return np.column_stack([data['position'], data['velocity']])
    if topic == '/truth/odom':
        return np.hstack(
            [
                data['position'],
                data['orientation'],
                data['linear_velocity'],
                data['angular_velocity'],
            ]
        )
    if topic == '/clock':
        return data['clock_ns'][:, None].astype(float)
    if topic == '/diagnostics':
        return np.array([[float(m['status'][0]['values'][0]['value'])] for m in data.messages])
    return data['data'][:, None]


def wait_for_matches(executor: Executor, recorder: Recorder, publishers: dict[str, Any]) -> None:
    """Recorder subscribed to every topic and every publisher matched to it."""
    assert spin_until(
        executor,
        lambda: (
            not recorder.poll_graph()
            and set(recorder.subscribed_topics()) == set(publishers)
            and all(p.get_subscription_count() >= 1 for p in publishers.values())
        ),
    ), f'not matched: subscribed {recorder.subscribed_topics()}'


@pytest.fixture
def executor(ros_context: Context) -> Any:
    ex = EventsExecutor(context=ros_context)
    yield ex
    ex.shutdown()


def test_round_trip_two_readers(ros_context: Context, executor: Executor, tmp_path: Path) -> None:
    bag = tmp_path / 'run'
    source = Node('source', context=ros_context)
    publishers = {t: source.create_publisher(c, t, p) for t, (c, p) in TOPICS.items()}
    recorder = Recorder(
        context=ros_context,
        parameter_overrides=[
            Parameter('output_dir', value=str(bag)),
            Parameter('topics', value=list(TOPICS)),
            Parameter('use_sim_time', value=True),
        ],
    )
    executor.add_node(source)
    executor.add_node(recorder)
    wait_for_matches(executor, recorder, publishers)

    rng = np.random.default_rng(7)
    n_steps = 100
    sent: dict[str, list[Any]] = {t: [] for t in TOPICS}
    sent_times: dict[str, list[int]] = {t: [] for t in TOPICS}
    for k in range(1, n_steps + 1):
        t_ns = 1_000_000_000 + k * 1_000_000  # 1 kHz sim time from t = 1 s
        clock = Clock(clock=stamp(t_ns))
        publishers['/clock'].publish(clock)
        sent['/clock'].append(clock)
        # The recorder's log time is its sim clock at receipt: wait for the tick to land.
        assert spin_until(executor, lambda t=t_ns: recorder.get_clock().now().nanoseconds == t)
        for topic, msg in make_messages(k, t_ns, rng).items():
            publishers[topic].publish(msg)
            sent[topic].append(msg)
            sent_times[topic].append(t_ns)
        assert spin_until(
            executor,
            lambda: all(recorder.received_counts().get(t, 0) == len(sent[t]) for t in TOPICS),
        ), f'step {k}: received {recorder.received_counts()}'
    recorder.destroy_node()
    source.destroy_node()

    # metadata.yaml: rosbag2 v9, mcap storage, no file/message compression (chunks are).
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    # Chunk compression lives inside the MCAP; a non-empty compression_format here would make
    # `ros2 bag play` use its decompressing reader, which rejects mode '' (rosbag2 writes '').
    assert info['compression_format'] == ''
    assert info['compression_mode'] == ''
    assert info['custom_data']['chunk_compression'] == 'zstd'
    assert info['message_count'] == sum(len(x) for x in sent.values())
    meta_counts = {
        x['topic_metadata']['name']: x['message_count'] for x in info['topics_with_message_count']
    }
    assert meta_counts == {t: len(x) for t, x in sent.items()}
    mcap_file = bag / info['relative_file_paths'][0]

    # MCAP summary: ros2msg schemas, per-channel offered QoS (the publishers'), zstd chunks.
    with mcap_file.open('rb') as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
    assert {s.name for s in summary.schemas.values()} == set(TYPE_NAMES.values())
    assert summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
    for channel in summary.channels.values():
        offered = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        profile = TOPICS[channel.topic][1]
        assert len(offered) == 1
        assert offered[0]['reliability'] == profile.reliability.name.lower()
        assert offered[0]['durability'] == profile.durability.name.lower()
        assert offered[0]['depth'] == profile.depth
        assert channel.message_encoding == 'cdr'

    # Reader 1: mcap_ros2 (its own CDR decoder).
    got: dict[str, list[Any]] = {t: [] for t in TOPICS}
    log_times: dict[str, list[int]] = {t: [] for t in TOPICS}
    for m in read_ros2_messages(mcap_file):
        got[m.channel.topic].append(m.ros_msg)
        log_times[m.channel.topic].append(m.log_time_ns)
        assert m.schema is not None
        assert m.schema.name == TYPE_NAMES[TOPICS[m.channel.topic][0]]
    for topic in TOPICS:
        assert [values_of(topic, x) for x in got[topic]] == [
            values_of(topic, x) for x in sent[topic]
        ]
        if topic != '/clock':  # /clock and the time source race: its log time is t or t - 1 ms
            assert log_times[topic] == sent_times[topic], topic

    # Reader 2: rosbags AnyReader, deserializing with the bag's embedded definitions.
    with AnyReader([bag]) as reader:
        assert {t: i.msgtype for t, i in reader.topics.items()} == {
            t: TYPE_NAMES[c] for t, (c, _) in TOPICS.items()
        }
        decoded: dict[str, list[Any]] = {t: [] for t in TOPICS}
        for connection, _, raw in reader.messages():
            decoded[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    for topic in TOPICS:
        assert [values_of(topic, x) for x in decoded[topic]] == [
            values_of(topic, x) for x in sent[topic]
        ]

    # read_bag: the arrays, equal to what was published (exactly: CDR keeps the bits).
    data = read_bag(bag)
    assert set(data) == set(TOPICS)
    for topic in TOPICS:
        assert len(data[topic]) == len(sent[topic])
        expected = np.array([values_of(topic, x) for x in sent[topic]])
        np.testing.assert_array_equal(array_values(topic, data[topic]), expected, err_msg=topic)
    np.testing.assert_array_equal(data['/imu/data']['stamp_ns'], sent_times['/imu/data'])
    np.testing.assert_array_equal(data['/imu/data'].log_time_ns, sent_times['/imu/data'])
    np.testing.assert_array_equal(
        data['/gimbal/encoder_angle'].log_time_ns, sent_times['/gimbal/encoder_angle']
    )


def test_discovery_picks_up_late_topics(
    ros_context: Context, executor: Executor, tmp_path: Path
) -> None:
    source = Node('source', context=ros_context)
    # A result published before the recorder exists: transient local hands it over late.
    k_pub = source.create_publisher(Float64, '/paper/sf/correction', qos.RESULT)
    k_pub.publish(Float64(data=1.000123))
    recorder = Recorder(
        context=ros_context,
        parameter_overrides=[
            Parameter('output_dir', value=str(tmp_path / 'bag')),
            Parameter('discovery_period_s', value=0.05),
        ],
    )
    executor.add_node(source)
    executor.add_node(recorder)
    assert spin_until(
        executor, lambda: recorder.received_counts().get('/paper/sf/correction') == 1
    )

    late = source.create_publisher(Float64, '/late/topic', qos.SENSOR_STREAM)
    assert spin_until(
        executor,
        lambda: (
            '/late/topic' in recorder.subscribed_topics() and late.get_subscription_count() >= 1
        ),
    )
    for i in range(5):
        late.publish(Float64(data=float(i)))
    assert spin_until(executor, lambda: recorder.received_counts().get('/late/topic') == 5)
    recorder.destroy_node()
    source.destroy_node()

    data = read_bag(
        tmp_path / 'bag',
        {'/late/topic': 'std_msgs/msg/Float64', '/paper/sf/correction': 'std_msgs/msg/Float64'},
    )
    np.testing.assert_array_equal(data['/late/topic']['data'], np.arange(5.0))
    np.testing.assert_array_equal(data['/paper/sf/correction']['data'], [1.000123])
    info = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    by_name = {
        x['topic_metadata']['name']: x['topic_metadata']
        for x in info['rosbag2_bagfile_information']['topics_with_message_count']
    }
    assert (
        by_name['/paper/sf/correction']['offered_qos_profiles'][0]['durability']
        == 'transient_local'
    )


def test_parameters_are_validated(ros_context: Context, tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match=r"recorder.compression = 'lz4' is not allowed; "
                       r"allowed: one of 'zstd', 'none'"):
        Recorder(
            context=ros_context,
            parameter_overrides=[
                Parameter('output_dir', value=str(tmp_path / 'a')),
                Parameter('compression', value='lz4'),
            ],
        )
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists already'):
        Recorder(
            context=ros_context,
            parameter_overrides=[
                Parameter('output_dir', value=str(tmp_path / 'exists')),
            ],
        )
    with pytest.raises(ParameterError, match=r'recorder.discovery_period_s must be in '
                       r'\[0.01, 60\] s, got 0.0'):
        Recorder(
            context=ros_context,
            parameter_overrides=[
                Parameter('output_dir', value=str(tmp_path / 'b')),
                Parameter('discovery_period_s', value=0.0),
            ],
        )
    with pytest.raises(ParameterError, match="recorder has no parameter 'topic'"):
        Recorder(
            context=ros_context,
            parameter_overrides=[
                Parameter('output_dir', value=str(tmp_path / 'c')),
                Parameter('topic', value=['/imu/data']),  # a misspelt name is not ignored
            ],
        )
    assert not any((tmp_path / name).exists() for name in 'abc')  # refused before any bag
    assert (
        default_output_dir(datetime(2025, 1, 31, 14, 25, 1, tzinfo=UTC)) == 'bags/20250131T142501Z'
    )


def test_the_recorder_is_a_graph_node_of_the_runner_contract(
    ros_context: Context, tmp_path: Path
) -> None:
    # its parameters are the spec block of params.py (docs/configuration.md's reference table)
    specs = {s.name: s for s in RECORDER}
    assert specs['compression'].choices == COMPRESSIONS
    recorder = Recorder(context=ros_context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'bag')),
        Parameter('topics', value=['/imu/data', 'sf/correction'])])
    try:
        assert isinstance(recorder, GraphNode)
        assert isinstance(recorder, Closable)
        assert isinstance(recorder, Failing)
        assert isinstance(recorder, Discovering)
        assert not isinstance(recorder, Source | Finishable)
        assert recorder.wanted == ('/imu/data', '/sf/correction')
        assert recorder.published == {}
        assert recorder.received == {}
    finally:
        recorder.destroy_node()


def test_sigterm_leaves_a_readable_bag(
    ros_context: Context, executor: Executor, tmp_path: Path
) -> None:
    bag = tmp_path / 'sigterm'
    env = {
        **os.environ,
        'PYTHONPATH': os.pathsep.join([str(ROOT), os.environ.get('PYTHONPATH', '')]),
    }
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'rollsf_ros.nodes.recorder',
            '--ros-args',
            '-p',
            f'output_dir:={bag}',
            '-p',
            'topics:=[/imu/data]',
            '-p',
            'discovery_period_s:=0.05',
        ],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        source = Node('source', context=ros_context)
        pub = source.create_publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
        executor.add_node(source)
        assert spin_until(executor, lambda: pub.get_subscription_count() >= 1, 30.0), 'no recorder'
        msg = Imu()
        sent = 0
        signalled_at = None
        deadline = time.monotonic() + 30.0
        while proc.poll() is None and time.monotonic() < deadline:
            msg.header.stamp = stamp(sent * 1_000_000)
            msg.angular_velocity.x = float(sent)
            pub.publish(msg)
            sent += 1
            executor.spin_once(timeout_sec=0.0005)
            if signalled_at is None and sent == 1500:
                proc.send_signal(signal.SIGTERM)  # mid-stream: publishing goes on
                signalled_at = sent
        output, _ = proc.communicate(timeout=30.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, output
    assert signalled_at is not None
    found = re.search(r'recorder: closed bag .*?: (\d+) messages; counts (\{.*\})', output)
    assert found, output
    logged = json.loads(found.group(2))['/imu/data']
    data = read_bag(bag)['/imu/data']
    assert 0 < len(data) == logged == int(found.group(1))
    assert sent > signalled_at  # the stream went on after the signal: it came mid-stream
    print(f'SIGTERM after {signalled_at} sent; recorder logged {logged}; {sent} sent in all')
    # What was recorded is a gap-free prefix of what was sent (reliable, in order).
    np.testing.assert_array_equal(
        data['angular_velocity'][:, 0], np.arange(len(data), dtype=float)
    )
