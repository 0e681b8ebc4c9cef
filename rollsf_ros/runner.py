"""Run a graph description in one process, on one EventsExecutor, losslessly and fast.

The simulator is driven by a credit window: it publishes only while every subscription in
the graph is fewer than `window` messages behind what was published on its topic, so no
reliable history ever overflows and nothing is lost, at whatever pace the executor allows.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from rollsf_ros.nodes.base import (
    Closable,
    Discovering,
    Failing,
    Finishable,
    GraphNode,
    Source,
    overrides,
)
from rollsf_ros.nodes.run_guard import ForeignGraphError, RunGuard
from rollsf_ros.topics import LINK_PREFIX

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rollsf_ros.graph import NodeSpec

DISCOVERY_ENV = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
WINDOW = 64
"""Messages a subscription may lag behind its topic before the simulator waits."""


@dataclass
class GraphRun:
    """What a finished (or interrupted) in-process run leaves.

    It holds no node: once the spin returns, the graph (its nodes, their DDS participant)
    can be freed before the report allocates its arrays.

    Args:
        published: Messages published per topic, by all nodes (a link's inputs left out).
        received: Messages received per (node, topic).
        wall_s: Wall time of the spin.
        sim_s: Simulated time reached.
        interrupted: True when Ctrl-C stopped the run early.
        extra: What stopped it early: ``signal`` (its name) or ``failure`` (a node's
            one-line reason, e.g. the recorder's full disk; with ``foreign`` True when it
            was a publisher outside the run).
        dead: The nodes that raised, in order: ``node`` (full name), ``sim_s`` (the
            source's sim time then) and ``error`` (one line). Each was detached and the
            run went on without it (a source that raised ends the flight there).
    """

    published: dict[str, int]
    received: dict[tuple[str, str], int]
    wall_s: float
    sim_s: float
    interrupted: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    dead: list[dict[str, Any]] = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float('inf')


def _node_class(executable: str) -> Callable[..., GraphNode]:
    module = importlib.import_module(f'rollsf_ros.nodes.{executable}')
    cls: Callable[..., GraphNode] = module.NODE_CLASS
    return cls


def create_nodes(specs: Sequence[NodeSpec], context: Context,
                 classes: dict[str, Callable[..., GraphNode]] | None = None) -> list[GraphNode]:
    """Instantiate the nodes of a graph description in a context.

    Args:
        specs: The graph description.
        context: An initialised context.
        classes: Node class per executable, replacing `rollsf_ros.nodes.<executable>`
            (the benchmark's bare skeleton uses this).

    Raises:
        ParameterError: A node rejected its parameters (the others are destroyed).
    """
    nodes: list[GraphNode] = []
    try:
        for spec in specs:
            cls = (classes or {}).get(spec.executable) or _node_class(spec.executable)
            nodes.append(cls(
                context=context, namespace=spec.namespace,
                parameter_overrides=overrides(spec.parameters),
                cli_args=['--ros-args', *spec.ros_args] if spec.remappings else None,
                start_parameter_services=False, enable_rosout=False,
            ))
    except BaseException:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def _source(nodes: Sequence[GraphNode]) -> Source:
    """The graph's first node, which must drive it.

    Raises:
        TypeError: It is not a :class:`~rollsf_ros.nodes.base.Source` (a graph description
            that does not start with imu_simulator or player).
    """
    first = nodes[0] if nodes else None
    if not isinstance(first, Source):
        name = first.get_fully_qualified_name() if first is not None else 'none'
        msg = f'the first node of a graph must be its source (imu_simulator, player), not {name}'
        raise TypeError(msg)
    return first


def lag(nodes: Sequence[GraphNode]) -> int:
    """The largest number of messages any subscription is behind its topic."""
    published: dict[str, int] = {}
    for node in nodes:
        for topic, count in node.published.items():
            published[topic] = published.get(topic, 0) + count
    worst = 0
    for node in nodes:
        for topic in node.subscribed:
            behind = published.get(topic, 0) - node.received[topic]
            worst = max(worst, behind)
    return worst


def _wait_matched(executor: EventsExecutor, nodes: Sequence[GraphNode],
                  timeout_s: float = 20.0) -> None:
    """Spin until every reader of the graph is matched with its writers.

    DDS discovery is asynchronous even within a process; a sample published before the
    match is lost.
    """
    readers: dict[str, int] = {}
    for node in nodes:
        for topic in node.subscribed:
            readers[topic] = readers.get(topic, 0) + 1
    deadline = time.perf_counter() + timeout_s
    while True:
        for node in nodes:
            if isinstance(node, Discovering):
                node.poll_graph()
        readers = {}
        for node in nodes:
            for topic in node.subscribed:
                readers[topic] = readers.get(topic, 0) + 1
        missing = [(pub.topic_name, pub.get_subscription_count(), readers[pub.topic_name])
                   for node in nodes for pub in node.publishers
                   if pub.topic_name in readers
                   and pub.get_subscription_count() < readers[pub.topic_name]]
        wanted = {t for n in nodes if isinstance(n, Discovering) for t in n.wanted}
        unsubscribed = wanted - {t for n in nodes for t in n.subscribed}
        if not missing and not unsubscribed:
            return
        if time.perf_counter() > deadline:
            msg = f'graph discovery did not complete in {timeout_s} s: {missing} {unsubscribed}'
            raise RuntimeError(msg)
        executor.spin_once(timeout_sec=0.01)


def _drain(executor: EventsExecutor, nodes: Sequence[GraphNode], timeout_s: float = 30.0) -> None:
    deadline = time.perf_counter() + timeout_s
    while lag(nodes) > 0 and time.perf_counter() < deadline:
        executor.spin_once(timeout_sec=0.01)


def _culprit(err: BaseException, nodes: Sequence[GraphNode]) -> GraphNode | None:
    """The node in whose code an exception was raised: the innermost frame of a node's."""
    found = None
    tb = err.__traceback__
    while tb is not None:
        owner = tb.tb_frame.f_locals.get('self')
        if any(owner is node for node in nodes):
            found = owner
        tb = tb.tb_next
    return found


def _catch_signals(stop: dict[str, Any]) -> dict[int, Any]:
    """Make SIGINT and SIGTERM request a clean stop: they only set ``stop['signal']``.

    No exception is raised from the handler: a KeyboardInterrupt landing inside an rclpy
    callback surfaces as a pybind RuntimeError instead. The runner polls the flag from a
    timer, stops the source, drains the graph and closes the bag. Returns the previous
    handlers (empty off the main thread, where handlers cannot be installed).
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum: int, frame: Any) -> None:
        stop.setdefault('signal', signal.Signals(signum).name)

    return {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}


def spin_graph(
    specs: Sequence[NodeSpec],
    *,
    progress: Callable[[float, float, float], None] | None = None,
    domain_id: int | None = None,
    window: int = WINDOW,
    on_nodes: Callable[[list[GraphNode]], None] | None = None,
    classes: dict[str, Callable[..., GraphNode]] | None = None,
    discoverable: bool = False,
) -> GraphRun:
    """Build the graph in a fresh Context, spin it to the end of the flight, tear it down.

    The contract with the nodes is the protocols of :mod:`rollsf_ros.nodes.base`: the
    first node is the :class:`Source` (its `credit` is set here; it completes `done` once
    it has published its last sample); each :class:`Finishable` is finished once the source
    is done and the graph is drained (integrators flush their last samples); each
    :class:`Closable` is closed at teardown (the recorder finalises its bag); a
    :class:`Failing` node with a `failure` stops the run; a :class:`Discovering` node is
    polled until subscribed to what it wants before the source starts. Ctrl-C stops the
    spin early, and the same teardown still runs: the bag stays valid.

    Args:
        specs: The graph description; the source first.
        progress: Called about twice a second with (sim time, duration, wall time).
        domain_id: ROS domain for this context (None: the environment's).
        window: Credit window of the source.
        on_nodes: Called with the nodes once created (tests, benchmarks).
        classes: Node classes replacing the package's, by executable (benchmarks).
        discoverable: Let other processes see the run (`ros2 topic echo`, Foxglove);
            by default discovery stays inside this process.

    Returns:
        The run's counters and timing.

    Raises:
        ParameterError: A node rejected its parameters.
        ForeignGraphError: Discoverable, and another graph publishes the run's topics (or
            an earlier discoverable run is on the domain): nothing was published.
    """
    stop: dict[str, Any] = {}
    previous_handlers = _catch_signals(stop)
    context = _init_context(domain_id, discoverable)
    executor = EventsExecutor(context=context)
    nodes: list[GraphNode] = []
    live: list[GraphNode] = []  # the nodes still in the executor
    guard = RunGuard(context, run_topics(specs)) if discoverable else None
    try:
        if guard is not None:
            guard.check_alone(executor)  # before the run has a publisher
        nodes = create_nodes(specs, context, classes)
        source = _source(nodes)
        source.credit = lambda: 0  # nothing before matching
        for node in nodes:
            executor.add_node(node)
        live.extend(nodes)
        if on_nodes is not None:
            on_nodes(nodes)
        _wait_matched(executor, nodes)
        if guard is not None:
            guard.check_matched()
            nodes[0].create_timer(GUARD_PERIOD_S, lambda: _guard(guard, source, stop),
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
        source.credit = lambda: 0 if stop else max(
            0, window - lag(live))
        return _Spin(executor, nodes, live, source, stop).run(progress)
    finally:
        _tear_down(executor, nodes, live, guard, context)
        for sig, previous in previous_handlers.items():
            signal.signal(sig, previous)


def _init_context(domain_id: int | None, discoverable: bool) -> Context:
    """A fresh rclpy Context, initialised on the domain, with discovery as asked.

    Args:
        domain_id: ROS domain (None: the environment's).
        discoverable: Let other processes see the run.
    """
    context = Context()
    init_kwargs: dict[str, Any] = {'context': context, 'args': []}
    if domain_id is not None:
        init_kwargs['domain_id'] = domain_id
    # Our handlers (_catch_signals), not rclpy's, so that a signal stops the run cleanly.
    # Unless the run is to be seen from outside, discovery stays inside this process: two
    # runs on one machine and domain would otherwise feed each other's estimators.
    saved = os.environ.get(DISCOVERY_ENV)
    if not discoverable:
        os.environ[DISCOVERY_ENV] = 'OFF'
    try:
        rclpy.init(**init_kwargs, signal_handler_options=SignalHandlerOptions.NO)
    finally:
        if saved is None:
            os.environ.pop(DISCOVERY_ENV, None)
        else:
            os.environ[DISCOVERY_ENV] = saved
    return context


class _Spin:
    """A matched graph spun to the end of the flight: the nodes that raise are detached.

    Args:
        executor: The executor holding the nodes.
        nodes: Every node, the source first.
        live: The nodes still in the executor (shared with the caller's teardown: a node
            detached here is not removed from the executor again).
        source: The source (nodes[0]).
        stop: What stopped the run early, filled by the signal handlers and the watch.
    """

    def __init__(self, executor: EventsExecutor, nodes: list[GraphNode],
                 live: list[GraphNode], source: Source, stop: dict[str, Any]) -> None:
        self.executor = executor
        self.nodes = nodes
        self.live = live
        self.source = source
        self.stop = stop
        self.dead: list[dict[str, Any]] = []
        self.end = Future()

    def run(self, progress: Callable[[float, float, float], None] | None) -> GraphRun:
        """Spin until the source is done or the run is stopped; drain, finish, count.

        Args:
            progress: Called about twice a second with (sim time, duration, wall time).
        """
        source = self.source
        start = time.perf_counter()
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.nodes[0].create_timer(0.01, self.watch, clock=steady)
        interrupted = False
        try:
            if progress is not None:
                self.nodes[0].create_timer(0.5, lambda: progress(
                    source.sim_time, source.duration,
                    time.perf_counter() - start), clock=steady)
            interrupted = self._spin_and_finish()
        except KeyboardInterrupt:  # raised outside the handlers' reach (e.g. off-thread)
            interrupted = True
        interrupted = interrupted or bool(self.stop)
        wall = time.perf_counter() - start
        sim = source.sim_time
        if progress is not None:
            progress(sim, source.duration, wall)
        return _graph_run(self.nodes, wall_s=wall, sim_s=sim, interrupted=interrupted,
                          extra=self.stop, dead=self.dead)

    def _spin_and_finish(self) -> bool:
        """Spin to the end, drain, then finish each node; whether the run was stopped."""
        executor, live = self.executor, self.live
        end = self.end
        # Always with a timeout: rclpy's EventsExecutor waits on its empty event queue
        # with a deadline of steady_clock::max() when given none, which libstdc++ turns
        # into a busy loop that can starve the threads enqueuing events (a livelock seen
        # in about 1 run in 10 under load: no callback ever runs again).
        while not end.done():
            self.guarded(lambda: executor.spin_until_future_complete(end, timeout_sec=0.1))
        interrupted = bool(self.stop)
        self.guarded(lambda: _drain(executor, live))
        # In graph order (a lane's corrector before its integrator), each flush reaching
        # its readers before the next node flushes.
        for node in self.nodes[1:]:
            if isinstance(node, Finishable) and node in live:
                self.guarded(node.finish)
                self.guarded(lambda: _drain(executor, live))
        return interrupted

    def guarded(self, call: Callable[[], Any]) -> None:
        """Run a spin or a node's call; a node that raises is named and detached.

        The run goes on without it: the credit window no longer waits for its readers.
        """
        try:
            call()
        except Exception as err:
            node = _culprit(err, self.nodes)
            if node is None:
                raise
            if node not in self.live:
                return  # an event queued for a node already detached
            self.live.remove(node)
            self.executor.remove_node(node)
            line = f'{type(err).__name__}: {err}'.splitlines()[0]
            self.dead.append({'node': node.get_fully_qualified_name(),
                              'sim_s': float(getattr(self.source, 'sim_time', 0.0)),
                              'error': line})
            if node is self.source and not self.end.done():
                self.end.set_result(True)

    def watch(self) -> None:
        """Stop the run on a node's failure; end the spin once stopped or the source is done."""
        for node in self.nodes:
            # A node that cannot go on (the recorder on a full disk) stops the run as a
            # signal would: the source stops, the graph drains, the bag is closed.
            if isinstance(node, Failing) and node.failure is not None:
                self.stop.setdefault('failure', node.failure)
        if not self.end.done() and (self.stop or self.source.done.done()):
            self.end.set_result(True)


def _graph_run(nodes: Sequence[GraphNode], *, wall_s: float, sim_s: float,
               interrupted: bool, extra: dict[str, Any],
               dead: list[dict[str, Any]]) -> GraphRun:
    """What the run leaves: the nodes' message counts summed by topic and by reader.

    A link's inputs (`/link/...`) are left out of ``published``: the same messages are
    published again under their own names, which are the run's topics.
    """
    published: dict[str, int] = {}
    for node in nodes:
        for topic, count in node.published.items():
            if not topic.startswith(f'{LINK_PREFIX}/'):
                published[topic] = published.get(topic, 0) + count
    received = {(n.get_fully_qualified_name(), t): c
                for n in nodes for t, c in n.received.items()}
    return GraphRun(published=published, received=received, wall_s=wall_s, sim_s=sim_s,
                    interrupted=interrupted, extra=extra, dead=dead)


def _tear_down(executor: EventsExecutor, nodes: Sequence[GraphNode],
               live: Sequence[GraphNode], guard: RunGuard | None, context: Context) -> None:
    """Close and destroy the nodes (last first: the recorder finalises its bag), shut down."""
    for node in reversed(nodes):
        if isinstance(node, Closable):
            node.close()
        if node in live:
            executor.remove_node(node)
        node.destroy_node()
    if guard is not None:
        guard.node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown(context=context)


GUARD_PERIOD_S = 0.25
"""Wall period of a discoverable run's look at the graph for foreign publishers."""


def run_topics(specs: Sequence[NodeSpec]) -> list[str]:
    """The topics of a run: every node's `topics` parameter (the recorder's: all of them)."""
    found: set[str] = set()
    for spec in specs:
        topics = spec.parameters.get('topics')
        if isinstance(topics, list):
            found.update(str(t) for t in topics if t)
    return sorted(found)


def _guard(guard: RunGuard, source: Source, stop: dict[str, Any]) -> None:
    """A foreign publisher mid-run stops the run as a failure (said by the guard)."""
    if (text := guard.check_during(float(source.sim_time))) is not None:
        stop.setdefault('failure', text)
        stop.setdefault('foreign', True)


def progress_bar(stream: Any = None) -> Callable[[float, float, float], None]:
    """A one-line progress display: sim time, share done, real-time factor."""
    stream = stream if stream is not None else sys.stderr  # at call time (pytest capture)
    tty = stream.isatty() and os.environ.get('TERM') != 'dumb'

    def show(sim: float, duration: float, wall: float) -> None:
        share = min(sim / duration, 1.0) if duration > 0 else 1.0
        bar = '#' * int(share * 30)
        rtf = sim / wall if wall > 0 else 0.0
        line = f'[{bar:<30}] sim {sim:7.2f} / {duration:.2f} s   RTF {rtf:5.2f}×'
        if tty:
            stream.write('\r' + line)
            if share >= 1.0:
                stream.write('\n')
        elif share >= 1.0 or int(wall) % 5 == 0:
            stream.write(line + '\n')
        stream.flush()

    return show


__all__ = ['GUARD_PERIOD_S', 'WINDOW', 'ForeignGraphError', 'GraphRun', 'create_nodes', 'lag',
           'progress_bar', 'run_topics', 'spin_graph']
