"""The gimbal board's stamps on the IMU's time base, through both boards' clocks at the host.

Each board's clock is measured against the host's receive times
(:func:`~rollsf_ros.estimation.clock.measure_clock`); the gimbal's rate against the IMU's
follows from the two. The gimbal stamps are mapped onto the IMU's time base by a continuous
piecewise-linear function of the gimbal stamp whose slope is measured again at receive times
:data:`FIRST_UPDATE_S` · 2^k after the first message, then every :data:`MAX_UPDATE_S`: a
stamp is mapped with the slope in force when it arrived, so a later estimate never moves a
stamp already mapped (the aligner has used it) and the map has no steps. Only the rate is
taken: the offset of the envelope is each link's least latency less the board's offset,
and the two links' least latencies are unknown; a constant offset is the time-offset
calibration's (and the Kalman lanes' offset state).
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.estimation.clock import ClockFit, measure_clock

__all__ = ['FIRST_UPDATE_S', 'MAX_UPDATE_S', 'BoardClockMap', 'BoardClocks', 'ClockUpdate',
           'map_gimbal_stamps']

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

FIRST_UPDATE_S = 1.05
"""Receive time after the first message of the first measurement, s (just past the
:data:`~rollsf_ros.estimation.clock.MIN_SPAN_S` of pairs a rate needs)."""
MAX_UPDATE_S = 32.0
"""Longest time between two measurements, s (their spacing doubles up to it: each uses
every pair so far, so the cost over a flight stays linear)."""


@dataclass(frozen=True)
class ClockUpdate:
    """One measurement of the gimbal's clock against the IMU's.

    Attributes:
        receive_ns: Receive time it was made at (from every pair received by then), ns.
        from_stamp_ns: Gimbal stamp from which its slope maps (the latest stamp received by
            then), ns.
        imu: The IMU stream's clock against the host.
        gimbal: The gimbal streams' clock against the host.
        rate_ppm: The gimbal's rate against the IMU's, ppm (d gimbal stamp / d IMU stamp
            − 1).
        rate_sigma_ppm: Its 1σ.
    """

    receive_ns: int
    from_stamp_ns: int
    imu: ClockFit
    gimbal: ClockFit
    rate_ppm: float
    rate_sigma_ppm: float


@dataclass(frozen=True)
class BoardClockMap:
    """The map of gimbal stamps onto the IMU's time base, as its measurements made it.

    Attributes:
        updates: Its measurements, in order (empty: no pairs enough, stamps unmoved).
    """

    updates: tuple[ClockUpdate, ...]

    @cached_property
    def _pieces(self) -> tuple[IntArray, FloatArray, FloatArray]:
        """Each piece's first gimbal stamp, its slope − 1, and the correction at its start."""
        starts = np.array([u.from_stamp_ns for u in self.updates], dtype=np.int64)
        # d IMU / d gimbal − 1 on each piece
        slopes = np.array([(1.0 / (1.0 + u.rate_ppm * 1e-6)) - 1.0 for u in self.updates])
        widths = np.diff(starts).astype(np.float64)
        at_start = np.concatenate(([0.0], np.cumsum(slopes[:-1] * widths)))
        return starts, slopes, at_start

    def apply(self, stamp_ns: ArrayLike) -> IntArray:
        """Gimbal stamps on the IMU's time base, ns (rounded to the ns).

        A stamp is mapped by the last piece that starts before it: the one in force when it
        arrived (a piece starts at the latest stamp received before its measurement).
        """
        stamp = np.asarray(stamp_ns, dtype=np.int64)
        if not self.updates:
            return stamp.copy()
        starts, slopes, at_start = self._pieces
        piece = np.searchsorted(starts, stamp, side='left') - 1
        inside = piece >= 0
        correction = np.zeros(stamp.size)
        p = piece[inside]
        correction[inside] = at_start[p] + slopes[p] * (stamp[inside] - starts[p])
        return stamp + np.round(correction).astype(np.int64)

    def apply_one(self, stamp_ns: int) -> int:
        """One gimbal stamp on the IMU's time base, ns (:meth:`apply`'s)."""
        return int(self.apply([stamp_ns])[0]) if self.updates else stamp_ns

    def drift_measurements(self) -> list[tuple[int, float, float]]:
        """The measurements as independent ones of the drift: (receive time ns, drift, var).

        Each measurement uses every pair before it, so the k-th says nothing new but what
        its information adds to the (k−1)-th's: for nested least-squares estimates
        (information I_k = 1/σ_k², value z_k) the increment I_k − I_{k−1} with value
        (I_k·z_k − I_{k−1}·z_{k−1}) / (I_k − I_{k−1}), summed, gives back (z_k, σ_k). A
        measurement that adds no information is left out.
        """
        out: list[tuple[int, float, float]] = []
        info_before, value_before = 0.0, 0.0
        for u in self.updates:
            info = 1.0 / (u.rate_sigma_ppm * 1e-6) ** 2 if u.rate_sigma_ppm > 0.0 else 0.0
            value = u.rate_ppm * 1e-6
            added = info - info_before
            if not math.isfinite(info) or added <= 0.0:
                continue
            out.append((u.receive_ns, (info * value - info_before * value_before) / added,
                        1.0 / added))
            info_before, value_before = info, value
        return out


