"""imu_simulator: the vehicle's flight and its strapdown IMU; the clock of the run.

Publishes `/imu/data` (measured, sensor_msgs/Imu, every sample: the average rate and
specific force over the sample interval, stamped at its end), `/truth/imu` (true rate,
specific force and orientation at the sample time, every sample from t0), and at the output
rate `/truth/odom` (nav_msgs/Odometry, ENU pose, body-frame twist), `/truth/roll` (Float64,
unwrapped true roll, rad) and `/clock` (unless `publish_clock` is false: in a graph whose
messages reach the host over a link, `nodes.host_link` is the clock, and `/imu/data` is
remapped onto the link). With an alignment other than `perfect` it says the
SINS's initial state from the pre-launch once on `/diagnostics` at t0 (what a replay starts
the lanes from).

The flight is generated as it is flown (`flight.vehicle.VehicleSimulation`), a window of
`flight.vehicle.CHUNK_S` at a time when the previous one has been published, so memory does not
grow with the flight; the timer writes each sample's fields into serialized messages. The
IMU's ranges are checked against the whole flight at start (one pass over the true
increments, window by window). Stand-alone it paces itself at
`real_time_factor`; in one process the runner sets `credit` (a credit window over every
reader) instead.

Stand-alone it also watches its readers: a subscription count that drops during the flight
is a warning naming the topic and the change; at the end it waits at most `ACK_WAIT_S` for
every reader to acknowledge the last samples (a reader killed with SIGKILL stays matched
until its DDS lease expires, 20 s with Fast DDS, and never acknowledges). Exit code 0:
every reader it started with acknowledged everything; 3: the flight was published to the
end but a reader left during it or did not acknowledge the end (named in the log).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.serialization import serialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag.cdr import MessageTemplate
from rollsf_ros.flight.prelaunch import alignment_values
from rollsf_ros.flight.simulators import imu_clock
from rollsf_ros.flight.vehicle import VehicleSimulation
from rollsf_ros.node_params import ImuSimulatorParams
from rollsf_ros.nodes.base import GraphNode, declare_parameters, run_node, say_status
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import IMU_SIMULATOR

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

BODY_FRAME = 'base_link'
WORLD_FRAME = 'odom'
TICK_S = 0.001
"""Wall period of the publishing timer."""
MAX_PER_TICK = 50
"""Samples published per tick at most, so other callbacks interleave."""
ACK_WAIT_S = 3.0
"""Wall seconds a stand-alone simulator waits for its readers' last acknowledgements. A
live reader's middleware acknowledges within ≈0.2 s even when its node is far behind (the
samples wait in its history, not in the writer's)."""
EXIT_READER_LOST = 3
"""Exit code of a stand-alone flight that a reader did not receive to the end."""


