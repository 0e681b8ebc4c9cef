"""Recorder node: writes topics of the graph to a bag (rosbag2 layout, MCAP storage).

Subscribes with ``raw=True`` and writes the CDR bytes as received (no deserialization),
stamped with the receive time on the node's clock, which is the sim time when
``use_sim_time`` is true. Before the first ``/clock`` message a sim-time node reads 0, so
messages received then are logged at t = 0.

Parameters (:data:`rollsf_ros.params.RECORDER`, docs/configuration.md):
``output_dir`` (empty: ``bags/<UTC timestamp>``), ``topics`` (empty: every topic,
discovered periodically), ``compression``, ``discovery_period_s`` (wall time, so discovery
also runs while a sim clock is paused) and ``min_free_mib`` (0: no free-space check).

A disk that fills does not leave a broken bag: at each poll the recorder checks the free
space, and below ``min_free_mib`` (room for the open chunk, the index, ``metadata.yaml``
and a report) it closes the bag, readable, and sets :attr:`Recorder.failure`, which the
in-process runner turns into a clean stop of the whole run. Should a write still fail
(another writer filled the disk between polls), it stops the same way; the bag may then be
unfinished (``allow_partial`` reads it).

A topic is subscribed once it has a publisher (its type comes from the graph), with a QoS
adapted to the publishers' offers as ``ros2 bag record`` does (reliable when every writer is,
transient local when every writer is, a deep history), so a reliable ``/clock`` writer is
recorded tick by tick. The publishers' offered QoS profiles are stored in the bag so that a
replay offers the same.

The bag is closed in :meth:`Recorder.destroy_node`, which ``main()`` calls in its
``finally``: SIGINT and SIGTERM (both handled by ``rclpy.init`` on ROS 2 Jazzy: it shuts
the context down, ``rclpy.spin`` raises ``ExternalShutdownException``) leave a complete,
readable bag with every message received before the signal, and the final per-topic counts
are logged (``recorder: closed bag ...``).
"""

from __future__ import annotations

import importlib
import json
import shutil
import struct
import sys
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, Protocol, cast

import rclpy
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.utilities import try_shutdown

from rollsf_ros import qos
from rollsf_ros.bag import BagError, BagWriter, jazzy_typestore
from rollsf_ros.node_params import RecorderParams
from rollsf_ros.nodes.base import GraphNode, declare_parameters, spin
from rollsf_ros.params import RECORDER

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.qos import QoSProfile
    from rclpy.subscription import Subscription


class _Logger(Protocol):
    """The typed part of rclpy's (untyped) node logger that the recorder uses."""

    def debug(self, message: str) -> bool: ...
    def info(self, message: str) -> bool: ...
    def warning(self, message: str) -> bool: ...


_TIME = struct.Struct('<iI')
"""builtin_interfaces/Time in CDR: int32 sec, uint32 nanosec."""

MIB = 1024 * 1024


def default_output_dir(now: datetime | None = None) -> str:
    """Default bag folder, ``bags/<UTC timestamp>`` (e.g. ``bags/20250131T142501Z``).

    Args:
        now: The time to use (default: now).

    Returns:
        The relative folder name.
    """
    stamp = (now or datetime.now(UTC)).strftime('%Y%m%dT%H%M%SZ')
    return f'bags/{stamp}'


def _is_hidden(topic: str) -> bool:
    """Hidden topics (a name token starting with ``_``) are never discovered."""
    return any(token.startswith('_') for token in topic.split('/'))


def _message_class(msgtype: str) -> Any:
    """The Python message class of ``pkg/msg/Type``."""
    package, _, name = msgtype.rpartition('/')
    return getattr(importlib.import_module(package.replace('/', '.')), name)


