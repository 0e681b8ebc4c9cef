"""What every node of the graph shares: declared parameters, message counts, the canonical main.

A node here is thin: parameters in (declared with a descriptor: description, unit, range),
messages to arrays, one call into a model, messages out. Every publish and every receive is
counted so that the in-process runner can pace the simulator (credit window) and the report
can state, per topic, how many messages were published and how many were recorded.
"""

from __future__ import annotations

import sys
import time
from collections import Counter
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy._rclpy_pybind11 import RCLError
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from rollsf_ros.param_spec import ParameterError, ParamSpec
from rollsf_ros.topics import diagnostic_text

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from builtin_interfaces.msg import Time
    from rclpy.task import Future


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter, so that `ros2 param describe` shows unit and range."""
    unit = f' [{spec.unit}]' if spec.unit else ''
    desc = ParameterDescriptor(
        name=spec.name, description=f'{spec.description}{unit}', dynamic_typing=False
    )
    low, high = spec.low, spec.high
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    elif isinstance(spec.default, bool) or low is None or high is None:
        pass
    elif isinstance(spec.default, int):
        desc.integer_range = [IntegerRange(from_value=int(low), to_value=int(high))]
    elif isinstance(spec.default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
    return desc


def declare_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on a node and return the validated values by name.

    Args:
        node: The node.
        specs: Its parameter specs.

    Returns:
        Parameter values by name.

    Raises:
        ParameterError: A value given by override or parameters file is invalid.
    """
    values: dict[str, Any] = {}
    for spec in specs:
        if spec.default == []:
            values[spec.name] = _declare_empty_list(node, spec)
            continue
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        except InvalidParameterTypeException as err:
            given = node._parameter_overrides.get(spec.name)
            spec.check(node.get_name(), given.value if given is not None else None)
            raise ParameterError(f'{node.get_name()}.{spec.name}: {err}') from err
        except (InvalidParameterValueException, ParameterException) as err:
            given = node._parameter_overrides.get(spec.name)
            if given is not None:
                spec.check(node.get_name(), given.value)
            raise ParameterError(f'{node.get_name()}.{spec.name}: {err}') from err
        values[spec.name] = spec.check(node.get_name(), param.value)
    # rclpy ignores an override nobody declares: a misspelt name would silently keep the
    # default. Built-ins (use_sim_time, ...) are declared by Node itself.
    for name in node._parameter_overrides:
        if not node.has_parameter(name) and not name.startswith('qos_overrides.'):
            names = ', '.join(s.name for s in specs)
            msg = f'{node.get_name()} has no parameter {name!r}; its parameters are: {names}'
            raise ParameterError(msg)
    return values


def _declare_empty_list(node: Node, spec: ParamSpec) -> list[str]:
    """A string-list parameter whose default is empty (the recorder's `topics`).

    Declared by type, without a value: rclpy types an empty-list default byte[] and then
    rejects a string-list override.
    """
    try:
        node.declare_parameter(spec.name, Parameter.Type.STRING_ARRAY, descriptor(spec))
    except (InvalidParameterTypeException, InvalidParameterValueException,
            ParameterException) as err:
        raise ParameterError(f'{node.get_name()}.{spec.name}: {err}') from err
    value = list(node.get_parameter_or(
        spec.name, Parameter(spec.name, Parameter.Type.STRING_ARRAY, [])).value or [])
    spec.check(node.get_name(), value)
    return value


def overrides(params: dict[str, Any]) -> list[Parameter]:
    """Parameter overrides for a Node from a plain dict."""
    return [Parameter(name, value=value) for name, value in params.items()]


