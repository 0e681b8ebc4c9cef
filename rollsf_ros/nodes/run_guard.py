"""One graph per run: a discoverable run refuses to start beside another graph's publishers.

A run made discoverable (`rollsf run --discoverable`: `ros2 topic echo`, Foxglove) shares
its DDS domain with every process on it. Subscribers from outside are welcome; a publisher
of the run's own topics that is not the run's would feed its estimators and its bag. rclpy
(Jazzy) gives no publisher GID with a message (its MessageInfo holds timestamps and sequence
numbers only, and the EventsExecutor takes no message-info callback), so such messages
cannot be told apart one by one. The guard keeps them out before, and says so during:

- before the run creates any node, a hidden node ``_rollsf_run_<start ns>_<pid>``, with no
  publisher yet, waits for discovery and looks at the graph: an earlier run's guard, or any
  publisher of the run's topics, refuses the run in one line naming them and the fix;
- during the run, a publisher of the run's topics from another DDS participant (its GID's
  GUID prefix is not the run's) stops the run as a full disk does: said in the log, as an
  ERROR on /diagnostics (so in the bag and its report), and by the command's exit code 2.

Two runs started together both see each other's guard before either creates a publisher;
the later (start time, then pid) refuses and the earlier one runs as if alone.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from rollsf_ros import qos

if TYPE_CHECKING:
    from collections.abc import Iterable, Sequence

    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.publisher import Publisher

__all__ = ['DISCOVERY_S', 'GUARD_PREFIX', 'NAMING_S', 'ForeignGraphError', 'RunGuard']

GUARD_PREFIX = '_rollsf_run_'
"""Name prefix of a run's hidden guard node (hidden: `ros2 node list` leaves it out)."""
DISCOVERY_S = 4.0
"""Wall time given to discovery before the graph is judged. A new participant is announced
at once, but one already up is seen only at its next periodic announcement (Fast DDS: every
3 s): measured here, a new node saw a running node's publisher after 0.07–2.93 s (14 tries);
1.5 s missed a running foreign node about half the time."""
_PREFIX_BYTES = 12
"""An endpoint GID is its RTPS GUID: a 12-byte participant prefix, then the entity id."""
NAMING_S = 3.0
"""Wall time a foreign publisher is given to have its node's name discovered before it is
said (its endpoints are discovered first, its node's name with the participant's data)."""
_UNKNOWN = '_NODE_NAME_UNKNOWN_'
_LISTED = 4
"""Foreign publishers named one by one; more are counted."""


class ForeignGraphError(RuntimeError):
    """Another graph publishes the run's topics on its domain (a user error: exit code 2)."""


def _fix() -> str:
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    return (f'start this run on another ROS_DOMAIN_ID (now {domain}), or without '
            '--discoverable (discovery then stays inside the run)')


