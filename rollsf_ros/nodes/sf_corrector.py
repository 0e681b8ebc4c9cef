"""sf_corrector: the roll-gyro scale-factor estimator of one lane.

Subscribes to `/imu/data` (the raw roll gyro) and the two stamped gimbal readings,
`/gimbal/joint_states` (encoder angle) and `/gimbal/imu` (platform MEMS residual rate),
each at its own rate and stamps; brings the GS roll reference (∫ω_n dt − encoder angle,
METHOD.md Fig. 2) onto the IMU's stamps (`estimation.alignment.GsAligner`: lost samples
bridged, the calibrated gimbal time offset taken off) and, every `period_s`, publishes in
its namespace `sf/correction` (Float64, the K the lane applies to the raw roll rate from
then on) and `sf/error` (Float64, the Δ1 estimate). A method that also removes a roll-gyro
bias (`kalman`, `kalman_aided`) publishes it on
`sf/bias` (Float64, rad/s, subtracted after scaling: the lane integrates K·ω_x − bias), and
an aided one (`kalman_aided`) the roll correction on `sf/roll_correction` (Float64, rad,
added to the lane's roll after the interval's last sample) and the interval's end on
`sf/interval_end` (Float64, s after the first IMU sample: the stamp of its results). An
aided lane publishes every `aiding_period_s` instead of every `period_s`. One message per
interval on each, in the same order. Every interval is reported on `/diagnostics`: OK with
its figures, or WARN with why it was rejected (a gap too long to bridge, saturation,
estimate too uncertain) or which samples the filter skipped; a rejected interval holds K
and bias and corrects no roll, so the n-th message always belongs to the n-th interval.
Gimbal streams that stop are given up on after `input_timeout_s` of IMU samples: one
ERROR, K held. With `gimbal_clock: measured` it also reads each message's receive time (the
last `/clock` before it: the host_link's, or a player's stepped to each log time) and
measures both boards' clocks against the host (`estimation.board_clock.BoardClocks`): a
Kalman lane takes the gimbal's rate against the IMU's as measurements of its drift state, a
paper lane maps the gimbal stamps onto the IMU's time base through it.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag.cdr import FieldReader, MessageTemplate
from rollsf_ros.estimation.board_clock import BoardClocks
from rollsf_ros.estimation.estimators import IntervalEstimate
from rollsf_ros.estimation.filter_estimate import FilterEstimate
from rollsf_ros.estimation.timebase import ImuTimeBase
from rollsf_ros.flight.lane import (
    KALMAN_METHODS,
    feed_estimator,
    load_estimator_kernels,
    make_aligner,
    make_estimator,
)
from rollsf_ros.models.rotation import mounting_dcm
from rollsf_ros.node_params import SfCorrectorParams
from rollsf_ros.nodes.base import (
    GraphNode,
    InputWatch,
    declare_parameters,
    run_node,
    set_stamp,
)
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import SF_CORRECTOR
from rollsf_ros.topics import (
    INTERVAL_DIAGNOSTICS,
    KALMAN_DIAGNOSTICS,
    corrector_topics,
    diagnostic_text,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rollsf_ros.estimation.estimators import RollScaleEstimator

BATCH = 10
"""IMU samples buffered before the streams are aligned and handed to the estimator."""
ESTIMATES_KEPT = 64
"""The latest intervals' estimates kept on the node (for a look after the run): the node
itself needs only the last one, and a Kalman estimate holds its state and covariance (≈ 8 kB),
ten a second in an aided lane: all of them would grow with the flight."""


class SfCorrector(GraphNode):
    """Pairs IMU and gimbal samples by stamp and runs the lane's estimator on them."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sf_corrector', **kwargs)
        self.params = SfCorrectorParams.of(declare_parameters(self, SF_CORRECTOR))
        self.estimator: RollScaleEstimator | None = None
        load_estimator_kernels(self.params)  # before the flight, not at its first interval
        self.estimates: deque[IntervalEstimate] = deque(maxlen=ESTIMATES_KEPT)
        self.intervals = 0  # intervals published: the index of the last one
        self.subscribed = ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
        self.aligner = make_aligner(self.params)
        self._kalman = self.params.method in KALMAN_METHODS
        self.timebase = (ImuTimeBase(self.params.imu_time_base_window_s)
                         if self.params.imu_time_base == 'fitted' else None)
        self._last_imu_ns = -(2**62)
        self._imu: list[tuple[int, float]] = []
        self._first_ns: int | None = None
        self._silent_said = False
        # Raw subscriptions: a stamp and one float read from the bytes of each message.
        # the roll rate, body x: of the IMU's x, or of all three axes through the mounting
        mounting = mounting_dcm(self.params.imu_mounting_rpy_deg)
        self._roll_axis = None if mounting is None else mounting[0]
        self._read_imu = FieldReader('sensor_msgs/msg/Imu', ('stamp', 'angular_velocity.x')
                                     if mounting is None else ('stamp', 'angular_velocity'))
        self._read_gimbal_imu = FieldReader('sensor_msgs/msg/Imu',
                                            ('stamp', 'angular_velocity.x'))
        self._read_joint = FieldReader('sensor_msgs/msg/JointState', ('stamp', 'position'))
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos.SENSOR_STREAM, raw=True)
        self.create_subscription(JointState, '/gimbal/joint_states', self._on_joint,
                                 qos.SENSOR_STREAM, raw=True)
        self.create_subscription(Imu, '/gimbal/imu', self._on_gimbal_imu, qos.SENSOR_STREAM,
                                 raw=True)
        self._float = MessageTemplate('std_msgs/msg/Float64', serialize_message(Float64()),
                                      ('data',))
        self._topic_k = self.resolve('sf/correction')
        self._topic_error = self.resolve('sf/error')
        self._pub_k = self.create_publisher(Float64, 'sf/correction', qos.RESULT)
        self._pub_error = self.create_publisher(Float64, 'sf/error', qos.RESULT)
        # The optional outputs of the method: (topic, resolved name, publisher, field).
        self._extra = [(t, self.resolve(t), self.create_publisher(Float64, t, qos.RESULT), f)
                       for t, f in (('sf/bias', 'bias'),
                                    ('sf/roll_correction', 'roll_correction'),
                                    ('sf/interval_end', 't_end'))
                       if t in corrector_topics(self.params.method)]
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
        self.watch = InputWatch(self, self.subscribed, self.params.input_wall_timeout_s,
                                self._pub_diag.publish, 'no GS reference, no K')
        # A gimbal clock of its own, measured against the host's receive times: each
        # message's is the last /clock before it (the host_link steps /clock to each
        # arrival), read from a deep subscription of this node's own so none is skipped.
        self.clocks: BoardClocks | None = None
        self._drifts: deque[tuple[int, float, float]] = deque()
        if self.params.gimbal_clock == 'measured':
            self.clocks = BoardClocks()
            self._clock_map = self.clocks.map
            self._drifts_taken = 0
            self._host_ns = 0
            self._read_clock = FieldReader('rosgraph_msgs/msg/Clock', ('clock',))
            self.create_subscription(ClockMsg, '/clock', self._on_clock,
                                     qos.recording_qos(qos.CLOCK), raw=True)

    def _on_clock(self, data: bytes) -> None:
        (self._host_ns,) = self._read_clock(data)

    def _arrived(self, ns: int, *, gimbal: bool) -> int:
        """A message stamped ``ns`` arrived: its pair for the clocks; its stamp to use."""
        clocks = self.clocks
        if clocks is None:
            return ns
        if clocks.arrive(self._host_ns):
            self._clock_map = clocks.map
            measured = self._clock_map.drift_measurements()
            self._drifts.extend(measured[self._drifts_taken:])
            self._drifts_taken = len(measured)
        if not gimbal:
            clocks.add_imu(ns, self._host_ns)
            return ns
        clocks.add_gimbal(ns, self._host_ns)
        # a paper lane maps the gimbal stamps through the clocks; a Kalman lane takes them
        # as measurements of its drift state (feed_estimator)
        return ns if self._kalman else self._clock_map.apply_one(ns)

    def _on_imu(self, data: bytes) -> None:
        self.received['/imu/data'] += 1
        ns, *omega = self._read_imu(data)
        ns = self._arrived(ns, gimbal=False)
        rate = omega[0] if self._roll_axis is None else float(self._roll_axis @ omega)
        if not math.isfinite(rate):
            self.rejected['nonfinite'] += 1  # bridged over like a lost sample
            return
        self._imu.append((ns, rate))
        self.watch.last_stamp_ns['/imu/data'] = ns
        if self.timebase is not None and ns > self._last_imu_ns:
            self._last_imu_ns = ns  # the aligner's bridge drops and counts the others
            self.timebase.push(ns)
        if len(self._imu) >= BATCH:
            self._advance()

    def _joint_angle(self, data: bytes) -> tuple[int, float]:
        """Stamp and position of the gimbal's joint (by name, or the first)."""
        name = self.params.gimbal_joint_name
        if not name:
            ns, angle = self._read_joint(data)  # an empty position reads NaN
            return ns, angle
        msg = deserialize_message(data, JointState)
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if name not in msg.name or msg.name.index(name) >= len(msg.position):
            self.rejected['joint_missing'] += 1  # a lost reading: bridged
            return ns, math.nan
        return ns, float(msg.position[msg.name.index(name)])

    def _on_joint(self, data: bytes) -> None:
        self.received['/gimbal/joint_states'] += 1
        ns, angle = self._joint_angle(data)
        self.watch.last_stamp_ns['/gimbal/joint_states'] = ns
        ns = self._arrived(ns, gimbal=True)
        self.aligner.add_encoder(ns, angle)

    def _on_gimbal_imu(self, data: bytes) -> None:
        self.received['/gimbal/imu'] += 1
        ns, rate = self._read_gimbal_imu(data)
        self.watch.last_stamp_ns['/gimbal/imu'] = ns
        ns = self._arrived(ns, gimbal=True)
        self.aligner.add_gyro(ns, rate)

    def _advance(self, *, final: bool = False) -> None:
        """Bring what is buffered onto the IMU's stamps; hand it to the estimator."""
        if self.timebase is not None:
            if not self.timebase.ready and not (final and self.timebase.refit_now()):
                return  # the IMU samples wait for the first fit of the period
            self.aligner.period_ns = self.timebase.period_ns
        if self._imu:
            t, rate = zip(*self._imu, strict=True)
            self._imu.clear()
            self.aligner.add_imu(np.asarray(t, dtype=np.int64), np.asarray(rate))
        aligned = self.aligner.pop(final=final)
        self._say_silent()
        if len(aligned) == 0:
            return
        if self._first_ns is None:
            self._first_ns = int(aligned.stamp_ns[0])
        if self.estimator is None:
            try:
                self.estimator = make_estimator(self.params, self.aligner.dt_ns * 1e-9)  # type: ignore[operator]
            except ValueError as err:
                raise ParameterError(f'sf_corrector: {err}') from err
        for est in feed_estimator(self.estimator, aligned, self._first_ns, self._drifts):
            for index in range(self.intervals + 1, est.index):
                self._publish(self._empty_interval(index))
            self._publish(est)

    def _say_silent(self) -> None:
        """An ERROR on /diagnostics, once, when the gimbal streams stop coming."""
        since = self.aligner.counters.silent_since_ns
        if since is None or self._silent_said:
            return
        self._silent_said = True
        wait = self.params.input_timeout_s
        msg = (f'gimbal streams silent since {since * 1e-9:.3f} s ({wait} s of IMU samples '
               'came without a gimbal reading): no GS reference, K held')
        self.get_logger().error(msg)
        status = DiagnosticStatus(level=DiagnosticStatus.ERROR,
                                  name=self.get_fully_qualified_name(), message=msg,
                                  values=[KeyValue(key='silent_since',
                                                  value=diagnostic_text(since * 1e-9))])
        diag = DiagnosticArray(status=[status])
        set_stamp(diag.header.stamp, since)
        self._pub_diag.publish(diag)
        self.published['/diagnostics'] += 1

    def _empty_interval(self, index: int) -> IntervalEstimate:
        """An interval without a single sample, inside a gap longer than the period.

        The estimator skips it; it is published rejected with K held, so that the n-th K
        stays the n-th interval's (the integrators count the K messages: no stamp).
        """
        period = self.params.correction_period_s
        return IntervalEstimate(
            index=index,
            t_start=(index - 1) * period,
            t_end=index * period,
            samples=0,
            sins_increment=0.0,
            gs_increment=0.0,
            roll_difference=0.0,
            sf_error=math.nan,
            correction=self.estimates[-1].correction if self.estimates else 1.0,
            accepted=False,
            reason='gap',
            bias=self.estimates[-1].bias if self.estimates else 0.0,
        )

    def _publish(self, est: IntervalEstimate) -> None:
        self.estimates.append(est)
        self.intervals += 1
        self._pub_k.publish(self._float(float(est.correction)))
        self._pub_error.publish(self._float(float(est.sf_error)))
        self.published[self._topic_k] += 1
        self.published[self._topic_error] += 1
        for _, resolved, pub, name in self._extra:
            pub.publish(self._float(float(getattr(est, name))))
            self.published[resolved] += 1
        ok = est.accepted
        values: list[tuple[str, Any]] = [
            (k, getattr(est, 'index' if k == 'interval' else k)) for k in INTERVAL_DIAGNOSTICS]
        skipped = 0
        if isinstance(est, FilterEstimate):
            skipped = est.skipped
            values += [(k, getattr(est, k)) for k in KALMAN_DIAGNOSTICS]
        message = (f'interval {est.index} accepted' if ok
                   else f'interval {est.index} rejected: {est.reason}; K held')
        if skipped:
            message += f'; {skipped} of {est.samples} samples not used'
        inflation = float(getattr(est, 'nis_inflation', 1.0))
        if inflation > 1.0:
            # the sensors are worse than the filter assumes: say that its 1σ was widened
            message += (f'; filter inconsistent (NIS {getattr(est, "nis", math.nan):.3g}): '
                        f'measurement noise inflated ×{inflation:.3g} so far')
        status = DiagnosticStatus(
            level=(DiagnosticStatus.OK if ok and not skipped and inflation == 1.0
                   else DiagnosticStatus.WARN),
            name=self.get_fully_qualified_name(), message=message,
            values=[KeyValue(key=k, value=diagnostic_text(v)) for k, v in values])
        diag = DiagnosticArray(status=[status])
        set_stamp(diag.header.stamp, (self._first_ns or 0) + round(est.t_end * 1e9))
        self._pub_diag.publish(diag)
        self.published['/diagnostics'] += 1

    def finish(self) -> None:
        """Hand the estimator what is still buffered at the end of the flight."""
        self.watch.finished = True  # the inputs end here: silence is no longer news
        self._advance(final=True)
        c = self.aligner.counters
        for name, count in (('gimbal_missing', c.missing), ('gimbal_gaps', c.gimbal_gaps),
                            ('imu_bridged', self.aligner.bridge.bridged)):
            if count:
                self.rejected[name] = count


NODE_CLASS = SfCorrector


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros sf_corrector`."""
    return run_node(SfCorrector, args)


if __name__ == '__main__':
    raise SystemExit(main())