class GraphNode(Node):
    """A node that counts what it publishes and receives, per topic (resolved names).

    The runner's contract with every node: ``published`` and ``received`` (messages per
    topic) and ``subscribed`` (the topics it reads, set by the node), which pace the source.
    What else a node offers the runner is one of the protocols below.
    """

    def __init__(self, name: str, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.published: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()

    def resolve(self, topic: str) -> str:
        """Fully qualified name of a topic as this node sees it (namespace, remaps)."""
        return str(self.resolve_topic_name(topic))


@runtime_checkable
class Source(Protocol):
    """The node that drives a run (imu_simulator, player): the first node of a graph.

    Attributes:
        credit: Set by an in-process runner: how many messages may be published now (a
            credit window over every reader); None stand-alone (the node paces itself).
        done: Completed once the last message is published.
        finished: True from then on.
        sim_time: The time reached, s.
        duration: The flight's length, s.
    """

    credit: Callable[[], int] | None
    done: Future
    finished: bool
    sim_time: float
    duration: float


@runtime_checkable
class Finishable(Protocol):
    """A node that holds samples back (a batch, an interval) until the end of the flight."""

    def finish(self) -> None:
        """Process what is still buffered: nothing more will come."""


@runtime_checkable
class Closable(Protocol):
    """A node with something to finalise at teardown (the recorder's bag)."""

    def close(self) -> None:
        """Finalise; idempotent."""


@runtime_checkable
class Failing(Protocol):
    """A node that can stop working mid-run (the recorder on a full disk)."""

    failure: str | None
    """Why it stopped (one line), else None: the runner then stops the run cleanly."""


@runtime_checkable
class Discovering(Protocol):
    """A node that subscribes to topics as their publishers appear (the recorder)."""

    @property
    def wanted(self) -> tuple[str, ...]:
        """Topics it must be subscribed to before the source may start (empty: any)."""

    def poll_graph(self) -> list[str]:
        """Subscribe to wanted topics that now have a publisher; the ones newly subscribed."""


class InputWatch:
    """Says once, in wall time, that a node's inputs stopped while their writers are still there.

    Sim-time checks (the aligner's gimbal timeout, the integrator's overdue K) need IMU
    stamps to advance; when nothing comes at all (the simulator killed, a hung process)
    they never fire. This watch runs on the steady clock: once any input has arrived, when
    none has for ``timeout_s`` wall seconds and a writer of a silent stream is still in the
    graph, it logs an error and publishes one ERROR on /diagnostics naming each silent
    stream, its last stamp and how long it has been silent. A writer that left the graph
    (an orderly end of the flight: the simulator exits once its readers acknowledged)
    is not an error. A killed process stays in the graph until its DDS lease expires
    (Fast DDS: 20 s), well beyond a timeout of a few seconds.

    Args:
        node: The node; its ``received`` counters show that something arrived.
        topics: The streams watched (resolved names).
        timeout_s: Wall seconds of silence before the ERROR (0: never).
        publish: Publishes the DiagnosticArray (the node's /diagnostics publisher).
        consequence: What the silence means for the node's output, ending the message.
    """

    def __init__(self, node: GraphNode, topics: Sequence[str], timeout_s: float,
                 publish: Callable[[DiagnosticArray], None], consequence: str) -> None:
        self.node = node
        self.topics = tuple(topics)
        self.timeout_s = timeout_s
        self.last_stamp_ns: dict[str, int] = {}
        self.said = False
        self.finished = False
        self._publish = publish
        self._consequence = consequence
        self._counts: dict[str, int] = {}
        self._last_wall: dict[str, float] = {}
        if timeout_s > 0:
            period = min(0.25, timeout_s / 4)
            node.create_timer(period, self.check, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def check(self, now: float | None = None) -> bool:
        """Poll the counters; say so once if every input is silent. True when it said so."""
        now = time.monotonic() if now is None else now
        for topic in self.topics:
            count = self.node.received[topic]
            if count != self._counts.get(topic, 0):
                self._counts[topic] = count
                self._last_wall[topic] = now
        if self.said or self.finished or self.timeout_s <= 0 or not self._last_wall:
            return False
        if now - max(self._last_wall.values()) < self.timeout_s:
            return False
        if not any(self.node.count_publishers(t) for t in self.topics):
            return False  # the writers left the graph: an orderly end, not a death
        self.said = True
        parts = []
        for topic in self.topics:
            if topic not in self._last_wall:
                parts.append(f'{topic} nothing received')
                continue
            stamp = self.last_stamp_ns.get(topic)
            at = f'last stamp {stamp * 1e-9:.3f} s, ' if stamp is not None else ''
            parts.append(f'{topic} {at}silent {now - self._last_wall[topic]:.1f} s')
        msg = (f'inputs silent for {self.timeout_s} s of wall time while their writers are '
               f'still in the graph (dead or hung?): {"; ".join(parts)}: {self._consequence}')
        self.node.get_logger().error(msg)
        values = [KeyValue(key=f'last_stamp:{t}', value=diagnostic_text(s * 1e-9))
                  for t, s in self.last_stamp_ns.items()]
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                  name=self.node.get_fully_qualified_name(), message=msg,
                                  values=[KeyValue(key='input_wall_timeout', value='1'),
                                          *values])
        diag = DiagnosticArray(status=[status])
        if self.last_stamp_ns:
            set_stamp(diag.header.stamp, max(self.last_stamp_ns.values()))
        self._publish(diag)
        self.node.published['/diagnostics'] += 1
        return True


def say_status(node: GraphNode, pub: Any, ns: int, message: str,
               values: dict[str, Any]) -> None:
    """One OK status of ``node`` in its log and on /diagnostics, stamped ``ns``.

    What a board says once, such as its pre-launch calibrations; counted in ``published``.
    """
    node.get_logger().info(message)
    status = DiagnosticStatus(
        level=DiagnosticStatus.OK, name=node.get_fully_qualified_name(), message=message,
        values=[KeyValue(key=k, value=diagnostic_text(v)) for k, v in values.items()])
    diag = DiagnosticArray(status=[status])
    set_stamp(diag.header.stamp, ns)
    pub.publish(diag)
    node.published['/diagnostics'] += 1


def stamp_ns(stamp: Time) -> int:
    """Nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def set_stamp(stamp: Time, ns: int) -> None:
    """Write nanoseconds into a builtin_interfaces/Time in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)


