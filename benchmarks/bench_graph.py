#!/usr/bin/env python3
"""Real-time factor of `rollsf run`'s graph, beside a bare skeleton of the same graph.

Runs, back to back in this one process (interleaved, so both see the same machine load):

* **real**: the graph of `rollsf run` — `flight_nodes(config, out)` on the embedded default
  configuration (both lanes, raw and paper), the real nodes, the recorder writing an MCAP
  bag to a temporary folder — on the in-process runner (`spin_graph`: one EventsExecutor,
  source paced by the credit window);
* **skeleton**: the same `NodeSpec` list run by the same runner with the classes of
  `benchmarks/skeleton.py` (same names, namespaces, topics, types, QoS and message counts,
  no computation; the recorder only counts).

For each run it checks that nothing was lost (every subscription received every message
published on its topic) and prints messages published, wall s, sim s, RTF, and the
process CPU time with its RTF (steadier than wall time when other work shares the
machine); then the real/skeleton ratio, and (unless --no-breakdown) the wall time spent
in each node's callbacks. Targets: real RTF ≥ 2, ratio ≥ 0.8. A measurement: PASS/FAIL
is printed and the exit status is 0 either way; 1 only when the measurement is not valid
(a run lost messages or was interrupted, or the two graphs published different counts).

Usage::

    python benchmarks/bench_graph.py [--duration 20] [--repeat 1]
"""

from __future__ import annotations

import os
import random

# A private graph: a random domain, discovery on this host only. Read by the middleware
# when a context is initialised, so set before rclpy is imported.
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated spelling; would conflict
os.environ.pop('ROS_STATIC_PEERS', None)

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from skeleton import SKELETON

from rollsf_ros.graph import flight_nodes
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import WINDOW, spin_graph

if TYPE_CHECKING:
    from collections.abc import Callable

    from rollsf_ros.nodes.base import GraphNode
    from rollsf_ros.run_config import RunConfig
    from rollsf_ros.runner import GraphRun

TARGET_RTF = 2.0
"""The real graph must run at least twice as fast as real time."""
TARGET_RATIO = 0.8
"""The real graph must keep at least 80 % of the skeleton's pace (the transport's limit)."""
KINDS = ('real', 'skeleton')


@dataclass
class Measured:
    """One run of one graph."""

    kind: str
    index: int
    run: GraphRun
    callback_s: dict[str, float] = field(default_factory=dict)
    callbacks: dict[str, int] = field(default_factory=dict)
    bag_bytes: int = 0
    cpu_s: float = float('nan')

    @property
    def messages(self) -> int:
        return sum(self.run.published.values())

    @property
    def cpu_rtf(self) -> float:
        """Simulated seconds per CPU second of this process (all its threads)."""
        return self.run.sim_s / self.cpu_s

    def lost(self) -> list[tuple[str, str, int, int]]:
        """(node, topic, received, published) of every subscription short of its topic."""
        return [
            (node, topic, count, self.run.published.get(topic, 0))
            for (node, topic), count in sorted(self.run.received.items())
            if count != self.run.published.get(topic, 0)
        ]


def _timed_subscription(
    callback: Callable[[Any], Any], node: str, times: dict[str, float], counts: dict[str, int]
) -> Callable[[Any], Any]:
    clock = time.perf_counter

    def timed(msg: Any) -> Any:
        start = clock()
        try:
            return callback(msg)
        finally:
            times[node] += clock() - start
            counts[node] += 1

    return timed


def _timed_timer(
    callback: Callable[[], Any], node: str, times: dict[str, float], counts: dict[str, int]
) -> Callable[[], Any]:
    clock = time.perf_counter

    def timed() -> Any:
        start = clock()
        try:
            return callback()
        finally:
            times[node] += clock() - start
            counts[node] += 1

    return timed


