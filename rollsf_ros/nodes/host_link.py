"""host_link: the boards' links to the flight computer, and the host's clock.

In a graph whose messages reach the host over a link (a transport latency, a stall), the
simulators publish their sensor streams under :data:`LINK_PREFIX` (`/link/imu/data`,
`/link/gimbal/joint_states`, `/link/gimbal/imu`: remapped by the graph description) and
this node delivers each message on its contract topic at its receive time at the host
(`models.timing`: send time + a fixed and an exponential latency, held by a stall, in order
per stream), with `/clock` stepped to that receive time just before it: a node's clock at
its callback and the recorder's log time are then the host's receive time, to the ns. The
receive times are the link's model of the same parameters and seeds the simulators fly
(one :class:`~rollsf_ros.models.timing.StreamClock` per stream, fed the true IMU grid from
`/truth/imu`), so the offline chain models the same ones. A message is delivered once no
message of any stream can still arrive before it: the next message each stream's schedule
expects has not come yet and is due later, and the grid has passed it.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from rollsf_ros import qos
from rollsf_ros.bag.cdr import FieldReader, MessageTemplate
from rollsf_ros.flight.simulators import GIMBAL_LINK, IMU_LINK, gimbal_timing, imu_timing
from rollsf_ros.models.timing import StreamClock
from rollsf_ros.node_params import GimbalSimulatorParams, ImuSimulatorParams
from rollsf_ros.nodes.base import GraphNode, declare_parameters, run_node
from rollsf_ros.param_spec import ParamSpec
from rollsf_ros.params import GIMBAL_SIMULATOR, IMU_SIMULATOR
from rollsf_ros.topics import ESTIMATOR_INPUTS, LINK_PREFIX

if TYPE_CHECKING:
    from collections.abc import Sequence

GRID_BATCH = 20
"""True instants taken into the schedules at once (a board message not yet expected takes
them at once)."""
MATCH_AHEAD = 8
"""Expected messages of a stream searched for a message's stamp."""


def _prefixed(specs: Sequence[ParamSpec], names: Sequence[str], prefix: str
              ) -> tuple[ParamSpec, ...]:
    by_name = {s.name: s for s in specs}
    return tuple(replace(by_name[n], name=f'{prefix}.{n}') for n in names)


HOST_LINK: tuple[ParamSpec, ...] = (*_prefixed(IMU_SIMULATOR, IMU_LINK, 'imu'),
                                    *_prefixed(GIMBAL_SIMULATOR, GIMBAL_LINK, 'gimbal'))
"""The link's parameters: the simulators' own (the one source of their ranges), set by the
graph description (:func:`rollsf_ros.flight.simulators.link_parameters`)."""


