"""gimbal_simulator: the roll-isolated platform (gyrostabilizer), driven by the body's true motion.

Subscribes to `/truth/imu` (true body roll rate and specific force, from t0), steps the
platform on its grid, and publishes what the hardware would, each sensor at its own rate
and stamped by the gimbal board (latency, jitter, drift; lost samples not sent:
`models.timing`, `models.gimbal_sensors`): `/gimbal/joint_states` (JointState, joint
`platform_roll`, position = encoder angle at its instant, rad) and `/gimbal/imu` (Imu,
`angular_velocity.x` = the platform MEMS gyro's measured residual rate over its own sample
interval, rad/s); and at the output rate the plain mirrors `/gimbal/encoder_angle` and
`/gimbal/residual_rate` (Float64). The physics is `rollsf_ros.models.gimbal`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.bag.cdr import FieldReader, MessageTemplate
from rollsf_ros.flight.prelaunch import bias_calibration_values
from rollsf_ros.flight.simulators import make_gimbal, make_gimbal_sensors
from rollsf_ros.models.units import PPM
from rollsf_ros.node_params import GimbalSimulatorParams
from rollsf_ros.nodes.base import GraphNode, declare_parameters, run_node, say_status
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import GIMBAL_SIMULATOR

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rollsf_ros.models.gimbal import Gimbal
    from rollsf_ros.models.gimbal_sensors import GimbalSensors

JOINT = 'platform_roll'
PLATFORM_FRAME = 'gimbal_platform'
BATCH = 10
"""True samples stepped through the model at once."""


class GimbalSimulator(GraphNode):
    """Steps the gimbal model over the true IMU samples and publishes its sensor readings."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('gimbal_simulator', **kwargs)
        self.params = GimbalSimulatorParams.of(declare_parameters(self, GIMBAL_SIMULATOR))
        self.gimbal: Gimbal | None = None
        self.subscribed = ('/truth/imu',)
        self._t0_ns: int | None = None
        self._out_period_ns = round(1e9 / self.params.output_rate_hz)
        self._last_ns: int | None = None
        self._first: tuple[float, float] | None = None
        # Raw bytes in and out: only the fields used are read and written, no Python
        # message converted per sample.
        self._read_truth = FieldReader('sensor_msgs/msg/Imu', (
            'stamp', 'angular_velocity.x', 'linear_acceleration.y', 'linear_acceleration.z'))
        self.create_subscription(Imu, '/truth/imu', self._on_truth, qos.SENSOR_STREAM,
                                 raw=True)
        self._pub_joint = self.create_publisher(JointState, '/gimbal/joint_states',
                                                qos.SENSOR_STREAM)
        self._pub_imu = self.create_publisher(Imu, '/gimbal/imu', qos.SENSOR_STREAM)
        self._pub_encoder = self.create_publisher(Float64, '/gimbal/encoder_angle',
                                                  qos.SENSOR_STREAM)
        self._pub_residual = self.create_publisher(Float64, '/gimbal/residual_rate',
                                                   qos.SENSOR_STREAM)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', qos.RESULT)
        imu = Imu()
        imu.header.frame_id = PLATFORM_FRAME
        imu.orientation_covariance[0] = -1.0
        self._joint = MessageTemplate('sensor_msgs/msg/JointState', serialize_message(
            JointState(name=[JOINT], position=[0.0])), ('stamp', 'position'))
        self._imu = MessageTemplate('sensor_msgs/msg/Imu', serialize_message(imu),
                                    ('stamp', 'angular_velocity.x'))
        self._float = MessageTemplate('std_msgs/msg/Float64', serialize_message(Float64()),
                                      ('data',))
        self._pending: list[tuple[int, float, float]] = []
        self.sensors: GimbalSensors | None = None
        self._next_mirror_ns = [0, 0]
        self._pending_ticks = 0
        self.create_timer(0.05, self._flush_stale, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _on_truth(self, data: bytes) -> None:
        self.received['/truth/imu'] += 1
        ns, roll_rate, ay, az = self._read_truth(data)
        # numpy's hypot, as the offline chain (flight.offline.sensor_streams): math.hypot rounds
        # differently in the last bit, which a g-dependent friction carries into the gyro
        lateral = float(np.hypot(ay, az))
        if self._t0_ns is None:
            # The first true sample is t0; the second gives the sample interval, and the
            # loop is taken as settled on the t0 rate (see the model).
            self._t0_ns = self._last_ns = ns
            self._first = (roll_rate, lateral)
            self._next_mirror_ns = [ns, ns]
            return
        if ns <= self._last_ns:
            self.rejected['stamp_backwards'] += 1
            return
        if self.gimbal is None:
            rate0, lateral0 = self._first  # type: ignore[misc]  # set with _t0_ns
            try:
                self.gimbal = make_gimbal(self.params, (ns - self._t0_ns) * 1e-9, rate0,
                                          lateral0)
            except ValueError as err:
                raise ParameterError(f'gimbal_simulator: {err}') from err
            self.sensors = make_gimbal_sensors(self.params, self.gimbal, self._t0_ns)
            self._say_ground_calibration()
            self._say_bias_calibration()
        self._last_ns = ns
        self._pending.append((ns, roll_rate, lateral))
        # One model call per BATCH samples (≈2 µs a sample instead of ≈20 µs for one).
        if len(self._pending) >= BATCH:
            self._step()

    def _step(self) -> None:
        """Step the gimbal over the pending samples and publish its sensors' readings."""
        pending, self._pending = self._pending, []
        if not pending or self.gimbal is None or self.sensors is None:
            return
        n = len(pending)
        out = self.gimbal.step(np.fromiter((p[1] for p in pending), float, n),
                               np.fromiter((p[2] for p in pending), float, n))
        grid = np.fromiter((p[0] for p in pending), np.int64, n)
        enc, gyro = self.sensors.push(grid, out.relative_angle_true, out.residual_rate,
                                      out.saturated)
        # in stamp order across the two streams, as one board would send them
        for stream, ns, value in sorted(
                [(0, t, v) for t, v, k in zip(enc.stamp_ns.tolist(), enc.value.tolist(),
                                              enc.kept.tolist(), strict=True) if k]
                + [(1, t, v) for t, v, k in zip(gyro.stamp_ns.tolist(), gyro.value.tolist(),
                                                gyro.kept.tolist(), strict=True) if k],
                key=lambda e: (e[1], e[0])):
            self._publish(stream, ns, value)

    def _say_ground_calibration(self) -> None:
        """The board's pre-launch SF calibration, once on /diagnostics and in the log."""
        cal = self.gimbal.ground_calibration if self.gimbal is not None else None
        if cal is None:
            return
        seconds = self.params.ground_calibration_s
        msg = (f'platform gyro SF calibrated at rest before launch ({seconds:g} s, '
               f'{cal.periods} swing periods): s_g {cal.sf_error / PPM:.3f} ± '
               f'{cal.sigma / PPM:.3f} ppm (1σ); readings divided by 1 + s_g from launch on')
        values = {'ground_calibration_s': seconds, 'ground_sf_error': cal.sf_error,
                  'ground_sf_sigma': cal.sigma, 'ground_periods': cal.periods}
        say_status(self, self._pub_diag, self._t0_ns or 0, msg, values)

    def _say_bias_calibration(self) -> None:
        """The board's bias calibration at rest before launch, once on /diagnostics."""
        cal = self.gimbal.bias_calibration if self.gimbal is not None else None
        if cal is None:
            return
        values = bias_calibration_values(self.params, cal)
        msg = (f'platform gyro bias calibrated at rest before launch against the Earth rate '
               f'({values["launcher_earth_rate_dph"]:.3f} °/h along the axis, {cal.duration_s:g} '
               f's): b̂ {values["bias_calibration_dph"]:+.3f} ± '
               f'{values["bias_calibration_sigma_dph"]:.3f} °/h (1σ; stated '
               f'{values["bias_calibration_stated_dph"]:g} °/h); readings less b̂ from launch on')
        say_status(self, self._pub_diag, self._t0_ns or 0, msg, values)

    def _flush_stale(self) -> None:
        """Stand-alone, the stream may stop mid-batch: publish what waits (wall timer)."""
        if self._pending and self._pending_ticks > 0:
            self._step()
        self._pending_ticks = 1 if self._pending else 0

    def finish(self) -> None:
        """Publish the samples still pending at the end of the flight (the runner's flush)."""
        self._step()

    def _publish(self, stream: int, ns: int, value: float) -> None:
        """One reading: the encoder (stream 0) or the platform gyro (1), and its mirror."""
        if stream == 0:
            self._pub_joint.publish(self._joint(ns, value))
            self.published[self._pub_joint.topic_name] += 1
            mirror, topic = self._pub_encoder, '/gimbal/encoder_angle'
        else:
            self._pub_imu.publish(self._imu(ns, value))
            self.published[self._pub_imu.topic_name] += 1
            mirror, topic = self._pub_residual, '/gimbal/residual_rate'
        # the plain mirrors at the output rate: the first reading at or after each instant
        if ns >= self._next_mirror_ns[stream]:
            period = self._out_period_ns
            self._next_mirror_ns[stream] += period * ((ns - self._next_mirror_ns[stream])
                                                      // period + 1)
            mirror.publish(self._float(value))
            self.published[topic] += 1


NODE_CLASS = GimbalSimulator


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run rollsf_ros gimbal_simulator`."""
    return run_node(GimbalSimulator, args)


if __name__ == '__main__':
    raise SystemExit(main())
