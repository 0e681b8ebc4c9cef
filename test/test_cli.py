"""The `rollsf` command: `budget` text and JSON, and one-line user errors (exit code 2)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rollsf_ros.cli import main

ROOT = Path(__file__).resolve().parents[1]


def test_budget_text(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['budget']) == 0
    out = capsys.readouterr().out
    # The paper's printed figures, the as-printed recomputation and the corrected ones.
    for figure in (
        '21.25',
        '4590',
        '36730',
        '0.363',
        '0.726',
        '0.0934',  # paper
        '0.06162',
        '13.31',
        '106.5',
        '37.99',
        '62.41',  # Table 2 corrected
        '0.3672',
        '171',
        '77.8',
        '42.8',
        '71.5 %',
        '87.0 %',
        '92.9 %',
    ):
        assert figure in out, figure
    for unit in (' km ', ' ° ', 'ppm', '°/s'):
        assert unit in out
    # Columns line up: in each of the three tables the header and body rows (right-aligned
    # numbers, last column never empty) end in the same column.
    lines = out.splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(('quantity ', 'case '))]
    assert len(starts) == 3
    for i in starts:
        block = [lines[i]]
        for line in lines[i + 1 :]:
            if line.startswith('  * '):
                break
            block.append(line)
        assert len(block) >= 4
        assert {len(line) for line in block} == {len(lines[i])}


def test_budget_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['budget', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    rows = {r['quantity']: r for r in data['table2']['rows']}
    assert rows['lateral_error']['paper'] == [21.25, 4590.0, 36730.0]
    assert rows['lateral_error']['as_printed'][0] == pytest.approx(21.25, abs=0.005)
    assert rows['lateral_error']['corrected'][2] == pytest.approx(106.5, abs=0.05)
    assert data['headline']['as_printed']['correction_error'] == pytest.approx(0.093, abs=5e-4)
    first = data['headline']['corrected'][0]
    assert (first['spin_rate_dps'], first['residual_rate_dps']) == (900.0, 300.0)
    assert first['correction_error'] == pytest.approx(1.71e-4, abs=1e-6)


def test_budget_options(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                'budget',
                '--json',
                '--sf-error-ppm',
                '300',
                '--times-s',
                '10',
                '30',
                '--headline-spin-rates-dps',
                '1800',
            ]
        )
        == 0
    )
    data = json.loads(capsys.readouterr().out)
    roll = data['table2']['rows'][0]
    # 300 ppm · 3600 °/s · 10 s = 10.8°; the paper has no 30 s column.
    assert roll['corrected'][0] == pytest.approx(10.8)
    assert roll['paper'] == [21.6, None]
    assert [c['spin_rate_dps'] for c in data['headline']['corrected']] == [1800.0, 1800.0]


@pytest.mark.parametrize(
    'argv',
    [
        ['budget', '--period-s', 'abc'],
        ['budget', '--period-s', '-1'],
        ['budget', '--times-s', '0'],
        ['budget', '--spin-rate-dps', 'nan'],
        ['budget', '--sf-error-ppm', '1e9'],
        ['budget', '--bogus'],
        ['frobnicate'],
        [],
    ],
)
def test_user_error_is_one_line_exit_2(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith('rollsf: error: ')


def test_help_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['budget', '--help']) == 0
    assert '--spin-rate-dps' in capsys.readouterr().out


def test_module_entry_point() -> None:
    env = {**os.environ, 'PYTHONPATH': str(ROOT)}
    ok = subprocess.run(
        [sys.executable, '-m', 'rollsf_ros.cli', 'budget'],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    assert '36730' in ok.stdout
    bad = subprocess.run(
        [sys.executable, '-m', 'rollsf_ros.cli', 'budget', '--period-s', 'x'],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert bad.returncode == 2
    assert bad.stderr.splitlines() == [
        "rollsf: error: argument --period-s: must be a finite number in (0, 1000000], got 'x'"
    ]
    assert 'Traceback' not in bad.stderr


@pytest.mark.parametrize(
    'sets',
    [
        ['imu_simulator.maneuver_g=50.0'],  # a weave on a level cruise
        ['imu_simulator.profile=spin_cone', 'imu_simulator.spin_rate_dps=100.0'],
    ],
)
def test_a_flight_the_models_reject_is_one_line_exit_2(
    sets: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # parameters each valid alone that make no flight together: refused before any node runs
    argv = ['run', '--duration', '1', '--out', str(tmp_path / 'bag')]
    for s in sets:
        argv += ['--set', s]
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith('rollsf: error: imu_simulator: ')
    assert not (tmp_path / 'bag').exists()


@pytest.mark.parametrize(
    ('sets', 'needle'),
    [
        (['rollsf.lanes=[raw, fast]'], "rollsf.lanes: lane 'fast' has no method: set one under "
         '/fast/sf_corrector (method: paper) or --set /fast/sf_corrector.method=paper'),
        (['/nowhere/sf_corrector.period_s=1.0'], "'nowhere' is not a lane of this run"),
    ],
)
def test_a_lane_without_a_method_is_one_line_exit_2(
    sets: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ['run', '--duration', '1', '--out', str(tmp_path / 'bag')]
    for s in sets:
        argv += ['--set', s]
    assert main(argv) == 2
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f'rollsf: error: {needle}'] or (
        len(lines) == 1 and needle in lines[0]), lines
    assert not (tmp_path / 'bag').exists()


def test_params_writes_each_lanes_own_sections(tmp_path: Path) -> None:
    import yaml

    out = tmp_path / 'params.yaml'
    argv = ['params', '--out', str(out), '--set', 'rollsf.lanes=[raw, paper, paper_1s]',
            '--set', '/paper_1s/sf_corrector.method=paper',
            '--set', '/paper_1s/sf_corrector.period_s=1.0']
    assert main(argv) == 0
    doc = yaml.safe_load(out.read_text())
    fast = doc['/paper_1s/sf_corrector']['ros__parameters']
    assert (fast['method'], fast['period_s']) == ('paper', 1.0)
    assert doc['/paper_1s/sins_integrator']['ros__parameters']['correction_period_s'] == 1.0
    assert doc['/paper/sf_corrector']['ros__parameters']['period_s'] == 5.0
    assert doc['/paper/sins_integrator']['ros__parameters']['correction_period_s'] == 5.0
    assert '/raw/sf_corrector' not in doc
    # the file reads back into the same lanes (its node keys are the lanes' sections)
    config_file = tmp_path / 'again.yaml'
    sections = {k: {'ros__parameters': {n: x for n, x in v['ros__parameters'].items()
                                         if n != 'use_sim_time'}}  # a ROS built-in
                for k, v in doc.items() if k.endswith('sf_corrector')}
    config_file.write_text(yaml.safe_dump({
        **sections,
        'rollsf': {'ros__parameters': {'lanes': ['raw', 'paper', 'paper_1s']}}}))
    from rollsf_ros.run_config import load_config

    again = load_config(config_file)
    assert again.period('paper_1s') == 1.0
    assert again.method('paper_1s') == 'paper'
