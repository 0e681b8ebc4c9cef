"""A run's report in the fresh image its process becomes (rollsf_ros/run_report.py)."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from hostile import ROOT

from rollsf_ros import commands
from rollsf_ros.commands import RunOutcome
from rollsf_ros.run_config import load_config


class _Exec(Exception):  # noqa: N818 (stands for the exec, not an error)
    pass


def test_an_outcome_crosses_as_json() -> None:
    outcome = RunOutcome(out='b', published={'/imu/data': 3}, mounting=[0.0, 1.5, 0.0],
                         draw='seeds', failure='disk full', foreign=False, interrupted=True,
                         signal='SIGTERM', lost_node=True)
    assert RunOutcome.from_json(outcome.to_json()) == outcome


@pytest.mark.skipif(not hasattr(os, 'memfd_create'), reason='no in-memory file to hand over')
def test_the_fresh_image_reports_as_the_run_would(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    """The exec's command, run as a process of its own: the run's lines, files and code."""
    taken: dict[str, Any] = {}

    def execve(path: str, args: list[str], env: dict[str, str]) -> None:
        taken.update(path=path, args=args, env=env)
        raise _Exec

    monkeypatch.setattr(commands.os, 'execve', execve)
    config = load_config(sets=['imu_simulator.duration_s=1.0'])
    bag = tmp_path / 'bag'
    with pytest.raises(_Exec):
        commands.run_flight(config, bag, progress=False, fresh_image=True)
    assert not (bag / 'report.json').exists()  # not made here: the new image makes it
    fd = int(taken['args'][-1])
    outcome = RunOutcome.from_json(os.pread(fd, 1 << 20, 0).decode())
    assert outcome.out == str(bag)
    assert outcome.published['/imu/data'] == 1000
    done = subprocess.run(taken['args'], executable=taken['path'], env=taken['env'],
                          pass_fds=(fd,), cwd=tmp_path, capture_output=True, text=True,
                          timeout=300, check=False)
    os.close(fd)
    assert done.returncode == 0, done.stderr
    assert f'wrote {bag / "report.json"}' in done.stdout
    fresh = json.loads((bag / 'report.json').read_text())
    (bag / 'report.json').unlink()
    assert commands.report_run(outcome) == 0  # the same outcome, reported in this process
    assert json.loads((bag / 'report.json').read_text()) == fresh
    assert fresh['message_counts']['/imu/data']['published'] == 1000


def test_a_run_in_its_own_process_reports_in_a_fresh_image(tmp_path: Path) -> None:
    """`rollsf run`'s process (the command line's own) replaces its image for the report.

    The image runs the same copy of rollsf_ros as the graph, although the working
    directory holds another (one that exits 97 on import).
    """
    (tmp_path / 'rollsf_ros').mkdir()
    (tmp_path / 'rollsf_ros' / '__init__.py').write_text('raise SystemExit(97)\n')
    script = (
        'import os, sys\n'
        'from rollsf_ros import cli\n'
        'real = os.execve\n'
        'def execve(path, args, env):\n'
        '    print("exec", args[1:4], file=sys.stderr, flush=True)\n'
        '    real(path, args, env)\n'
        'os.execve = execve\n'
        'sys.argv = ["rollsf", "run", "--duration", "1", "--no-progress", "--out", "bag"]\n'
        'raise SystemExit(cli.main())\n'
    )
    # -P: this process imports the tests' copy, not the working directory's
    done = subprocess.run([sys.executable, '-P', '-c', script], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300, check=False,
                          env={**os.environ, 'PYTHONPATH': str(ROOT)})
    assert done.returncode == 0, done.stderr
    assert "exec ['-P', '-m', 'rollsf_ros.run_report']" in done.stderr
    assert (tmp_path / 'bag' / 'report.json').exists()


def test_an_installed_copy_is_not_put_before_the_standard_library(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A source checkout goes first on PYTHONPATH; a copy in a site directory stays there."""
    monkeypatch.setenv('PYTHONPATH', '/elsewhere')
    monkeypatch.setattr(commands.site, 'getsitepackages', lambda: ['/site'])
    monkeypatch.setattr(commands.site, 'getusersitepackages', lambda: '/user-site')
    command, env = commands.report_command(7)
    assert command == [sys.executable, '-P', '-m', 'rollsf_ros.run_report', '7']
    assert env['PYTHONPATH'] == os.pathsep.join((str(ROOT), '/elsewhere'))
    monkeypatch.setattr(commands.site, 'getsitepackages', lambda: [str(ROOT)])
    assert commands.report_command(7)[1]['PYTHONPATH'] == '/elsewhere'


@pytest.mark.skipif(not hasattr(os, 'memfd_create'), reason='no in-memory file to hand over')
def test_ctrl_c_as_the_image_is_replaced_is_130_and_one_line(tmp_path: Path) -> None:
    """A SIGINT while the fresh image imports is held, and taken as one during the report."""
    proc = subprocess.Popen([sys.executable, '-m', 'rollsf_ros.cli', 'run', '--duration', '1',
                             '--no-progress', '--out', 'bag'], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    deadline, replaced = time.monotonic() + 240, False
    while not replaced and time.monotonic() < deadline and proc.poll() is None:
        with contextlib.suppress(OSError):
            replaced = 'rollsf_ros.run_report' in Path(f'/proc/{proc.pid}/cmdline').read_text()
        time.sleep(0.005)
    if not replaced:
        proc.kill()
        pytest.fail(f'the run never became its report image: {proc.communicate()[1][-2000:]}')
    proc.send_signal(signal.SIGINT)  # in the new interpreter's start-up, before any handler
    _, err = proc.communicate(timeout=240)
    assert proc.returncode == 130, err[-3000:]
    assert err.strip().splitlines()[-1] == (
        'rollsf: interrupted (SIGINT): what was not finished is not written')
    assert 'Traceback' not in err
    assert not (tmp_path / 'bag' / 'report.json').exists()


def _default_sigint() -> None:
    """Ctrl-C's default in the child: tests started in the background have SIGINT ignored,
    which the run, and the image it becomes, inherit (and then rightly ignore it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
