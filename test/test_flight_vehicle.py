"""The flight generated as it is flown (`flight.vehicle.VehicleSimulation`): any windows give the
whole flight's truth, IMU noise and losses bit for bit, and the range check before the
flight says what the whole record's check says."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from rollsf_ros.flight.simulators import imu_clock, imu_schedule
from rollsf_ros.flight.vehicle import Vehicle, VehicleSimulation, simulate_vehicle
from rollsf_ros.models.imu import ImuMeasurement
from rollsf_ros.node_params import ImuSimulatorParams
from rollsf_ros.run_config import load_config

TRUTH_ROWS = ('t', 'quat_nb', 'omega_b', 'specific_force_b', 'vel_n', 'pos_n', 'roll',
              'delta_theta', 'delta_v', 'lateral_accel')
MEASURED = ('delta_theta', 'delta_v', 'gyro_saturated', 'accel_saturated')


def join_vehicle(parts: list[Vehicle]) -> Vehicle:
    """Consecutive windows of one flight as one."""
    truth = dataclasses.replace(parts[0].truth, **{
        name: np.concatenate([getattr(p.truth, name) for p in parts]) for name in TRUTH_ROWS})
    measured = ImuMeasurement(*(np.concatenate([getattr(p.measured, name) for p in parts])
                                for name in MEASURED))
    return Vehicle(truth=truth, measured=measured, imu=parts[0].imu)


def imu_params(*sets: str) -> ImuSimulatorParams:
    return load_config(None, ['imu_simulator.duration_s=2.5', *sets]).imu_simulator


def windows(imu: ImuSimulatorParams, sizes: list[int]) -> list[Any]:
    sim = VehicleSimulation(imu)
    parts, i = [], 0
    while not sim.finished:
        parts.append(sim.advance(sizes[i % len(sizes)]))
        i += 1
    return parts


@pytest.mark.parametrize('sets', [(), ('imu_simulator.imu_sample_kind=instantaneous',),
                                  ('imu_simulator.profile=spin_cone',)])
def test_any_windows_give_the_whole_flight_bit_for_bit(sets: tuple[str, ...]) -> None:
    imu = imu_params(*sets)
    sim = VehicleSimulation(imu)
    whole = sim.advance(sim.rows_total)  # one window over the flight
    for sizes in ([1, 2, 997], [1000], [7, 3001]):
        joined = join_vehicle(windows(imu, sizes))
        for field in TRUTH_ROWS:
            assert getattr(joined.truth, field).tobytes() == getattr(whole.truth, field).tobytes()
        for field in MEASURED:
            assert getattr(joined.measured, field).tobytes() == \
                getattr(whole.measured, field).tobytes()
        assert joined.velocity_body.tobytes() == whole.velocity_body.tobytes()
    assert simulate_vehicle(imu).published.tobytes() == whole.published.tobytes()


def test_the_imu_losses_in_windows_are_the_whole_flights() -> None:
    imu = imu_params('imu_simulator.drop_fraction=0.05', 'imu_simulator.burst_start_s=1.0',
                     'imu_simulator.burst_duration_s=0.1')
    grid = np.arange(2501, dtype=np.int64) * 1_000_000
    whole = imu_schedule(imu, grid).kept
    clock = imu_clock(imu)
    joined = np.concatenate([clock.take(grid[s:s + 333]).kept for s in range(0, grid.size, 333)])
    assert np.array_equal(joined, whole)
    assert 50 < np.count_nonzero(~whole) < 300  # 5 % of 2400 and the 100-sample burst


def test_the_range_check_before_the_flight_is_the_whole_records() -> None:
    imu = imu_params('imu_simulator.spin_rate_dps=9500.0')
    with pytest.raises(ValueError, match='cannot measure this flight') as whole:
        simulate_vehicle(imu)
    sim = VehicleSimulation(imu)
    with pytest.raises(ValueError, match='cannot measure this flight') as ahead:
        sim.check_range()
    assert str(ahead.value) == str(whole.value)
    assert sim.next_row == 0  # nothing generated yet
    VehicleSimulation(imu_params()).check_range()  # the default flight fits
