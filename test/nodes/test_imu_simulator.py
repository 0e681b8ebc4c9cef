"""imu_simulator alone: what it publishes (types, frames, units, stamps) and what it rejects."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rollsf_ros import qos
from rollsf_ros.flight.simulators import imu_schedule
from rollsf_ros.flight.vehicle import simulate_vehicle
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.node_params import ImuSimulatorParams
from rollsf_ros.nodes.base import stamp_ns
from rollsf_ros.nodes.imu_simulator import ImuSimulator
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import IMU_SIMULATOR

if TYPE_CHECKING:
    from conftest import Bench

RATE_HZ = 1000.0
OUTPUT_RATE_HZ = 100.0
DURATION_S = 0.05
N = round(DURATION_S * RATE_HZ)
DECIMATION = round(RATE_HZ / OUTPUT_RATE_HZ)
FLIGHT: dict[str, Any] = {
    'profile': 'level_cruise',
    'rate_hz': RATE_HZ,
    'duration_s': DURATION_S,
    'spin_rate_dps': 3600.0,
    'speed_mps': 250.0,
    'heading_deg': 30.0,
    'imu_model': 'siimu02',
    'roll_gyro_sf_error_ppm': 600.0,
    'seed': 7,
    'output_rate_hz': OUTPUT_RATE_HZ,
}
DEFAULT_FLIGHT = ImuSimulatorParams.of({s.name: s.default for s in IMU_SIMULATOR} | FLIGHT)
"""The flight of FLIGHT, the rest at their defaults: what the node flies."""


def vec(v: Any) -> list[float]:
    return [v.x, v.y, v.z]


def quat(q: Any) -> list[float]:
    return [q.w, q.x, q.y, q.z]


@pytest.fixture
def flight(bench: Bench) -> tuple[ImuSimulator, dict[str, list[Any]]]:
    """The simulator's whole short flight, every output collected."""
    sim: ImuSimulator = bench.add(ImuSimulator, **FLIGHT)
    sim.credit = lambda: 0  # hold the flight until discovery is complete
    got = {
        '/imu/data': bench.collect(Imu, '/imu/data', qos.SENSOR_STREAM),
        '/truth/imu': bench.collect(Imu, '/truth/imu', qos.SENSOR_STREAM),
        '/truth/odom': bench.collect(Odometry, '/truth/odom', qos.SENSOR_STREAM),
        '/truth/roll': bench.collect(Float64, '/truth/roll', qos.SENSOR_STREAM),
        # reliable and deep, as the recorder reads it: every tick is kept
        '/clock': bench.collect(Clock, '/clock', qos.SENSOR_STREAM),
    }
    bench.wait_matched()
    sim.credit = lambda: 1_000_000  # the runner's credit window, never the limit here
    assert bench.spin_until(lambda: sim.done.done())
    assert bench.spin_until(lambda: all(len(got[t]) == sim.published[t] for t in got))
    return sim, got


def test_counts_and_completion(flight: tuple[ImuSimulator, dict[str, list[Any]]]) -> None:
    sim, got = flight
    outputs = N // DECIMATION + 1  # t0 and every DECIMATION-th sample after it
    expected = {
        '/imu/data': N,
        '/truth/imu': N + 1,
        '/truth/odom': outputs,
        '/truth/roll': outputs,
        '/clock': outputs,
    }
    assert {t: len(m) for t, m in got.items()} == expected
    # and once, at t0, the alignment on the launcher (the default's leveling)
    assert dict(sim.published) == {**expected, '/diagnostics': 1}
    assert sim.finished
    assert sim.done.result() is True
    assert sim.sim_time == pytest.approx(DURATION_S, abs=1e-12)


