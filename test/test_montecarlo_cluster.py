"""`rollsf montecarlo --scheduler`: a campaign on a Dask cluster started as a cluster is, as
processes of their own (`dask scheduler`, two `dask worker tcp://…`), on loopback only."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rollsf_ros.cli import main
from rollsf_ros.montecarlo.runners import run_montecarlo
from rollsf_ros.run_config import load_config

ROOT = Path(__file__).resolve().parents[1]
SHORT = ['imu_simulator.duration_s=2.0']
DASK = Path(sys.executable).with_name('dask')
pytestmark = pytest.mark.skipif(
    importlib.util.find_spec('distributed') is None or not DASK.exists(),
    reason='Dask not installed (pip install -e ".[dask]")')


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """End a process this test started (its own process group: a nanny and its worker)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture(scope='module')
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A scheduler and two single-threaded workers, each a process of its own; the address."""
    tmp = tmp_path_factory.mktemp('dask')
    info = tmp / 'scheduler.json'
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'OMP_NUM_THREADS': '1',
           'NUMBA_NUM_THREADS': '1', 'OPENBLAS_NUM_THREADS': '1'}
    procs = [subprocess.Popen(
        [str(DASK), 'scheduler', '--host', '127.0.0.1', '--port', '0', '--no-dashboard',
         '--scheduler-file', str(info)], cwd=tmp, env=env, start_new_session=True,
        stdout=subprocess.DEVNULL, stderr=(tmp / 'scheduler.log').open('wb'))]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text(encoding='utf-8').strip():
            assert time.monotonic() < deadline, 'the Dask scheduler did not start in 60 s'
            assert procs[0].poll() is None, (tmp / 'scheduler.log').read_text()
            time.sleep(0.2)
        address = json.loads(info.read_text(encoding='utf-8'))['address']
        assert address.startswith('tcp://127.0.0.1:')
        for i in range(2):
            procs.append(subprocess.Popen(
                [str(DASK), 'worker', address, '--nthreads', '1', '--nworkers', '1',
                 '--no-dashboard', '--name', f'w{i}', '--local-directory', str(tmp / f'w{i}')],
                cwd=tmp, env=env, start_new_session=True, stdout=subprocess.DEVNULL,
                stderr=(tmp / f'worker{i}.log').open('wb')))
        from distributed import Client
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)


def test_a_campaign_on_separate_scheduler_and_worker_processes_equals_in_process(
    cluster: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / 'mc'
    argv = ['montecarlo', '--runs', '6', '--seed', '5', '--scheduler', cluster, '--out',
            str(out), '--no-progress', *(a for s in SHORT for a in ('--set', s))]
    started = time.monotonic()
    assert main(argv) == 0
    assert time.monotonic() - started < 240
    text = capsys.readouterr().out
    assert f'dask {cluster}, 2 workers' in text
    assert not (out / 'flights.jsonl').exists()  # streamed, then folded into the document
    doc = json.loads((out / 'montecarlo.json').read_text(encoding='utf-8'))
    assert doc['execution']['scheduler'] == f'dask {cluster}'
    assert doc['execution']['workers'] == 2
    local = json.loads(run_montecarlo(load_config(None, SHORT), runs=6, seed=5,
                                      workers=1).to_json())
    assert doc['flights'] == local['flights']
    assert doc['summary'] == local['summary']
    assert [f['index'] for f in doc['flights']] == list(range(6))


def test_an_unreachable_scheduler_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / 'mc'
    # a port nothing listens on (the cluster's scheduler is elsewhere)
    assert main(['montecarlo', '--runs', '2', '--scheduler', 'tcp://127.0.0.1:9',
                 '--out', str(out), '--no-progress']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1
    assert 'cannot reach the Dask scheduler' in err
    assert not out.exists()
