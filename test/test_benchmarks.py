"""Smoke test of the benchmark scripts: each runs at a tiny size and prints its figures.

No timing is asserted (the machine is shared; the figures are measurements, printed with
PASS/FAIL but never failing the script): only that each script runs to the end, exits 0
and prints every figure line, with a number on it.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / 'benchmarks'
NUMBER = r'[0-9]+(\.[0-9]+)?'


def run(script: str, *args: str, timeout: float) -> str:
    proc = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout


def test_bench_models_prints_its_table_and_the_chain_verdict() -> None:
    out = run('bench_models.py', '--duration', '0.5', '--repeat', '1', timeout=120)
    assert 'single core: NUMBA_NUM_THREADS=1' in out
    for model in (
        'make_truth (spin)',
        'make_truth (spin_decay)',
        'make_truth (level_cruise)',
        'make_truth (spin_cone)',
        'make_truth (ballistic)',
        'imu (siimu02)',
        'gimbal',
        'strapdown (integrate, 1 lane)',
        'paper estimator',
        'kalman estimator',
        'simulate_offline (raw, paper, kalman_aided)',
    ):
        # 0.5 s at 1 kHz: 501 samples (t[0] included), then seconds, samples/s, RTF
        assert re.search(
            rf'^{re.escape(model)}.*\s501\s+{NUMBER}\s+[0-9,]+\s+[0-9]+×$', out, re.MULTILINE
        ), model
    assert re.search(
        rf'whole chain real-time factor: {NUMBER}× \(target ≥ 200×\) (PASS|FAIL)', out
    )


def test_bench_graph_prints_both_runs_the_ratio_and_loses_nothing() -> None:
    out = run('bench_graph.py', '--duration', '1.0', '--warmup', '0', timeout=240)
    for kind in ('real', 'skeleton'):
        # run, graph, messages, wall s, sim s (the whole flight), RTF, CPU s, CPU RTF, 0 lost
        assert re.search(
            rf'^\s+1\s+{kind}\s+[0-9]+\s+{NUMBER}\s+1\.00(\s+{NUMBER}){{3}}\s+0\s',
            out,
            re.MULTILINE,
        ), kind
    assert 'same message counts on all' in out
    assert re.search(rf'real graph RTF: {NUMBER} \(target ≥ 2\) (PASS|FAIL)', out)
    assert re.search(rf'ratio real/skeleton: {NUMBER} \(target ≥ 0.8\) (PASS|FAIL)', out)
    assert 'nothing lost: PASS' in out
    assert re.search(r'^\s+/paper/sf_corrector\s', out, re.MULTILINE)  # the breakdown


def test_bench_bag_damage_detects_every_flip_and_recovers_every_intact_chunk() -> None:
    out = run(
        'bench_bag_damage.py',
        '--bag',
        'bags/gimbal_friction',
        '--flips',
        '6',
        '--truncations',
        '2',
        timeout=240,
    )
    assert re.search(r'^  with CRCs: detected\s+6 of 6, harmless\s+0 .* silent\s+0 ', out, re.M)
    assert re.search(r'^  CRCs 0\s+: detected\s+[0-6] of 6, ', out, re.M)
    assert len(re.findall(r'^  cut at byte .* messages recovered .* PASS$', out, re.M)) == 2
    assert 'no silent flip, every recovery complete: PASS' in out


def test_bench_scale_prints_every_job_its_growth_and_the_monte_carlo_cost() -> None:
    out = run('bench_scale.py', '--durations', '1,2,3', '--mc-flights', '1,2',
              '--mc-duration', '1', '--repeat', '2', timeout=1200)
    for job in ('run', 'report', 'replay'):
        for d in (1, 2, 3):
            for r in (1, 2):
                # job, flight s, wall s, peak RSS MB, MB per flight s since the shortest, round
                assert re.search(
                    rf'^{job}\s+{d}\s+{NUMBER}\s+[0-9]+\s+(-|-?{NUMBER})\s+{r}$', out, re.M
                ), (job, d, r)
        # at 1..3 s the start-up may swamp the growth: a figure (the rounds' median, each
        # round's beside it), or saying there is none
        assert re.search(
            rf'^  {job}\s+({NUMBER}  exponent p = ({NUMBER}|nan)  (PASS|FAIL)  rounds '
            rf'-?{NUMBER} -?{NUMBER}, worst -?{NUMBER}|no figure: )', out, re.M), job
        assert re.search(
            rf'^  {job}\s+-?{NUMBER} MB/s\s+-?[0-9]+ MB at 3600 s \(limit [0-9]+ MB\)  '
            r'(PASS|FAIL)$', out, re.M), job
    assert len(re.findall(rf'^report inside run at [123] s: {NUMBER} s of {NUMBER} s', out,
                          re.M)) == 3
    assert re.search(r'^montecarlo: .* per 1 s flight \(2 − 1 flights\); a worker holds ≤ '
                     r'[0-9]+ MB', out, re.M)
def test_bench_offline_prints_both_trees_and_their_ratio() -> None:
    out = run('bench_offline.py', '--rounds', '1', '--flights', '1', '--duration', '0.5',
              timeout=300)
    for tree in ('74dc09f', 'this tree'):
        assert re.search(rf'{tree}: median {NUMBER} s, best {NUMBER} s a flight', out), tree
    assert re.search(rf'ratio of the medians: {NUMBER}× \((PASS|FAIL).*lanes identical', out)


def test_bench_campaign_prints_the_worker_the_parent_and_the_sizing() -> None:
    out = run('bench_campaign.py', '--flights', '1', '--duration', '0.5', '--small', '2',
              '--large', '4', '--short-s', '0.5', timeout=300)
    assert re.search(rf'worker: one 0.5 s flight .* in {NUMBER} s .* peak RSS {NUMBER} MB', out)
    assert re.search(rf'peak RSS {NUMBER} MB at 2 flights, {NUMBER} MB at 4', out)
    assert re.search(rf'a 10000-flight campaign .*: {NUMBER} core-hours', out)
