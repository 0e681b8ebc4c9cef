"""Sample instants and stamps of a sensor on its own electronics.

The SINS IMU's stamps are the time base (no latency, no drift by definition). Any other
sensor samples at its own rate, and its samples reach the flight computer stamped with a
latency, a jitter and, for a sensor stamped by its own free-running clock, a clock drift;
some are lost. The truth stays on true time: a sample's reading is taken at its true
instant, its stamp is what the recorder sees.

Each message then reaches the host (the flight computer) over a link: its receive time is
its send time (the true instant, or the stamp's latency after it when that is later) plus
a transport latency ≥ 0, a fixed part and an exponential part, and a stall holds every
message sent within it to its end; the link delivers in order. The host's clock is the
IMU's today: a host clock of its own would multiply every receive time by its rate, which
moves the IMU's and the gimbal's rates against the host by the same amount and leaves their
difference, what the lanes use, as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.checks import check_range

IntArray = NDArray[np.int64]

LINK_GAP_NS = 5_000
"""Least time between two messages of one link at the host, ns: a message's transfer (a
run released after a stall arrives as a burst, not at one instant)."""


@dataclass(frozen=True, kw_only=True)
class StreamTiming:
    """The timing of one sensor stream relative to the SINS IMU's stamps.

    ``stamp = t0 + (t_true − t0)·(1 + clock_drift_ppm·1e-6) + latency_s + N(0, jitter_s²)``,
    rounded to the ns. A sample is lost with probability ``drop_fraction``, and every sample
    whose true instant falls in ``[burst_start_s, burst_start_s + burst_duration_s)`` from
    t0 is lost. It reaches the host at ``t_true + max(latency_s, 0) + transport_latency_s +
    Exp(transport_random_s)``, held to the end of a stall
    ``[stall_start_s, stall_start_s + stall_duration_s)`` it is sent in, and never before
    the stream's previous message has arrived plus :data:`LINK_GAP_NS` (one link, in
    order).

    Attributes:
        rate_hz: Sample rate, Hz (0: on the IMU's own sample instants).
        latency_s: Constant stamp latency, s.
        jitter_s: 1σ of the Gaussian stamp jitter, s (independent per sample).
        clock_drift_ppm: Drift of the stamping clock against the IMU's, ppm.
        drop_fraction: Probability that a sample is lost.
        burst_start_s: Start of a burst of lost samples, s from t0.
        burst_duration_s: Its length, s (0: no burst).
        transport_latency_s: Fixed part of the latency from the board to the host, s.
        transport_random_s: Mean of its exponential part, s (0: none).
        stall_start_s: Start of a stall of the link, s from t0.
        stall_duration_s: Its length, s (0: no stall).
    """

    rate_hz: float = 0.0
    latency_s: float = 0.0
    jitter_s: float = 0.0
    clock_drift_ppm: float = 0.0
    drop_fraction: float = 0.0
    burst_start_s: float = 0.0
    burst_duration_s: float = 0.0
    transport_latency_s: float = 0.0
    transport_random_s: float = 0.0
    stall_start_s: float = 0.0
    stall_duration_s: float = 0.0

    def __post_init__(self) -> None:
        check_range('rate_hz', self.rate_hz, 0.0)
        check_range('latency_s', self.latency_s, -1.0, 1.0)
        check_range('jitter_s', self.jitter_s, 0.0, 0.01)
        check_range('clock_drift_ppm', self.clock_drift_ppm, -1e4, 1e4)
        check_range('drop_fraction', self.drop_fraction, 0.0, 0.5)
        check_range('burst_start_s', self.burst_start_s, 0.0)
        check_range('burst_duration_s', self.burst_duration_s, 0.0)
        check_range('transport_latency_s', self.transport_latency_s, 0.0, 1.0)
        check_range('transport_random_s', self.transport_random_s, 0.0, 0.1)
        check_range('stall_start_s', self.stall_start_s, 0.0)
        check_range('stall_duration_s', self.stall_duration_s, 0.0, 1.0)


@dataclass(frozen=True)
class Schedule:
    """The samples of one stream over a flight.

    Attributes:
        true_ns: True instant of every sample taken, ns (sorted, the first at t0).
        stamp_ns: Its stamp, ns.
        kept: Whether it reached the recorder (False: lost).
        receive_ns: When it reached the host, ns (host clock; for a lost one, when it
            would have).
    """

    true_ns: IntArray
    stamp_ns: IntArray
    kept: NDArray[np.bool_]
    receive_ns: IntArray

    @property
    def lost(self) -> int:
        """Samples lost."""
        return int(self.kept.size - np.count_nonzero(self.kept))


class StreamClock:
    """The samples of one stream, generated as the flight advances.

    Fed the IMU's grid instants in order (batches of any size give the same samples: the
    jitter, the losses and the transport latency come from generators of their own, drawn
    per sample), it returns the samples whose true instants the grid now covers. Sample 0
    is at t0 (the first grid instant); the first two samples are never lost (they set the
    stream's sample interval for the estimators).

    Args:
        timing: The stream's timing.
        seed: The node's seed.
        stream: Which stream (0: IMU, 1: encoder, 2: platform gyro).
    """

    def __init__(self, timing: StreamTiming, seed: int, stream: int) -> None:
        self.timing = timing
        self._jitter = np.random.default_rng([int(seed), 0x7157, int(stream), 0])
        self._drop = np.random.default_rng([int(seed), 0x7157, int(stream), 1])
        self._transport = np.random.default_rng([int(seed), 0x7157, int(stream), 2])
        self._last_receive: int | None = None  # the link delivers in order
        self._t0: int | None = None
        self._next = 0  # number of the next sample

    def take(self, grid_ns: IntArray) -> Schedule:
        """The samples up to the last of these grid instants (after every earlier one)."""
        grid = np.asarray(grid_ns, dtype=np.int64)
        timing = self.timing
        if self._t0 is None:
            self._t0 = int(grid[0])
        t0 = self._t0
        if timing.rate_hz == 0.0:
            true_ns = grid if self._next == 0 else grid[grid > t0]
            true_ns = true_ns[true_ns >= t0]
        else:
            period = 1e9 / timing.rate_hz
            last = math.floor((int(grid[-1]) - t0) / period + 1e-9)
            idx = np.arange(self._next, last + 1, dtype=np.float64)
            true_ns = t0 + np.round(idx * period).astype(np.int64)
        n = true_ns.size
        first = self._next
        self._next += n
        jitter = self._jitter.standard_normal(n)
        drop = self._drop.random(n) < timing.drop_fraction
        rel = (true_ns - t0).astype(np.float64)
        stamp = true_ns + np.round(rel * (timing.clock_drift_ppm * 1e-6)
                                   + timing.latency_s * 1e9
                                   + jitter * (timing.jitter_s * 1e9)).astype(np.int64)
        if timing.burst_duration_s > 0.0:
            start = timing.burst_start_s * 1e9
            drop |= (rel >= start) & (rel < start + timing.burst_duration_s * 1e9)
        drop[:max(0, 2 - first)] = False
        return Schedule(true_ns=true_ns, stamp_ns=stamp, kept=~drop,
                        receive_ns=self._receive(true_ns, rel))

    def _receive(self, true_ns: IntArray, rel: NDArray[np.float64]) -> IntArray:
        """Each sample's receive time at the host: sent, carried, held by a stall, in order."""
        timing = self.timing
        late = (max(timing.latency_s, 0.0) + timing.transport_latency_s) * 1e9
        receive = true_ns + round(late)
        if timing.transport_random_s > 0.0:
            extra = self._transport.exponential(timing.transport_random_s * 1e9, true_ns.size)
            receive = receive + np.round(extra).astype(np.int64)
        if timing.stall_duration_s > 0.0 and self._t0 is not None:
            start = timing.stall_start_s * 1e9
            held = (rel >= start) & (rel < start + timing.stall_duration_s * 1e9)
            end = self._t0 + round(start + timing.stall_duration_s * 1e9)
            receive = np.where(held, np.maximum(receive, end), receive)
        if receive.size:
            # one link, in order, a message's transfer apart: r_i = max(a_i, r_(i−1) + gap),
            # i.e. r_i − gap·i is the running maximum of a_i − gap·i
            step = LINK_GAP_NS * np.arange(receive.size, dtype=np.int64)
            first = (self._last_receive + LINK_GAP_NS if self._last_receive is not None
                     else int(receive[0]))
            receive = np.maximum.accumulate(np.maximum(receive - step, first)) + step
            self._last_receive = int(receive[-1])
        return receive