def spin(node: Node) -> None:
    """Spin a node on an EventsExecutor until its context is shut down.

    The EventsExecutor runs ≈4× the callbacks/s of the default executor here. Shutdown
    comes from SIGINT, SIGTERM, or the node itself; a callback whose publish fails because
    the shutdown came meanwhile ends the spin as the shutdown does.
    `EventsExecutor.spin()` does not notice a shutdown from a signal handler, so it is
    spun in short slices that check the context.
    """
    executor = EventsExecutor(context=node.context)
    executor.add_node(node)
    # spin_once() of an idle EventsExecutor does not time out: a wall-clock tick wakes it.
    tick = node.create_timer(0.1, lambda: None, clock=Clock(clock_type=ClockType.STEADY_TIME))
    try:
        while node.context.ok():
            try:
                executor.spin_once(timeout_sec=0.1)
            except RCLError:
                if node.context.ok():
                    raise
                # a callback publishing as SIGINT/SIGTERM shut the context: the stop asked for
                break
    finally:
        node.destroy_timer(tick)
        executor.shutdown()


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """The canonical node main (ros2/demos): init, spin, clean shutdown on SIGINT/SIGTERM.

    Args:
        factory: Builds the node once rclpy is initialised.
        args: Command-line arguments (``--ros-args ...``); sys.argv when None.

    Returns:
        Process exit code: the node's ``exit_code`` (0 unless it says otherwise), or 2 for a
        parameter error (one line on stderr).
    """
    try:
        rclpy.init(args=args)  # on Jazzy this turns SIGINT and SIGTERM into a clean shutdown
    except RCLError as err:  # e.g. a --params-file that does not parse
        print(f'error: {str(err).splitlines()[0]}', file=sys.stderr)
        return 2
    node = None
    try:
        node = factory()
        spin(node)
    except ParameterError as err:
        print(f'error: {err}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return int(getattr(node, 'exit_code', 0))
