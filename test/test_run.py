"""`rollsf run`, the main job, as a user runs it: outputs, bad input, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import pytest

from rollsf_ros.bag import read_bag

if TYPE_CHECKING:
    from pathlib import Path

ENV = {**os.environ, 'PYTHONUNBUFFERED': '1'}


def rollsf(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-m', 'rollsf_ros.cli', *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=300)


def test_run_writes_bag_report_and_plots(tmp_path: Path) -> None:
    proc = rollsf('run', '--duration', '6', '--no-progress', cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (bag,) = (tmp_path / 'bags').iterdir()
    assert bag.name.startswith('level_cruise_')
    for name in ('metadata.yaml', 'report.json', 'roll_error.png', 'correction.png'):
        assert (bag / name).is_file(), name
    report = json.loads((bag / 'report.json').read_text())
    assert report['lost_messages'] == 0
    for topic, counts in report['message_counts'].items():
        assert counts['recorded'] == counts['published'], topic
    assert set(report['lanes']) == {'raw', 'paper', 'kalman_aided'}
    assert 'paper' in proc.stdout
    assert 'raw' in proc.stdout
    assert 'messages lost: 0' in proc.stdout


@pytest.mark.parametrize(('args', 'needle'), [
    (['--set', 'imu_simulator.spin_rate_dps=-5'], 'imu_simulator.spin_rate_dps'),
    (['--set', 'gimbal_simulator.encoder_cpr=0'], 'gimbal_simulator.encoder_cpr'),
    (['--set', 'nonsense'], 'NODE.PARAM=VALUE'),
    (['--set', 'imu_simulator.nope=1.0'], "no parameter 'nope'"),
    (['--config', 'missing.yaml'], 'missing.yaml'),
    (['--duration', '-1'], '--duration'),
    (['--set', 'imu_simulator.profile=spin', '--set', 'imu_simulator.spin_rate_dps=12000.0'],
     'range'),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], needle: str) -> None:
    proc = rollsf('run', '--no-progress', '--duration', '1', *args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip() and 'is ignored' not in ln]
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert 'Traceback' not in proc.stderr


def test_existing_out_is_refused(tmp_path: Path) -> None:
    (tmp_path / 'taken').mkdir()
    proc = rollsf('run', '--duration', '1', '--out', 'taken', cwd=tmp_path)
    assert proc.returncode == 2
    assert 'taken already exists' in proc.stderr


def test_ctrl_c_leaves_a_valid_bag_of_everything_up_to_the_stop(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, '-m', 'rollsf_ros.cli', 'run', '--duration', '60',
                             '--out', 'bag', '--no-progress'], cwd=tmp_path, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (tmp_path / 'bag').exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(3.0)  # a few seconds of flight
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-3000:]
    assert 'interrupted at t =' in err
    report = json.loads((tmp_path / 'bag' / 'report.json').read_text())
    data = read_bag(tmp_path / 'bag')
    assert 0 < len(data['/imu/data']) < 60_000
    for topic, counts in report['message_counts'].items():
        assert counts['recorded'] == len(data[topic]), topic
    assert 'Traceback' not in err
