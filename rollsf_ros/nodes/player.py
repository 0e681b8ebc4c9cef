"""player: replays a recorded flight (rosbag2 layout, MCAP storage) into the graph.

Streams the bag (:func:`rollsf_ros.bag.stream_raw`: checked whole first, keeping counts, then
read again a window of chunks at a time, so its memory does not grow with the flight) and
publishes the recorded sensor topics (`/imu/data`,
`/gimbal/joint_states`, `/gimbal/imu`, the gimbal's Float64 mirrors and the truth topics,
where the bag has them) as the CDR bytes recorded, so every header stamp is the original
one, in log-time order; and `/clock` (best effort, depth 1, as `ros2 bag play --clock`)
with the playback time, at `clock_rate_hz` of bag time.

Stand-alone (`ros2 run rollsf_ros player --ros-args -p bag:=bags/<run>`) it plays at
`rate` times real time once `/imu/data` has `wait_for_readers` readers and `start_delay_s`
has passed, waits for its readers to acknowledge the last message and exits. In one
process the runner sets `credit` instead (a credit window over every reader: as fast as
the graph keeps up, nothing lost), exactly as for imu_simulator.

The estimator downstream computes from stamps only (the n-th K applies to the samples
stamped in (t_n, t_{n+1}]; streams are paired by stamp), so a replay reproduces a live
run whatever the pace or the interleaving of the topics.
"""

from __future__ import annotations

import importlib
import time
from typing import TYPE_CHECKING, Any

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg

from rollsf_ros import qos
from rollsf_ros.bag import BagError, stream_raw
from rollsf_ros.nodes.base import GraphNode, declare_parameters, run_node, set_stamp
from rollsf_ros.param_spec import ParameterError, ParamSpec
from rollsf_ros.topics import SENSOR_TOPICS, parse_remaps

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.publisher import Publisher

P = ParamSpec
PLAYER: tuple[ParamSpec, ...] = (
    P('bag', '', 'bag to play: a rosbag2 folder (metadata.yaml + .mcap) or a .mcap file'),
    P('topics', list(SENSOR_TOPICS), 'topics to play where the bag has them (at least one)'),
    P(
        'rate',
        1.0,
        'stand-alone playback rate (bag s per wall s; in one process: lockstep)',
        '',
        0.01,
        1000.0,
    ),
    P('clock_rate_hz', 100.0, 'rate of /clock, in bag time (1e9: a /clock at each message\'s '
      'log time before it, for lanes that measure clocks against the receive times)', 'Hz',
      1.0, 1e9),
    P('allow_partial', False, 'play the readable messages of a truncated or corrupt bag'),
    P('remap', [''], 'recorded topics played under other names, each FROM:=TO (as ros2 bag '
      'play --remap)'),
    P(
        'wait_for_readers',
        0,
        'stand-alone: start once /imu/data has this many readers',
        '',
        0,
        1000,
    ),
    P(
        'start_delay_s',
        1.0,
        'stand-alone: then wait this long for the rest of the graph',
        's',
        0.0,
        600.0,
    ),
)
"""The player's parameters (its user contract)."""

TICK_S = 0.001
"""Wall period of the publishing timer."""
MAX_PER_TICK = 500
"""Messages published per tick at most, so other callbacks interleave."""


def _message_class(msgtype: str) -> Any:
    """The Python message class of ``pkg/msg/Type``."""
    package, _, name = msgtype.rpartition('/')
    return getattr(importlib.import_module(package.replace('/', '.')), name)


