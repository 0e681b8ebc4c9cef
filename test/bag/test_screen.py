"""Times and samples a bag cannot be used with (issue 21): refused in one line, or skipped.

The bags are real MCAP files: a shipped flight copied through the project's BagWriter with
one message's log time, header stamp or IMU sample made hostile.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, read_bag, read_raw
from rollsf_ros.bag.cdr import FieldReader
from rollsf_ros.bag.screen import BagStampError, drop_nonfinite, screen_times
from rollsf_ros.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hostile import ROS_ADDRESS_SPACE, rollsf

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / 'bags' / 'gimbal_friction'  # a shipped flight, 7 s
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


def _derive(dst: Path, edit: Callable[[str, int, int, bytes], tuple[int, bytes]]) -> Path:
    """A copy of the shipped flight, (log time, bytes) of each message through `edit`."""
    raw = read_raw(SOURCE)
    index: dict[str, int] = {}
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            i = index[topic] = index.get(topic, -1) + 1
            bag.write(topic, *edit(topic, i, log_ns, data))
    return dst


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
    bag = _derive(tmp_path / 'bag', edit)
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
    bag = _derive(tmp_path / 'bag', _late)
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
    bag = _derive(tmp_path / 'bag', _stamp(3, 10**9))
    out = tmp_path / 'replay'
    done = rollsf('replay', str(bag), '--out', str(out), '--allow-partial', '--no-progress',
                  '--lanes', 'raw', 'paper', address_space=None, timeout=120)
    assert done.code == 0, done.stderr[-3000:]
    assert ('warning: ' f'{bag}: messages left out, not used (the figures are from the rest): '
            '/gimbal/joint_states: 1 stamp nanosec ≥ 10^9') in done.stderr
    counts = json.loads((out / 'report.json').read_text())['message_counts']
    assert counts['/gimbal/joint_states']['recorded'] == 7000  # the player left it out


def _nonfinite(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
    if topic == '/imu/data' and i in {3000, 4500}:
        value = math.nan if i == 3000 else math.inf
        offset = data.index(struct.pack('<d', RATE_X(data)[0]))  # angular_velocity.x
        data = data[:offset] + struct.pack('<d', value) + data[offset + 8:]
    return log_ns, data


def test_drop_nonfinite_leaves_out_only_those_samples(tmp_path: Path) -> None:
    bag = _derive(tmp_path / 'bag', _nonfinite)
    data = read_bag(bag)
    kept, dropped = drop_nonfinite(data)
    assert dropped == {'/imu/data': 2}
    imu, before = kept['/imu/data'], data['/imu/data']
    assert len(imu) == len(before) - 2
    assert math.isfinite(imu['angular_velocity'].sum())
    assert imu['stamp_ns'].tolist() == [s for i, s in enumerate(before['stamp_ns'].tolist())
                                        if i not in {3000, 4500}]
    assert kept['/truth/imu'] is data['/truth/imu']


def test_report_of_a_bag_with_nonfinite_samples_keeps_every_figure(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    clean, dirty = tmp_path / 'clean', tmp_path / 'dirty'
    assert main(['report', str(SOURCE), '--out', str(clean)]) == 0
    assert main(['report', str(_derive(tmp_path / 'bag', _nonfinite)), '--out', str(dirty)]) == 0
    text = capfd.readouterr().out
    assert 'nan' not in text.lower().replace('nan/inf', '')
    assert 'messages left out, not used (the figures are from the rest): /imu/data: 2 NaN/Inf ' \
           'sample' in text
    a = json.loads((clean / 'report.json').read_text())
    b = json.loads((dirty / 'report.json').read_text())
    assert b['skipped'] == {'/imu/data': {'nonfinite': 2}}
    assert b['message_counts']['/imu/data']['recorded'] == 7000  # what the bag holds
    assert b['true_sf_error_ppm'] == pytest.approx(a['true_sf_error_ppm'], abs=0.1)
    for name, lane in a['lanes'].items():
        other = b['lanes'][name]
        for figure in ('residual_sf_error_ppm', 'rate_error_ppm', 'final_roll_error_deg'):
            assert other[figure] is not None, (name, figure)
            assert other[figure] == pytest.approx(lane[figure], abs=0.1), (name, figure)
        assert other['budget'].keys() == lane['budget'].keys()
