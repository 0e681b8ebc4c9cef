"""The whole chain offline on arrays: what the graph computes, without ROS, bit for bit.

Truth → IMU → gimbal → sensor streams → aligner → estimator → strapdown, per lane
(:func:`simulate_offline`), from the models the nodes build (:mod:`.simulators`,
:mod:`.lane`, :mod:`.vehicle`, :mod:`.prelaunch`). The Monte Carlo runs it per seed.
Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.estimation.alignment import AlignedSamples, GsAligner
from rollsf_ros.estimation.board_clock import BoardClockMap, map_gimbal_stamps
from rollsf_ros.estimation.estimators import correction_schedule
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.estimation.imu_bridge import ImuBridge, IntervalAverage
from rollsf_ros.flight.lane import (
    aligner_key,
    feed_estimator,
    gravity_model,
    make_aligner,
    make_estimator,
    maps_gimbal_stamps,
    nav_state,
)
from rollsf_ros.flight.prelaunch import (
    aligned_initial_state,
    corrector_parameters,
    gimbal_parameters,
)
from rollsf_ros.flight.simulators import imu_schedule, make_gimbal, make_gimbal_sensors
from rollsf_ros.flight.vehicle import Vehicle, simulate_vehicle
from rollsf_ros.models.gimbal import GimbalOutput
from rollsf_ros.models.profiles import Truth
from rollsf_ros.models.strapdown import Navigation, NavState, Strapdown, integrate

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.estimation.estimators import IntervalEstimate
    from rollsf_ros.node_params import SfCorrectorParams, SinsIntegratorParams
    from rollsf_ros.run_config import RunConfig

__all__ = [
    'Lane',
    'OfflineRun',
    'SensorStreams',
    'align_streams',
    'integrate_lane',
    'lane_schedules',
    'maps_gimbal_stamps',
    'sensor_streams',
    'simulate_offline',
]


def lane_schedules(t: NDArray[np.float64], estimates: list[IntervalEstimate]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64], list[tuple[int, float]]]:
    """Per sample K and bias, and the roll aids (index of the first sample after, angle).

    The sins_integrator's rule: an interval's K and bias apply to the samples after its
    t_end up to the next interval's; its roll correction is applied after its t_end sample,
    i.e. before the first later sample.
    """
    k = correction_schedule(t, estimates)
    ends = np.array([e.t_end for e in estimates], dtype=np.float64)
    biases = np.concatenate(([0.0], [e.bias for e in estimates]))
    bias = biases[np.searchsorted(ends, t, side='left')]
    aided = [e for e in estimates if e.roll_correction != 0.0]
    after = np.searchsorted(t, [e.t_end for e in aided], side='right').tolist()
    return k, bias, [(i, e.roll_correction) for i, e in zip(after, aided, strict=True)
                     if i < len(t)]


def integrate_lane(initial: NavState, delta_theta: NDArray[np.float64],
                   delta_v: NDArray[np.float64], dt: float, sins: SinsIntegratorParams,
                   k: NDArray[np.float64], bias: NDArray[np.float64],
                   aids: list[tuple[int, float]]) -> Navigation:
    """A lane's strapdown over a whole record, with its K, bias and roll aids.

    One `Strapdown` stepped between the aids (what the sins_integrator node does), so an
    aided lane runs the node's code; without aids it is `integrate`.
    """
    gravity = gravity_model(sins)
    if not aids:
        return integrate(initial, delta_theta, delta_v, dt, gravity=gravity,
                         coning=sins.coning, sculling=sins.sculling, roll_scale=k,
                         roll_bias=bias)
    sd = Strapdown(initial, dt, gravity=gravity, coning=sins.coning,
                   sculling=sins.sculling)
    n1 = delta_theta.shape[0]
    first = sd.state
    t = first.t + np.arange(n1, dtype=np.float64) * dt
    nav = Navigation(t=t, quat_nb=np.empty((n1, 4)), vel_n=np.empty((n1, 3)),
                     pos_n=np.empty((n1, 3)), roll=np.empty(n1))
    nav.quat_nb[0], nav.vel_n[0], nav.pos_n[0] = first.quat_nb, first.vel_n, first.pos_n
    nav.roll[0] = first.roll_unwrapped
    # contiguous once, and each stretch written in place (600 stretches a minute aided)
    dth, dv = np.ascontiguousarray(delta_theta), np.ascontiguousarray(delta_v)
    scale = np.ascontiguousarray(k, dtype=np.float64)
    rate_bias = np.ascontiguousarray(bias, dtype=np.float64)
    start = 1
    for stop, angle in [*aids, (n1, 0.0)]:
        if stop > start:
            rows = Navigation(t=t[start:stop], quat_nb=nav.quat_nb[start:stop],
                              vel_n=nav.vel_n[start:stop], pos_n=nav.pos_n[start:stop],
                              roll=nav.roll[start:stop])
            sd.step_into(dth[start:stop], dv[start:stop], scale[start:stop],
                         rate_bias[start:stop], rows)
            start = stop
        if angle != 0.0:
            sd.aid_roll(angle)
    return nav


@dataclass(frozen=True)
class Lane:
    """One lane of an offline run.

    Attributes:
        name: Lane (method) name.
        estimates: Its intervals.
        correction: K per sample.
        navigation: Its strapdown solution.
        bias: Roll-gyro bias subtracted per sample (after K), rad/s.
        aids: Roll corrections applied: (index of the first sample after, angle rad).
        corrected: Whether it has a corrector (in the graph: a `/<lane>/sf/correction`
            topic, even one that never published).
    """

    name: str
    estimates: list[IntervalEstimate]
    correction: NDArray[np.float64]
    navigation: Navigation
    bias: NDArray[np.float64]
    aids: list[tuple[int, float]]
    corrected: bool


@dataclass(frozen=True)
class SensorStreams:
    """What reached the graph: each stream at its own stamps (lost samples left out).

    Attributes:
        imu_ns: /imu/data stamps, ns.
        imu: Its rates and specific forces, (n, 6).
        encoder_ns: /gimbal/joint_states stamps, ns (in the order sent).
        encoder: Encoder readings, rad.
        gyro_ns: /gimbal/imu stamps, ns (in the order sent).
        gyro: Platform gyro readings, rad/s.
        imu_receive_ns: When each /imu/data sample reached the host, ns.
        encoder_receive_ns: When each encoder reading did, ns.
        gyro_receive_ns: When each platform gyro reading did, ns.
    """

    imu_ns: NDArray[np.int64]
    imu: NDArray[np.float64]
    encoder_ns: NDArray[np.int64]
    encoder: NDArray[np.float64]
    gyro_ns: NDArray[np.int64]
    gyro: NDArray[np.float64]
    imu_receive_ns: NDArray[np.int64]
    encoder_receive_ns: NDArray[np.int64]
    gyro_receive_ns: NDArray[np.int64]

    def gimbal_clock_map(self) -> BoardClockMap:
        """The gimbal stamps' map onto the IMU's, from both boards' clocks at the host."""
        return map_gimbal_stamps(
            self.imu_ns, self.imu_receive_ns,
            np.concatenate((self.encoder_ns, self.gyro_ns)),
            np.concatenate((self.encoder_receive_ns, self.gyro_receive_ns)))


