"""Output places the OS refuses, and Ctrl-C during a report (issue 21): one line, 2 or 130.

Each case is a real `rollsf` process (test/hostile.py); the interruptions are real SIGINTs.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile import ROOT, ROS_ADDRESS_SPACE, rollsf

SOURCE = ROOT / 'bags' / 'gimbal_friction'  # a shipped flight, 7 s
PLOTS = {'correction.png', 'residual_rate.png', 'roll_error.png', 'sins_minus_gs.png'}
"""The plots of its report."""
LONG_NAME = 'n' * 300  # NAME_MAX is 255
REFUSED = {
    'long_path': 'File name too long',
    'long_name': 'File name too long',
    'no_permission': 'Operation not permitted',  # /sys refuses even root
}


def _place(tmp_path: Path, kind: str) -> Path:
    if kind == 'long_path':  # each name allowed, the path over PATH_MAX (4096)
        return tmp_path.joinpath(*['d' * 200] * 25, 'out')
    if kind == 'long_name':
        return tmp_path / LONG_NAME
    return Path('/sys/rollsf_hostile_out')


@pytest.mark.parametrize('kind', REFUSED)
@pytest.mark.parametrize('command', ['run', 'replay', 'report', 'params'])
def test_an_out_the_os_refuses_is_one_line(tmp_path: Path, command: str, kind: str) -> None:
    out = _place(tmp_path, kind)
    argv = {'run': ['run', '--duration', '1'], 'replay': ['replay', str(SOURCE)],
            'report': ['report', str(SOURCE)], 'params': ['params']}[command]
    line = rollsf(*argv, '--out', str(out), address_space=ROS_ADDRESS_SPACE).refused()
    said = {'no_permission': ('Operation not permitted', 'Permission denied')}.get(
        kind, (REFUSED[kind],))
    assert any(x in line for x in said), line
    assert line.startswith(str(out)[:50])
    assert line.endswith('--out')
    assert not any(tmp_path.iterdir())  # nothing written, not even a parent


@pytest.mark.parametrize('command', ['replay', 'report'])
def test_a_bag_path_the_os_refuses_is_one_line(tmp_path: Path, command: str) -> None:
    line = rollsf(command, str(tmp_path / LONG_NAME), '--out', str(tmp_path / 'out'),
                  address_space=ROS_ADDRESS_SPACE).refused()
    assert line == f'{tmp_path / LONG_NAME}: cannot read the bag (File name too long): give a ' \
                   'readable BAG'


def _default_sigint() -> None:
    """Ctrl-C's default in the child: a shell that started these tests in the background
    has SIGINT ignored, and Python then installs no KeyboardInterrupt for it."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _report_until(out: Path, marker: str) -> subprocess.Popen[str]:
    """Start `rollsf report` of the shipped flight into `out`; return once stdout shows
    `marker` ('': once it reads the bag)."""
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'PYTHONUNBUFFERED': '1'}
    # Its imports compiled first: in a fresh clone they alone can outlast the wait below,
    # and a SIGINT inside a C extension's import is not the report's to handle.
    subprocess.run([sys.executable, '-c', 'import rollsf_ros.commands'], cwd=ROOT, env=env,
                   check=True, timeout=120)
    proc = subprocess.Popen(
        [sys.executable, '-m', 'rollsf_ros.cli', 'report', str(out.parent / 'bag'), '--out',
         str(out)], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, preexec_fn=_default_sigint)
    if marker:
        assert proc.stdout is not None
        deadline = time.monotonic() + 120
        while marker not in proc.stdout.readline():
            assert time.monotonic() < deadline
            assert proc.poll() is None
    else:  # once it holds the bag open: reading it, computing (a fixed wait can outlast both)
        deadline = time.monotonic() + 120
        while not _holds(proc.pid, out.parent / 'bag') and proc.poll() is None:
            assert time.monotonic() < deadline
            time.sleep(0.001)
    return proc


def _holds(pid: int, folder: Path) -> bool:
    """Whether the process has a file of ``folder`` open or mapped."""
    prefix = f'{folder}{os.sep}'
    try:
        fds = [os.readlink(f'/proc/{pid}/fd/{fd}') for fd in os.listdir(f'/proc/{pid}/fd')]
        maps = Path(f'/proc/{pid}/maps').read_text()
    except OSError:  # it exited, or a descriptor closed while listed
        return False
    return any(f.startswith(prefix) for f in fds) or prefix in maps


@pytest.mark.parametrize('phase', ['computing', 'writing'])
def test_ctrl_c_during_a_report_is_130_and_leaves_no_report_json(tmp_path: Path,
                                                                   phase: str) -> None:
    shutil.copytree(SOURCE, tmp_path / 'bag')
    out = tmp_path / 'report'
    out.mkdir()
    (out / 'report.json').write_text('{"old": true}\n')  # a report of before
    proc = _report_until(out, '' if phase == 'computing' else 'SINS − GS roll at the end')
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip(f'the report finished before the SIGINT ({phase}): nothing to interrupt')
    assert proc.returncode == 130, err
    assert 'Traceback' not in err, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert lines == ['rollsf: interrupted (SIGINT): what was not finished is not written']
    left = sorted(p.name for p in out.iterdir())
    assert not [n for n in left if n.startswith('.')], left  # no staging folder left
    # The old report whole, no report.json, or (the signal held while the files moved in)
    # the new report whole: never a new report.json without its plots.
    if 'report.json' in left and (out / 'report.json').read_text() != '{"old": true}\n':
        assert phase == 'writing', left
        json.loads((out / 'report.json').read_text())
        assert {n for n in left if n.endswith('.png')} == PLOTS, left
    else:
        assert left == ['report.json'] or 'report.json' not in left, left
