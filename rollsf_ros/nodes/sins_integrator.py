"""sins_integrator: the strapdown INS of one lane, applying that lane's roll-gyro correction K.

Subscribes to `/imu/data` and, in a corrected lane, to `sf/correction` (its namespace), and,
where the lane's method publishes them, to `sf/bias` (`use_bias`) and `sf/roll_correction`
and `sf/interval_end` (`use_roll_aiding`); publishes `sins/odom` (Odometry: ENU pose,
body-frame twist, stamped with the IMU sample it represents) and `sins/roll` (Float64,
unwrapped roll, rad) at the output rate.

Determinism: the n-th K on `sf/correction` is the estimate at t_n = t0 + n·Δt and applies to
the samples in (t_n, t_{n+1}] (METHOD.md eq. 3); so does the n-th bias (the roll gyro
integrated is K·ω_x − bias). The n-th roll correction is added to the roll
(`Strapdown.aid_roll`) after the sample at t_n, i.e. before the first sample after t_n: the
odometry stamped t_n is still uncorrected. A sample is integrated once everything that
applies to it is known, so the result depends on stamps alone, never on the order in which
messages happen to arrive; but only boundedly: once IMU stamps pass t_n +
`correction_wait_s` the n-th results are overdue, the lane goes on with its last ones and
says so (a late K applies from the next sample on). Lost IMU samples are bridged on the
grid (`estimation.imu_bridge.ImuBridge`), so a gap costs no roll; outputs are the first sample
at or after each output instant from t0.

The lane counts its results at `correction_period_s`, which must be its corrector's period
(`graph.estimator_nodes` sets it; an aided lane's is the corrector's `aiding_period_s`). An
aided lane checks it on every result: the n-th `sf/interval_end` must lie within half a
period of n·period, else the node stops with an error instead of applying the results to
the wrong samples.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag.cdr import FieldReader, MessageTemplate
from rollsf_ros.estimation.imu_bridge import ImuBridge, IntervalAverage
from rollsf_ros.estimation.intervals import GAP_FACTOR
from rollsf_ros.estimation.timebase import ImuTimeBase
from rollsf_ros.flight.lane import make_strapdown
from rollsf_ros.models.rotation import mounting_dcm, quat_rotate_inverse
from rollsf_ros.node_params import SinsIntegratorParams
from rollsf_ros.nodes.base import (
    GraphNode,
    InputWatch,
    declare_parameters,
    run_node,
    set_stamp,
)
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import SINS_INTEGRATOR

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rollsf_ros.models.strapdown import Strapdown

BODY_FRAME = 'base_link'
WORLD_FRAME = 'odom'
ATTITUDE_NORM_TOLERANCE = 1e-3
"""Allowed departure of `initial_attitude` from a unit norm (it is then normalised): typed
quaternions with four decimals pass, a wrong one ([0, 0, 0, 0], [2, 0, 0, 0]) does not."""
FORGET_AT = 256
"""Results no later sample can use that are kept until they are forgotten at once (a list's
head deleted now and then, not at every sample)."""


class Results:
    """One per-interval result topic's values, in order; those no later sample needs forgotten.

    Indexed like the list of every value received (``len`` counts them all), so that memory
    stays bounded by the intervals still open, not the flight's (ten a second in an aided
    lane, for hours).
    """

    def __init__(self) -> None:
        self._values: list[float] = []
        self._base = 0  # the index of _values[0]

    def __len__(self) -> int:
        return self._base + len(self._values)

    def append(self, value: float) -> None:
        """The next interval's value."""
        self._values.append(value)

    def __getitem__(self, index: int) -> float:
        """The value of interval ``index + 1`` (negative: from the end), if not forgotten.

        Raises:
            IndexError: Forgotten, or not received.
        """
        at = index + len(self) if index < 0 else index
        if not self._base <= at < len(self):
            msg = f'result {index} of {len(self)}: the first {self._base} are forgotten'
            raise IndexError(msg)
        return self._values[at - self._base]

    def forget(self, before: int) -> None:
        """Forget the values before index ``before`` (the last one is always kept)."""
        drop = min(before, len(self) - 1) - self._base
        if drop >= FORGET_AT:
            del self._values[:drop]
            self._base += drop