@dataclass(frozen=True)
class OfflineRun:
    """The whole chain run offline on arrays: what the graph computes, without ROS.

    Attributes:
        vehicle: Truth and IMU.
        gimbal: The gimbal on the IMU's grid (physics and grid-rate readings).
        streams: The sensor streams as the graph received them.
        lanes: Every lane.
    """

    vehicle: Vehicle
    gimbal: GimbalOutput
    streams: SensorStreams
    lanes: dict[str, Lane]


def sensor_streams(config: RunConfig, vehicle: Vehicle) -> tuple[GimbalOutput, SensorStreams]:
    """The gimbal over the flight and every sensor stream as the simulator nodes send it."""
    imu = config.imu_simulator
    gim = gimbal_parameters(config)
    truth = vehicle.truth
    grid = np.round(truth.t * 1e9).astype(np.int64)
    lateral = np.hypot(truth.specific_force_b[:, 1], truth.specific_force_b[:, 2])
    model = make_gimbal(gim, truth.dt, float(truth.omega_b[0, 0]), float(lateral[0]))
    first = model.initial_output()
    rest = model.step(truth.omega_b[1:, 0], lateral[1:])
    gimbal = first.then(rest)
    enc, gyro = make_gimbal_sensors(gim, model, int(grid[0])).push(
        grid[1:], rest.relative_angle_true, rest.residual_rate, rest.saturated)
    schedule = imu_schedule(imu, grid)
    kept = schedule.kept
    kept[0] = False  # no measurement at t0
    samples = vehicle.published
    return gimbal, SensorStreams(
        imu_ns=grid[kept], imu=samples[kept],
        encoder_ns=enc.stamp_ns[enc.kept], encoder=enc.value[enc.kept],
        gyro_ns=gyro.stamp_ns[gyro.kept], gyro=gyro.value[gyro.kept],
        imu_receive_ns=schedule.receive_ns[kept], encoder_receive_ns=enc.receive_ns[enc.kept],
        gyro_receive_ns=gyro.receive_ns[gyro.kept])


