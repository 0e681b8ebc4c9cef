"""The CDR layout codec of the nodes' raw subscriptions and publishers (`rollsf_ros.bag.cdr`).

A template's bytes must be those a typed publisher sends (the recorder stores them: bags
byte-equal whichever way a node publishes); rosbags' serializer writes exactly those
(zero padding, nothing after the end), so it is the reference here.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros.bag import jazzy_typestore
from rollsf_ros.bag.cdr import FieldReader, MessageTemplate, canonical

IMU = 'sensor_msgs/msg/Imu'
JOINT = 'sensor_msgs/msg/JointState'
ODOM = 'nav_msgs/msg/Odometry'


def _imu(frame: str = 'base_link') -> Imu:
    msg = Imu()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_000, 123_456_789
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = 62.8, -0.1, 0.2
    msg.linear_acceleration.x = 9.81
    msg.linear_acceleration.y, msg.linear_acceleration.z = -0.5, 1.5
    return msg


def _odometry() -> Odometry:
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = 'odom', 'base_link'
    msg.header.stamp.sec = 7
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = 1.0, 2.0, 3.0
    pose.orientation.w, pose.orientation.x = 0.6, 0.8
    msg.twist.twist.linear.y, msg.twist.twist.angular.x = -4.0, 62.8
    return msg


MESSAGES: list[tuple[str, Any]] = [
    (IMU, _imu()),
    (IMU, _imu('gimbal_platform')),
    (JOINT, JointState(name=['platform_roll'], position=[1.25])),
    (JOINT, JointState(name=['platform_roll'])),
    (ODOM, _odometry()),
    ('std_msgs/msg/Float64', Float64(data=0.999)),
    ('rosgraph_msgs/msg/Clock', Clock()),
]


@pytest.mark.parametrize(('msgtype', 'msg'), MESSAGES)
def test_canonical_bytes_are_those_of_the_reference_serializer(msgtype: str, msg: Any) -> None:
    store = jazzy_typestore()
    raw = canonical(serialize_message(msg), msgtype)
    assert store.serialize_cdr(store.deserialize_cdr(raw, msgtype), msgtype) == raw


def test_canonical_drops_what_rclpy_leaves_after_a_joint_state() -> None:
    raw = serialize_message(JointState(name=['platform_roll'], position=[1.25]))
    assert len(raw) == 76  # rclpy's size bound; the message ends at 68 bytes
    assert len(canonical(raw, JOINT)) == 68


def test_a_reader_gives_the_fields_of_every_layout() -> None:
    read = FieldReader(IMU, ('stamp', 'angular_velocity.x', 'linear_acceleration'))
    for frame in ('base_link', 'gimbal_platform', 'base_link', 'x'):  # layouts alternate
        raw = canonical(serialize_message(_imu(frame)), IMU)
        assert read(raw) == (1_700_000_000_123_456_789, 62.8, 9.81, -0.5, 1.5)


def test_a_reader_gives_an_element_and_nan_for_an_empty_sequence() -> None:
    read = FieldReader(JOINT, ('stamp', 'position'))
    full = JointState(name=['platform_roll'], position=[1.25])
    full.header.stamp.sec = 2
    assert read(canonical(serialize_message(full), JOINT)) == (2_000_000_000, 1.25)
    ns, angle = read(canonical(serialize_message(JointState(name=['platform_roll'])), JOINT))
    assert ns == 0
    assert math.isnan(angle)
    orientation = FieldReader(ODOM, ('orientation.x', 'orientation.w'))
    assert orientation(canonical(serialize_message(_odometry()), ODOM)) == (0.8, 0.6)


def test_a_template_writes_what_the_typed_message_serializes_to() -> None:
    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = 'odom', 'base_link'
    write = MessageTemplate(ODOM, serialize_message(odom), (
        'stamp', 'position', 'orientation', 'linear_velocity', 'angular_velocity'))
    expected = canonical(serialize_message(_odometry()), ODOM)
    values = (7_000_000_000, 1.0, 2.0, 3.0, 0.8, 0.0, 0.0, 0.6, 0.0, -4.0, 0.0, 62.8, 0.0, 0.0)
    assert write(*values) == expected
    imu = MessageTemplate(IMU, serialize_message(_imu()), ('stamp', 'angular_velocity.x'))
    first = imu(5, 1.0)
    assert imu(1_700_000_000_123_456_789, 62.8) == canonical(serialize_message(_imu()), IMU)
    assert first != imu(5, 2.0)  # each call's bytes are its own


@pytest.mark.parametrize(('fields', 'says'), [
    (('stamp', 'angular_rate'), "no field 'angular_rate'"),
    (('angular_velocity.w',), "no field 'angular_velocity.w'"),
    (('linear_acceleration', 'stamp'), 'not in message order'),
])
def test_bad_fields_are_named(fields: tuple[str, ...], says: str) -> None:
    with pytest.raises(ValueError, match=says):
        FieldReader(IMU, fields)(canonical(serialize_message(_imu()), IMU))


def test_a_template_writes_no_absent_field_and_no_second_time() -> None:
    empty = serialize_message(JointState(name=['platform_roll']))
    with pytest.raises(ValueError, match='a time and then floats'):
        MessageTemplate(JOINT, empty, ('stamp', 'position'))


def test_big_endian_cdr_is_refused_by_name() -> None:
    raw = bytearray(canonical(serialize_message(_imu()), IMU))
    raw[1] = 0
    with pytest.raises(ValueError, match='not little-endian plain CDR'):
        FieldReader(IMU, ('stamp',))(bytes(raw))
