"""Where a run writes, and what it refuses: one line naming the thing and the fix, exit 2.

`--out` inside a read-only folder or under a file, a disk that fills while recording,
settings a replay cannot honour, and the parameters file of `rollsf params`.
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest
import yaml

from rollsf_ros.bag import BagWriter, read_bag
from rollsf_ros.cli import main
from rollsf_ros.flight.checks import check_flight, lowest_imu_rate_hz
from rollsf_ros.flight.simulators import gimbal_config
from rollsf_ros.graph import flight_nodes
from rollsf_ros.models.gimbal import Gimbal
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from collections.abc import Iterator

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'paper_3600'


def _errors(err: str) -> list[str]:
    """The lines a user reads as errors (the nodes' [INFO]/[WARN] logs aside)."""
    return [ln for ln in err.splitlines() if ln.startswith('rollsf: error')]


def _one_line(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith('rollsf: error: '), lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert 'Traceback' not in err
    return lines[0]


@contextlib.contextmanager
def _mounted_tmpfs(where: Path, options: str) -> Iterator[Path]:
    """A small tmpfs at `where` (root only), unmounted after; skip where it cannot be."""
    where.mkdir()
    if os.geteuid() != 0:
        pytest.skip('mounting a tmpfs needs root')
    proc = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(where)],
                          capture_output=True, text=True, timeout=30)
    if proc.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {proc.stderr.strip()}')
    try:
        yield where
    finally:
        subprocess.run(['umount', str(where)], capture_output=True, timeout=30, check=True)


@pytest.mark.parametrize('command', ['run', 'replay'])
def test_out_under_a_file_is_one_line(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / 'afile').write_text('x')
    out = tmp_path / 'afile' / 'sub' / 'bag'
    argv = ['run', '--duration', '1'] if command == 'run' else ['replay', str(BAG)]
    assert main([*argv, '--no-progress', '--out', str(out)]) == 2
    _one_line(capsys, 'afile is a file, not a folder', '--out')
    assert (tmp_path / 'afile').read_text() == 'x'


