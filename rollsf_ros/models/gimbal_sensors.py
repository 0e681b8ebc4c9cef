"""The gimbal's encoder and platform gyro sampled at their own instants.

The platform's physics is stepped on the IMU's sample grid (:mod:`rollsf_ros.models.
gimbal`); its two sensors sample on their own clocks (:mod:`rollsf_ros.models.timing`).
The encoder reads the true relative angle at its instant (interpolated linearly between
grid points, where the platform angle moves at the smooth body rate), through the same
quantisation and periodic error as on the grid. The platform gyro reports the average of
its measured rate over its own sample interval, from the cumulative measured angle at the
grid points; a sample is saturated if any grid interval it overlaps was. A gyro faster than
the grid would repeat a grid interval's average, so its rate is at most the IMU's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.encoder import EncoderConfig, encoder_reading
from rollsf_ros.models.timing import Schedule, StreamClock

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class SensorSamples:
    """Readings of one sensor taken over a batch, lost ones included.

    Attributes:
        stamp_ns: Stamp, ns.
        value: Reading (encoder angle rad, or platform rate rad/s).
        kept: Whether it reaches the recorder.
        saturated: Platform gyro saturated within the sample (False for the encoder).
        receive_ns: When it reaches the host, ns.
    """

    stamp_ns: IntArray
    value: FloatArray
    kept: NDArray[np.bool_]
    saturated: NDArray[np.bool_]
    receive_ns: IntArray


class GimbalSensors:
    """Streams the encoder's and platform gyro's samples as the gimbal's grid advances.

    Fed the gimbal's grid outputs in order (any batch sizes: the same samples), it returns
    the samples whose instants (encoder) or whose intervals (gyro) the grid now covers.

    Args:
        encoder: The encoder (quantisation, periodic error).
        phases: The drawn phases of the encoder error harmonics, rad.
        encoder_clock: The encoder's instants and stamps.
        gyro_clock: The platform gyro's instants and stamps (on the grid when its rate is 0:
            its reading is then the grid's own average, untouched).
        t0_ns: The first grid instant (t0), ns.
    """

    def __init__(self, encoder: EncoderConfig, phases: FloatArray, encoder_clock: StreamClock,
                 gyro_clock: StreamClock, t0_ns: int) -> None:
        self._encoder = encoder
        self._phases = phases
        self._enc_clock = encoder_clock
        self._gyro_clock = gyro_clock
        self._on_grid = gyro_clock.timing.rate_hz == 0.0
        self._t0 = int(t0_ns)
        # The last grid point: time from t0 (ns, float), relative angle, cumulative
        # measured platform angle, time spent saturated.
        self._last = (0.0, 0.0, 0.0, 0.0)
        self._gyro_prev = (0.0, 0.0, 0.0)  # the last gyro instant: t, angle, saturated time
        self._first = True

    def push(self, grid_ns: IntArray, alpha: FloatArray, rate: FloatArray,
             saturated: NDArray[np.bool_]) -> tuple[SensorSamples, SensorSamples]:
        """Advance over the next grid samples.

        Args:
            grid_ns: Their instants, ns (after every earlier one; t0 is not among them).
            alpha: True platform angle relative to the body at each, rad.
            rate: Measured platform rate, average over each grid interval, rad/s.
            saturated: Gyro saturated within each grid interval.

        Returns:
            The encoder's and the gyro's samples now covered (the t0 ones on the first
            call).
        """
        t_last, a_last, m_last, s_last = self._last
        grid = np.asarray(grid_ns, dtype=np.int64)
        t = np.concatenate(([t_last], (grid - self._t0).astype(np.float64)))
        a = np.concatenate(([a_last], alpha))
        dt_s = np.diff(t) * 1e-9
        # cumulative measured platform angle, and cumulative time spent saturated: both
        # piecewise linear between grid points, so any window's share is an interpolation;
        # summed left to right from the carried value, so any batches give the same sums
        m = np.cumsum(np.concatenate(([m_last], rate * dt_s)))
        s = np.cumsum(np.concatenate(([s_last], saturated * dt_s)))
        self._last = (float(t[-1]), float(a[-1]), float(m[-1]), float(s[-1]))
        full = np.concatenate(([self._t0], grid)) if self._first else grid
        self._first = False
        enc = self._enc_clock.take(full)
        gyro = self._gyro_clock.take(full)
        return (self._encoder_samples(enc, t, a),
                self._gyro_samples(gyro, t, m, s, rate, saturated))

    def _encoder_samples(self, sched: Schedule, t: FloatArray, a: FloatArray) -> SensorSamples:
        inst = (sched.true_ns - self._t0).astype(np.float64)
        angle, _, _ = encoder_reading(self._encoder, np.interp(inst, t, a), self._phases)
        return SensorSamples(stamp_ns=sched.stamp_ns, value=angle, kept=sched.kept,
                             saturated=np.zeros(inst.size, dtype=np.bool_),
                             receive_ns=sched.receive_ns)

    def _gyro_samples(self, sched: Schedule, t: FloatArray, m: FloatArray, s: FloatArray,
                      rate: FloatArray, saturated: NDArray[np.bool_]) -> SensorSamples:
        inst = (sched.true_ns - self._t0).astype(np.float64)
        value = np.zeros(inst.size)
        sat = np.zeros(inst.size, dtype=np.bool_)
        if self._on_grid:
            # sample j is grid point j (sample 0, at t0, is the empty interval: zero)
            pos = np.searchsorted(t, inst)
            rows = inst > 0.0
            value[rows] = rate[pos[rows] - 1]
            sat[rows] = saturated[pos[rows] - 1]
        else:
            cum, sat_time = np.interp(inst, t, m), np.interp(inst, t, s)
            t_prev, m_prev, s_prev = self._gyro_prev
            for n in range(inst.size):
                if inst[n] > 0.0:
                    value[n] = (cum[n] - m_prev) / ((inst[n] - t_prev) * 1e-9)
                    sat[n] = sat_time[n] > s_prev
                t_prev, m_prev, s_prev = float(inst[n]), float(cum[n]), float(sat_time[n])
            self._gyro_prev = (t_prev, m_prev, s_prev)
        return SensorSamples(stamp_ns=sched.stamp_ns, value=value, kept=sched.kept,
                             saturated=sat, receive_ns=sched.receive_ns)
