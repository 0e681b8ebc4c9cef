#!/usr/bin/env python3
"""How `rollsf run`, `report` and `replay` grow with the flight, and a Monte Carlo flight's cost.

For each flight duration (default 60, 300 and 900 s) it runs, each in a subprocess of its
own, ``rollsf run --duration D`` (the graph, its bag and its report), ``rollsf report`` of
that bag and ``rollsf replay`` of it (and, with ``--jobs play``, the player node alone
playing it stand-alone at rate 1000), and prints each one's wall time (measured here, from
start to exit) and peak RSS (the child's own ``ru_maxrss`` from ``os.wait4``, its children
included). Each tree first flies one untimed 1 s run, so that numba's compilation (or its
cache load, in a tree's first process) is not counted in the shortest flight. Then, from the
figures of this one run:

- the growth of each job's wall time with the start-up removed,
  (t₃ − t₂) / (t₂ − t₁) for the three durations d₁ < d₂ < d₃, against the target
  1.1 × (d₃ − d₂) / (d₂ − d₁) (2.75 for 60/300/900 s: 10 % over linear), and the exponent p
  of t = c + a·dᵖ through the three points (1: linear, 2: quadratic);
- the report's share of `run` (from the moment `run` prints ``recorded ...``, the end of the
  flight and its bag, to its exit);
- each job's peak RSS per added flight second, and the peak it would reach at 3600 s,
  extrapolated linearly from the two longest flights, against the target (≤ the peak at the
  shortest flight + 100 MB, and ≤ 700 MB);
- the Monte Carlo's cost per flight, ``rollsf montecarlo --workers 1`` (flights in the
  process itself) at two campaign sizes, (t_b − t_a) / (b − a), after one untimed flight
  (numba's compilation or cache load), and its peak RSS (what one worker holds, the
  parent's share included).

With ``--repeat N`` every job and duration is measured N times, a round of all the durations
after another; the growth verdict is then on the median of the rounds' ratios (the worst
printed beside it), the peak RSS the largest of the rounds.

With ``--against REV`` the report, replay and play jobs also run from another revision of
the project (``git archive`` into a temporary folder), on the same bags, each pair back to
back (which tree goes first alternating from one duration to the next, so that load from
other work falls on both); its rows are labelled ``job@REV`` and its growth is given beside
this tree's. `run` is this tree's only (its bag is the input of both).

A measurement, not a test: PASS/FAIL is printed and the exit status is 0 either way; 1 only
when a job failed (its figures would not be valid).

Usage::

    python benchmarks/bench_scale.py [--durations 60,300,900] [--mc-flights 2,6]
        [--mc-duration 60] [--keep DIR] [--jobs run,report,replay,play] [--bags DIR]
        [--no-montecarlo] [--against REV] [--repeat N]
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, '-m', 'rollsf_ros.cli']
PLAYER = [sys.executable, '-m', 'rollsf_ros.nodes.player']
JOBS = ('run', 'report', 'replay', 'play')
DEFAULT_JOBS = ('run', 'report', 'replay')
GROWTH_SLACK = 1.1
"""The growth target: 10 % over what a linear cost gives."""
RSS_TARGET_S = 3600.0
RSS_OVER_SHORTEST_MB = 100.0
RSS_CEILING_MB = 700.0


@dataclass(frozen=True)
class Measure:
    """One child process: wall time s, peak RSS MB, its output lines with their times."""

    wall: float
    rss_mb: float
    lines: list[tuple[float, str]]


def measure(args: list[str], command: list[str] = CLI, tree: Path = ROOT) -> Measure:
    """Run ``rollsf <args>`` (or ``command <args>``) of ``tree`` in a child process, measured.

    Raises:
        SystemExit: The child failed (its output is printed).
    """
    # A stand-alone node stays out of other processes' graphs (the runner's default too).
    env = {**os.environ, 'PYTHONPATH': str(tree), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}
    start = time.perf_counter()
    proc = subprocess.Popen(
        [*command, *args], cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True,
    )
    assert proc.stdout is not None
    lines = [(time.perf_counter() - start, line) for line in proc.stdout]
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = code = os.waitstatus_to_exitcode(status)
    if code != 0:
        sys.stdout.write(''.join(line for _, line in lines[-30:]))
        print(f'rollsf {" ".join(args)}: exit {code}: no valid measurement')
        raise SystemExit(1)
    return Measure(wall, usage.ru_maxrss / 1024.0, lines)


def _command(job: str, duration: float, bag: Path, out: Path) -> list[str]:
    """The arguments of one job on a bag (``run``: the bag it flies), writing into ``out``."""
    if job == 'run':
        return ['run', '--duration', f'{duration:g}', '--out', str(bag), '--no-progress']
    if job == 'report':
        return ['report', str(bag), '--out', str(out)]
    if job == 'replay':
        return ['replay', str(bag), '--out', str(out), '--no-progress']
    # the player alone, stand-alone, as fast as it goes: what replay's source holds
    return ['--ros-args', '-p', f'bag:={bag}', '-p', 'rate:=1000.0', '-p', 'start_delay_s:=0.0']


def report_share(run: Measure) -> float:
    """Seconds from the line `run` prints when its bag is closed to its exit (NaN: none)."""
    at = next((t for t, line in run.lines if line.startswith('recorded ')), math.nan)
    return run.wall - at


def exponent(d: tuple[float, float, float], t: tuple[float, float, float]) -> float:
    """p of t = c + a·dᵖ through three points (NaN where none fits in 0.05..5)."""
    if not t[1] - t[0] > 0 or not t[2] - t[1] > 0:
        return math.nan
    ratio = (t[2] - t[1]) / (t[1] - t[0])

    def through(p: float) -> float:
        return float((d[2] ** p - d[1] ** p) / (d[1] ** p - d[0] ** p))

    lo, hi = 0.05, 5.0
    if not through(lo) <= ratio <= through(hi):
        return math.nan
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if through(mid) < ratio else (lo, mid)
    return 0.5 * (lo + hi)


def verdict(ok: bool) -> str:
    return 'PASS' if ok else 'FAIL'


def flights(durations: list[float], scratch: Path, jobs: tuple[str, ...],
            bags: Path | None, against: dict[str, Path] | None = None, repeat: int = 1,
            ) -> dict[str, dict[float, list[Measure]]]:
    """Run, report and replay each duration ``repeat`` times; print one row each as it ends.

    With ``bags`` the flights are not flown: ``bags/run_<D>`` (a ``--keep`` folder of an
    earlier run) are reported and replayed. With ``against`` (``{REV: its tree}``) every job
    but `run` is measured from that tree too, under the key ``job@REV``. Each round measures
    every duration, so that load which comes and goes falls on all of them.
    """
    other = next(iter(against.items())) if against else None
    keys = [*jobs, *(f'{job}@{other[0]}' for job in jobs if job != 'run' and other)]
    out: dict[str, dict[float, list[Measure]]] = {key: {d: [] for d in durations}
                                                  for key in keys}
    width = max(8, *(len(key) + 2 for key in keys))
    # One short run untimed in each tree first: numba compiles its kernels (or loads its
    # cache) in a tree's first process, which would be counted in the shortest flight's time.
    for i, tree in enumerate((ROOT, *([other[1]] if other else []))):
        measure(['run', '--duration', '1', '--out', str(scratch / f'warmup_{i}'),
                 '--no-progress'], CLI, tree)
    print(f'{"job":{width}}{"flight s":>10}{"wall s":>10}{"peak RSS MB":>13}'
          f'{"MB / flight s":>15}' + ('   round' if repeat > 1 else ''))
    n = 0
    for r in range(repeat):
        for d in durations:
            bag = (bags or scratch) / f'run_{d:g}'
            for job in jobs:
                trees = [(job, ROOT)]
                if other is not None and job != 'run':
                    trees.append((f'{job}@{other[0]}', other[1]))
                    trees = trees[::-1] if n % 2 else trees  # who goes first, alternating
                for key, tree in trees:
                    into = scratch / f'{key}_{d:g}_{r}'.replace('@', '_')
                    # a later round's run flies a bag of its own; the first's is the input
                    flown = into if job == 'run' and r else bag
                    command = _command(job, d, flown, into)
                    m = measure(command, PLAYER if job == 'play' else CLI, tree)
                    out[key][d].append(m)
                    first = out[key][durations[0]][0]
                    per = ((m.rss_mb - first.rss_mb) / (d - durations[0])
                           if d > durations[0] else math.nan)
                    print(f'{key:{width}}{d:>10g}{m.wall:>10.1f}{m.rss_mb:>13.0f}'
                          f'{_per(per):>15}' + (f'{r + 1:>8}' if repeat > 1 else ''),
                          flush=True)
            n += 1
    return out


def _per(value: float) -> str:
    """MB per flight second since the shortest flight ('-' for the shortest itself)."""
    return '-' if math.isnan(value) else f'{value:.3f}'


def growth(durations: list[float], measured: dict[str, dict[float, list[Measure]]]) -> None:
    """The wall-time growth of each job (three durations) and its RSS per flight second.

    Over several rounds the verdict is on the median of the rounds' ratios (each round's
    three times measured close together), with the worst beside it; the exponent is of the
    median times. The peak RSS is the largest of the rounds.
    """
    jobs = [*(job for job in JOBS if job in measured),
            *(key for key in measured if '@' in key)]
    w = max(8, *(len(job) + 1 for job in jobs))
    rounds = len(next(iter(measured.values()))[durations[0]])
    if len(durations) >= 3:
        d = (durations[-3], durations[-2], durations[-1])
        target = GROWTH_SLACK * (d[2] - d[1]) / (d[1] - d[0])
        over = f' (median of {rounds} rounds)' if rounds > 1 else ''
        print(f'wall-time growth, start-up removed: (t{d[2]:g} − t{d[1]:g}) / '
              f'(t{d[1]:g} − t{d[0]:g}){over}; target ≤ {target:.2f} '
              f'({GROWTH_SLACK:g} × linear)')
        for job in jobs:
            walls = [[m.wall for m in measured[job][x]] for x in d]
            ratios = [(c - b) / (b - a) for a, b, c in zip(*walls, strict=True)
                      if b > a and c > b]
            t = (statistics.median(walls[0]), statistics.median(walls[1]),
                 statistics.median(walls[2]))
            if len(ratios) < rounds:
                times = ', '.join(f'{x:.1f}' for x in t)
                print(f'  {job:{w}}   no figure: the wall times {times} s (medians) do not '
                      'grow in every round (start-up and load swamp the flight)')
                continue
            ratio = statistics.median(ratios)
            spread = (f'  rounds {" ".join(f"{x:.2f}" for x in ratios)}, worst {max(ratios):.2f}'
                      if rounds > 1 else '')
            p = exponent(d, t)
            print(f'  {job:{w}}{ratio:8.2f}  exponent p = {p:.2f}  {verdict(ratio <= target)}'
                  f'{spread}')
    for flight in durations if 'run' in measured else ():
        runs = measured['run'][flight]
        share = statistics.median(report_share(run) for run in runs)
        wall = statistics.median(run.wall for run in runs)
        print(f'report inside run at {flight:g} s: {share:.1f} s of {wall:.1f} s '
              f'({100 * share / wall:.0f} %)')
    if len(durations) < 2:
        return
    a, b = durations[-2], durations[-1]
    print(f'peak RSS: MB per flight second ({a:g} → {b:g} s) and at {RSS_TARGET_S:g} s '
          f'extrapolated linearly; target ≤ peak at {durations[0]:g} s + '
          f'{RSS_OVER_SHORTEST_MB:g} MB and ≤ {RSS_CEILING_MB:g} MB')
    for job in jobs:
        peak = {x: max(m.rss_mb for m in measured[job][x]) for x in durations}
        slope = (peak[b] - peak[a]) / (b - a)
        at = peak[b] + slope * (RSS_TARGET_S - b)
        limit = min(peak[durations[0]] + RSS_OVER_SHORTEST_MB, RSS_CEILING_MB)
        print(f'  {job:{w}}{slope:8.3f} MB/s  {at:8.0f} MB at {RSS_TARGET_S:g} s '
              f'(limit {limit:.0f} MB)  {verdict(at <= limit)}')


def montecarlo(sizes: tuple[int, int], duration: float, scratch: Path) -> None:
    """A flight's cost and memory in a Monte Carlo campaign (flown in one process)."""
    # One flight untimed first: numba compiles (or loads its cache) in the first process.
    measure(['montecarlo', '--seeds', '1', '--workers', '1', '--duration', f'{duration:g}',
             '--out', str(scratch / 'mc_warmup'), '--no-progress'])
    walls = []
    rss = 0.0
    for n in sizes:
        m = measure(['montecarlo', '--seeds', f'1..{n}', '--sf-mode', 'fixed', '--workers', '1',
                     '--duration', f'{duration:g}', '--out', str(scratch / f'mc_{n}'),
                     '--no-progress'])
        walls.append(m.wall)
        rss = max(rss, m.rss_mb)
        print(f'montecarlo {n} flights of {duration:g} s (--workers 1): {m.wall:.1f} s wall, '
              f'{m.rss_mb:.0f} MB peak RSS', flush=True)
    per = (walls[1] - walls[0]) / (sizes[1] - sizes[0])
    cost = f'{per:.2f} s' if per > 0 else 'not measurable (start-up and load swamp it)'
    print(f'montecarlo: {cost} per {duration:g} s flight ({sizes[1]} − {sizes[0]} flights); '
          f'a worker holds ≤ {rss:.0f} MB (peak RSS of one process flying them itself)')


