"""A graph that notices a dead node (issue 12): the graph as separate processes on one
domain, one node killed with SIGKILL mid-flight, and what the others do about it.

Each test runs a short flight (raw + paper lanes, Δt = 1 s) at real time, kills one node
at t = 2.5 s and checks, within bounded wall times, that the others say so and go on: the
corrector's ERROR on /diagnostics, the integrators' odometry to the end of the flight with
their last K and a WARN about the overdue K, the simulator's exit code 3 (a reader did not
receive the flight to the end) within seconds, a readable bag and a report that names
what ended early. Run with `-s` for the figures (FIGURE lines: how long the others took to
say so, in wall and sim seconds; messages recovered after a SIGKILL of the recorder).
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.experimental import EventsExecutor
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag import read_bag
from rollsf_ros.graph import flight_nodes, parameters_file
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    from rclpy.context import Context

DURATION_S = 6.0
KILL_AT_S = 2.5
PERIOD_S = 1.0
WALL_TIMEOUT_S = 4.0
"""Above the simulator's 3 s wait for its last acks (ACK_WAIT_S), during which its
writers are still there but silent."""
LANES = ('raw', 'paper')
START_S = 120.0
"""Bound on the graph's start (imports, discovery, numba cache) on a loaded 2-core machine."""
STEP_S = 60.0
"""Bound on each later wait."""
SETS = [
    f'imu_simulator.duration_s={DURATION_S}', f'rollsf.lanes=[{", ".join(LANES)}]',
    'imu_simulator.start_delay_s=3.0', f'sf_corrector.period_s={PERIOD_S}',
    f'sf_corrector.input_wall_timeout_s={WALL_TIMEOUT_S}',
    f'sins_integrator.input_wall_timeout_s={WALL_TIMEOUT_S}',
]
LAST_NS = round(DURATION_S * 1e9)

@dataclass
class Seen:
    """What a watcher in the test process saw, each with its wall time and sim time."""

    clock_ns: int = -1
    end_wall: float | None = None
    diags: list[tuple[float, int, int, str, str]] = field(default_factory=list)
    odom: dict[str, list[tuple[float, int]]] = field(default_factory=dict)
    ks: list[float] = field(default_factory=list)

    def first(self, since: float, name: str, level: int, text: str
              ) -> tuple[float, int] | None:
        """(wall, sim ns) of the first status of a node at a level whose message has text."""
        for wall, sim, lvl, who, message in self.diags:
            if wall >= since and who == name and lvl == level and text in message:
                return wall, sim
        return None


@dataclass
class Outcome:
    """A flight with one node killed."""

    seen: Seen
    returncodes: dict[str, int]
    logs: dict[str, str]
    kill_wall: float
    kill_sim_ns: int
    simulator_exit_wall: float | None
    bag: Path