def align_streams(corrector: SfCorrectorParams, streams: SensorStreams) -> GsAligner:
    """The sf_corrector's aligner fed a whole flight (its ``pop(final=True)`` is the node's).

    With a `gimbal_clock` measured, the paper lanes' gimbal stamps are first mapped onto
    the IMU's time base through both boards' clocks against the host
    (:mod:`~rollsf_ros.estimation.board_clock`); a Kalman lane takes the clocks as
    measurements of its drift state instead (:func:`~rollsf_ros.flight.lane.feed_estimator`).
    """
    encoder_ns, gyro_ns = streams.encoder_ns, streams.gyro_ns
    if maps_gimbal_stamps(corrector):
        clock = streams.gimbal_clock_map()
        encoder_ns, gyro_ns = clock.apply(encoder_ns), clock.apply(gyro_ns)
    aligner = make_aligner(corrector)
    aligner.add_imu(streams.imu_ns, streams.imu[:, 0])
    aligner.add_encoders(encoder_ns, streams.encoder)
    aligner.add_gyros(gyro_ns, streams.gyro)
    return aligner


def simulate_offline(config: RunConfig) -> OfflineRun:
    """Truth → IMU → gimbal → sensor streams → estimator → strapdown, per lane, on arrays.

    Args:
        config: The run configuration (the same one `rollsf run` uses).

    Returns:
        Every lane's estimates, K schedule and navigation solution.
    """
    imu = config.imu_simulator
    vehicle = simulate_vehicle(imu)
    truth = vehicle.truth
    gimbal, streams = sensor_streams(config, vehicle)
    initial = aligned_initial_state(imu)
    # The node's inputs depend on a few of a lane's parameters only: computed once for
    # each setting of those (every lane of the default configuration shares them).
    lane_inputs: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    aligned: dict[tuple[float | str, ...], tuple[AlignedSamples, float]] = {}
    lanes: dict[str, Lane] = {}
    # what /imu/data carries is the simulator's to say, as in the graph (flight_nodes)
    stream = {'imu_sample_kind': imu.imu_sample_kind}
    for name in config.lanes:
        sins = config.integrator(name).with_values({**initial, **stream})
        kind = sins.imu_sample_kind
        if kind not in lane_inputs:
            lane_inputs[kind] = _lane_increments(streams, truth, sins)
        t_lane, increments = lane_inputs[kind]
        estimates: list[IntervalEstimate] = []
        if config.method(name) is not None:
            corrector = corrector_parameters(config, name).with_values(stream)
            # The node's estimator on the whole record (the node feeds it in batches: the
            # same estimates), on the streams aligned onto the IMU's stamps as in the node.
            key = aligner_key(corrector)
            if key not in aligned:
                aligner = align_streams(corrector, streams)
                aligned[key] = (aligner.pop(final=True), aligner.dt_ns * 1e-9)  # type: ignore[operator]
            samples, dt = aligned[key]
            estimator = make_estimator(corrector, dt)
            drifts = deque(streams.gimbal_clock_map().drift_measurements()
                           if corrector.gimbal_clock == 'measured'
                           and isinstance(estimator, KalmanRollEstimator) else ())
            estimates = feed_estimator(estimator, samples, int(samples.stamp_ns[0]), drifts)
        k, bias, aids = lane_schedules(t_lane, estimates)
        nav = integrate_lane(nav_state(sins), increments[:, :3], increments[:, 3:], truth.dt,
                             sins, k, bias, aids)
        lanes[name] = Lane(name=name, estimates=estimates, correction=k, navigation=nav,
                           bias=bias, aids=aids, corrected=config.method(name) is not None)
    return OfflineRun(vehicle=vehicle, gimbal=gimbal, streams=streams, lanes=lanes)


def _lane_increments(streams: SensorStreams, truth: Truth, sins: SinsIntegratorParams
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A lane integrator's sample times and increments, as the node forms them.

    Lost samples are bridged on the IMU's interval; instantaneous samples are averaged
    over their intervals. Returns (t from the flight start, s; increments (n+1, 6)).
    """
    t0_ns = round(sins.initial_time * 1e9)
    bridge = ImuBridge(math.inf)
    bridge.dt_ns = int(streams.imu_ns[0]) - t0_ns
    lane_imu = bridge.push(streams.imu_ns, streams.imu)
    lane_samples = lane_imu.samples
    if sins.imu_sample_kind == 'instantaneous':
        lane_samples = IntervalAverage().push(lane_samples)
    t_lane = (np.concatenate(([t0_ns], lane_imu.stamp_ns)) - t0_ns) * 1e-9 + truth.t[0]
    increments = np.vstack((np.zeros((1, 6)), lane_samples * truth.dt))
    return t_lane, increments