class SinsIntegrator(GraphNode):
    """Strapdown mechanization over `/imu/data`, in batches at the output rate."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('sins_integrator', **kwargs)
        self.params = SinsIntegratorParams.of(declare_parameters(self, SINS_INTEGRATOR))
        p = self.params
        norm = math.sqrt(sum(c * c for c in p.initial_attitude))
        if abs(norm - 1.0) > ATTITUDE_NORM_TOLERANCE:
            msg = (f'sins_integrator.initial_attitude = {list(p.initial_attitude)} is not a unit '
                   f'quaternion [w, x, y, z] (norm {norm:.6g}; allowed: 1 ± '
                   f'{ATTITUDE_NORM_TOLERANCE})')
            raise ParameterError(msg)
        # A float in s cannot hold an epoch stamp to the ns; the integer parameter can.
        self.t0_ns = p.initial_time_ns or round(p.initial_time * 1e9)
        self.period_ns = round(p.correction_period_s * 1e9)
        self.out_period_ns = round(1e9 / p.output_rate_hz)
        self.corrections = Results()
        self.biases = Results()
        self.roll_corrections = Results()
        self.interval_ends = Results()
        self.use_bias = bool(p.use_correction and p.use_bias)
        self.use_aiding = bool(p.use_correction and p.use_roll_aiding)
        self._aids_applied = 0
        self.strapdown: Strapdown | None = None
        self._mounting = mounting_dcm(p.imu_mounting_rpy_deg)
        self.timebase = ImuTimeBase(p.imu_time_base_window_s,
                                    irregular_period_ns=p.imu_period_s * 1e9 or None)
        self._waiting: list[tuple[int, tuple[float, ...]]] = []
        self._last_ns = self._taken_ns = self.t0_ns
        self._last_sample: tuple[float, ...] = ()
        self._dts: list[float] = []
        self.wait_ns = round(p.correction_wait_s * 1e9)
        self.bridge = ImuBridge(math.inf)
        self._stamps_seen = False
        self._average = IntervalAverage() if p.imu_sample_kind == 'instantaneous' else None
        self._overdue_said: set[int] = set()
        # outputs on the output grid from t0: the first sample at or after each instant
        self._next_out_ns = self.t0_ns + self.out_period_ns
        self._next_trigger_ns = self._next_out_ns
        self._stamps: list[int] = []
        self._rates: list[tuple[float, ...]] = []
        topics = ['/imu/data']
        # Raw: the stamp, ω and f read from the bytes, no Python message built.
        self._read_imu = FieldReader('sensor_msgs/msg/Imu',
                                     ('stamp', 'angular_velocity', 'linear_acceleration'))
        self.create_subscription(Imu, '/imu/data', self._on_imu, qos.SENSOR_STREAM, raw=True)
        for use, name, values in ((p.use_correction, 'sf/correction', self.corrections),
                                  (self.use_bias, 'sf/bias', self.biases),
                                  (self.use_aiding, 'sf/roll_correction',
                                   self.roll_corrections)):
            if use:
                topics.append(self.resolve(name))
                self.create_subscription(Float64, name, self._receiver(topics[-1], values),
                                         qos.RESULT)
        if self.use_aiding:
            topics.append(self.resolve('sf/interval_end'))
            self.create_subscription(Float64, 'sf/interval_end',
                                     self._on_interval_end(topics[-1]), qos.RESULT)
        self.subscribed = tuple(topics)
        self._topic_odom = self.resolve('sins/odom')
        self._topic_roll = self.resolve('sins/roll')
        self._pub_odom = self.create_publisher(Odometry, 'sins/odom', qos.SENSOR_STREAM)
        self._pub_roll = self.create_publisher(Float64, 'sins/roll', qos.SENSOR_STREAM)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
        self.watch = InputWatch(self, ('/imu/data',), p.input_wall_timeout_s,
                                self._pub_diag.publish, 'this lane has no more output')
        odom = Odometry()
        odom.header.frame_id = WORLD_FRAME
        odom.child_frame_id = BODY_FRAME
        # Published as bytes: the fields written into a serialized message (the
        # covariances, 72 zeros, are not converted from Python at every publish).
        self._odom = MessageTemplate('nav_msgs/msg/Odometry', serialize_message(odom), (
            'stamp', 'position', 'orientation', 'linear_velocity', 'angular_velocity'))
        self._roll = MessageTemplate('std_msgs/msg/Float64', serialize_message(Float64()),
                                     ('data',))

    # -- inputs -------------------------------------------------------------------------

    def _receiver(self, topic: str, values: Results) -> Callable[[Float64], None]:
        """The callback of a per-interval result topic: keep the value, integrate."""
        def on_value(msg: Float64) -> None:
            self.received[topic] += 1
            values.append(msg.data)
            self._integrate_ready()
        return on_value

    def _on_interval_end(self, topic: str) -> Callable[[Float64], None]:
        """The callback of `sf/interval_end`: the n-th result must end at ≈ n·period."""
        period = self.params.correction_period_s

        def on_end(msg: Float64) -> None:
            self.received[topic] += 1
            self.interval_ends.append(msg.data)
            n = len(self.interval_ends)
            if not abs(msg.data - n * period) <= 0.5 * period:
                text = (f'sins_integrator: result {n} of the corrector ends at {msg.data!r} s, '
                        f'not at {n} × correction_period_s = {n * period!r} s: the corrector '
                        'publishes at another period (an aided lane at sf_corrector.'
                        'aiding_period_s); set sins_integrator.correction_period_s to it')
                self.get_logger().error(text)
                raise ParameterError(text)
            self.interval_ends.forget(n)  # only their count is needed
        return on_end

    def _on_imu(self, data: bytes) -> None:
        self.received['/imu/data'] += 1
        values = self._read_imu(data)
        ns, sample = values[0], values[1:]  # sample: ω x, y, z, f x, y, z
        if self._mounting is not None:  # IMU axes → body axes
            sample = tuple((self._mounting @ np.reshape(sample, (2, 3)).T).T.reshape(6).tolist())
        self.watch.last_stamp_ns['/imu/data'] = ns
        if ns <= self._last_ns:
            self._out_of_order(ns, sample)
            return
        if not all(map(math.isfinite, sample)):
            self._reject('nonfinite', ns)  # bridged over like a lost sample
            return
        self._last_ns, self._last_sample = ns, sample
        self.timebase.push(ns)
        if not self.timebase.ready:
            self._waiting.append((ns, sample))  # until the first fit of the period
            return
        if self._waiting:
            self._take_waiting()
        self._take(ns, sample)
        if ns >= self._next_trigger_ns:
            self._next_trigger_ns += self.out_period_ns * (
                (ns - self._next_trigger_ns) // self.out_period_ns + 1)
            self._integrate_ready()

    def _out_of_order(self, ns: int, sample: tuple[float, ...]) -> None:
        """A stamp that does not advance: merged into the last sample or dropped, and said.

        A repeat of the last sample (same stamp, same data) is merged into it; another
        sample at the same stamp, or one stamped earlier, is dropped. Each is counted; the
        rest of the flight is used.
        """
        if ns == self._last_ns and sample == self._last_sample:
            self._reject('stamp_repeat_merged', ns)
        elif ns == self._last_ns:
            self._reject('stamp_repeated', ns)
        else:
            self._reject('stamp_backwards', ns)

    def _take_waiting(self) -> None:
        """The samples that came before the first fit of the period, now that it is known."""
        waiting, self._waiting = self._waiting, []
        for ns, sample in waiting:
            self._take(ns, sample)

    def _take(self, ns: int, sample: tuple[float, ...]) -> None:
        """One accepted sample onto the integration buffer (lost samples before it bridged)."""
        period_ns = self.timebase.period_ns
        if self.strapdown is None:
            try:
                self.strapdown = make_strapdown(self.params, period_ns * 1e-9)
            except ValueError as err:
                raise ParameterError(f'sins_integrator: {err}') from err
        # holes are counted only on a regular stream (each sample of another is one period)
        self.bridge.dt_ns = round(period_ns) if self.timebase.regular else 2**62
        step = ns - self._taken_ns
        self._taken_ns = ns
        own_steps = self.params.imu_time_base == 'stamps'
        if self._average is None and step <= GAP_FACTOR * self.bridge.dt_ns and self._stamps_seen:
            # the common case, a sample on the grid: no arrays (≈10 µs a sample saved)
            self.bridge.follow(ns, sample)
            self._stamps.append(ns)
            self._rates.append(sample)
            self._dts.append(step * 1e-9 if own_steps else period_ns * 1e-9)
        else:
            before = self.bridge.bridged
            out = self.bridge.push(np.array([ns], dtype=np.int64), np.array([sample]))
            if self.bridge.bridged > before:
                self.rejected['gap'] += 1  # bridged, and said
                self._reject('gap', ns, accept=True,
                             detail=f'{self.bridge.bridged - before} samples bridged')
            rows = out.samples if self._average is None else self._average.push(out.samples)
            stamps = out.stamp_ns.tolist()
            if own_steps:
                edges = [ns - step, *stamps]
                self._dts.extend((b - a) * 1e-9 for a, b in itertools.pairwise(edges))
            else:
                self._dts.extend([period_ns * 1e-9] * len(stamps))
            self._stamps.extend(stamps)
            self._rates.extend(map(tuple, rows.tolist()))
        self._stamps_seen = True

    def _reject(self, reason: str, ns: int, *, accept: bool = False, detail: str = '') -> None:
        """Count a bad sample and say so on /diagnostics (a gap is bridged, and said)."""
        if not accept:
            self.rejected[reason] += 1
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN, name=self.get_fully_qualified_name(),
            message=f'{reason} at {ns * 1e-9:.6f} s' + (f': {detail}' if detail else '')
            + ('' if accept else ': sample skipped'),
            values=[KeyValue(key=reason, value=str(self.rejected[reason]))])
        diag = DiagnosticArray(status=[status])
        set_stamp(diag.header.stamp, ns)
        self._pub_diag.publish(diag)
        self.published['/diagnostics'] += 1

    # -- integration ----------------------------------------------------------------------

    def _interval(self, ns: int) -> int:
        """Correction interval j of the sample stamped ns: (t_{j-1}, t_j] is j."""
        return int(-(-(ns - self.t0_ns) // self.period_ns))

    def _correction_for(self, ns: int, newest_ns: int) -> tuple[float, float, int] | None:
        """K, bias and roll corrections due before the sample stamped ns (None: wait).

        The results of the interval ending at t_n are due for the samples after t_n; once
        IMU stamps (``newest_ns``) pass t_n + ``correction_wait_s`` they are overdue, and
        the sample goes on with the last results known (a late K applies from the next
        sample on, never backwards).

        Returns:
            (K, bias rad/s, number of roll corrections to apply before it), or None.
        """
        if not self.params.use_correction:
            return 1.0, 0.0, 0
        due = self._interval(ns) - 1  # interval j's samples follow the (j-1)-th results
        if due <= 0:
            return 1.0, 0.0, 0
        known = min(len(self.corrections),
                    len(self.biases) if self.use_bias else due,
                    len(self.roll_corrections) if self.use_aiding else due)
        if known < due:
            if newest_ns < self.t0_ns + due * self.period_ns + self.wait_ns:
                return None
            self._overdue(due, ns)
            due = known
            if due == 0:
                return 1.0, 0.0, 0
        bias = float(self.biases[due - 1]) if self.use_bias else 0.0
        return float(self.corrections[due - 1]), bias, due if self.use_aiding else 0

    def _overdue(self, index: int, ns: int) -> None:
        """Say once per interval that its results are overdue and the lane goes on without."""
        self.rejected['correction_overdue'] += 1
        if index in self._overdue_said:
            return
        # the intervals come in order: only this one and the one before are asked again
        self._overdue_said = {i for i in self._overdue_said if i >= index - 1} | {index}
        k = self.corrections[-1] if self.corrections else 1.0
        msg = (f'K of interval {index} overdue at {ns * 1e-9:.3f} s (waited '
               f'{self.params.correction_wait_s} s of IMU stamps): going on with K = {k!r}')
        if index - 1 not in self._overdue_said:  # the log: the first of each overdue run
            self.get_logger().warning(msg)
        status = DiagnosticStatus(level=DiagnosticStatus.WARN,
                                  name=self.get_fully_qualified_name(), message=msg,
                                  values=[KeyValue(key='correction_overdue', value=str(index))])
        diag = DiagnosticArray(status=[status])
        set_stamp(diag.header.stamp, ns)
        self._pub_diag.publish(diag)
        self.published['/diagnostics'] += 1

    def _integrate_ready(self, *, final: bool = False) -> None:
        if self.strapdown is None or not self._stamps:
            return
        plan: list[tuple[float, float, int]] = []
        # at the end of the flight nothing more will come: everything is overdue
        newest = 2**62 if final else self._stamps[-1]
        for ns in self._stamps:
            kb = self._correction_for(ns, newest)
            if kb is None:
                break
            plan.append(kb)
        n = len(plan)
        if n == 0:
            return
        self._forget_results(self._stamps[n - 1])
        stamps, self._stamps = self._stamps[:n], self._stamps[n:]
        rates = np.asarray(self._rates[:n])
        del self._rates[:n]
        dts = np.asarray(self._dts[:n])[:, None]
        del self._dts[:n]
        # the kernel's own dt (gravity, position) is the current period
        self.strapdown.dt = self.timebase.period_ns * 1e-9
        scales = np.array([k for k, _, _ in plan])
        biases = np.array([b for _, b, _ in plan])
        start = 0
        while start < n:
            # a run of samples with the same roll corrections due before them
            due = plan[start][2]
            stop = start + 1
            while stop < n and plan[stop][2] == due:
                stop += 1
            while self._aids_applied < due:
                self.strapdown.aid_roll(self.roll_corrections[self._aids_applied])
                self._aids_applied += 1
            nav = self.strapdown.step(rates[start:stop, :3] * dts[start:stop],
                                      rates[start:stop, 3:] * dts[start:stop],
                                      roll_scale=scales[start:stop],
                                      roll_bias=biases[start:stop])
            vel_b = quat_rotate_inverse(nav.quat_nb, nav.vel_n)  # Odometry twist: body frame
            for i in range(start, stop):
                ns = stamps[i]
                if ns >= self._next_out_ns:
                    self._next_out_ns += self.out_period_ns * (
                        (ns - self._next_out_ns) // self.out_period_ns + 1)
                    # the twist is the rate this lane integrates: K·ω_x − bias on the roll
                    rate = rates[i, :3] * (scales[i], 1.0, 1.0) - (biases[i], 0.0, 0.0)
                    self._publish(ns, nav, i - start, vel_b[i - start], rate)
            start = stop

    def _forget_results(self, last_ns: int) -> None:
        """Forget the results that no sample after the one stamped ``last_ns`` can use.

        A later sample is in the same interval or a later one, and when its results are
        overdue it takes the last ones known by then, never fewer than are known now
        (:meth:`_correction_for`); the roll corrections up to those applied are done with.
        """
        known = len(self.corrections)
        if self.use_bias:
            known = min(known, len(self.biases))
        if self.use_aiding:
            known = min(known, len(self.roll_corrections))
        oldest = min(self._interval(last_ns) - 1, known) - 1
        self.corrections.forget(oldest)
        self.biases.forget(oldest)
        self.roll_corrections.forget(min(oldest, self._aids_applied))

    def _publish(self, ns: int, nav: Any, i: int, vel_b: np.ndarray, rate: np.ndarray) -> None:
        w, x, y, z = nav.quat_nb[i].tolist()
        self._pub_odom.publish(self._odom(ns, *nav.pos_n[i].tolist(), x, y, z, w,
                                          *vel_b.tolist(), *rate.tolist()))
        self._pub_roll.publish(self._roll(float(nav.roll[i])))
        self.published[self._topic_odom] += 1
        self.published[self._topic_roll] += 1

    def finish(self) -> None:
        """Integrate what is still buffered at the end of the flight."""
        self.watch.finished = True  # the inputs end here: silence is no longer news
        if self._waiting and self.timebase.refit_now():  # a flight shorter than a fit
            self._take_waiting()
        self._integrate_ready(final=True)


NODE_CLASS = SinsIntegrator


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros sins_integrator`."""
    return run_node(SinsIntegrator, args)


if __name__ == '__main__':
    raise SystemExit(main())