def archive(rev: str, into: Path) -> None:
    """The project at ``rev`` (``git archive``) in the folder ``into``.

    Raises:
        SystemExit: git cannot archive it (not a revision of this repository).
    """
    into.mkdir(parents=True)
    got = subprocess.run(['git', 'archive', rev], cwd=ROOT, capture_output=True, check=False)
    if got.returncode != 0:
        print(f'--against {rev}: git archive failed: {got.stderr.decode().strip()}')
        raise SystemExit(1)
    subprocess.run(['tar', '-x', '-C', str(into)], input=got.stdout, check=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--durations', default='60,300,900',
                        help='flight durations, s, comma-separated (default 60,300,900)')
    parser.add_argument('--mc-flights', default='2,6',
                        help='two Monte Carlo campaign sizes (default 2,6)')
    parser.add_argument('--mc-duration', type=float, default=60.0,
                        help='Monte Carlo flight duration, s (default 60)')
    parser.add_argument('--keep', type=Path, default=None,
                        help='keep the bags and reports in this (new) folder')
    parser.add_argument('--jobs', default=','.join(DEFAULT_JOBS),
                        help='of run,report,replay,play (play: the player node alone, '
                        'stand-alone at rate 1000; default run,report,replay)')
    parser.add_argument('--bags', type=Path, default=None,
                        help='report and replay the bags run_<D> of this folder (an earlier '
                        '--keep) instead of flying them')
    parser.add_argument('--no-montecarlo', action='store_true',
                        help='leave the Monte Carlo out')
    parser.add_argument('--repeat', type=int, default=1, metavar='N',
                        help='rounds of every job and duration (default 1); the growth '
                        'verdict is on the median of the rounds')
    parser.add_argument('--against', default=None, metavar='REV',
                        help='also measure report, replay and play from this git revision '
                        '(git archive into a temporary folder), on the same bags')
    args = parser.parse_args()
    durations = sorted(float(x) for x in args.durations.split(','))
    sizes = sorted(int(x) for x in args.mc_flights.split(','))
    if len(sizes) != 2 or sizes[0] == sizes[1]:
        parser.error('--mc-flights: two different campaign sizes, e.g. 2,6')
    if args.repeat < 1:
        parser.error(f'--repeat must be at least 1, got {args.repeat}')
    jobs = tuple(j for j in JOBS if j in args.jobs.split(','))
    if not jobs or (args.bags is not None and 'run' in jobs):
        parser.error('--jobs: some of run,report,replay,play (not run with --bags)')
    print(f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the start')
    with tempfile.TemporaryDirectory(prefix='bench_scale_') as tmp:
        scratch = args.keep or Path(tmp)
        scratch.mkdir(parents=True, exist_ok=True)
        against = None
        if args.against:
            against = {args.against: Path(tmp) / 'against'}
            archive(args.against, against[args.against])
        if not args.no_montecarlo:
            montecarlo((sizes[0], sizes[1]), args.mc_duration, scratch)
        measured = flights(durations, scratch, jobs, args.bags, against, args.repeat)
        growth(durations, measured)
    print(f'load average {os.getloadavg()[0]:.1f} at the end')
    return 0


if __name__ == '__main__':
    sys.exit(main())