def instrument(
    times: dict[str, float], counts: dict[str, int]
) -> Callable[[list[GraphNode]], None]:
    """An `on_nodes` hook wrapping every subscription and timer callback in a stopwatch.

    Subscriptions created later (the recorder's, once discovery has found the publishers)
    are wrapped at their first poll: the hook wraps `poll_graph` too.
    """

    def wrap_all(node: GraphNode) -> None:
        name = node.get_fully_qualified_name()
        for sub in node.subscriptions:
            if not getattr(sub, '_bench_timed', False):
                sub.callback = _timed_subscription(sub.callback, name, times, counts)
                sub._bench_timed = True  # type: ignore[attr-defined]
        for timer in node.timers:
            if not getattr(timer, '_bench_timed', False):
                timer.callback = _timed_timer(timer.callback, name, times, counts)
                timer._bench_timed = True  # type: ignore[attr-defined]

    def hook(nodes: list[GraphNode]) -> None:
        for node in nodes:
            wrap_all(node)
            poll = getattr(node, 'poll_graph', None)
            if poll is not None:

                def polled(poll: Callable[[], Any] = poll, node: GraphNode = node) -> Any:
                    result = poll()
                    wrap_all(node)
                    return result

                node.poll_graph = polled  # type: ignore[attr-defined]

    return hook


def run_graph(kind: str, index: int, config: RunConfig, tmp: Path, *, breakdown: bool) -> Measured:
    """One run of the real graph or of its skeleton, from the same NodeSpec list."""
    out = tmp / f'{kind}_{index}'
    specs = flight_nodes(config, out)
    times: dict[str, float] = defaultdict(float)
    counts: dict[str, int] = defaultdict(int)
    timing = instrument(times, counts) if breakdown else None
    cpu: dict[str, float] = {}

    def hook(nodes: list[GraphNode]) -> None:
        if timing is not None:
            timing(nodes)
        # CPU time of the process from here (graph built; discovery, ms, still to come) to
        # the last sample published: what the flight cost, whatever else ran on the machine.
        cpu['start'] = time.process_time()
        nodes[0].done.add_done_callback(  # type: ignore[attr-defined]
            lambda _: cpu.setdefault('end', time.process_time())
        )

    classes = SKELETON if kind == 'skeleton' else None
    run = spin_graph(specs, classes=classes, on_nodes=hook)
    bag = sum(p.stat().st_size for p in out.rglob('*') if p.is_file()) if out.exists() else 0
    cpu_s = cpu['end'] - cpu['start'] if 'end' in cpu else float('nan')
    return Measured(kind, index, run, dict(times), dict(counts), bag, cpu_s)


def published_mismatch(real: GraphRun, skeleton: GraphRun) -> list[str]:
    """Topics on which the two graphs published different numbers of messages."""
    topics = sorted(set(real.published) | set(skeleton.published))
    return [
        f'{t}: real {real.published.get(t, 0)}, skeleton {skeleton.published.get(t, 0)}'
        for t in topics
        if real.published.get(t, 0) != skeleton.published.get(t, 0)
    ]


def verdict(ok: bool) -> str:
    return 'PASS' if ok else 'FAIL'


