"""A bare rclpy skeleton of the flight graph: same topology and message counts, no computation.

Each class stands in for one executable of `rollsf_ros.graph.flight_nodes` and is run by
the real runner (`spin_graph(specs, classes=SKELETON)`) from the real `NodeSpec` list, so
it has the same node names, namespaces, parameters (`use_sim_time`: each node's time
source subscribes to `/clock`), topics, message types and QoS, and the source is paced
by the same credit window with the same timer. What is left out is the work: no flight
is computed, no model is stepped, messages are published as they are (only their stamps
are set), the recorder only counts the raw bytes it receives.

The skeleton's real-time factor is therefore the most this graph's transport and executor
can do on this machine; the real graph's RTF divided by it says how much of that the
computation leaves.
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.nodes.base import GraphNode, set_stamp, stamp_ns
from rollsf_ros.nodes.imu_simulator import MAX_PER_TICK, TICK_S
from rollsf_ros.topics import corrector_topics


def _param(node: GraphNode, name: str, default: Any) -> Any:
    return node.declare_parameter(name, default).value


class SourceSkeleton(GraphNode):
    """imu_simulator without the flight: /imu/data, /truth/imu at the IMU rate (N, N+1
    messages), /truth/odom, /truth/roll, /clock at the output rate, paced by `credit`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('imu_simulator', **kwargs)
        rate = float(_param(self, 'rate_hz', 1000.0))
        self.duration = float(_param(self, 'duration_s', 60.0))
        self.count = round(self.duration * rate) + 1
        self.decimation = max(1, round(rate / float(_param(self, 'output_rate_hz', 100.0))))
        self.dt_ns = round(1e9 / rate)
        self.next_index = 0
        self.sim_time = 0.0
        self.finished = False
        self.done = Future()  # type: ignore[no-untyped-call]
        self.credit: Any = None
        self.subscribed: tuple[str, ...] = ()
        self._pub_imu = self.create_publisher(Imu, '/imu/data', qos.SENSOR_STREAM)
        self._pub_truth = self.create_publisher(Imu, '/truth/imu', qos.SENSOR_STREAM)
        self._pub_odom = self.create_publisher(Odometry, '/truth/odom', qos.SENSOR_STREAM)
        self._pub_roll = self.create_publisher(Float64, '/truth/roll', qos.SENSOR_STREAM)
        self._pub_clock = self.create_publisher(ClockMsg, '/clock', qos.CLOCK_SOURCE)
        self._imu = Imu()
        self._imu.header.frame_id = 'base_link'
        self._truth = Imu()
        self._truth.header.frame_id = 'base_link'
        self._odom = Odometry()
        self._odom.header.frame_id = 'odom'
        self._odom.child_frame_id = 'base_link'
        self._roll = Float64()
        self._clock_msg = ClockMsg()
        # the pre-launch's alignment status, once at t0 (none for a perfect start)
        self._pub_diag = (None if _param(self, 'alignment', 'leveling') == 'perfect' else
                          self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT))
        self.create_timer(TICK_S, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _tick(self) -> None:
        if self.finished or self.credit is None:
            return
        for _ in range(min(MAX_PER_TICK, self.credit())):
            k = self.next_index
            ns = k * self.dt_ns
            self.sim_time = ns * 1e-9
            set_stamp(self._truth.header.stamp, ns)
            self._pub_truth.publish(self._truth)
            self.published['/truth/imu'] += 1
            if k > 0:
                self._imu.header.stamp = self._truth.header.stamp
                self._pub_imu.publish(self._imu)
                self.published['/imu/data'] += 1
            if k % self.decimation == 0:
                self._odom.header.stamp = self._truth.header.stamp
                self._pub_odom.publish(self._odom)
                self._pub_roll.publish(self._roll)
                self._clock_msg.clock = self._truth.header.stamp
                self._pub_clock.publish(self._clock_msg)
                self.published['/truth/odom'] += 1
                self.published['/truth/roll'] += 1
                self.published['/clock'] += 1
            if k == 0 and self._pub_diag is not None:
                self._pub_diag.publish(DiagnosticArray(header=self._truth.header))
                self.published['/diagnostics'] += 1
            self.next_index += 1
            if self.next_index == self.count:
                self.finished = True
                self.done.set_result(True)  # type: ignore[no-untyped-call]
                return


class GimbalSkeleton(GraphNode):
    """gimbal_simulator without the gimbal: JointState + Imu per /truth/imu, and the two
    Float64 mirrors at the output rate."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('gimbal_simulator', **kwargs)
        self.out_period_ns = round(1e9 / float(_param(self, 'output_rate_hz', 100.0)))
        self.subscribed = ('/truth/imu',)
        self.create_subscription(Imu, '/truth/imu', self._on_truth, qos.SENSOR_STREAM)
        self._pub_joint = self.create_publisher(
            JointState, '/gimbal/joint_states', qos.SENSOR_STREAM
        )
        self._pub_imu = self.create_publisher(Imu, '/gimbal/imu', qos.SENSOR_STREAM)
        self._pub_encoder = self.create_publisher(
            Float64, '/gimbal/encoder_angle', qos.SENSOR_STREAM
        )
        self._pub_residual = self.create_publisher(
            Float64, '/gimbal/residual_rate', qos.SENSOR_STREAM
        )
        self._joint = JointState(name=['platform_roll'], position=[0.0])
        self._imu = Imu()
        self._imu.header.frame_id = 'gimbal_platform'
        self._float = Float64()
        # the board's calibrations before launch, one status each at t0 (as the gimbal's)
        self._statuses = sum(float(_param(self, name, 0.0)) > 0.0
                             for name in ('ground_calibration_s', 'prelaunch_s'))
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)

    def _on_truth(self, msg: Imu) -> None:
        self.received['/truth/imu'] += 1
        for _ in range(self._statuses):
            self._pub_diag.publish(DiagnosticArray(header=msg.header))
            self.published['/diagnostics'] += 1
        self._statuses = 0
        self._joint.header.stamp = msg.header.stamp
        self._pub_joint.publish(self._joint)
        self._imu.header.stamp = msg.header.stamp
        self._pub_imu.publish(self._imu)
        self.published['/gimbal/joint_states'] += 1
        self.published['/gimbal/imu'] += 1
        if stamp_ns(msg.header.stamp) % self.out_period_ns == 0:
            self._pub_encoder.publish(self._float)
            self._pub_residual.publish(self._float)
            self.published['/gimbal/encoder_angle'] += 1
            self.published['/gimbal/residual_rate'] += 1


class CorrectorSkeleton(GraphNode):
    """sf_corrector without the estimator: counts the three streams and, every `period_s`
    of /imu/data stamps, publishes the method's sf/* topics (sf/correction, sf/error, and
    sf/bias, sf/roll_correction where the method has them) and a /diagnostics status."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sf_corrector', **kwargs)
        self.period_ns = round(float(_param(self, 'period_s', 5.0)) * 1e9)
        self.subscribed = ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos.SENSOR_STREAM)
        self.create_subscription(
            JointState, '/gimbal/joint_states', self._on_joint, qos.SENSOR_STREAM
        )
        self.create_subscription(Imu, '/gimbal/imu', self._on_gimbal_imu, qos.SENSOR_STREAM)
        self._pubs = [
            (self.resolve(t), self.create_publisher(Float64, t, qos.RESULT))
            for t in corrector_topics(str(_param(self, 'method', 'paper')))
        ]
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
        self._k = Float64(data=1.0)
        self._diag = DiagnosticArray()

    def _on_imu(self, msg: Imu) -> None:
        self.received['/imu/data'] += 1
        if stamp_ns(msg.header.stamp) % self.period_ns == 0:
            for topic, pub in self._pubs:
                pub.publish(self._k)
                self.published[topic] += 1
            self._diag.header.stamp = msg.header.stamp
            self._pub_diag.publish(self._diag)
            self.published['/diagnostics'] += 1

    def _on_joint(self, msg: JointState) -> None:
        self.received['/gimbal/joint_states'] += 1

    def _on_gimbal_imu(self, msg: Imu) -> None:
        self.received['/gimbal/imu'] += 1


