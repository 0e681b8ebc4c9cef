"""sf_corrector: the roll-gyro scale-factor estimator of one lane.

Subscribes to `/imu/data` (the raw roll gyro) and the two stamped gimbal readings,
`/gimbal/joint_states` (encoder angle) and `/gimbal/imu` (platform MEMS residual rate);
pairs them by stamp, forms the GS roll reference (∫ω_n dt − encoder angle, METHOD.md Fig. 2)
and, every `period_s`, publishes in its namespace `sf/correction` (Float64, the K the lane
applies to the raw roll rate from then on) and `sf/error` (Float64, the Δ1 estimate). A
method that also removes a roll-gyro bias (`kalman`, `kalman_aided`) publishes it on
`sf/bias` (Float64, rad/s, subtracted after scaling: the lane integrates K·ω_x − bias), and
an aided one (`kalman_aided`) the roll correction on `sf/roll_correction` (Float64, rad,
added to the lane's roll after the interval's last sample). One message per interval on
each, in the same order. Every interval is reported on `/diagnostics`: OK with its figures,
or WARN with why it was rejected (gap, saturation, non-finite or backwards samples,
estimate too uncertain) or which samples the filter skipped; a rejected interval holds K
and bias and corrects no roll, so the n-th message always belongs to the n-th interval.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.models.estimators import IntervalEstimate
from rollsf_ros.models.filters import FilterEstimate
from rollsf_ros.models.units import DEG
from rollsf_ros.nodes.base import GraphNode, declare_parameters, run_node, set_stamp, stamp_ns
from rollsf_ros.params import SF_CORRECTOR, ParameterError
from rollsf_ros.scenario import make_estimator
from rollsf_ros.topics import corrector_topics

if TYPE_CHECKING:
    from collections.abc import Sequence

BATCH = 10
"""Paired samples handed to the estimator at once."""
FILTER_DIAGNOSTICS = (
    'bias', 'roll_correction', 'sf_sigma', 'bias_estimate', 'bias_sigma', 'mean_rate',
    'effective_sf_error', 'effective_sf_sigma', 'sf_bias_correlation', 'separable',
    'roll_error', 'roll_sigma', 'lane_roll_error', 'skipped', 'nis')
"""Fields of a Kalman interval reported as /diagnostics key-values (SI, repr)."""


class SfCorrector(GraphNode):
    """Pairs IMU and gimbal samples by stamp and runs the lane's estimator on them."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sf_corrector', **kwargs)
        self.params = declare_parameters(self, SF_CORRECTOR)
        self.estimator: Any = None
        self.estimates: list[IntervalEstimate] = []
        self.gimbal_range = self.params['gimbal_gyro_range_dps'] * DEG
        self.subscribed = ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
        self._imu: deque[tuple[int, float]] = deque()
        self._encoder: deque[tuple[int, float]] = deque()
        self._residual: deque[tuple[int, float]] = deque()
        self._first_ns: int | None = None
        self._last_ns = -1
        self._paired = 0
        self._batch: list[tuple[float, float, float, float, bool]] = []
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos.SENSOR_STREAM)
        self.create_subscription(JointState, '/gimbal/joint_states', self._on_joint,
                                 qos.SENSOR_STREAM)
        self.create_subscription(Imu, '/gimbal/imu', self._on_gimbal_imu, qos.SENSOR_STREAM)
        self._topic_k = self.resolve('sf/correction')
        self._topic_error = self.resolve('sf/error')
        self._pub_k = self.create_publisher(Float64, 'sf/correction', qos.RESULT)
        self._pub_error = self.create_publisher(Float64, 'sf/error', qos.RESULT)
        # The optional outputs of the method: (topic, resolved name, publisher, field).
        self._extra = [(t, self.resolve(t), self.create_publisher(Float64, t, qos.RESULT), f)
                       for t, f in (('sf/bias', 'bias'), ('sf/roll_correction',
                                                          'roll_correction'))
                       if t in corrector_topics(self.params['method'])]
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)

    def _on_imu(self, msg: Imu) -> None:
        self.received['/imu/data'] += 1
        self._imu.append((stamp_ns(msg.header.stamp), msg.angular_velocity.x))
        self._pair()

    def _on_joint(self, msg: JointState) -> None:
        self.received['/gimbal/joint_states'] += 1
        angle = msg.position[0] if len(msg.position) else math.nan
        self._encoder.append((stamp_ns(msg.header.stamp), angle))
        self._pair()

    def _on_gimbal_imu(self, msg: Imu) -> None:
        self.received['/gimbal/imu'] += 1
        self._residual.append((stamp_ns(msg.header.stamp), msg.angular_velocity.x))
        self._pair()

    def _pair(self) -> None:
        """Move every sample present on all three streams into the batch, by stamp."""
        enc, res, imu = self._encoder, self._residual, self._imu
        while enc and res:
            ns = enc[0][0]
            if res[0][0] != ns:  # a gimbal reading without its partner: drop the older
                (enc if enc[0][0] < res[0][0] else res).popleft()
                self.rejected['gimbal_unpaired'] += 1
                continue
            if self._first_ns is None:
                # t0: the gimbal's initial reading; the IMU has no interval ending there.
                self._first_ns = ns
                roll_rate = 0.0
            else:
                while imu and imu[0][0] < ns:
                    imu_ns, rate = imu.popleft()
                    if imu_ns > self._last_ns:
                        # Its gimbal readings were lost (each stream arrives in order):
                        # the lane integrates this sample, so the estimator must count its
                        # roll angle; the GS has nothing at this stamp.
                        self.rejected['gimbal_missing'] += 1
                        self._add(imu_ns, rate, math.nan, math.nan, saturated=False)
                    else:
                        self.rejected['imu_unpaired'] += 1
                if not imu:
                    return  # wait for the IMU sample of this stamp
                roll_rate = imu.popleft()[1] if imu[0][0] == ns else math.nan
            residual = res.popleft()[1]
            encoder = enc.popleft()[1]
            saturated = abs(residual) >= self.gimbal_range
            self._add(ns, roll_rate, residual, encoder, saturated=saturated)

    def _add(self, ns: int, roll_rate: float, residual: float, encoder: float, *,
             saturated: bool) -> None:
        """Batch one sample (stamp in ns); hand a full batch to the estimator."""
        # Time from t0, in s: a float cannot hold an epoch stamp (≈1.7e9 s) to better than
        # ≈0.2 µs, which is 240 ppm of a 1 ms sample interval.
        t_rel = (ns - self._first_ns) * 1e-9  # type: ignore[operator]
        self._batch.append((t_rel, roll_rate, residual, encoder, saturated))
        self._last_ns = ns
        self._paired += 1
        # Batches end every BATCH samples from t0, so one ends on every interval end that is
        # a whole number of batches (5 s at 1 kHz): K goes out without waiting.
        if self._paired % BATCH == 1:
            self._estimate()

    def _estimate(self) -> None:
        if not self._batch or (self.estimator is None and len(self._batch) < 2):
            return  # the estimator needs dt: the first two samples' stamp step
        t, roll_rate, residual, encoder, saturated = (np.asarray(c) for c in zip(
            *self._batch, strict=True))
        self._batch.clear()
        if self.estimator is None:
            try:
                self.estimator = make_estimator(self.params, float(t[1] - t[0]))
            except ValueError as err:
                raise ParameterError(f'sf_corrector: {err}') from err
        for est in self.estimator.update(t, roll_rate, residual, encoder, saturated):
            for index in range(len(self.estimates) + 1, est.index):
                self._publish(self._empty_interval(index))
            self._publish(est)

    def _empty_interval(self, index: int) -> IntervalEstimate:
        """An interval without a single sample, inside a gap longer than the period.

        The estimator skips it; it is published rejected with K held, so that the n-th K
        stays the n-th interval's (the integrators count the K messages: no stamp).
        """
        period = self.params['period_s']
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
        self._pub_k.publish(Float64(data=float(est.correction)))
        self._pub_error.publish(Float64(data=float(est.sf_error)))
        self.published[self._topic_k] += 1
        self.published[self._topic_error] += 1
        for _, resolved, pub, name in self._extra:
            pub.publish(Float64(data=float(getattr(est, name))))
            self.published[resolved] += 1
        ok = est.accepted
        values: list[tuple[str, Any]] = [
            ('interval', est.index), ('t_start', est.t_start), ('t_end', est.t_end),
            ('sf_error', est.sf_error), ('correction', est.correction),
            ('reason', est.reason or ''), ('accepted', est.accepted)]
        skipped = 0
        if isinstance(est, FilterEstimate):
            skipped = est.skipped
            values += [(k, getattr(est, k)) for k in FILTER_DIAGNOSTICS]
        message = (f'interval {est.index} accepted' if ok
                   else f'interval {est.index} rejected: {est.reason}; K held')
        if skipped:
            message += f'; {skipped} of {est.samples} samples not used'
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if ok and not skipped else DiagnosticStatus.WARN,
            name=self.get_fully_qualified_name(), message=message,
            values=[KeyValue(key=k, value=repr(v)) for k, v in values])
        diag = DiagnosticArray(status=[status])
        set_stamp(diag.header.stamp, (self._first_ns or 0) + round(est.t_end * 1e9))
        self._pub_diag.publish(diag)
        self.published['/diagnostics'] += 1

    def finish(self) -> None:
        """Hand the estimator what is still batched at the end of the flight."""
        self._estimate()


NODE_CLASS = SfCorrector


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros sf_corrector`."""
    return run_node(SfCorrector, args)


if __name__ == '__main__':
    raise SystemExit(main())