def _fly_and_kill(tmp_path: Path, context: Context, victim: str,
                  how: signal.Signals = signal.SIGKILL,
                  said: Sequence[tuple[str, int, str]] = ()) -> Outcome:
    """Start the graph as separate processes, signal ``victim`` at KILL_AT_S, wind down.

    ``said``: (node, level, text) of statuses to wait for (bounded) before winding down: a
    node that is behind its queue on a loaded machine says them after the lanes have
    finished."""
    config = load_config(sets=SETS)
    bag = tmp_path / 'bag'
    specs = flight_nodes(config, bag)
    params = tmp_path / 'params.yaml'
    params.write_text(parameters_file(specs))
    env = {**os.environ, 'PYTHONUNBUFFERED': '1'}
    seen = Seen(odom={lane: [] for lane in LANES})
    watcher = rclpy.create_node('watcher', context=context)

    def on_clock(msg: Clock) -> None:
        seen.clock_ns = msg.clock.sec * 10**9 + msg.clock.nanosec
        if seen.clock_ns >= LAST_NS and seen.end_wall is None:
            seen.end_wall = time.monotonic()  # the flight's last sample is out

    def on_diag(msg: DiagnosticArray) -> None:
        now = time.monotonic()
        seen.diags += [(now, seen.clock_ns, s.level[0], s.name, s.message)
                       for s in msg.status]

    def on_odom(lane: str) -> Callable[[Odometry], None]:
        return lambda m: seen.odom[lane].append(
            (time.monotonic(), m.header.stamp.sec * 10**9 + m.header.stamp.nanosec))

    watcher.create_subscription(Clock, '/clock', on_clock, qos.CLOCK)
    watcher.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.RESULT)
    for lane in LANES:
        watcher.create_subscription(Odometry, f'/{lane}/sins/odom', on_odom(lane),
                                    qos.SENSOR_STREAM)
    watcher.create_subscription(Float64, '/paper/sf/correction',
                                lambda m: seen.ks.append(m.data), qos.RESULT)
    executor = EventsExecutor(context=context)
    executor.add_node(watcher)

    def spin_until(done: Callable[[], bool], bound: float) -> bool:
        deadline = time.monotonic() + bound
        while not done():
            if time.monotonic() > deadline:
                return False
            executor.spin_once(timeout_sec=0.05)
        return True

    procs: dict[str, subprocess.Popen[str]] = {}
    logs = {spec.fqn: tmp_path / f'{spec.fqn.strip("/").replace("/", "_")}.log'
            for spec in specs}
    simulator_exit: float | None = None
    try:
        for spec in [*specs[1:], specs[0]]:  # the simulator last: it waits for its readers
            cmd = [sys.executable, '-m', f'rollsf_ros.nodes.{spec.executable}', '--ros-args',
                   '-r', f'__node:={spec.name}', '-r', f'__ns:={spec.namespace}',
                   '--params-file', str(params)]
            # output to files: a pipe nobody reads during the flight could fill and block
            with logs[spec.fqn].open('w') as log:
                procs[spec.fqn] = subprocess.Popen(cmd, env=env, stdout=log,
                                                   stderr=subprocess.STDOUT, text=True)
        simulator = procs['/imu_simulator']
        assert spin_until(lambda: seen.clock_ns >= KILL_AT_S * 1e9, START_S), 'no flight'
        if victim == '/paper/sf_corrector':
            # killed once it has published a K (a loaded machine can hold its first back
            # past KILL_AT_S): what the lane goes on with is then the dead corrector's
            assert spin_until(lambda: bool(seen.ks), STEP_S), 'no K before the kill'
            spin_until(lambda: False, 1.0)  # and it has reached the other processes
        procs[victim].send_signal(how)
        kill_wall, kill_sim = time.monotonic(), seen.clock_ns
        procs[victim].wait(timeout=STEP_S)
        if victim == '/imu_simulator':
            # nothing comes any more: every lane node says so on the wall clock
            names = ['/paper/sf_corrector', *(f'/{lane}/sins_integrator' for lane in LANES)]
            spin_until(lambda: all(seen.first(kill_wall, n, 2, 'inputs silent')
                                   for n in names), STEP_S)
        else:
            spin_until(lambda: simulator.poll() is not None, STEP_S)
            simulator_exit = time.monotonic() if simulator.poll() is not None else None
            # the surviving lanes work through their queues to the last sample (bounded)
            alive = [lane for lane in LANES if procs[f'/{lane}/sins_integrator'].poll() is None]
            spin_until(lambda: all(seen.odom[lane] and seen.odom[lane][-1][1] >= LAST_NS
                                   for lane in alive), STEP_S)
        spin_until(lambda: all(seen.first(kill_wall, *s) for s in said), STEP_S)
        time.sleep(0.5)  # and reach the recorder
    finally:
        executor.shutdown()
        watcher.destroy_node()
        for proc in procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in procs.values():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:  # never leave a node behind
                proc.kill()
                proc.wait()
    return Outcome(seen, {n: p.returncode for n, p in procs.items()},
                   {n: p.read_text() for n, p in logs.items()}, kill_wall, kill_sim,
                   simulator_exit, bag)


