"""The vehicle's flight and its IMU, generated in windows as they are flown.

imu_simulator flies :class:`VehicleSimulation` a window of :data:`CHUNK_S` at a time; the
offline chain flies it in one window (:func:`simulate_vehicle`): the same numbers, bit for
bit. Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.flight.simulators import flight_profile, imu_config
from rollsf_ros.models import imu as imu_model
from rollsf_ros.models.profiles import Truth, TruthStream
from rollsf_ros.models.rotation import quat_conjugate, quat_rotate

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.models.imu import ImuMeasurement
    from rollsf_ros.node_params import ImuSimulatorParams

__all__ = [
    'CHUNK_S',
    'Vehicle',
    'VehicleSimulation',
    'mean_spin_rate',
    'simulate_vehicle',
]


@dataclass(frozen=True)
class Vehicle:
    """A simulated flight: truth and what the IMU measured.

    Attributes:
        truth: The truth at the IMU sample times.
        measured: The IMU's measured increments (for ``imu_sample_kind`` 'instantaneous',
            its readings at the stamps times dt).
        imu: The IMU model (drawn errors for reports).
    """

    truth: Truth
    measured: ImuMeasurement
    imu: imu_model.ImuModel

    @property
    def velocity_body(self) -> NDArray[np.float64]:
        """Truth velocity in the body frame (the Odometry twist), (N+1, 3)."""
        truth = self.truth
        out: NDArray[np.float64] = quat_rotate(quat_conjugate(truth.quat_nb), truth.vel_n)
        return out

    @property
    def published(self) -> NDArray[np.float64]:
        """What each /imu/data sample carries: rates and specific forces, (N+1, 6)."""
        m = self.measured
        out: NDArray[np.float64] = np.hstack((m.delta_theta, m.delta_v)) / self.truth.dt
        return out


CHUNK_S = 1.0
"""Flight seconds generated at a time (the simulators and the offline chain alike): the
truth, the IMU's noise and the losses are drawn window by window, each process carrying its
state across, so any windows give the numbers of one window over the flight, bit for bit."""


class VehicleSimulation:
    """The flight and its IMU, generated as they are flown: the next rows on each call.

    Args:
        imu: imu_simulator's parameters.

    Raises:
        ValueError: A parameter the models reject (named in the message).
    """

    def __init__(self, imu: ImuSimulatorParams) -> None:
        self.params = imu
        self.truth = TruthStream(flight_profile(imu))
        self.config = imu_config(imu)
        self.dt = self.truth.dt
        self.model = imu_model.ImuModel(self.config, np.random.default_rng(imu.seed),
                                        self.dt)
        self.rows_total = self.truth.rows_total
        self.chunk_rows = max(1, round(CHUNK_S / self.dt))
        self.next_row = 0

    @property
    def finished(self) -> bool:
        """Whether every row has been generated."""
        return self.next_row >= self.rows_total

    def check_range(self) -> None:
        """The IMU's ranges checked against the whole flight, before it is flown.

        One pass over the true increments, window by window: what
        :meth:`ImuConfig.check_truth` says of the whole record.

        Raises:
            ValueError: The IMU cannot measure this flight (the message says what to set).
        """
        most = np.zeros(6)
        for start in range(0, self.rows_total, self.chunk_rows):
            inc = self.truth.increments(start, min(start + self.chunk_rows, self.rows_total))
            np.maximum(most, np.max(np.abs(inc), axis=0), out=most)
        try:
            self.config.check_measurement_range(max_rate=most[:3] / self.dt,
                                                max_specific_force=most[3:] / self.dt)
        except ValueError as err:
            raise _cannot_measure(self.params, err) from err

    def check_truth(self, truth: Truth) -> None:
        """The IMU's ranges checked against a truth record of this flight.

        Raises:
            ValueError: The IMU cannot measure it (the message says what to set).
        """
        try:
            self.config.check_truth(truth.delta_theta, truth.delta_v, truth.dt)
        except ValueError as err:
            raise _cannot_measure(self.params, err) from err

    def advance(self, count: int | None = None) -> Vehicle:
        """The next ``count`` rows (default ``chunk_rows``; fewer at the end of the flight).

        Raises:
            ValueError: Every row has been generated.
        """
        if self.finished:
            msg = 'the flight is over: every row has been generated'
            raise ValueError(msg)
        start = self.next_row
        stop = min(start + (self.chunk_rows if count is None else count), self.rows_total)
        self.next_row = stop
        truth = self.truth.rows(start, stop)
        if self.params.imu_sample_kind == 'instantaneous':
            # the error model on the rate and specific force at each stamp (times dt)
            rate, force = truth.omega_b * truth.dt, truth.specific_force_b * truth.dt
            if start == 0:
                rate[0] = force[0] = 0.0
            measured = self.model.measure(rate, force)
        else:
            measured = self.model.measure(truth.delta_theta, truth.delta_v)
        return Vehicle(truth=truth, measured=measured, imu=self.model)


def simulate_vehicle(imu: ImuSimulatorParams) -> Vehicle:
    """Truth and IMU measurement of a whole flight, from imu_simulator's parameters.

    :class:`VehicleSimulation` in one window over the flight (the node flies it in
    windows of ``CHUNK_S``: the same numbers, bit for bit, test/test_flight_vehicle.py).

    Raises:
        ValueError: A parameter the models reject (named in the message), or an IMU range
            that cannot hold the flight.
    """
    sim = VehicleSimulation(imu)
    vehicle = sim.advance(sim.rows_total)
    sim.check_truth(vehicle.truth)
    return vehicle


def _cannot_measure(imu: ImuSimulatorParams, err: ValueError) -> ValueError:
    msg = (f'the {imu.imu_model} IMU cannot measure this flight (spin_rate_dps '
           f'{imu.spin_rate_dps}): {err}; lower spin_rate_dps or choose another imu_model')
    return ValueError(msg)


def mean_spin_rate(truth: Truth) -> float:
    """Mean roll rate of a flight, rad/s."""
    span = float(truth.t[-1] - truth.t[0])
    return float(np.sum(truth.delta_theta[:, 0]) / span) if span > 0 else math.nan
