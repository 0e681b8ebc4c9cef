"""The gimbal stamps mapped onto the IMU's time base through both boards' clocks at the host."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.estimation.board_clock import BoardClocks, map_gimbal_stamps
from rollsf_ros.models.timing import StreamClock, StreamTiming

GRID = np.arange(0, 30_001, dtype=np.int64) * 1_000_000  # 30 s at 1 kHz
IMU_LINK = StreamTiming(transport_latency_s=200e-6, transport_random_s=100e-6)


def gimbal_link(drift_ppm: float) -> StreamTiming:
    return StreamTiming(rate_hz=2000.0, latency_s=310e-6, jitter_s=20e-6,
                        clock_drift_ppm=drift_ppm, transport_latency_s=400e-6,
                        transport_random_s=200e-6, stall_start_s=12.0, stall_duration_s=0.03)


def streams(drift_ppm: float, seed: int) -> tuple[np.ndarray, ...]:
    imu = StreamClock(IMU_LINK, seed, 0).take(GRID)
    gim = StreamClock(gimbal_link(drift_ppm), seed, 1).take(GRID)
    return imu.stamp_ns, imu.receive_ns, gim.true_ns, gim.stamp_ns, gim.receive_ns


def test_a_free_running_gimbal_clock_is_measured_within_its_sigma() -> None:
    for drift, seed in ((-50.0, 1), (20.0, 2), (35.0, 3)):
        clock = map_gimbal_stamps(*streams(drift, seed)[:2], *streams(drift, seed)[3:])
        last = clock.updates[-1]
        assert abs(last.rate_ppm - drift) < 3.0 * last.rate_sigma_ppm, (drift, last)
        assert last.rate_sigma_ppm < 1.0
        # the measurements made as the flight goes: 1.05·2^k s after the first message
        assert [u.receive_ns * 1e-9 for u in clock.updates] == pytest.approx(
            [1.05, 2.1, 4.2, 8.4, 16.8], abs=1e-3)


def test_the_mapped_stamps_have_no_step_and_lose_the_drift() -> None:
    imu_stamp, imu_receive, true, stamp, receive = streams(-50.0, 4)
    clock = map_gimbal_stamps(imu_stamp, imu_receive, stamp, receive)
    mapped = clock.apply(stamp)
    # what is left against the true instants after the first measurement: a constant (the
    # latency and the first second's drift) and the later estimates' errors times the time
    late = (mapped - true).astype(np.float64)
    after = true > true[0] + 2_100_000_000
    left = late[after] - late[after][0]
    slope = np.polyfit((true[after] - true[0]) * 1e-9, left * 1e-9, 1)[0]
    raw = np.polyfit((true[after] - true[0]) * 1e-9, (stamp - true)[after] * 1e-9, 1)[0]
    assert abs(raw * 1e6 + 50.0) < 0.1  # the stamps themselves run 50 ppm slow
    assert abs(slope) * 1e6 < 1.0  # the mapped ones within 1 ppm of the IMU's clock
    # continuity at each new slope: the step across it is the stamps' own step (±jitter)
    steps = np.diff(mapped) - np.diff(stamp)
    assert np.abs(steps).max() < 100  # ns: at most 50 ppm of a 500 µs step, rounded


def test_without_pairs_enough_the_stamps_are_left_as_they_are() -> None:
    imu_stamp, imu_receive, _, stamp, receive = streams(20.0, 5)
    short = stamp < 500_000_000  # half a second: no rate can be measured
    clock = map_gimbal_stamps(imu_stamp[:400], imu_receive[:400], stamp[short], receive[short])
    assert clock.updates == ()
    assert np.array_equal(clock.apply(stamp[short]), stamp[short])


def test_the_drift_measurements_add_up_to_the_last_one() -> None:
    imu_stamp, imu_receive, _, stamp, receive = streams(35.0, 6)
    clock = map_gimbal_stamps(imu_stamp, imu_receive, stamp, receive)
    parts = clock.drift_measurements()
    assert len(parts) == len(clock.updates)
    info = sum(1.0 / var for _, _, var in parts)
    value = sum(z / var for _, z, var in parts) / info
    last = clock.updates[-1]
    assert info == np.float64(1.0 / (last.rate_sigma_ppm * 1e-6) ** 2).item() or abs(
        info * (last.rate_sigma_ppm * 1e-6) ** 2 - 1.0) < 1e-9
    assert abs(value * 1e6 - last.rate_ppm) < 1e-6
    assert [at for at, _, _ in parts] == [u.receive_ns for u in clock.updates]


def test_messages_fed_one_by_one_give_the_measurements_of_the_whole_record() -> None:
    imu_stamp, imu_receive, _, stamp, receive = streams(-20.0, 7)
    whole = map_gimbal_stamps(imu_stamp, imu_receive, stamp, receive)
    clocks = BoardClocks()
    events = sorted([(int(r), 0, int(s)) for s, r in zip(imu_stamp, imu_receive, strict=True)]
                    + [(int(r), 1, int(s)) for s, r in zip(stamp, receive, strict=True)])
    for r, board, s in events:
        clocks.arrive(r)
        (clocks.add_gimbal if board else clocks.add_imu)(s, r)
    assert clocks.map == whole


def test_one_stamp_maps_as_the_array_does() -> None:
    imu_stamp, imu_receive, _, stamp, receive = streams(47.3, 8)
    clock = map_gimbal_stamps(imu_stamp, imu_receive, stamp, receive)
    picks = stamp[::97]
    assert [clock.apply_one(int(s)) for s in picks] == clock.apply(picks).tolist()