def _report(bag: Path, out: Path, *extra: str) -> tuple[int, str]:
    proc = subprocess.run([sys.executable, '-m', 'rollsf_ros.cli', 'report', str(bag),
                           '--out', str(out), *extra], capture_output=True, text=True,
                          timeout=STEP_S, check=False)
    return proc.returncode, proc.stdout + proc.stderr


def _figure(victim: str, what: str, got: tuple[float, int] | None, out: Outcome) -> None:
    assert got is not None, f'{what} after killing {victim}'
    wall, sim = got
    sim_s = (sim - out.kill_sim_ns) * 1e-9 if sim >= 0 else float('nan')
    print(f'FIGURE kill {victim}: {what} after {wall - out.kill_wall:.2f} s wall, '
          f'{sim_s:.2f} s sim')


def _lane_went_on(out: Outcome, lane: str) -> None:
    """The lane published odometry after the kill, on its grid, up to the last sample."""
    stamps = [s for w, s in out.seen.odom[lane] if w > out.kill_wall]
    assert stamps, f'{lane}: no odometry after the kill'
    assert stamps[-1] == LAST_NS, f'{lane}: last odometry at {stamps[-1]} ns'


def _simulator_exit(out: Outcome, victim: str) -> None:
    rc = out.returncodes['/imu_simulator']
    log = out.logs['/imu_simulator']
    assert rc == 3, log[-2000:]
    assert 'a reader did not receive it all: exit code 3' in log
    assert out.simulator_exit_wall is not None
    assert out.seen.end_wall is not None
    after_end = out.simulator_exit_wall - out.seen.end_wall
    # its 3 s wait for the acks, and no more (was 10 s per topic, without a word)
    assert after_end < 3.0 + 5.0, after_end
    print(f'FIGURE kill {victim}: imu_simulator exit code {rc}, '
          f'{out.simulator_exit_wall - out.kill_wall:.2f} s wall after the kill, '
          f'{after_end:.2f} s after the flight\'s last sample')


def _incomplete(text: str) -> set[str]:
    return set(re.findall(r'INCOMPLETE (?:stream|lane) (\S+):', text))


def test_killed_gimbal(tmp_path: Path, ros_context: Context) -> None:
    victim = '/gimbal_simulator'
    out = _fly_and_kill(tmp_path, ros_context, victim,
                        said=[('/paper/sf_corrector', 2, 'gimbal streams silent'),
                              ('/paper/sf_corrector', 1, 'rejected: gap; K held')])
    error = out.seen.first(out.kill_wall, '/paper/sf_corrector', 2, 'gimbal streams silent')
    _figure(victim, 'corrector ERROR', error, out)
    # the corrector goes on publishing K, held: the lane is never left waiting for one
    held = out.seen.first(out.kill_wall, '/paper/sf_corrector', 1, 'rejected: gap; K held')
    _figure(victim, 'corrector WARN K held', held, out)
    for lane in LANES:
        _lane_went_on(out, lane)
    _simulator_exit(out, victim)
    rc, text = _report(out.bag, tmp_path / 'report')
    assert rc in (0, 3), text
    assert {'/gimbal/imu', '/gimbal/joint_states'} <= _incomplete(text), text


