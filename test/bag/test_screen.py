"""Times and samples a bag cannot be used with (issue 21): refused in one line, or skipped.

The bags are real MCAP files: a shipped flight copied through the project's BagWriter with
one message's log time, header stamp or IMU sample made hostile.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from rollsf_ros.bag.cdr import FieldReader
from rollsf_ros.bag.screen import BagStampError, screen_times
from rollsf_ros.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hostile import ROS_ADDRESS_SPACE, derive_bag, rollsf

if TYPE_CHECKING:
    from collections.abc import Callable

IMU = 'sensor_msgs/msg/Imu'
RATE_X = FieldReader(IMU, ('angular_velocity.x',))


def _imu(sec: int, nanosec: int) -> bytes:
    """An Imu's CDR bytes with this header stamp (little-endian, empty frame id)."""
    head = struct.pack('<4siII', b'\x00\x01\x00\x00', sec, nanosec, 1) + b'\x00'
    return head + bytes(-len(head) % 8 + 8 * (4 + 9 + 3 + 9 + 3 + 9) + 4)


def test_usable_times_pass_unchanged() -> None:
    messages = [('/imu/data', 10, _imu(1, 5)), ('/x', 11, b'\x00\x01\x00\x00')]
    kept, skipped = screen_times(messages, {'/imu/data': IMU}, Path('b'), allow_partial=False)
    assert kept == messages
    assert skipped == {}


@pytest.mark.parametrize(
    ('log_ns', 'sec', 'nanosec', 'said', 'fault'),
    [
        (2**63, 1, 0, 'log time 9223372036854775808 ns is past 2262', 'log_time'),
        (2**64 - 1, 1, 0, 'log time 18446744073709551615 ns is past 2262', 'log_time'),
        (10, 1, 10**9, 'header stamp nanosec = 1000000000 is not below 10^9', 'nanosec'),
        (10, 1, 2**32 - 1, 'header stamp nanosec = 4294967295 is not below 10^9', 'nanosec'),
        (10, -1, 0, 'header stamp sec = -1 is negative (before 1970)', 'negative_sec'),
    ],
)
def test_a_bad_time_is_refused_naming_topic_and_index_or_skipped(
        log_ns: int, sec: int, nanosec: int, said: str, fault: str) -> None:
    messages = [('/imu/data', 1, _imu(0, 1)), ('/x', 2, b''), ('/imu/data', 3, _imu(0, 2)),
                ('/imu/data', log_ns, _imu(sec, nanosec)), ('/imu/data', 4, _imu(0, 3))]
    types = {'/imu/data': IMU, '/x': 'std_msgs/msg/String'}
    with pytest.raises(BagStampError) as err:
        screen_times(messages, types, Path('b'), allow_partial=False)
    assert str(err.value).startswith(f'b: /imu/data message 3 of 4: {said}')
    assert str(err.value).endswith('(1 such on /imu/data); run again with --allow-partial to '
                                   'skip them')
    kept, skipped = screen_times(messages, types, Path('b'), allow_partial=True)
    assert kept == [m for i, m in enumerate(messages) if i != 3]
    assert skipped == {'/imu/data': {fault: 1}}


def test_a_big_endian_stamp_is_read_in_its_byte_order() -> None:
    good = struct.pack('>4siI', b'\x00\x00\x00\x00', 5, 999_999_999)
    bad = struct.pack('>4siI', b'\x00\x00\x00\x00', 5, 10**9)
    types = {'/c': 'rosgraph_msgs/msg/Clock'}
    assert screen_times([('/c', 1, good)], types, Path('b'), allow_partial=False)[1] == {}
    assert screen_times([('/c', 1, bad)], types, Path('b'), allow_partial=True)[1] == {
        '/c': {'nanosec': 1}}


def _stamp(sec: int, nanosec: int) -> Callable[[str, int, int, bytes], tuple[int, bytes]]:
    def edit(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
        if topic == '/gimbal/joint_states' and i == 99:
            data = data[:4] + struct.pack('<iI', sec, nanosec) + data[12:]
        return log_ns, data
    return edit


def _late(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
    return (log_ns + 2**63 if topic == '/imu/data' and i == 4999 else log_ns), data


@pytest.mark.parametrize(
    ('edit', 'said'),
    [
        (_late, '/imu/data message 5000 of 7000: log time '),
        (_stamp(3, 10**9), '/gimbal/joint_states message 100 of 7001: header stamp nanosec = '
                           '1000000000 is not below 10^9'),
        (_stamp(-5, 0), '/gimbal/joint_states message 100 of 7001: header stamp sec = -5 is '
                        'negative'),
    ],
)
def test_report_and_replay_refuse_a_bad_time_in_one_line(
        tmp_path: Path, edit: Callable[[str, int, int, bytes], tuple[int, bytes]],
        said: str) -> None:
    bag = derive_bag(tmp_path / 'bag', edit)
    for command in ('report', 'replay'):
        out = tmp_path / f'{command}_out'
        line = rollsf(command, str(bag), '--out', str(out),
                      address_space=ROS_ADDRESS_SPACE).refused()
        assert said in line, line
        assert line.endswith('run again with --allow-partial to skip them')
        assert not out.exists()
    assert not (bag / 'report.json').exists()


def test_report_with_allow_partial_skips_and_counts_a_bad_time(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    bag = derive_bag(tmp_path / 'bag', _late)
    out = tmp_path / 'report'
    assert main(['report', str(bag), '--out', str(out), '--allow-partial']) == 0
    text = capfd.readouterr().out
    assert ('messages left out, not used (the figures are from the rest): /imu/data: 1 log '
            'time past 2262') in text
    report = json.loads((out / 'report.json').read_text())
    assert report['skipped'] == {'/imu/data': {'log_time': 1}}
    assert report['partial'] is False  # nothing is damaged
    assert report['message_counts']['/imu/data']['recorded'] == 6999


def test_replay_with_allow_partial_skips_a_bad_stamp(tmp_path: Path) -> None:
    bag = derive_bag(tmp_path / 'bag', _stamp(3, 10**9))
    out = tmp_path / 'replay'
    done = rollsf('replay', str(bag), '--out', str(out), '--allow-partial', '--no-progress',
                  '--lanes', 'raw', 'paper', address_space=None, timeout=120)
    assert done.code == 0, done.stderr[-3000:]
    assert ('warning: ' f'{bag}: messages left out, not used (the figures are from the rest): '
            '/gimbal/joint_states: 1 stamp nanosec ≥ 10^9') in done.stderr
    counts = json.loads((out / 'report.json').read_text())['message_counts']
    assert counts['/gimbal/joint_states']['recorded'] == 7000  # the player left it out