class RunGuard:
    """The hidden node that checks the graph before and during a discoverable run.

    Args:
        context: The run's initialised context.
        topics: The run's topics (resolved names): what it publishes and records.
    """

    def __init__(self, context: Context, topics: Iterable[str]) -> None:
        self.start = (time.time_ns(), os.getpid())
        self.name = f'{GUARD_PREFIX}{self.start[0]}_{self.start[1]}'
        self.node = Node(self.name, context=context, start_parameter_services=False,
                         enable_rosout=False)
        self.topics = tuple(sorted(set(topics)))
        self._diagnostics: Publisher | None = None  # none until the run may go on
        self._own: set[bytes] = set()
        self._first_seen = 0.0
        self.said: list[str] = []

    def _foreign(self) -> list[str]:
        """`node on topic` for every publisher of the run's topics outside the run."""
        found = []
        for topic in self.topics:
            for info in self.node.get_publishers_info_by_topic(topic):
                if bytes(info.endpoint_gid)[:_PREFIX_BYTES] in self._own:
                    continue
                where = info.node_namespace.rstrip('/')
                found.append(f'{where}/{info.node_name} on {topic}')
        return found

    def _own_prefixes(self) -> set[bytes]:
        """The GUID prefix of this run's participant (every node of the run shares it)."""
        infos = self.node.get_publishers_info_by_topic(qos.DIAGNOSTICS_TOPIC)
        return {bytes(i.endpoint_gid)[:_PREFIX_BYTES] for i in infos
                if i.node_name == self.name}

    def check_alone(self, executor: Executor) -> None:
        """Before any node of the run exists: refuse beside an earlier run or a publisher.

        Raises:
            ForeignGraphError: One line naming the other run or the publishers, and the fix.
        """
        executor.add_node(self.node)
        deadline = time.monotonic() + DISCOVERY_S
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        # a publisher's endpoint is known before its node's name (which tells an earlier
        # run's guard from any other publisher): give the names their time
        named_by = time.monotonic() + NAMING_S
        while (any(_UNKNOWN in f for f in self._foreign())
               and time.monotonic() < named_by):
            executor.spin_once(timeout_sec=0.05)
        earlier = sorted(
            n for n, _ in self.node.get_node_names_and_namespaces()
            if n.startswith(GUARD_PREFIX) and n != self.name and _key(n) < self.start)
        if earlier:
            pid = earlier[0].rsplit('_', 1)[-1]
            msg = (f'another rollsf run (pid {pid}) is running discoverable on this ROS '
                   f'domain; its topics are this run\'s: {_fix()}')
            raise ForeignGraphError(msg)
        if found := self._foreign():  # the run has no publisher yet: every one is foreign
            msg = (f'publishers outside this run already publish its topics: '
                   f'{_listed(found)}: {_fix()}')
            raise ForeignGraphError(msg)
        # Alone: from now on the run's endpoints are told from others by their GUID prefix.
        self._diagnostics = self.node.create_publisher(
            DiagnosticArray, qos.DIAGNOSTICS_TOPIC, qos.RESULT)
        while not self._own and time.monotonic() < deadline + 10.0:
            executor.spin_once(timeout_sec=0.05)
            self._own = self._own_prefixes()

    def check_matched(self) -> None:
        """Once the run's nodes exist and before anything is published: the same check.

        Raises:
            ForeignGraphError: A publisher outside the run appeared meanwhile.
        """
        if found := self._foreign():
            msg = f'publishers outside this run publish its topics: {_listed(found)}: {_fix()}'
            raise ForeignGraphError(msg)

    def check_during(self, sim_s: float) -> str | None:
        """During the run: a foreign publisher of its topics, said once (None: none).

        Returns:
            The one-line failure that stops the run, also logged and published as an ERROR
            on /diagnostics.
        """
        if self.said or not self._own:
            return None
        found = self._foreign()
        if not found:
            return None
        unnamed = any(_UNKNOWN in f for f in found)
        first = self._first_seen = self._first_seen or time.monotonic()
        if unnamed and time.monotonic() - first < NAMING_S:
            return None  # its endpoints are known before its node's name: wait for it
        text = (f'a publisher outside this run appeared at t = {sim_s:.3f} s: '
                f'{_listed(found)}; the bag may hold its messages from then on ({_fix()})')
        self.said.append(text)
        self.node.get_logger().error(text)
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR, name=f'/{self.name}',
                                  message=text,
                                  values=[KeyValue(key='foreign_publisher', value=f)
                                          for f in found])
        if self._diagnostics is not None:
            self._diagnostics.publish(DiagnosticArray(status=[status]))
        return text


def _key(name: str) -> tuple[int, int]:
    """(start ns, pid) of a guard node's name; a name that does not parse sorts last."""
    try:
        start, pid = name.removeprefix(GUARD_PREFIX).split('_')
        return int(start), int(pid)
    except ValueError:
        return (2**63, 0)


def _listed(found: Sequence[str]) -> str:
    more = f' and {len(found) - _LISTED} more' if len(found) > _LISTED else ''
    return ', '.join(found[:_LISTED]) + more