def test_killed_corrector(tmp_path: Path, ros_context: Context) -> None:
    victim = '/paper/sf_corrector'
    out = _fly_and_kill(tmp_path, ros_context, victim)
    overdue = out.seen.first(out.kill_wall, '/paper/sins_integrator', 1, 'overdue')
    _figure(victim, 'paper integrator WARN overdue K', overdue, out)
    # it goes on with the last K the dead corrector published (as recorded), and says so
    # (on a loaded machine a slow start can make an earlier K overdue too: not this one)
    ks = read_bag(out.bag, ['/paper/sf/correction'])['/paper/sf/correction']['data']
    assert len(ks) >= 1
    said = [m for _, _, level, who, m in out.seen.diags
            if who == '/paper/sins_integrator' and level == 1 and 'overdue' in m]
    assert any(m.endswith(f'going on with K = {float(ks[-1])!r}') for m in said), said
    assert 'overdue' in out.logs['/paper/sins_integrator']
    for lane in LANES:
        _lane_went_on(out, lane)
    _simulator_exit(out, victim)
    rc, text = _report(out.bag, tmp_path / 'report')
    assert rc in (0, 3), text
    assert '/paper/sf/correction' in text
    assert _incomplete(text) & {'/paper/sf/correction', 'paper'}, text


def test_killed_integrator(tmp_path: Path, ros_context: Context) -> None:
    victim = '/paper/sins_integrator'
    out = _fly_and_kill(tmp_path, ros_context, victim)
    _lane_went_on(out, 'raw')
    _simulator_exit(out, victim)
    rc, text = _report(out.bag, tmp_path / 'report')
    assert rc in (0, 3), text
    assert _incomplete(text) & {'/paper/sins/odom', 'paper'}, text


def test_killed_recorder(tmp_path: Path, ros_context: Context) -> None:
    victim = '/recorder'
    out = _fly_and_kill(tmp_path, ros_context, victim)
    for lane in LANES:
        _lane_went_on(out, lane)
    _simulator_exit(out, victim)
    rc, text = _report(out.bag, tmp_path / 'strict')
    assert rc == 2, text
    assert 'allow-partial' in text
    rc, text = _report(out.bag, tmp_path / 'report', '--allow-partial')
    assert rc in (0, 3), text
    data: Any = read_bag(out.bag, allow_partial=True)
    recovered = len(data['/imu/data']['stamp_ns'])
    last_s = max(float(td['stamp_ns'][-1]) for td in data.values()
                 if 'stamp_ns' in td.arrays and len(td)) * 1e-9
    published_by_kill = round(out.kill_sim_ns / 1e6)  # 1 kHz from t0, one per ms
    assert 0 < recovered <= published_by_kill + 50
    print(f'FIGURE kill {victim}: /imu/data recovered {recovered} of ≈{published_by_kill} '
          f'published before the kill ({round(DURATION_S * 1000)} in the flight); '
          f'{sum(len(td) for td in data.values())} messages on all topics, the last stamped '
          f'{last_s:.3f} s (killed at {out.kill_sim_ns * 1e-9:.3f} s)')


def test_killed_imu_simulator(tmp_path: Path, ros_context: Context) -> None:
    victim = '/imu_simulator'
    out = _fly_and_kill(tmp_path, ros_context, victim)
    for name in ('/paper/sf_corrector', '/raw/sins_integrator', '/paper/sins_integrator'):
        said = out.seen.first(out.kill_wall, name, 2, 'inputs silent')
        _figure(victim, f'{name} ERROR inputs silent', said, out)
        assert said[0] - out.kill_wall < WALL_TIMEOUT_S + 10.0  # type: ignore[index]
        assert 'inputs silent' in out.logs[name]
    assert '/imu/data last stamp' in out.logs['/paper/sf_corrector']


def test_a_reader_that_leaves_is_named(tmp_path: Path, ros_context: Context) -> None:
    # A clean exit (SIGINT) unregisters at once: the simulator sees the count drop in flight.
    victim = '/raw/sins_integrator'
    out = _fly_and_kill(tmp_path, ros_context, victim, signal.SIGINT)
    assert out.returncodes[victim] == 0
    log = out.logs['/imu_simulator']
    said = re.search(r'/imu/data: a reader left at t = (\d+\.\d+) s: 4 → 3 subscriptions', log)
    assert said, log[-2000:]
    assert KILL_AT_S <= float(said[1]) < KILL_AT_S + 2.0
    _lane_went_on(out, 'paper')
    _simulator_exit(out, victim)