class Player(GraphNode):
    """Publishes a bag's sensor messages in log-time order, as recorded."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('player', **kwargs)
        self.params = declare_parameters(self, PLAYER)
        p = self.params
        if not p['bag']:
            msg = 'player.bag: give the bag to play (-p bag:=bags/<run>)'
            raise ParameterError(msg)
        try:
            remap = parse_remaps(r for r in p['remap'] if r)
        except ValueError as err:
            raise ParameterError(f'player.remap: {err}') from err
        try:
            # Only the topics played are read; the whole file is checked and screened here,
            # keeping counts, so a bag that is refused is refused before a message is sent.
            stream = stream_raw(p['bag'], p['topics'], allow_partial=p['allow_partial'],
                                remap=remap)
        except BagError as err:
            raise ParameterError(f'player: {err}') from err
        raw = stream.bag
        wanted = [t for t in p['topics'] if t in raw.types]
        if not wanted:
            msg = (
                f'player: {p["bag"]}: none of the topics {", ".join(p["topics"])} is in '
                f'the bag (it has: {", ".join(sorted(raw.available)) or "no topics"})'
            )
            raise ParameterError(msg)
        wrong = [
            f'{t} is {raw.types[t]}, expected {SENSOR_TOPICS[t]}'
            for t in wanted
            if t in SENSOR_TOPICS and raw.types[t] != SENSOR_TOPICS[t]
        ]
        if wrong:
            msg = f'player: {p["bag"]}: wrong message type: {"; ".join(wrong)}'
            raise ParameterError(msg)
        self.partial = raw.partial
        self.damage = raw.damage
        self.topics = tuple(wanted)
        self._index = {t: i for i, t in enumerate(self.topics)}
        self.count = sum(stream.counts.values())
        if not self.count or stream.first_ns is None or stream.last_ns is None:
            msg = f'player: {p["bag"]}: no messages on {", ".join(self.topics)}'
            raise ParameterError(msg)
        self._first_ns = stream.first_ns
        self._last_ns = stream.last_ns
        self.duration = (self._last_ns - self._first_ns) * 1e-9
        # The second pass: read as it is played, a window of chunks at a time.
        self._messages = stream.messages()
        self._next: tuple[str, int, bytes] | None = next(self._messages, None)
        self.sim_time = 0.0
        self.next_index = 0
        self.finished = False
        self.done = Future()
        self.credit: Callable[[], int] | None = None
        self.subscribed: tuple[str, ...] = ()

        self._publishers: list[Publisher] = [
            self.create_publisher(_message_class(raw.types[t]), t, qos.qos_for_topic(t))
            for t in self.topics
        ]
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
        self.clock_published = 0
        self._msg_clock = ClockMsg()
        self._clock_period_ns = round(1e9 / p['clock_rate_hz'])
        self._next_clock_ns = self._first_ns
        self._wall_start: float | None = None
        self.create_timer(TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'playing {p["bag"]}: {self.count} messages on {", ".join(self.topics)}, '
            f'{self.duration:.3f} s'
            + (f' (readable part of a damaged bag: {self.damage})' if self.partial else '')
        )

    def _budget(self) -> tuple[int, int]:
        """(messages per topic, last log time) that may be published now."""
        if self.credit is not None:
            return min(MAX_PER_TICK, self.credit()), self._last_ns
        now = time.monotonic()
        if self._wall_start is None:
            # Stand-alone: a reliable sample sent before a reader is matched is lost.
            imu = self.topics.index('/imu/data') if '/imu/data' in self.topics else 0
            if self._publishers[imu].get_subscription_count() < self.params['wait_for_readers']:
                return 0, 0
            self._wall_start = now + self.params['start_delay_s']
        elapsed = (now - self._wall_start) * self.params['rate']
        if elapsed < 0.0:
            return 0, 0
        return MAX_PER_TICK, self._first_ns + round(elapsed * 1e9)

    def _tick(self) -> None:
        if self.finished:
            return
        budget, until_ns = self._budget()
        if budget <= 0:
            return
        # At most `budget` messages on any one topic: no reader falls further behind its
        # topic than the credit window allows.
        sent = [0] * len(self.topics)
        index, pubs, messages = self._index, self._publishers, self._messages
        published = self.published
        k = self.next_index
        last_ns: int | None = None
        nxt = self._next
        while nxt is not None and nxt[1] <= until_ns:
            topic, log_ns, data = nxt
            i = index[topic]
            if sent[i] >= budget:
                break
            if log_ns >= self._next_clock_ns:
                self._publish_clock(log_ns)
            pubs[i].publish(data)
            published[topic] += 1
            sent[i] += 1
            k += 1
            last_ns = log_ns
            nxt = next(messages, None)
        self._next = nxt
        self.next_index = k
        if last_ns is not None:
            self.sim_time = (last_ns - self._first_ns) * 1e-9
        if nxt is None:
            self.finished = True
            self.done.set_result(True)
            self.get_logger().info(f'bag played: {k} messages, {self.duration:.3f} s')
            if self.credit is None:
                self._end_standalone()

    def _publish_clock(self, ns: int) -> None:
        """/clock at the playback time, every clock period of bag time."""
        set_stamp(self._msg_clock.clock, ns)
        self._pub_clock.publish(self._msg_clock)
        # Counted apart from `published`: a best-effort tick may be dropped by design, and
        # the runner's credit window must not wait for it.
        self.clock_published += 1
        periods = (ns - self._next_clock_ns) // self._clock_period_ns + 1
        self._next_clock_ns += periods * self._clock_period_ns

    def _end_standalone(self) -> None:
        """Stand-alone: let every reader acknowledge the last messages, then stop the node."""
        for pub in self._publishers:
            pub.wait_for_all_acked(Duration(seconds=10.0))
        self.context.try_shutdown()


NODE_CLASS = Player


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros player --ros-args -p bag:=bags/<run>`."""
    return run_node(Player, args)


if __name__ == '__main__':
    raise SystemExit(main())
