#!/usr/bin/env python3
"""A Monte Carlo campaign's costs: per flight, per worker, and the parent's memory.

Measures, each in a fresh process:

- one flight of the default configuration (60 s, lanes raw, paper, kalman_aided) as a
  worker flies it (``montecarlo.runners.simulate_flight``): wall time per flight (median of
  ``--flights`` after one warm-up) and the worker's peak RSS (VmHWM);
- the parent of a campaign whose rows stream to disk (``run_montecarlo(store=…)`` on a
  2-worker pool): its peak RSS for ``--small`` and ``--large`` flights of ``--short-s``
  seconds each, and the growth between them per 1000 flights (a ratio measured in one run).

Prints the figures and what a 10,000-flight campaign needs from them (docs/results.md,
"A campaign past one machine"). A measurement, not a test: exits 0.

Usage::

    python benchmarks/bench_campaign.py [--flights 5] [--small 40] [--large 400]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THREADS = {name: '1' for name in ('NUMBA_NUM_THREADS', 'OMP_NUM_THREADS',
                                  'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')}

_HWM = '''
def hwm_mb():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
'''

_WORKER = _HWM + '''
import json, statistics, sys, time
from rollsf_ros.montecarlo.runners import simulate_flight
from rollsf_ros.montecarlo.tasks import flight_tasks
from rollsf_ros.run_config import load_config
config = load_config(None, sys.argv[2:])
tasks = flight_tasks(config, int(sys.argv[1]) + 1, 1)
simulate_flight(tasks[0])  # warm-up: numba cache load
times = []
for task in tasks[1:]:
    start = time.perf_counter()
    simulate_flight(task)
    times.append(time.perf_counter() - start)
print(json.dumps({"median_s": statistics.median(times), "rss_mb": hwm_mb(),
                  "flight_s": config.nodes["imu_simulator"]["duration_s"]}))
'''

_PARENT = _HWM + '''
import json, sys, tempfile, time
from pathlib import Path
from rollsf_ros.montecarlo.runners import run_montecarlo
from rollsf_ros.run_config import load_config
config = load_config(None, [f"imu_simulator.duration_s={sys.argv[2]}"])
with tempfile.TemporaryDirectory() as tmp:
    start = time.perf_counter()
    result = run_montecarlo(config, runs=int(sys.argv[1]), seed=1, workers=2,
                            store=Path(tmp) / "flights.jsonl")
    result.write_json(Path(tmp) / "montecarlo.json")
    wall = time.perf_counter() - start
    size = (Path(tmp) / "montecarlo.json").stat().st_size
print(json.dumps({"rss_mb": hwm_mb(), "wall_s": wall, "json_mb": size / 1e6}))
'''


def _child(code: str, *args: str) -> dict[str, float]:
    env = {**os.environ, **THREADS, 'PYTHONPATH': str(ROOT)}
    out = subprocess.run([sys.executable, '-c', code, *args], cwd=ROOT, env=env,
                         capture_output=True, text=True, check=True, timeout=3600)
    result: dict[str, float] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--flights', type=int, default=5, help='60 s flights timed')
    parser.add_argument('--small', type=int, default=40)
    parser.add_argument('--large', type=int, default=400)
    parser.add_argument('--short-s', type=float, default=2.0, help='flight length, s')
    parser.add_argument('--duration', type=float, default=None,
                        help="the timed flights' length, s (default: the configuration's)")
    args = parser.parse_args()
    sets = [] if args.duration is None else [f'imu_simulator.duration_s={args.duration!r}']
    worker = _child(_WORKER, str(args.flights), *sets)
    print(f'worker: one {worker["flight_s"]:g} s flight (3 lanes) in {worker["median_s"]:.3f} s '
          f'(median of {args.flights}); worker peak RSS {worker["rss_mb"]:.0f} MB')
    small = _child(_PARENT, str(args.small), str(args.short_s))
    large = _child(_PARENT, str(args.large), str(args.short_s))
    growth = (large['rss_mb'] - small['rss_mb']) / (args.large - args.small) * 1000.0
    print(f'parent (rows streamed to disk, 2-worker pool, {args.short_s:g} s flights): '
          f'peak RSS {small["rss_mb"]:.0f} MB at {args.small} flights, '
          f'{large["rss_mb"]:.0f} MB at {args.large}: {growth:+.1f} MB per 1000 flights; '
          f'montecarlo.json {large["json_mb"] / args.large * 1e3:.1f} kB a flight')
    n = 10_000
    core_h = n * worker['median_s'] / 3600.0
    print(f'a {n}-flight campaign of these {worker["flight_s"]:g} s flights: '
          f'{core_h:.1f} core-hours '
          f'({core_h / 2:.1f} h on this 2-core machine, {core_h / 64 * 60:.0f} min on 64 '
          f'workers), {worker["rss_mb"]:.0f} MB per worker, the parent '
          f'{large["rss_mb"] + growth * (n - args.large) / 1000.0:.0f} MB')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