def test_imu_data_is_the_measured_interval_average(
    flight: tuple[ImuSimulator, dict[str, list[Any]]],
) -> None:
    _, got = flight
    imu = got['/imu/data']
    # stamped at the end of each interval: k·dt for k = 1..N (none at t0)
    assert [stamp_ns(m.header.stamp) for m in imu] == [k * 1_000_000 for k in range(1, N + 1)]
    assert {m.header.frame_id for m in imu} == {'base_link'}
    assert {m.orientation_covariance[0] for m in imu} == {-1.0}  # REP-145: no orientation
    # the model's measurement for the same parameters and seed, bit for bit
    params = DEFAULT_FLIGHT
    vehicle = simulate_vehicle(params)
    dt = vehicle.truth.dt
    rate = np.array([vec(m.angular_velocity) for m in imu])
    force = np.array([vec(m.linear_acceleration) for m in imu])
    assert np.array_equal(rate, vehicle.measured.delta_theta[1:] / dt)
    assert np.array_equal(force, vehicle.measured.delta_v[1:] / dt)
    # Units: rad/s. The roll gyro reads (1 + 600 ppm)·3600 °/s = 3602.16 °/s. Per sample,
    # ARW 0.5 °/√h is σ = 0.26 °/s at 1 kHz: 1.5 °/s is 5σ plus the bias (150 °/h) and LSB
    # (2^-20 rad/ms = 0.05 °/s). The 50-sample mean has σ = 0.04 °/s: within 0.25 °/s it
    # tells the 600 ppm (2.16 °/s) from none.
    error = rate[:, 0] - (1.0 + 600.0 * PPM) * 3600.0 * DEG
    assert np.abs(error).max() < 1.5 * DEG
    assert abs(error.mean()) < 0.25 * DEG
    # m/s²: level flight, lift = weight, so |f| = g: VRW 0.05 m/s/√h is σ = 0.026 m/s² per
    # sample; 0.2 m/s² is 5σ plus the bias (2 mg 1σ per axis, 3σ) and SF (300 ppm).
    assert np.abs(np.linalg.norm(force, axis=1) - 9.81).max() < 0.2


def test_truth_imu_from_t0_with_true_orientation(
    flight: tuple[ImuSimulator, dict[str, list[Any]]],
) -> None:
    _, got = flight
    truth_msgs = got['/truth/imu']
    truth = simulate_vehicle(DEFAULT_FLIGHT).truth
    assert [stamp_ns(m.header.stamp) for m in truth_msgs] == [k * 1_000_000 for k in range(N + 1)]
    assert {m.header.frame_id for m in truth_msgs} == {'base_link'}
    assert np.array_equal([quat(m.orientation) for m in truth_msgs], truth.quat_nb)
    assert np.array_equal([vec(m.angular_velocity) for m in truth_msgs], truth.omega_b)
    assert np.array_equal([vec(m.linear_acceleration) for m in truth_msgs], truth.specific_force_b)
    # the true roll rate is the spin exactly (level cruise: no pitch or yaw rate)
    assert np.allclose([m.angular_velocity.x for m in truth_msgs], 3600.0 * DEG, rtol=1e-12)


def test_output_rate_topics(flight: tuple[ImuSimulator, dict[str, list[Any]]]) -> None:
    _, got = flight
    truth = simulate_vehicle(DEFAULT_FLIGHT).truth
    rows = np.arange(0, N + 1, DECIMATION)
    stamps = [int(k) * 1_000_000 for k in rows]
    odom = got['/truth/odom']
    assert [stamp_ns(m.header.stamp) for m in odom] == stamps
    assert {(m.header.frame_id, m.child_frame_id) for m in odom} == {('odom', 'base_link')}
    assert np.array_equal([vec(m.pose.pose.position) for m in odom], truth.pos_n[rows])
    assert np.array_equal([quat(m.pose.pose.orientation) for m in odom], truth.quat_nb[rows])
    assert np.array_equal([vec(m.twist.twist.angular) for m in odom], truth.omega_b[rows])
    # REP-105 twist in the body frame: the forward speed, whatever the roll and heading
    # (1e-9 m/s: a rotation of 250 m/s in double precision)
    twist = np.array([vec(m.twist.twist.linear) for m in odom])
    assert np.abs(twist - [250.0, 0.0, 0.0]).max() < 1e-9
    assert [m.data for m in got['/truth/roll']] == truth.roll[rows].tolist()
    assert [stamp_ns(m.clock) for m in got['/clock']] == stamps


def make(bench: Bench, **params: Any) -> ImuSimulator:
    node: ImuSimulator = bench.add(ImuSimulator, **{**FLIGHT, **params})
    return node