class IntegratorSkeleton(GraphNode):
    """sins_integrator without the strapdown: sins/odom + sins/roll at the output rate of
    /imu/data stamps; counts sf/correction (and sf/bias, sf/roll_correction where the lane
    uses them) in a corrected lane."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sins_integrator', **kwargs)
        self.t0_ns = round(float(_param(self, 'initial_time', 0.0)) * 1e9)
        self.out_period_ns = round(1e9 / float(_param(self, 'output_rate_hz', 100.0)))
        topics = ['/imu/data']
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos.SENSOR_STREAM)
        if _param(self, 'use_correction', True):
            for name, use in (
                ('sf/correction', True),
                ('sf/bias', _param(self, 'use_bias', False)),
                ('sf/roll_correction', _param(self, 'use_roll_aiding', False)),
            ):
                if use:
                    topics.append(self.resolve(name))
                    self.create_subscription(
                        Float64, name, self._counter_of(topics[-1]), qos.RESULT
                    )
        self.subscribed = tuple(topics)
        self._topic_odom = self.resolve('sins/odom')
        self._topic_roll = self.resolve('sins/roll')
        self._pub_odom = self.create_publisher(Odometry, 'sins/odom', qos.SENSOR_STREAM)
        self._pub_roll = self.create_publisher(Float64, 'sins/roll', qos.SENSOR_STREAM)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
        self._odom = Odometry()
        self._odom.header.frame_id = 'odom'
        self._odom.child_frame_id = 'base_link'
        self._roll = Float64()

    def _counter_of(self, topic: str) -> Any:
        def on_value(msg: Float64) -> None:
            self.received[topic] += 1

        return on_value

    def _on_imu(self, msg: Imu) -> None:
        self.received['/imu/data'] += 1
        if (stamp_ns(msg.header.stamp) - self.t0_ns) % self.out_period_ns == 0:
            self._odom.header.stamp = msg.header.stamp
            self._pub_odom.publish(self._odom)
            self._pub_roll.publish(self._roll)
            self.published[self._topic_odom] += 1
            self.published[self._topic_roll] += 1


class RecorderSkeleton(GraphNode):
    """The recorder without the bag: the same raw subscriptions (QoS adapted to the offers,
    as the recorder does), each callback only counting."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        topics = _param(self, 'topics', Parameter.Type.STRING_ARRAY) or []
        self._explicit = [self.resolve_topic_name(t) for t in topics]
        self._subscriptions_by_topic: dict[str, Any] = {}
        self.create_timer(0.2, self.poll_graph, clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def subscribed(self) -> tuple[str, ...]:
        return tuple(self._subscriptions_by_topic)

    @property
    def wanted(self) -> tuple[str, ...]:
        return tuple(self._explicit)

    def poll_graph(self) -> list[str]:
        new: list[str] = []
        for topic in self._explicit:
            if topic in self._subscriptions_by_topic:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue
            msgtype = _message_class(self.get_topic_names_and_types(), topic)
            offered = [qos.with_known_history(p.qos_profile, topic) for p in publishers]
            self._subscriptions_by_topic[topic] = self.create_subscription(
                msgtype, topic, self._counter(topic), qos.adapt_to_offers(offered), raw=True
            )
            new.append(topic)
        return new

    def _counter(self, topic: str) -> Any:
        received = self.received

        def on_message(data: bytes) -> None:
            received[topic] += 1

        return on_message


def _message_class(names_and_types: list[tuple[str, list[str]]], topic: str) -> Any:
    import importlib

    (msgtype,) = dict(names_and_types)[topic]
    package, _, name = msgtype.rpartition('/')
    return getattr(importlib.import_module(package.replace('/', '.')), name)


SKELETON: dict[str, type[GraphNode]] = {
    'imu_simulator': SourceSkeleton,
    'gimbal_simulator': GimbalSkeleton,
    'sf_corrector': CorrectorSkeleton,
    'sins_integrator': IntegratorSkeleton,
    'recorder': RecorderSkeleton,
}
"""Skeleton class per executable of the flight graph (`spin_graph(..., classes=SKELETON)`)."""
