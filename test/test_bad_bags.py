"""Bad input to `rollsf replay` / `rollsf report`: exit 2, one line naming the file, no traceback.

And a run stopped by SIGTERM leaves a bag that reads back with every message the report
says was recorded (SIGINT: test_run.py).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from mcap.reader import make_reader

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, read_bag, read_raw
from rollsf_ros.cli import main

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / 'bags' / 'gimbal_friction'  # a shipped flight, 7 s: small and quick
ENV = {**os.environ, 'PYTHONUNBUFFERED': '1'}
IMU = 'sensor_msgs/msg/Imu'


def rollsf(capfd: pytest.CaptureFixture[str], *args: str) -> tuple[int, list[str], str]:
    """`rollsf ARGS` in this process: exit code, the non-empty stderr lines, stdout."""
    code = main(list(args))
    out, err = capfd.readouterr()
    return code, [ln for ln in err.splitlines() if ln.strip()], out


def one_error(code: int, lines: list[str], *needles: str) -> str:
    """Assert the user-error contract; return the line."""
    assert code == 2, lines
    assert len(lines) == 1, lines
    line = lines[0]
    assert line.startswith('rollsf: error: '), line
    for needle in needles:
        assert needle in line, (needle, line)
    return line


def derive(
    dst: Path,
    *,
    drop: tuple[str, ...] = (),
    retype: dict[str, str] | None = None,
    edit: Callable[[str, int, bytes], bytes] | None = None,
    source: dict[str, str] | None = None,
) -> Path:
    """A copy of the source flight, some topics dropped, retyped or edited (CDR bytes)."""
    raw = read_raw(SOURCE)
    copies = source or {}
    index: dict[str, int] = {}
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            if topic not in drop:
                bag.add_topic(topic, (retype or {}).get(topic, msgtype), qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            for target, origin in copies.items():  # the retyped topic gets another's bytes
                if topic == origin:
                    bag.write(target, log_ns, data)
            if topic in drop or topic in copies:
                continue
            i = index[topic] = index.get(topic, -1) + 1
            bag.write(topic, log_ns, edit(topic, i, data) if edit else data)
    return dst


def test_path_that_does_not_exist(capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(tmp_path / 'nope'))
        one_error(code, lines, f'{tmp_path / "nope"}: no such bag')


def test_folder_that_is_not_a_bag(capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    (tmp_path / 'notes.txt').write_text('not a bag')
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(tmp_path))
        one_error(code, lines, f'{tmp_path}: not a bag folder')


def test_metadata_that_does_not_parse(capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9\n  bad: [')
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(bag))
        one_error(code, lines, f'{bag / "metadata.yaml"}: metadata.yaml does not parse', 'line 2')


def test_truncated_mcap_offers_its_readable_part(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    mcap = bag / 'gimbal_friction.mcap'
    total = sum(len(td) for td in read_bag(bag).values())
    os.truncate(mcap, mcap.stat().st_size * 3 // 5)
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(bag), '--out', str(tmp_path / command))
        line = one_error(code, lines, f'{mcap}: truncated (no MCAP footer', '--allow-partial')
        readable = int(line.split('; ')[1].split(' of ')[0])
        assert 0 < readable < total, line
        assert f'{readable} of {total} messages could be read' in line
    partial = read_bag(bag, allow_partial=True)
    assert sum(len(td) for td in partial.values()) == readable
    out = tmp_path / 'replayed'
    code, lines, stdout = rollsf(
        capfd,
        'replay',
        str(bag),
        '--allow-partial',
        '--out',
        str(out),
        '--no-progress',
        '--lanes',
        'raw',
        'paper',
    )
    assert code == 0, lines
    assert any('damaged; replaying the readable part' in ln for ln in lines)
    # The replay used every readable sensor message, no more.
    replayed = read_bag(out, ['/imu/data', '/gimbal/imu'])
    for topic in ('/imu/data', '/gimbal/imu'):
        assert len(replayed[topic]) == len(partial[topic]), topic
    code, lines, stdout = rollsf(
        capfd, 'report', str(bag), '--allow-partial', '--out', str(tmp_path / 'report')
    )
    assert code == 0, lines
    assert 'PARTIAL' in stdout
    assert json.loads((tmp_path / 'report' / 'report.json').read_text())['partial'] is True


def test_corrupt_mcap(capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    mcap = bag / 'gimbal_friction.mcap'
    with mcap.open('rb') as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    chunk = summary.chunk_indexes[len(summary.chunk_indexes) // 2]
    # Zero the start of a chunk's compressed data (its zstd frame header): the frame does
    # not decompress. (Damage elsewhere in a chunk is caught by its CRC: test/bag/; in the
    # message index between chunks it does not matter.)
    start = chunk.chunk_start_offset + 1 + 8 + 8 + 8 + 8 + 4 + 4 + len(chunk.compression) + 8
    data = bytearray(mcap.read_bytes())
    data[start : start + 64] = bytes(64)
    mcap.write_bytes(bytes(data))
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(bag), '--out', str(tmp_path / command))
        one_error(
            code, lines, f'{mcap}: corrupt (chunk ', 'messages could be read', '--allow-partial'
        )


def test_recording_killed_without_closing(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """What SIGKILL leaves: no metadata.yaml, no MCAP footer."""
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    (bag / 'metadata.yaml').unlink()
    mcap = bag / 'gimbal_friction.mcap'
    os.truncate(mcap, mcap.stat().st_size * 3 // 4)
    code, lines, _ = rollsf(capfd, 'report', str(bag), '--out', str(tmp_path / 'r'))
    one_error(code, lines, f'{bag}: not a complete bag: no metadata.yaml', '--allow-partial')
    code, lines, stdout = rollsf(
        capfd, 'report', str(bag), '--allow-partial', '--out', str(tmp_path / 'r')
    )
    assert code == 0, lines
    assert 'PARTIAL' in stdout


def test_bag_without_the_topics_the_estimator_needs(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bag = derive(tmp_path / 'bag', drop=('/gimbal/imu',))
    code, lines, _ = rollsf(capfd, 'replay', str(bag), '--out', str(tmp_path / 'o'))
    one_error(code, lines, f'{bag}: the estimator needs /gimbal/imu, which the bag does not have')
    # A report needs none of them in particular: it says what the bag has.
    code, lines, _ = rollsf(capfd, 'report', str(bag), '--out', str(tmp_path / 'r'))
    assert code == 0, lines
    empty = derive(tmp_path / 'empty', drop=tuple(read_raw(SOURCE, []).available))
    code, lines, _ = rollsf(capfd, 'report', str(empty), '--out', str(tmp_path / 'r2'))
    one_error(code, lines, f'{empty}: nothing to report')


def test_bag_with_a_needed_topic_of_another_type(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bag = derive(
        tmp_path / 'bag',
        retype={'/gimbal/joint_states': IMU},
        source={'/gimbal/joint_states': '/gimbal/imu'},
    )
    want = (
        'wrong message type: /gimbal/joint_states is sensor_msgs/msg/Imu, expected '
        'sensor_msgs/msg/JointState'
    )
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(bag), '--out', str(tmp_path / command))
        one_error(code, lines, f'{bag}: {want}')


def _restamp(data: bytes, ns: int) -> bytes:
    out = bytearray(data)
    struct.pack_into('<iI', out, 4, *divmod(ns, 1_000_000_000))  # after the CDR header
    return bytes(out)


def test_bag_whose_stamps_repeat_and_go_backwards(
    capfd: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """The samples are dropped (an identical repeat merged), counted and said; exit 0."""
    kept: dict[int, bytes] = {}

    def edit(topic: str, i: int, data: bytes) -> bytes:
        if topic != '/imu/data':
            return data
        kept[i] = data
        if i == 3000:  # 3 ms back: two samples before
            sec, nanosec = struct.unpack_from('<iI', data, 4)
            return _restamp(data, sec * 1_000_000_000 + nanosec - 3_000_000)
        if i == 4000:  # the driver sent the last message again
            return kept[3999]
        return data

    bag = derive(tmp_path / 'bag', edit=edit)
    code, lines, out = rollsf(capfd, 'report', str(bag), '--out', str(tmp_path / 'report'))
    assert code == 0, lines
    assert ('stamps out of order on /imu/data: 1 repeated (1 of them identical repeats, '
            'merged), 1 backwards: those samples dropped, the rest used') in ' '.join(
                out.split())
    report = json.loads((tmp_path / 'report' / 'report.json').read_text(encoding='utf-8'))
    imu = report['streams']['/imu/data']
    assert imu['stamps_dropped'] == {'repeated': 1, 'merged': 1, 'backwards': 1}
    assert imu['count'] == 7000 - 2
    code, lines, _ = rollsf(capfd, 'replay', str(bag), '--out', str(tmp_path / 'replay'),
                            '--no-progress')
    assert code == 0, lines
    said = [s for d in read_bag(tmp_path / 'replay', ['/diagnostics'])['/diagnostics'].messages
            for s in d['status'] if s['name'] == '/raw/sins_integrator']
    reasons = [s['message'].split(' at ')[0] for s in said]
    assert reasons.count('stamp_backwards') == 1
    assert reasons.count('stamp_repeat_merged') == 1


def test_a_stream_that_cannot_be_used(capfd: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Every /imu/data message at one stamp (a driver that does not stamp): one line, exit 2."""
    bag = derive(tmp_path / 'bag',
                 edit=lambda topic, _i, data: _restamp(data, 0) if topic == '/imu/data' else data)
    for command in ('replay', 'report'):
        code, lines, _ = rollsf(capfd, command, str(bag), '--out', str(tmp_path / command))
        one_error(code, lines, f'{bag}: /imu/data cannot be used: its 7000 messages have fewer '
                  'than two increasing header stamps')
        assert not (tmp_path / command).exists()


