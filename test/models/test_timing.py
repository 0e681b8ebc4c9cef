"""Sensor streams on their own clocks: sample instants, stamps, losses; the gimbal's sensors
sampled at those instants."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.models.encoder import EncoderConfig, encoder_reading
from rollsf_ros.models.gimbal_sensors import GimbalSensors
from rollsf_ros.models.timing import LINK_GAP_NS, StreamClock, StreamTiming

GRID = np.arange(0, 20_001, dtype=np.int64) * 1_000_000  # 20 s at 1 kHz


def take(timing: StreamTiming, chunk: int = 10_000, seed: int = 3
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """True instants, stamps and kept flags of a stream over GRID, fed in chunks."""
    clock = StreamClock(timing, seed, 1)
    parts = [clock.take(GRID[s:s + chunk]) for s in range(0, GRID.size, chunk)]
    return tuple(np.concatenate([getattr(p, k) for p in parts])  # type: ignore[return-value]
                 for k in ('true_ns', 'stamp_ns', 'kept'))


def test_on_the_imu_samples_nothing_changes() -> None:
    true, stamp, kept = take(StreamTiming())
    assert np.array_equal(true, GRID)
    assert np.array_equal(stamp, GRID)
    assert kept.all()


def test_latency_jitter_drift_and_losses_are_what_was_asked() -> None:
    timing = StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6,
                          clock_drift_ppm=20.0, drop_fraction=0.01, burst_start_s=5.0,
                          burst_duration_s=0.05)
    true, stamp, kept = take(timing)
    assert true.size == 40_001
    assert np.array_equal(np.diff(true), np.full(40_000, 500_000))
    late = (stamp - true) * 1e-9 - (true - true[0]) * 1e-9 * 20e-6
    assert np.mean(late) == pytest.approx(310e-6, abs=0.5e-6)  # 4σ/√n of the jitter
    assert np.std(late) == pytest.approx(20e-6, rel=0.03)
    burst = (true >= 5_000_000_000) & (true < 5_050_000_000)
    assert not kept[burst].any()
    assert burst.sum() == 100
    rest = ~burst
    lost = np.count_nonzero(~kept[rest]) / rest.sum()
    assert lost == pytest.approx(0.01, abs=4 * np.sqrt(0.01 * 0.99 / rest.sum()))
    assert kept[:2].all()  # the first two set the stream's sample interval


def test_batches_of_any_size_give_the_same_stream() -> None:
    timing = StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6,
                          drop_fraction=0.01)
    a = take(timing, chunk=20_001)
    b = take(timing, chunk=7)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def test_the_gimbal_sensors_read_at_their_own_instants() -> None:
    encoder = EncoderConfig(encoder_cpr=2500, encoder_error_arcmin=20.0)
    phases = np.linspace(0.3, 1.1, len(encoder.encoder_error_harmonics))
    grid = GRID[:2001]
    t = (grid - grid[0]) * 1e-9
    alpha = -3600.0 * np.pi / 180.0 * t  # the platform still, the body spinning
    rate = 0.01 * np.sin(2 * np.pi * t)  # measured platform rate, grid averages
    sat = np.zeros(t.size, dtype=bool)
    sat[1000] = True

    def run(enc_hz: float, gyro_hz: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sensors = GimbalSensors(encoder, phases, StreamClock(StreamTiming(rate_hz=enc_hz), 1, 1),
                                StreamClock(StreamTiming(rate_hz=gyro_hz), 1, 2), int(grid[0]))
        out = [sensors.push(grid[s:s + 10], alpha[s:s + 10], rate[s:s + 10], sat[s:s + 10])
               for s in range(1, grid.size, 10)]
        enc = np.concatenate([o[0].value for o in out])
        gyro = np.concatenate([o[1].value for o in out])
        gsat = np.concatenate([o[1].saturated for o in out])
        return enc, gyro, gsat

    # on the grid: exactly the grid's readings
    enc, gyro, gsat = run(0.0, 0.0)
    assert np.array_equal(enc, encoder_reading(encoder, alpha, phases)[0])
    assert np.array_equal(gyro[1:], rate[1:])
    assert np.array_equal(gsat[1:], sat[1:])
    # encoder at 2 kHz: the reading of the angle at its instant (linear between grid points)
    enc2, gyro2, gsat2 = run(2000.0, 500.0)
    t2 = np.arange(enc2.size) * 0.5e-3
    assert np.array_equal(enc2, encoder_reading(encoder, np.interp(t2, t, alpha), phases)[0])
    # gyro at 500 Hz: the mean of the two grid averages of its 2 ms
    assert gyro2[1:] == pytest.approx(0.5 * (rate[1::2] + rate[2::2])[: gyro2.size - 1],
                                      abs=1e-15)
    assert np.flatnonzero(gsat2).tolist() == [500]  # the one that holds grid interval 1000


def test_the_gimbal_sensors_in_batches_of_any_size_give_the_same_readings() -> None:
    # the gimbal node steps 10 samples at a time, the offline chain the whole flight: the
    # platform gyro's cumulative angle is summed left to right either way
    encoder = EncoderConfig(encoder_cpr=2500, encoder_error_arcmin=20.0)
    phases = np.linspace(0.3, 1.1, len(encoder.encoder_error_harmonics))
    grid = GRID[:3001]
    t = (grid - grid[0]) * 1e-9
    alpha = -3600.0 * np.pi / 180.0 * t
    rate = 0.01 * np.sin(2 * np.pi * t) + 1e-3 * np.cos(37.0 * t)
    sat = np.zeros(t.size, dtype=bool)
    sat[1000:1003] = True

    def run(batch: int) -> list[np.ndarray]:
        timing = StreamTiming(rate_hz=1900.0, latency_s=300e-6, jitter_s=20e-6,
                              drop_fraction=0.01)
        sensors = GimbalSensors(encoder, phases, StreamClock(timing, 4, 1),
                                StreamClock(StreamTiming(rate_hz=733.0, jitter_s=1e-5), 4, 2),
                                int(grid[0]))
        out = [sensors.push(grid[s:s + batch], alpha[s:s + batch], rate[s:s + batch],
                            sat[s:s + batch]) for s in range(1, grid.size, batch)]
        return [np.concatenate([getattr(o[i], k) for o in out])
                for i in (0, 1) for k in ('stamp_ns', 'value', 'kept', 'saturated')]

    whole = run(grid.size)
    for batch in (1, 7, 10, 1000):
        for a, b in zip(run(batch), whole, strict=True):
            assert a.tobytes() == b.tobytes(), batch


LINK = StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6, clock_drift_ppm=20.0,
                    transport_latency_s=400e-6, transport_random_s=200e-6,
                    stall_start_s=4.0, stall_duration_s=0.03)


def receive(timing: StreamTiming, chunk: int = 10_000) -> tuple[np.ndarray, np.ndarray]:
    """True instants and receive times of a stream over GRID, fed in chunks."""
    clock = StreamClock(timing, 3, 1)
    parts = [clock.take(GRID[s:s + chunk]) for s in range(0, GRID.size, chunk)]
    return (np.concatenate([p.true_ns for p in parts]),
            np.concatenate([p.receive_ns for p in parts]))


def test_without_a_link_a_message_arrives_when_it_is_sent() -> None:
    true, got = receive(StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6))
    assert np.array_equal(got, true + 310_000)  # sent once stamped, 310 µs after the sample
    true, got = receive(StreamTiming())
    assert np.array_equal(got, true)


def test_the_link_delays_in_order_never_early_and_holds_a_stall() -> None:
    true, got = receive(LINK)
    sent = true + 310_000
    assert (got >= sent + 400_000).all()  # the fixed part, never before it was sent
    assert (np.diff(got) >= LINK_GAP_NS).all()  # one link, in order, a transfer apart
    burst = np.flatnonzero(np.diff(got) == LINK_GAP_NS)
    assert burst.size > 0  # the stall's run arrives as a burst
    rel = true - true[0]
    stall = (rel >= 4_000_000_000) & (rel < 4_030_000_000)
    assert (got[stall] >= true[0] + 4_030_000_000).all()
    free = ~stall & (rel > 4_100_000_000)  # past the stall's queue
    extra = (got[free] - sent[free] - 400_000) * 1e-9
    # exponential of mean 200 µs: in-order delivery raises the ≈4 % drawn more than a
    # period (500 µs) below their predecessor's, by ≈0.5·e^−2.5·200 µs on the mean
    assert np.mean(extra) == pytest.approx(200e-6 * (1 + 0.5 * np.exp(-2.5)), rel=0.03)


def test_the_link_in_batches_of_any_size_gives_the_same_receive_times() -> None:
    a, b = receive(LINK, chunk=20_001), receive(LINK, chunk=7)
    assert np.array_equal(a[1], b[1])
    # its own generator: the stamps and losses are those of the same stream without a link
    plain = take(StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6,
                              clock_drift_ppm=20.0))
    linked = take(LINK)
    for x, y in zip(plain, linked, strict=True):
        assert np.array_equal(x, y)
