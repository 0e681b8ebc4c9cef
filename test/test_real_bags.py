"""The CLI on real bags from other people's drivers: `rollsf report` and `rollsf replay`.

The bags (``../shared/realbags``, robot_localization's test bags) are ROS 1; the sqlite3
conversion is made here with rosbags' own converter.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest
from rosbags.convert import convert

from rollsf_ros.cli import main

if TYPE_CHECKING:
    from pathlib import Path

REMAP = {'test1.bag': [], 'test3.bag': ['--remap', '/ardrone/imu:=/imu/data']}
IMU_COUNT = {'test1.bag': 11865, 'test3.bag': 25217}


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