def print_breakdown(m: Measured) -> None:
    total = sum(m.callback_s.values())
    wall = m.run.wall_s
    print(
        f'\ncallback time per node, {m.kind} run {m.index + 1} '
        f'(wall {wall:.2f} s; sim {m.run.sim_s:.2f} s):'
    )
    for node, seconds in sorted(m.callback_s.items(), key=lambda kv: -kv[1]):
        per = 1e6 * seconds / max(m.callbacks.get(node, 0), 1)
        print(
            f'  {node:<26} {seconds:7.3f} s  {100 * seconds / wall:5.1f} %  '
            f'{m.callbacks.get(node, 0):>8d} callbacks  {per:6.1f} µs each'
        )
    rest = wall - total
    print(f'  {"(executor, DDS, idle)":<26} {rest:7.3f} s  {100 * rest / wall:5.1f} %')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='flight duration, s')
    parser.add_argument(
        '--repeat', type=int, default=1, help='pairs of runs (real and skeleton, interleaved)'
    )
    parser.add_argument(
        '--warmup',
        type=float,
        default=0.5,
        help='duration of an untimed warm-up run of each graph, s (0: none)',
    )
    parser.add_argument(
        '--no-breakdown', action='store_true', help='do not time the callbacks of each node'
    )
    parser.add_argument(
        '--lanes', default='raw,paper',
        help="comma-separated lanes (the target is stated for 'raw,paper'; the default config "
        'also runs kalman_aided)',
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    lanes = f'rollsf.lanes=[{args.lanes}]'
    config = load_config(sets=[f'imu_simulator.duration_s={float(args.duration)!r}', lanes])
    breakdown = not args.no_breakdown
    rmw = os.environ.get('RMW_IMPLEMENTATION', 'default RMW')
    print(
        f'bench_graph: {config.get("imu_simulator", "duration_s"):g} s flight at '
        f'{config.get("imu_simulator", "rate_hz"):g} Hz, lanes {"+".join(config.lanes)}, '
        f'credit window {WINDOW}, {args.repeat} interleaved pair(s); '
        f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]} (localhost only), {rmw}; '
        f'{os.cpu_count()} CPUs on the machine'
    )
    if breakdown:
        print('callbacks timed per node (perf_counter wrapper; --no-breakdown to disable)')
    results: list[Measured] = []
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp_name:
        tmp = Path(tmp_name)
        if args.warmup > 0:
            warm = load_config(sets=[f'imu_simulator.duration_s={float(args.warmup)!r}', lanes])
            start = time.perf_counter()
            for kind in KINDS:
                run_graph(kind, -1, warm, tmp / 'warmup', breakdown=False)
            print(
                f'warm-up: {args.warmup:g} s of each graph in '
                f'{time.perf_counter() - start:.1f} s wall'
            )
        for i in range(args.repeat):
            # Alternate which graph goes first, so a slow drift in load hits both alike.
            for kind in KINDS if i % 2 == 0 else reversed(KINDS):
                results.append(run_graph(kind, i, config, tmp, breakdown=breakdown))
                m = results[-1]
                print(
                    f'  run {i + 1} {kind:<8} done: RTF {m.run.real_time_factor:.2f}', flush=True
                )

    print(
        f'\n{"run":>3}  {"graph":<8} {"messages":>9} {"wall s":>7} {"sim s":>6} {"RTF":>6} '
        f'{"CPU s":>6} {"CPU RTF":>7} {"lost":>5}  bag'
    )
    failed = False
    for m in sorted(results, key=lambda m: (m.index, KINDS.index(m.kind))):
        lost = m.lost()
        failed |= bool(lost) or m.run.interrupted
        bag = f'{m.bag_bytes / 1e6:.1f} MB' if m.kind == 'real' else '-'
        print(
            f'{m.index + 1:>3}  {m.kind:<8} {m.messages:>9d} {m.run.wall_s:>7.2f} '
            f'{m.run.sim_s:>6.2f} {m.run.real_time_factor:>6.2f} {m.cpu_s:>6.2f} '
            f'{m.cpu_rtf:>7.2f} {len(lost):>5d}  {bag}'
        )
        for node, topic, got, sent in lost:
            print(f'     LOST {node} {topic}: received {got} of {sent}')

    by_kind = {k: [m for m in results if m.kind == k] for k in KINDS}
    pairs = list(zip(by_kind['real'], by_kind['skeleton'], strict=True))
    mismatch = sorted({x for r, s in pairs for x in published_mismatch(r.run, s.run)})
    if mismatch:
        failed = True
        print('message counts differ between the graphs: ' + '; '.join(mismatch))
    else:
        print(f'same message counts on all {len(pairs[0][0].run.published)} topics in both graphs')
    real_rtf = max(m.run.real_time_factor for m in by_kind['real'])
    skel_rtf = max(m.run.real_time_factor for m in by_kind['skeleton'])
    ratio = real_rtf / skel_rtf
    cpu_ratio = max(m.cpu_rtf for m in by_kind['real']) / max(
        m.cpu_rtf for m in by_kind['skeleton']
    )
    best = ' (best of each)' if len(pairs) > 1 else ''
    if len(pairs) > 1:
        ratios = [r.run.real_time_factor / s.run.real_time_factor for r, s in pairs]
        print(
            'real/skeleton RTF per pair: '
            + ', '.join(f'{r:.2f}' for r in ratios)
            + f' (median {statistics.median(ratios):.2f})'
        )
    print(
        f'\nreal graph RTF{best}: {real_rtf:.2f} (target ≥ {TARGET_RTF:g}) '
        f'{verdict(real_rtf >= TARGET_RTF)}'
    )
    print(f'skeleton RTF{best}: {skel_rtf:.2f}')
    print(
        f'ratio real/skeleton{best}: {ratio:.2f} (target ≥ {TARGET_RATIO:g}) '
        f'{verdict(ratio >= TARGET_RATIO)}'
    )
    print(
        f'ratio real/skeleton in CPU time{best}: {cpu_ratio:.2f} '
        '(less sensitive to other load on the machine)'
    )
    print(f'nothing lost: {verdict(not failed)}')
    if breakdown:
        for pair in pairs[:1]:
            for m in pair:
                print_breakdown(m)
    return 1 if failed else 0


if __name__ == '__main__':
    raise SystemExit(main())
