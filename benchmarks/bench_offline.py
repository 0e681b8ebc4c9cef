#!/usr/bin/env python3
"""One offline flight, this tree against another revision, side by side in one run.

Times ``flight.offline.simulate_offline`` on the default configuration (60 s, lanes raw, paper,
kalman_aided) in child processes, one per tree and round, the trees alternating (A B A B …)
so that load on the machine falls on both alike; each child warms up once (numba cache
load, first-call caches) and then flies ``--flights`` flights. Prints each tree's median
and best per-flight time, the real-time factor per core, and the ratio of the medians;
checks that both trees give the same lanes (a digest of every lane's K, bias and roll).
This tree flies with a perfect start (``imu_simulator.alignment=perfect``), the flight of a
tree older than the pre-launch phase.

A measurement, not a test: it prints PASS/FAIL against the target (≥ 2× the other tree)
and exits 0 either way (2 when a tree cannot be set up or the digests differ).

Usage::

    python benchmarks/bench_offline.py [--against 74dc09f] [--rounds 5] [--flights 3]

``offline_flight_seconds`` is the function another benchmark calls (bench_scale.py).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
THREADS = {name: '1' for name in ('NUMBA_NUM_THREADS', 'OMP_NUM_THREADS',
                                  'OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS')}
TARGET = 2.0
"""This tree's offline flight at least this many times faster than the other's."""

_CHILD = '''
import hashlib, json, sys, time
import numpy as np
try:
    from rollsf_ros.flight.offline import simulate_offline
except ImportError:  # a tree older than rollsf_ros.flight
    from rollsf_ros.scenario import simulate_offline
try:
    from rollsf_ros.run_config import load_config
except ImportError:  # a tree older than rollsf_ros.run_config
    from rollsf_ros.params import load_config
config = load_config(None, sys.argv[2:])
simulate_offline(config)  # warm-up: numba cache load, first-call caches
times = []
for _ in range(int(sys.argv[1])):
    start = time.perf_counter()
    run = simulate_offline(config)
    times.append(time.perf_counter() - start)
digest = hashlib.sha256()
for name, lane in run.lanes.items():
    for a in (lane.correction, lane.bias, lane.navigation.roll, lane.navigation.pos_n):
        digest.update(np.ascontiguousarray(a).tobytes())
print(json.dumps({"times": times, "digest": digest.hexdigest(),
                  "duration_s": float(run.vehicle.truth.t[-1])}))
'''


PERFECT_START = ('imu_simulator.alignment=perfect',)
"""This tree's flight as the other tree flies it (one older than the pre-launch phase)."""


def offline_flight_seconds(tree: Path, flights: int, sets: tuple[str, ...] = ()
                           ) -> dict[str, object]:
    """Per-flight wall times of ``simulate_offline`` in a fresh process on ``tree``.

    Args:
        tree: A source tree of rollsf_ros (its root: the folder holding ``rollsf_ros/``).
        flights: Flights timed after one warm-up flight.
        sets: ``--set`` overrides of the default configuration.

    Returns:
        ``times`` (s, one per flight), ``digest`` (of the last flight's lanes) and
        ``duration_s`` (the flight's length).
    """
    env = {**os.environ, **THREADS, 'PYTHONPATH': str(tree)}
    out = subprocess.run([sys.executable, '-c', _CHILD, str(flights), *sets], cwd=tree,
                         env=env, capture_output=True, text=True, check=True, timeout=900)
    result: dict[str, object] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _checkout(rev: str, into: Path) -> Path:
    """The tree of ``rev`` (``git archive``) under ``into``."""
    archive = subprocess.run(['git', '-C', str(ROOT), 'archive', rev], capture_output=True,
                             check=True, timeout=120).stdout
    subprocess.run(['tar', '-x', '-C', str(into)], input=archive, check=True, timeout=120)
    return into


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--against', default='74dc09f', help='revision to compare with')
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--flights', type=int, default=3, help='flights per child')
    parser.add_argument('--duration', type=float, default=None,
                        help='flight length, s (default: the configuration\'s 60 s)')
    args = parser.parse_args()
    sets = () if args.duration is None else (f'imu_simulator.duration_s={args.duration!r}',)
    with tempfile.TemporaryDirectory(prefix='bench_offline_') as tmp:
        try:
            other = _checkout(args.against, Path(tmp))
        except (subprocess.CalledProcessError, OSError) as err:
            print(f'bench_offline: cannot check out {args.against!r}: {err}', file=sys.stderr)
            return 2
        trees = {args.against: other, 'this tree': ROOT}
        times: dict[str, list[float]] = {name: [] for name in trees}
        digests: dict[str, str] = {}
        duration = 0.0
        for _ in range(args.rounds):
            for name, tree in trees.items():
                # the same flights: a perfect start here, as every tree before issue 18
                extra = PERFECT_START if name == 'this tree' else ()
                got = offline_flight_seconds(tree, args.flights, (*sets, *extra))
                times[name] += got['times']  # type: ignore[arg-type]
                digests[name] = str(got['digest'])
                duration = float(got['duration_s'])  # type: ignore[arg-type]
    print(f'simulate_offline, default configuration ({duration:g} s flight, lanes raw, paper, '
          f'kalman_aided; a perfect start), {args.rounds} rounds × {args.flights} flights per '
          'tree, alternating, one thread:')
    medians = {}
    for name, t in times.items():
        medians[name] = statistics.median(t)
        print(f'  {name:>12}: median {medians[name]:.4f} s, best {min(t):.4f} s a flight '
              f'({duration / medians[name]:.0f}× real time per core)')
    ratio = medians[args.against] / medians['this tree']
    same = digests[args.against] == digests['this tree']
    print(f'  ratio of the medians: {ratio:.2f}× ({"PASS" if ratio >= TARGET else "FAIL"}: '
          f'target ≥ {TARGET:g}×); lanes {"identical" if same else "DIFFER"} '
          f'(sha256 {digests["this tree"][:12]})')
    return 0 if same else 2


if __name__ == '__main__':
    raise SystemExit(main())
