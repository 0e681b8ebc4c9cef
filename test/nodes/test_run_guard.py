"""One graph per run (issue 21): real runs and a real foreign node on one test domain.

Every process here inherits the test run's own ROS_DOMAIN_ID and localhost discovery
(test/conftest.py), so two graphs meet exactly as two users' runs on one machine would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
DURATION = '8'
RUN = ['run', '--duration', DURATION, '--no-progress', '--set', 'sf_corrector.period_s=1.0',
       '--set', 'sf_corrector.aiding_period_s=0.5']
# the first run of the two-run test must still fly when the second has started and looked
# (imports, then the guard's DISCOVERY_S): at this machine's RTF an 8 s flight can be over first
LONG_RUN = ['run', '--duration', '40', *RUN[3:]]
ENV = {**os.environ, 'PYTHONPATH': str(ROOT), 'PYTHONUNBUFFERED': '1'}


def _start(*argv: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, '-m', *argv], cwd=ROOT, env=ENV, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _rollsf(*argv: str) -> subprocess.Popen[str]:
    return _start('rollsf_ros.cli', *argv)


def _finish(proc: subprocess.Popen[str], timeout: float = 240) -> tuple[int, list[str]]:
    """Exit code and the stderr lines that are not ROS log lines."""
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, [x for x in err.splitlines()
                             if x.strip() and not x.startswith(('[INFO]', '[WARN]'))]


def _wait_for(path: Path, proc: subprocess.Popen[str], timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.1)


def _figures(out: Path) -> dict[str, Any]:
    report = json.loads((out / 'report.json').read_text())
    recorded = {t: c['recorded'] for t, c in report['message_counts'].items()}
    lanes = {n: (lane['final_roll_error_deg'], lane['final_correction'])
             for n, lane in report['lanes'].items()}
    return {'recorded': recorded, 'lanes': lanes, 'sf': report['true_sf_error_ppm']}


def test_a_second_run_on_the_domain_is_refused_and_the_first_is_as_alone(
        tmp_path: Path) -> None:
    first = _rollsf(*LONG_RUN, '--discoverable', '--out', str(tmp_path / 'first'))
    _wait_for(tmp_path / 'first', first)  # its guard passed: its recorder made the bag
    second = _rollsf(*RUN, '--discoverable', '--out', str(tmp_path / 'second'))
    code, lines = _finish(second)
    assert first.poll() is None, _finish(first)  # still running when the second looked
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith('rollsf: error: another rollsf run (pid ')
    assert lines[0].endswith('start this run on another ROS_DOMAIN_ID (now '
                             f'{os.environ["ROS_DOMAIN_ID"]}), or without --discoverable '
                             '(discovery then stays inside the run)')
    assert not (tmp_path / 'second').exists()
    code, lines = _finish(first)
    assert code == 0, lines
    alone = _rollsf(*LONG_RUN, '--out', str(tmp_path / 'alone'))
    assert _finish(alone)[0] == 0
    assert _figures(tmp_path / 'first') == _figures(tmp_path / 'alone')


def _foreign_integrator() -> subprocess.Popen[str]:
    """A sins_integrator started by hand in the /paper namespace (as `ros2 run` would)."""
    return _start('rollsf_ros.nodes.sins_integrator', '--ros-args', '-r', '__ns:=/paper')


def _wait_published(topic: str, proc: subprocess.Popen[str], timeout: float = 120) -> None:
    """Until the graph shows a publisher of `topic` (a process that is up and announced)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(context=context)
    try:
        node = Node('_wait_for_the_foreign_node', context=context,
                    start_parameter_services=False, enable_rosout=False)
        deadline = time.monotonic() + timeout
        while not node.get_publishers_info_by_topic(topic):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, f'no publisher of {topic} after {timeout} s'
            time.sleep(0.1)
        node.destroy_node()
    finally:
        context.try_shutdown()


def _stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    proc.communicate(timeout=30)


def test_a_foreign_integrator_already_there_refuses_the_run(tmp_path: Path) -> None:
    foreign = _foreign_integrator()
    try:
        _wait_published('/paper/sins/odom', foreign)  # it is up and announced
        code, lines = _finish(_rollsf(*RUN, '--discoverable', '--out', str(tmp_path / 'x')))
    finally:
        _stop(foreign)
    assert code == 2, lines
    assert len(lines) == 1, lines
    assert lines[0].startswith('rollsf: error: publishers outside this run already publish '
                               'its topics: ')
    assert '/paper/sins_integrator on /paper/sins/odom' in lines[0]
    assert not (tmp_path / 'x').exists()


def test_a_foreign_integrator_mid_run_is_said_and_stops_the_run(tmp_path: Path) -> None:
    out = tmp_path / 'run'
    run = _rollsf('run', '--duration', '30', '--no-progress', '--discoverable', '--out',
                  str(out))
    _wait_for(out, run)
    time.sleep(2.0)
    foreign = _foreign_integrator()
    try:
        code, lines = _finish(run)
    finally:
        _stop(foreign)
    assert code == 2, lines
    errors = [x for x in lines if x.startswith('rollsf: error: ')]
    assert len(errors) == 1, lines
    assert 'a publisher outside this run appeared at t = ' in errors[0]
    assert '/paper/sins_integrator on /paper/sins/odom' in errors[0]
    assert errors[0].endswith('the bag and its report cover the flight up to there')
    said = [line for line in lines if line.startswith('[ERROR]')]
    assert any('a publisher outside this run appeared' in x for x in said), lines
    report = json.loads((out / 'report.json').read_text())
    assert any('/paper/sins_integrator on /paper/sins/odom' in r['message']
               for r in report['rejections']), report['rejections']
    assert report['duration_s'] < 30.0  # stopped there, not flown to the end


@pytest.mark.parametrize('discoverable', [False])
def test_a_run_that_is_not_discoverable_ignores_the_foreign_node(tmp_path: Path,
                                                                discoverable: bool) -> None:
    foreign = _foreign_integrator()
    try:
        _wait_published('/paper/sins/odom', foreign)
        code, lines = _finish(_rollsf(*RUN, '--out', str(tmp_path / 'x')))
    finally:
        _stop(foreign)
    assert code == 0, lines
    assert not discoverable
    paper = json.loads((tmp_path / 'x' / 'report.json').read_text())['message_counts']
    assert paper['/paper/sins/odom']['recorded'] == paper['/paper/sins/odom']['published']