@pytest.mark.parametrize(
    ('params', 'text'),
    [
        (
            {'duration_s': math.nan},
            'imu_simulator.duration_s must be a finite number in [0.01, 7200] s, got nan',
        ),
        (
            {'duration_s': -1.0},
            'imu_simulator.duration_s must be in [0.01, 7200] s, got -1.0',
        ),
        (
            {'duration_s': 12},
            'imu_simulator.duration_s: expected a double, got the integer 12 (write 12.0)',
        ),
        (
            {'spin_rate_dps': 1e6},
            'imu_simulator.spin_rate_dps must be in [0, 20000] °/s, got 1000000.0',
        ),
        (
            {'profile': 'corkscrew'},
            "imu_simulator.profile = 'corkscrew' is not allowed; allowed: one of 'spin', "
            "'spin_decay', 'level_cruise', 'spin_cone', 'ballistic'",
        ),
        (
            {'seed': 1.5},
            'imu_simulator.seed: expected an integer, got 1.5; allowed: 0 … 2147483647',
        ),
        ({'imu_model': 3}, 'imu_simulator.imu_model: expected a string, got 3'),
    ],
)
def test_bad_parameters_are_rejected_by_name(
    bench: Bench, params: dict[str, Any], text: str
) -> None:
    with pytest.raises(ParameterError) as err:
        make(bench, **params)
    assert text in str(err.value)
    assert '\n' not in str(err.value)


def test_a_gyro_range_that_cannot_hold_the_spin_is_rejected(bench: Bench) -> None:
    # the SIIMU02 gyros read ±9000 °/s: a 12000 °/s spin would saturate the roll gyro
    with pytest.raises(ParameterError) as err:
        make(bench, profile='spin', spin_rate_dps=12000.0, imu_model='siimu02')
    text = str(err.value)
    assert text.startswith('imu_simulator')
    assert '9000' in text  # the range
    assert '12000' in text  # the spin it cannot hold
    assert '\n' not in text


def test_a_gyro_range_error_names_the_node_parameter(bench: Bench) -> None:
    with pytest.raises(ParameterError) as err:
        make(bench, profile='spin', spin_rate_dps=12000.0, imu_model='siimu02')
    assert 'spin_rate_dps' in str(err.value)


def test_flown_in_windows_it_publishes_the_whole_flights_samples(
    bench: Bench, monkeypatch: pytest.MonkeyPatch,
) -> None:
    # windows of 7 samples (the flight is generated as it is flown; 1 s windows in a run)
    monkeypatch.setattr('rollsf_ros.flight.vehicle.CHUNK_S', 0.007)
    params = ImuSimulatorParams.of({s.name: s.default for s in IMU_SIMULATOR} | FLIGHT
                                   | {'drop_fraction': 0.2})
    sim: ImuSimulator = bench.add(ImuSimulator, **FLIGHT, drop_fraction=0.2)
    assert sim.flight.chunk_rows == 7
    sim.credit = lambda: 0
    imu = bench.collect(Imu, '/imu/data', qos.SENSOR_STREAM)
    truth = bench.collect(Imu, '/truth/imu', qos.SENSOR_STREAM)
    bench.wait_matched()
    sim.credit = lambda: 1_000_000
    assert bench.spin_until(lambda: sim.done.done())
    assert bench.spin_until(lambda: len(imu) == sim.published['/imu/data']
                            and len(truth) == sim.published['/truth/imu'])
    assert len(sim._truth_fields) == len(sim._roll) == N + 1 - 7 * (N // 7)  # the last window
    monkeypatch.undo()
    vehicle = simulate_vehicle(params)
    grid = np.round(vehicle.truth.t * 1e9).astype(np.int64)
    kept = imu_schedule(params, grid).kept
    kept[0] = False
    assert 0 < np.count_nonzero(~kept[1:]) < N  # some samples lost, as asked
    assert [stamp_ns(m.header.stamp) for m in imu] == grid[kept].tolist()
    assert np.array_equal([vec(m.angular_velocity) for m in imu],
                          vehicle.measured.delta_theta[kept] / vehicle.truth.dt)
    assert np.array_equal([vec(m.angular_velocity) for m in truth], vehicle.truth.omega_b)
    assert np.array_equal([quat(m.orientation) for m in truth], vehicle.truth.quat_nb)