class BoardClocks:
    """Both boards' clocks at the host, measured as their messages arrive.

    Fed every message in the order the host received it (:meth:`arrive` with its receive
    time, then :meth:`add_imu` or :meth:`add_gimbal`), it measures at receive times
    :data:`FIRST_UPDATE_S` · 2^k after the first message, then every :data:`MAX_UPDATE_S`,
    from every pair received by then. A measurement is made once a later message arrives,
    so the pairs it uses are exactly those received up to its instant: fed a whole flight
    at once (:func:`map_gimbal_stamps`), it makes the same ones.
    """

    def __init__(self) -> None:
        self._imu_stamp: array[int] = array('q')
        self._imu_receive: array[int] = array('q')
        self._gim_stamp: array[int] = array('q')
        self._gim_receive: array[int] = array('q')
        self._first_ns: int | None = None
        self._next_s = FIRST_UPDATE_S
        self.updates: list[ClockUpdate] = []

    @property
    def map(self) -> BoardClockMap:
        """The gimbal stamps' map as the measurements so far make it."""
        return BoardClockMap(tuple(self.updates))

    def arrive(self, receive_ns: int) -> list[ClockUpdate]:
        """A message arrives at ``receive_ns``: the measurements due before it, made now."""
        if self._first_ns is None:
            self._first_ns = int(receive_ns)
        made: list[ClockUpdate] = []
        while (at := self._due_ns()) < receive_ns:
            update = self._measure(at, np.asarray(self._imu_stamp, dtype=np.int64),
                                   np.asarray(self._imu_receive, dtype=np.int64),
                                   np.asarray(self._gim_stamp, dtype=np.int64),
                                   np.asarray(self._gim_receive, dtype=np.int64))
            made += [update] if update is not None else []
        return made

    def add_imu(self, stamp_ns: int, receive_ns: int) -> None:
        """An /imu/data message (after :meth:`arrive`)."""
        self._imu_stamp.append(stamp_ns)
        self._imu_receive.append(receive_ns)

    def add_gimbal(self, stamp_ns: int, receive_ns: int) -> None:
        """A gimbal board's message, encoder or platform gyro (after :meth:`arrive`)."""
        self._gim_stamp.append(stamp_ns)
        self._gim_receive.append(receive_ns)

    def _due_ns(self) -> int:
        """Receive time of the next measurement, ns."""
        assert self._first_ns is not None
        return self._first_ns + round(self._next_s * 1e9)

    def _measure(self, at: int, imu_stamp: IntArray, imu_receive: IntArray,
                 gim_stamp: IntArray, gim_receive: IntArray) -> ClockUpdate | None:
        """The measurement at receive time ``at`` from the pairs received by then."""
        self._next_s = (2.0 * self._next_s if self._next_s < MAX_UPDATE_S
                        else self._next_s + MAX_UPDATE_S)
        if not imu_stamp.size or not gim_stamp.size:
            return None
        imu = measure_clock(imu_stamp, imu_receive).fit
        gim = measure_clock(gim_stamp, gim_receive).fit
        latest = int(gim_stamp.max())
        if imu is None or gim is None or (self.updates
                                          and latest <= self.updates[-1].from_stamp_ns):
            return None  # too few pairs; or no gimbal message since the last measurement
        # d gimbal / d IMU = (1 + r_g) / (1 + r_i)
        rate = ((1.0 + gim.rate_ppm * 1e-6) / (1.0 + imu.rate_ppm * 1e-6) - 1.0) * 1e6
        update = ClockUpdate(receive_ns=at, from_stamp_ns=latest, imu=imu, gimbal=gim,
                             rate_ppm=rate,
                             rate_sigma_ppm=math.hypot(imu.rate_sigma_ppm, gim.rate_sigma_ppm))
        self.updates.append(update)
        return update

    def add_record(self, imu_stamp: IntArray, imu_receive: IntArray, gim_stamp: IntArray,
                   gim_receive: IntArray) -> None:
        """A whole record at once, each stream in receive order, into an empty instance.

        The same measurements as its messages fed one by one, without the per-message
        calls: each is made from the pairs received up to its instant.
        """
        if self._first_ns is not None or (not imu_receive.size and not gim_receive.size):
            return
        self._first_ns = min(int(r[0]) for r in (imu_receive, gim_receive) if r.size)
        last = max(int(r[-1]) for r in (imu_receive, gim_receive) if r.size)
        while (at := self._due_ns()) < last:
            ni = int(np.searchsorted(imu_receive, at, side='right'))
            ng = int(np.searchsorted(gim_receive, at, side='right'))
            self._measure(at, imu_stamp[:ni], imu_receive[:ni], gim_stamp[:ng],
                          gim_receive[:ng])


def map_gimbal_stamps(imu_stamp_ns: ArrayLike, imu_receive_ns: ArrayLike,
                      gimbal_stamp_ns: ArrayLike, gimbal_receive_ns: ArrayLike
                      ) -> BoardClockMap:
    """Both boards' clocks measured over a whole record, as :class:`BoardClocks` online.

    Args:
        imu_stamp_ns: /imu/data stamps, ns.
        imu_receive_ns: Their receive times at the host, ns.
        gimbal_stamp_ns: The gimbal board's stamps (encoder and platform gyro), ns.
        gimbal_receive_ns: Their receive times, ns.

    Returns:
        The map, with each measurement that had pairs enough on both boards.
    """
    streams = []
    for stamp, receive in ((imu_stamp_ns, imu_receive_ns), (gimbal_stamp_ns, gimbal_receive_ns)):
        r = np.asarray(receive, dtype=np.int64)
        order = np.argsort(r, kind='stable')
        streams += [np.asarray(stamp, dtype=np.int64)[order], r[order]]
    clocks = BoardClocks()
    clocks.add_record(*streams)
    return clocks.map