class Recorder(GraphNode):
    """Records topics to a bag; see the module docstring for behaviour.

    Its parameters are :data:`rollsf_ros.params.RECORDER`. It publishes nothing
    (``published`` stays empty); ``received`` is the bag writer's count per topic.

    Args:
        **kwargs: Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``,
            ``cli_args`` ...).

    Raises:
        ParameterError: A parameter is invalid (named in the message).
        BagError: The bag cannot be created (e.g. ``output_dir`` exists).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        self._log = cast('_Logger', self.get_logger())
        p = RecorderParams.of(declare_parameters(self, RECORDER))
        output_dir = p.output_dir or default_output_dir()
        topics, compression, period = p.topics, p.compression, p.discovery_period_s
        self._min_free_bytes = p.min_free_mib * MIB
        self.failure: str | None = None
        """Why recording stopped early (one line), else None."""
        self._explicit: list[str] | None = (
            [self.resolve_topic_name(x) for x in topics] if topics else None
        )
        self._writer = BagWriter(
            output_dir,
            compression=compression,
            custom_data={'recorder_topics': json.dumps(self._explicit or 'all')},
        ).open()
        # The writer's own tally, live: what the runner's credit window reads.
        self.received = self._writer.tally
        self._subscriptions_by_topic: dict[str, Subscription] = {}
        self._sim_now = [0]  # ns of the last /clock, when recording it on sim time
        self._skipped: set[str] = set()
        self._closed = False
        self._discovery = self.create_timer(
            float(period), self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self.poll_graph()
        what = ', '.join(self._explicit) if self._explicit else 'all topics (discovery)'
        self._log.info(f'recording {what} to {self._writer.path}')

    @property
    def output_dir(self) -> str:
        """The bag folder being written."""
        return str(self._writer.path)

    @property
    def subscribed(self) -> tuple[str, ...]:
        """Topics subscribed so far (the runner's credit window counts them).

        None once recording has stopped early: the runner must not wait for a reader that
        drops what it receives.
        """
        return () if self.failure is not None else tuple(self._subscriptions_by_topic)

    @property
    def wanted(self) -> tuple[str, ...]:
        """The topics given (`topics`), resolved; empty when recording every topic."""
        return tuple(self._explicit or ())

    def received_counts(self) -> dict[str, int]:
        """Messages received (and written) so far, per subscribed topic."""
        return self._writer.counts

    def subscribed_topics(self) -> list[str]:
        """Topics subscribed so far, in subscription order."""
        return list(self._subscriptions_by_topic)

    def _tick(self) -> None:
        """The periodic wall-clock work: the free-space check, then the discovery poll."""
        if self._closed or self.failure is not None:
            return
        if self._min_free_bytes > 0:
            free = shutil.disk_usage(self._writer.path).free
            if free < self._min_free_bytes:
                self._stop(f'disk full: {free / MIB:.1f} MiB left on the disk of '
                           f'{self._writer.path} (min_free_mib {self._min_free_bytes / MIB:g})')
                return
        self.poll_graph()

    def _stop(self, reason: str) -> None:
        """Stop recording now and close the bag while there is room for its index."""
        at = self.get_clock().now().nanoseconds * 1e-9  # sim time on use_sim_time
        self.failure = f'{reason}; recording stopped at t = {at:.3f} s'
        reason = self.failure
        try:
            self._writer.close()
        except BagError as err:
            self.failure = f'{reason}; the bag could not be finished ({err})'
        self._log.warning(self.failure)

    def _write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one message unless recording has stopped; a failed write stops it."""
        if self.failure is not None:
            return
        try:
            self._writer.write(topic, timestamp_ns, data)
        except OSError as err:
            self._stop(f'{self._writer.path}: a write failed ({err.strerror})')

    def poll_graph(self) -> list[str]:
        """Subscribe to wanted topics that now have a publisher.

        Called by the discovery timer; an in-process runner may also call it directly
        after creating its publishers, to be subscribed before the first message.

        Returns:
            The topics newly subscribed.
        """
        if self._closed or self.failure is not None:
            return []
        new: list[str] = []
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscriptions_by_topic or topic in self._skipped:
                continue
            if self._explicit is not None:
                if topic not in self._explicit:
                    continue
            elif _is_hidden(topic):
                continue
            if self._subscribe(topic, types):
                new.append(topic)
        return new

    def _subscribe(self, topic: str, types: list[str]) -> bool:
        """Subscribe to one topic once it has publishers; False if not (yet)."""
        if len(types) != 1:
            self._skip(topic, f'it has {len(types)} types ({", ".join(types)})')
            return False
        msgtype = types[0]
        publishers = self.get_publishers_info_by_topic(topic)
        if not publishers:
            return False  # only subscribers so far: wait for a publisher
        if msgtype not in jazzy_typestore().fielddefs:
            self._skip(topic, f'{msgtype} is not a ROS 2 Jazzy type')
            return False
        try:
            message_class = _message_class(msgtype)
        except (ImportError, AttributeError):
            self._skip(topic, f'the Python package of {msgtype} is not installed')
            return False
        offered = [qos.with_known_history(x.qos_profile, topic) for x in publishers]
        # As `ros2 bag record`: match what the publishers offer (a reliable /clock writer
        # is recorded reliably, so the bag holds every tick).
        profile: QoSProfile = qos.adapt_to_offers(offered)
        self._writer.add_topic(topic, msgtype, offered)
        self._subscriptions_by_topic[topic] = self.create_subscription(
            message_class, topic, self._make_callback(topic), profile, raw=True
        )
        self._log.debug(f'subscribed to {topic} ({msgtype})')
        return True

    def _skip(self, topic: str, reason: str) -> None:
        """Never record a topic, and say why once."""
        self._skipped.add(topic)
        self._log.warning(f'not recording {topic}: {reason}')

    def _make_callback(self, topic: str) -> Callable[[bytes], None]:
        """Raw-message callback writing to the bag at the node clock's receive time.

        On sim time the node clock is the last ``/clock`` received; when the recorder
        records ``/clock`` itself it keeps that time from the raw bytes (sec, nanosec after
        the 4-byte CDR header), which saves a clock query (≈3 µs) per message.
        """
        write = self._write
        # The clock handle's time: what Clock.now() returns, without an rclpy Time built
        # per message.
        now = self.get_clock().handle.get_now
        sim = self.get_parameter('use_sim_time').value
        latest = self._sim_now
        if topic == qos.CLOCK_TOPIC and sim:

            def on_clock(data: bytes) -> None:
                sec, nanosec = _TIME.unpack_from(data, 4)
                latest[0] = sec * 1_000_000_000 + nanosec
                write(topic, latest[0], data)

            return on_clock
        if sim and self._explicit is not None and qos.CLOCK_TOPIC in self._explicit:

            def on_message_sim(data: bytes) -> None:
                write(topic, latest[0], data)

            return on_message_sim

        def on_message(data: bytes) -> None:
            write(topic, now().nanoseconds, data)

        return on_message

    def close(self) -> None:
        """Stop recording and finalise the bag; log the final counts. Idempotent."""
        if self._closed:
            return
        self._closed = True
        self.destroy_timer(self._discovery)
        for subscription in self._subscriptions_by_topic.values():
            self.destroy_subscription(subscription)
        try:
            self._writer.close()
        finally:
            counts = self._writer.counts
            line = (
                f'recorder: closed bag {self._writer.path}: {sum(counts.values())} messages; '
                f'counts {json.dumps(counts, sort_keys=True)}'
            )
            missing = [x for x in self._explicit or () if x not in counts]
            self._report(line, missing)

    def _report(self, line: str, missing: list[str]) -> None:
        """Log the closing summary; to stderr once the context is shut down (no rosout)."""
        if self.context.ok():
            self._log.info(line)
            if missing:
                self._log.warning(f'never published, not recorded: {", ".join(missing)}')
        else:
            print(line, file=sys.stderr, flush=True)
            if missing:
                print(
                    f'recorder: never published, not recorded: {", ".join(missing)}',
                    file=sys.stderr,
                    flush=True,
                )

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        try:
            self.close()
        finally:
            super().destroy_node()


NODE_CLASS = Recorder


def main(args: list[str] | None = None) -> None:
    """Run the recorder until SIGINT/SIGTERM; the bag is closed on the way out.

    Args:
        args: Command-line arguments (``--ros-args -p output_dir:=...``); default sys.argv.

    Raises:
        SystemExit: With status 2 and one line on stderr when a parameter is invalid or the
            bag cannot be created.
    """
    rclpy.init(args=args)
    try:
        node = Recorder()
    except (BagError, ValueError, ParameterException) as err:
        print(f'recorder: {err}', file=sys.stderr, flush=True)
        try_shutdown()
        raise SystemExit(2) from None
    try:
        spin(node)  # EventsExecutor: raw callbacks at ≈5 µs each
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        try_shutdown()


if __name__ == '__main__':
    main()