def test_a_real_process_prints_one_line_and_no_traceback(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    mcap = bag / 'gimbal_friction.mcap'
    os.truncate(mcap, mcap.stat().st_size // 2)
    proc = subprocess.run(
        [sys.executable, '-m', 'rollsf_ros.cli', 'replay', str(bag)],
        cwd=tmp_path,
        env=ENV,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f'rollsf: error: {mcap}: truncated'), lines[0]
    assert 'Traceback' not in proc.stderr
    assert not (tmp_path / 'bags').exists()  # nothing written


def test_sigterm_during_run_leaves_every_message_recorded(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'rollsf_ros.cli',
            'run',
            '--duration',
            '60',
            '--out',
            'bag',
            '--no-progress',
        ],
        cwd=tmp_path,
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not (tmp_path / 'bag').exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(3.0)  # a few seconds of flight
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err[-3000:]  # 128 + SIGTERM
    assert 'interrupted at t =' in err
    assert 'Traceback' not in err
    report = json.loads((tmp_path / 'bag' / 'report.json').read_text())
    data = read_bag(tmp_path / 'bag')  # closed properly: reads back whole
    assert 0 < len(data['/imu/data']) < 60_000
    recorded = {t: c['recorded'] for t, c in report['message_counts'].items()}
    assert recorded == {t: len(td) for t, td in data.items()}
    assert report['lost_messages'] == 0  # the source stops; the graph drains into the bag