@pytest.mark.parametrize('command', ['run', 'replay'])
def test_out_in_a_read_only_folder_is_one_line(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # root ignores file modes: a read-only mount is read-only for root too
    with _mounted_tmpfs(tmp_path / 'ro', 'ro,size=1m') as ro:
        argv = ['run', '--duration', '1'] if command == 'run' else ['replay', str(BAG)]
        assert main([*argv, '--no-progress', '--out', str(ro / 'bag')]) == 2
        _one_line(capsys, str(ro / 'bag'), 'Read-only file system', 'writable --out')
        assert not any(ro.iterdir())


def test_a_disk_that_fills_stops_the_run_with_a_readable_bag(tmp_path: Path) -> None:
    with _mounted_tmpfs(tmp_path / 'small', 'size=2m') as small:
        proc = subprocess.run(
            [sys.executable, '-m', 'rollsf_ros.cli', 'run', '--duration', '30', '--no-progress',
             '--out', str(small / 'bag')],
            capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr[-3000:]
        assert 'Traceback' not in proc.stderr
        (line,) = _errors(proc.stderr)
        assert 'disk full' in line
        assert 'recording stopped at t = ' in line
        assert 'free space or choose another --out' in line
        stopped = float(line.split('recording stopped at t = ')[1].split(' s')[0])
        assert 0.0 < stopped < 30.0
        data = read_bag(small / 'bag')  # closed: readable without allow_partial
        stamps = data['/imu/data']['stamp']
        assert 0 < len(stamps) < 30_000
        assert stamps[-1] <= stopped + 0.5
        report = json.loads((small / 'bag' / 'report.json').read_text())
        assert report['duration_s'] == pytest.approx(stamps[-1] - stamps[0], abs=0.05)
        assert 'messages lost:' in proc.stdout


def test_a_write_that_fails_mid_run_stops_it_cleanly(
    tmp_path: Path, capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """ENOSPC simulated at the writer boundary: a disk filled between two free-space polls."""
    real_write = BagWriter.write
    calls = [0]

    def write(self: BagWriter, topic: str, timestamp_ns: int, data: bytes) -> None:
        calls[0] += 1
        if calls[0] > 3000:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_write(self, topic, timestamp_ns, data)

    monkeypatch.setattr(BagWriter, 'write', write)
    out = tmp_path / 'bag'
    assert main(['run', '--duration', '10', '--no-progress', '--out', str(out)]) == 2
    (line,) = _errors(capfd.readouterr().err)
    assert 'a write failed (No space left on device)' in line
    assert 'recording stopped at t = ' in line
    data = read_bag(out)
    assert sum(len(td) for td in data.values()) == 3000
    assert (out / 'report.json').is_file()


def test_replay_refuses_simulator_settings(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    for node in ('imu_simulator', 'gimbal_simulator'):
        argv = ['replay', str(BAG), '--out', str(tmp_path / 'r'), '--set', f'{node}.seed=5']
        assert main(argv) == 2
        _one_line(capsys, f'{node}.seed=5', f'a replay does not run the {node}', 'rollsf run')
    assert not (tmp_path / 'r').exists()


def test_an_imu_rate_the_gimbal_cannot_follow_is_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / 'bag'
    assert main(['run', '--duration', '1', '--set', 'imu_simulator.rate_hz=50.0',
                 '--out', str(out)]) == 2
    _one_line(capsys, 'imu_simulator.rate_hz = 50.0 Hz', 'set imu_simulator.rate_hz to 75.4')
    assert not out.exists()


def test_the_lowest_imu_rate_is_the_gimbal_models_own_bound() -> None:
    gimbal = load_config().gimbal_simulator
    lowest = lowest_imu_rate_hz(gimbal)
    assert lowest == pytest.approx(75.398, abs=1e-3)
    rng = np.random.default_rng(1)
    Gimbal(gimbal_config(gimbal), 1.0 / (lowest * 1.0001), rng, 0.0)  # accepted
    with pytest.raises(ValueError, match='substeps'):
        Gimbal(gimbal_config(gimbal), 1.0 / (lowest * 0.9999), rng, 0.0)
    check_flight(load_config(sets=['imu_simulator.rate_hz=75.4']))
    with pytest.raises(ParameterError, match='rate_hz'):
        check_flight(load_config(sets=['imu_simulator.rate_hz=75.3']))


def test_a_ground_calibration_shorter_than_three_swings_is_refused_before_the_flight() -> None:
    check_flight(load_config(sets=['gimbal_simulator.ground_calibration_s=7.5']))
    with pytest.raises(ParameterError,
                       match=r'^gimbal_simulator\.ground_calibration_s must be 0 \(off\) or at '
                             r'least 3 swing periods \(7\.5 s\), got 7\.0$'):
        check_flight(load_config(sets=['gimbal_simulator.ground_calibration_s=7.0']))


def test_a_period_longer_than_the_flight_is_said(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    # A warning, not a refusal: the raw lane, the truth and the recording are still worth
    # having, and the bag can be replayed with a shorter period.
    assert main(['run', '--duration', '1', '--no-progress', '--out', str(tmp_path / 'b')]) == 0
    err = capfd.readouterr().err
    warnings = [ln for ln in err.splitlines() if ln.startswith('rollsf: warning')]
    assert warnings == [
        'rollsf: warning: sf_corrector.period_s = 5.0 s is longer than the 1 s flight: no '
        'correction interval closes and the paper, kalman_aided lane(s) stay uncorrected; '
        'lower sf_corrector.period_s or fly longer'
    ]


def test_params_writes_the_graph_parameters_file(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'flight_params.yaml'
    assert main(['params', '--set', 'imu_simulator.speed_mps=300.0', '--out', str(out)]) == 0
    doc = yaml.safe_load(out.read_text())
    config = load_config(sets=['imu_simulator.speed_mps=300.0'])
    specs = flight_nodes(config, tmp_path / 'unused')
    assert set(doc) == {s.fqn for s in specs}
    for spec in specs:
        want = {k: v for k, v in spec.parameters.items() if k != 'output_dir'}
        assert doc[spec.fqn]['ros__parameters'] == want, spec.fqn
    lane = doc['/paper/sins_integrator']['ros__parameters']
    # the lane starts as the flight does, flying north at 300 m/s (ENU: body x along y),
    # not at rest with its nose east (the integrator's own defaults); by default along the
    # leveled axis, whose heading and pitch errors are a fraction of a degree
    velocity = np.asarray(lane['initial_velocity'])
    assert np.linalg.norm(velocity) == pytest.approx(300.0, abs=1e-6)
    assert 0.0 < math.degrees(math.acos(velocity[1] / 300.0)) < 0.5
    assert lane['initial_attitude'] != pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-3)
    perfect = tmp_path / 'perfect.yaml'
    assert main(['params', '--set', 'imu_simulator.speed_mps=300.0', '--set',
                 'imu_simulator.alignment=perfect', '--out', str(perfect)]) == 0
    lane = yaml.safe_load(perfect.read_text())['/paper/sins_integrator']['ros__parameters']
    assert lane['initial_velocity'] == pytest.approx([0.0, 300.0, 0.0], abs=1e-6)
    assert 'output_dir' not in doc['/recorder']['ros__parameters']
    assert main(['params', '--out', str(out)]) == 2
    _one_line(capsys, 'already exists')


def test_the_parameters_file_loads_into_a_namespaced_node(tmp_path: Path) -> None:
    """What `ros2 run rollsf_ros sins_integrator --ros-args -r __ns:=/paper --params-file`
    does: rcl reads the file and the node in /paper takes its section."""
    out = tmp_path / 'p.yaml'
    assert main(['params', '--out', str(out)]) == 0
    want = yaml.safe_load(out.read_text())['/paper/sins_integrator']['ros__parameters']
    code = (
        'import json, rclpy\n'
        'from rclpy.context import Context\n'
        'from rollsf_ros.nodes.sins_integrator import NODE_CLASS\n'
        'c = Context()\n'
        f'rclpy.init(args=["--ros-args", "-r", "__ns:=/paper", "--params-file", {str(out)!r}],'
        ' context=c)\n'
        'n = NODE_CLASS(context=c)\n'
        'keys = ("initial_attitude", "initial_velocity", "use_bias", "correction_period_s")\n'
        'values = {k: n.get_parameter(k).value for k in keys}\n'
        'print(json.dumps({k: v if isinstance(v, bool | float) else list(v)'
        ' for k, v in values.items()}))\n'
        'n.destroy_node(); rclpy.shutdown(context=c)\n'
    )
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {k: want[k] for k in got}
    assert got['initial_attitude'] != [1.0, 0.0, 0.0, 0.0]  # the flight's, not the default