class HostLink(GraphNode):
    """Delivers the boards' messages at their receive times, and is the host's clock."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('host_link', **kwargs)
        p = declare_parameters(self, HOST_LINK)
        # the simulators' records as far as the link knows them (the rest at their defaults)
        imu = ImuSimulatorParams.of({**{s.name: s.default for s in IMU_SIMULATOR},
                                     **{n: p[f'imu.{n}'] for n in IMU_LINK}})
        gim = GimbalSimulatorParams.of({**{s.name: s.default for s in GIMBAL_SIMULATOR},
                                        **{n: p[f'gimbal.{n}'] for n in GIMBAL_LINK}})
        self._clocks = (
            StreamClock(imu_timing(imu), imu.seed, 0),
            StreamClock(gimbal_timing(gim, gim.encoder_rate_hz), gim.seed, 1),
            StreamClock(gimbal_timing(gim, gim.gyro_rate_hz), gim.seed, 2))
        # the streams in StreamClock's numbering: /imu/data, /gimbal/joint_states, /gimbal/imu
        self._linked = tuple(ESTIMATOR_INPUTS)
        self.subscribed = (*(f'{LINK_PREFIX}{t}' for t in self._linked), '/truth/imu')
        # per stream, the messages its schedule expects, in order: (stamp, receive time)
        self._expected: list[deque[tuple[int, int]]] = [deque(), deque(), deque()]
        self._grid_ns: int | None = None  # the last true instant the schedules cover
        self._grid: list[int] = []  # true instants received, not yet taken
        self._held: list[tuple[int, int, int, bytes]] = []  # (receive, stream, seq, data)
        self._seq = 0
        self._clock_ns = -1
        self._read_stamp = FieldReader('sensor_msgs/msg/Imu', ('stamp',))
        self._read_truth = FieldReader('sensor_msgs/msg/Imu', ('stamp',))
        self._read_joint = FieldReader('sensor_msgs/msg/JointState', ('stamp',))
        kinds = (Imu, JointState, Imu)
        self._pubs = tuple(self.create_publisher(kind, topic, qos.SENSOR_STREAM)
                           for kind, topic in zip(kinds, self._linked, strict=True))
        # reliable and deep: a reader of its own (the recorder's, a corrector's receive
        # clock) sees every step, in order with the messages
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', qos.SENSOR_STREAM)
        self._msg_clock = MessageTemplate('rosgraph_msgs/msg/Clock',
                                          serialize_message(ClockMsg()), ('clock',))
        self.failure: str | None = None
        self.create_subscription(Imu, '/truth/imu', self._on_truth, qos.SENSOR_STREAM,
                                 raw=True)
        for stream, (topic, kind) in enumerate(zip(self.subscribed[:3], kinds, strict=True)):
            self.create_subscription(kind, topic, self._on_board(stream, topic),
                                     qos.SENSOR_STREAM, raw=True)

    def _on_truth(self, data: bytes) -> None:
        """The true grid advances: the schedules' messages up to it are expected."""
        self.received['/truth/imu'] += 1
        (ns,) = self._read_truth(data)
        self._grid.append(ns)
        if len(self._grid) >= GRID_BATCH:
            self._expect()
            self._release()

    def _expect(self) -> None:
        """Extend each stream's expected messages over the grid instants received."""
        if not self._grid:
            return
        grid = np.array(self._grid, dtype=np.int64)
        self._grid.clear()
        first = self._grid_ns is None
        self._grid_ns = int(grid[-1])
        for stream, clock in enumerate(self._clocks):
            sched = clock.take(grid)
            keep = sched.kept.copy()
            if stream == 0 and first:
                keep[0] = False  # /imu/data has no sample at t0
            self._expected[stream].extend(zip(sched.stamp_ns[keep].tolist(),
                                              sched.receive_ns[keep].tolist(), strict=True))

    def _on_board(self, stream: int, topic: str) -> Any:
        reader = self._read_joint if stream == 1 else self._read_stamp

        def on_message(data: bytes) -> None:
            self.received[topic] += 1
            (ns,) = reader(data)
            receive = self._match(stream, ns)
            if receive is None:
                self.failure = self.failure or (
                    f'host_link: {topic} sent a message stamped {ns} ns that its schedule '
                    'does not hold: the link and the simulator do not fly the same '
                    'parameters (give both the same, as the graph description does)')
                return
            heapq.heappush(self._held, (receive, stream, self._seq, data))
            self._seq += 1
            self._release()

        return on_message

    def _match(self, stream: int, ns: int) -> int | None:
        """The receive time of a stream's message by its stamp (None: not expected)."""
        expected = self._expected[stream]
        for _ in range(2):
            # a board may send a few out of their sampling order (stamp jitter)
            for i, (stamp, receive) in enumerate(itertools.islice(expected, MATCH_AHEAD)):
                if stamp == ns:
                    del expected[i]
                    return receive
            self._expect()  # sent before the grid's latest instants were taken
        return None

    def _bound_ns(self) -> int:
        """Every message still to come arrives after this receive time."""
        if self._grid_ns is None:
            return -1
        bound = self._grid_ns  # a later sample is sent after the grid's last instant
        for expected in self._expected:
            if expected:
                bound = min(bound, expected[0][1] - 1)
        return bound

    def _release(self, *, everything: bool = False) -> None:
        """Deliver, in receive order, every held message nothing can arrive before."""
        if everything:
            self._expect()
        bound = self._bound_ns()
        while self._held and (everything or self._held[0][0] <= bound):
            receive, stream, _, data = heapq.heappop(self._held)
            if receive > self._clock_ns:
                self._clock_ns = receive
                self._pub_clock.publish(self._msg_clock(receive))
                self.published['/clock'] += 1
            self._pubs[stream].publish(data)
            self.published[self._linked[stream]] += 1

    def finish(self) -> None:
        """The flight is over: deliver what the link still holds."""
        self._release(everything=True)


NODE_CLASS = HostLink


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros host_link`."""
    return run_node(HostLink, args)


if __name__ == '__main__':
    raise SystemExit(main())