class ImuSimulator(GraphNode):
    """The flight and its IMU, published sample by sample."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('imu_simulator', **kwargs)
        self.params = ImuSimulatorParams.of(declare_parameters(self, IMU_SIMULATOR))
        try:
            self.flight = VehicleSimulation(self.params)
            self.flight.check_range()
        except ValueError as err:
            raise ParameterError(f'imu_simulator: {err}') from err
        self.count = self.flight.rows_total
        self.duration = float((self.count - 1) * self.flight.dt)
        self.decimation = max(1, round(self.params.rate_hz / self.params.output_rate_hz))
        # Which /imu/data samples reach the graph (the truth keeps every one).
        self._losses = imu_clock(self.params)
        self._chunk_start = 0
        self._chunk_stop = 0
        self.next_index = 0
        self.sim_time = 0.0
        self.finished = False
        self.done = Future()
        self.credit: Callable[[], int] | None = None
        self.subscribed: tuple[str, ...] = ()

        self._pub_imu = self.create_publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
        self._pub_truth = self.create_publisher(Imu, '/truth/imu', qos.SENSOR_STREAM)
        self._pub_odom = self.create_publisher(Odometry, '/truth/odom', qos.SENSOR_STREAM)
        self._pub_roll = self.create_publisher(Float64, '/truth/roll', qos.SENSOR_STREAM)
        # A graph whose messages reach the host over a link has the link as its clock
        self._pub_clock = (self.create_publisher(ClockMsg, '/clock', qos.CLOCK_SOURCE)
                           if self.params.publish_clock else None)
        # counted under the names they go out on (a link's graph remaps the sensor stream)
        self._topic_imu, self._topic_truth = (self._pub_imu.topic_name,
                                              self._pub_truth.topic_name)
        self._alignment = alignment_values(self.params)
        self._pub_diag = (self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
                          if self._alignment else None)
        # Published as bytes: each sample's fields written into a serialized message
        # (rclpy's conversion of a Python message costs more than the transport).
        imu, truth_imu, odom = Imu(), Imu(), Odometry()
        imu.header.frame_id = truth_imu.header.frame_id = BODY_FRAME
        imu.orientation_covariance[0] = -1.0  # REP-145: no orientation given
        odom.header.frame_id, odom.child_frame_id = WORLD_FRAME, BODY_FRAME
        rates = ('angular_velocity', 'linear_acceleration')
        self._msg_imu = MessageTemplate('sensor_msgs/msg/Imu', serialize_message(imu),
                                        ('stamp', *rates))
        self._msg_truth = MessageTemplate('sensor_msgs/msg/Imu', serialize_message(truth_imu),
                                          ('stamp', 'orientation', *rates))
        self._msg_odom = MessageTemplate('nav_msgs/msg/Odometry', serialize_message(odom), (
            'stamp', 'position', 'orientation', 'linear_velocity', 'angular_velocity'))
        self._msg_roll = MessageTemplate('std_msgs/msg/Float64', serialize_message(Float64()),
                                         ('data',))
        self._msg_clock = MessageTemplate('rosgraph_msgs/msg/Clock',
                                          serialize_message(ClockMsg()), ('clock',))
        # The window's fields per sample as plain lists, in message order (quaternions
        # x, y, z, w): indexing them is several times faster than numpy scalars.
        self._stamps_ns: list[int] = []
        self._kept: list[bool] = []
        self._imu_fields: list[list[float]] = []
        self._truth_fields: list[list[float]] = []
        self._odom_fields: list[list[float]] = []
        self._roll: list[float] = []
        self._wall_start: float | None = None
        self.exit_code = 0
        self._publishers_out = tuple(p for p in (self._pub_imu, self._pub_truth, self._pub_odom,
                                                 self._pub_roll, self._pub_clock)
                                     if p is not None)
        self._readers: dict[str, int] = {}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(TICK_S, self._tick, clock=steady)
        self.create_timer(0.2, self._watch_readers, clock=steady)

    def _due(self) -> int:
        """How many samples may be published now."""
        if self.credit is not None:
            return min(MAX_PER_TICK, self.credit())
        now = time.monotonic()
        if self._wall_start is None:
            # Stand-alone: a reliable sample sent before a reader is matched is lost.
            if self._pub_imu.get_subscription_count() < self.params.wait_for_readers:
                return 0
            self._wall_start = now + self.params.start_delay_s
            self._watch_readers()
        elapsed = (now - self._wall_start) * self.params.real_time_factor
        if elapsed < 0.0:
            return 0
        due = int(elapsed * self.params.rate_hz) + 1 - self.next_index
        return min(MAX_PER_TICK, due)

    def _tick(self) -> None:
        if self.finished:
            return
        for _ in range(self._due()):
            self._publish(self.next_index)
            self.next_index += 1
            if self.next_index == self.count:
                self.finished = True
                self.done.set_result(True)
                self.get_logger().info(
                    f'flight complete: {self.count} samples, {self.duration:.3f} s')
                if self.credit is None:
                    self._end_standalone()
                return

    def _watch_readers(self) -> None:
        """Stand-alone: warn when a topic has fewer readers than the most it had in flight."""
        if self.credit is not None or self._wall_start is None:
            return
        for pub in self._publishers_out:
            topic, count = pub.topic_name, pub.get_subscription_count()
            most = self._readers.get(topic, 0)
            if count < most:
                self.exit_code = EXIT_READER_LOST
                self.get_logger().warning(
                    f'{topic}: a reader left at t = {self.sim_time:.3f} s: {most} → {count} '
                    'subscriptions; the flight goes on without it')
            if count != most:
                self._readers[topic] = count

    def _end_standalone(self) -> None:
        """Stand-alone: let every reader acknowledge the last samples, then stop the node.

        A process that exits right after its last publish loses what is still in flight. A
        reader that stops acknowledging (killed, hung) is waited for at most ACK_WAIT_S.
        """
        self._watch_readers()
        deadline = time.monotonic() + ACK_WAIT_S
        waiting = list(self._publishers_out)
        while waiting and time.monotonic() < deadline:
            waiting = [p for p in waiting if not p.wait_for_all_acked(Duration(seconds=0.05))]
        self._watch_readers()  # a reader whose lease expired meanwhile is said by name
        if waiting:
            self.exit_code = EXIT_READER_LOST
            topics = ', '.join(f'{p.topic_name} ({p.get_subscription_count()} readers)'
                               for p in waiting)
            self.get_logger().warning(
                f'not every reader acknowledged the last samples within {ACK_WAIT_S} s on '
                f'{topics}: a reader is dead or hung; exiting without it')
        if self.exit_code:
            self.get_logger().warning(
                f'flight published to the end ({self.count} samples) but a reader did not '
                f'receive it all: exit code {self.exit_code}')
        self.context.try_shutdown()

    def _next_chunk(self) -> None:
        """Generate the next window of the flight and keep its messages' fields."""
        window = self.flight.advance()
        truth = window.truth
        stamps = np.round(truth.t * 1e9).astype(np.int64)
        self._chunk_start, self._chunk_stop = self._chunk_stop, self._chunk_stop + len(stamps)
        self._stamps_ns = stamps.tolist()
        self._kept = self._losses.take(stamps).kept.tolist()
        quat = truth.quat_nb[:, [1, 2, 3, 0]]
        self._imu_fields = window.published.tolist()  # average or instantaneous
        self._truth_fields = np.hstack([quat, truth.omega_b, truth.specific_force_b]).tolist()
        self._odom_fields = np.hstack([truth.pos_n, quat, window.velocity_body,
                                       truth.omega_b]).tolist()
        self._roll = truth.roll.tolist()

    def _publish(self, k: int) -> None:
        if k >= self._chunk_stop:
            self._next_chunk()
        i = k - self._chunk_start
        ns = self._stamps_ns[i]
        self.sim_time = ns * 1e-9
        self._pub_truth.publish(self._msg_truth(ns, *self._truth_fields[i]))
        self.published[self._topic_truth] += 1
        if k > 0 and self._kept[i]:  # a measurement needs an interval: none at t0
            self._pub_imu.publish(self._msg_imu(ns, *self._imu_fields[i]))
            self.published[self._topic_imu] += 1
        if k % self.decimation == 0:
            self._publish_output(i, ns)
        if k == 0 and self._pub_diag is not None:
            self._say_alignment(self._pub_diag, ns)

    def _say_alignment(self, pub: Any, ns: int) -> None:
        """The SINS's initial state from the pre-launch, once on /diagnostics at t0."""
        values = self._alignment
        msg = (f'SINS aligned on the launcher ({values["alignment"]}, '
               f'{self.params.prelaunch_s:g} s): roll 1σ '
               f'{values["initial_roll_sigma_deg"]:.4f}°, '
               f'errors roll {values["roll_error_deg"]:+.4f}° pitch '
               f'{values["pitch_error_deg"]:+.4f}° heading {values["heading_error_deg"]:+.4f}°')
        say_status(self, pub, ns, msg, values)

    def _publish_output(self, k: int, ns: int) -> None:
        self._pub_odom.publish(self._msg_odom(ns, *self._odom_fields[k]))
        self._pub_roll.publish(self._msg_roll(self._roll[k]))
        self.published['/truth/odom'] += 1
        self.published['/truth/roll'] += 1
        if self._pub_clock is not None:
            self._pub_clock.publish(self._msg_clock(ns))
            self.published['/clock'] += 1


NODE_CLASS = ImuSimulator


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros imu_simulator`."""
    return run_node(ImuSimulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
