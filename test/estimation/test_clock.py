"""A stream's clock against the host's receive clock: rate, offset and an honest 1σ."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.estimation import clock as clock_module
from rollsf_ros.estimation.clock import (
    BATCHED,
    MIN_PAIRS,
    SAME_CLOCK,
    STEP_BACK_S,
    measure_clock,
)

EPOCH_S = 1.7e9  # wall-clock receive times and stamps, as a real bag has them
AHEAD_S = 3.0  # the board's clock ahead of the host's


def _stream(seed: int, *, duration_s: float | None = None, rate_hz: float | None = None,
            jitter_s: float | None = None) -> tuple[np.ndarray, np.ndarray, float, float]:
    """A board's stream as the host receives it.

    Returns (stamps ns, receive times ns, the clock's rate ppm, the fixed latency s).

    The board's clock runs r ∈ ±50 ppm against the host's, its stamps jitter (Gaussian, σ
    none, up to 50 µs, or up to 600 µs as a host-stamping driver's); each message arrives
    after a fixed 0.1–3 ms plus an exponential part (mean 50 µs–1 ms), 0–3 stalls of 5–50
    ms hold every message sent in them, delivered in order (FIFO, 5 µs apart). Unset arguments are
    drawn from the seed.
    """
    rng = np.random.default_rng(seed)
    duration = duration_s if duration_s is not None else rng.uniform(2.0, 60.0)
    rate = rate_hz if rate_hz is not None else float(rng.choice([50, 100, 200, 500, 1000, 2000]))
    n = int(duration * rate)
    t = np.arange(n) / rate + rng.uniform(0.0, 1.0)
    r = rng.uniform(-50e-6, 50e-6)
    jitter = jitter_s if jitter_s is not None else float(
        rng.choice([0.0, rng.uniform(0.0, 50e-6), rng.uniform(0.0, 600e-6)]))
    fixed = rng.uniform(100e-6, 3e-3)
    stamp = EPOCH_S + AHEAD_S + (1.0 + r) * t + rng.normal(0.0, jitter, n)
    receive = t + fixed + rng.exponential(rng.uniform(50e-6, 1e-3), n)
    for _ in range(int(rng.integers(0, 4))):
        start, held = rng.uniform(t[0], t[-1]), rng.uniform(5e-3, 50e-3)
        inside = (t >= start) & (t < start + held)
        receive[inside] = np.maximum(receive[inside], start + held + fixed)
    # delivered in order, one message every 5 µs at most (the link's time per message)
    step = 5e-6 * np.arange(n)
    receive = np.maximum.accumulate(receive - step) + step
    return (np.rint(stamp * 1e9).astype(np.int64),
            np.rint((receive + EPOCH_S) * 1e9).astype(np.int64), r * 1e6, fixed)


def test_rate_sigma_is_honest_over_many_streams() -> None:
    z, errors, varies = [], [], 0
    for seed in range(1, 401):
        stamp, receive, rate, _ = _stream(seed)
        clock = measure_clock(stamp, receive)
        fit = clock.fit
        assert fit is not None
        varies += clock.rate_varies
        assert fit.rate_sigma_ppm > 0.0
        errors.append(fit.rate_ppm - rate)
        z.append((fit.rate_ppm - rate) / fit.rate_sigma_ppm)
    za = np.abs(np.array(z))
    print(f'error/σ over 400 streams: std {np.std(z):.3f}, |z| ≤ 3 in {np.mean(za <= 3):.1%}, '
          f'max {za.max():.2f}')
    assert np.mean(za <= 3.0) >= 0.99
    assert 0.8 < float(np.std(z)) < 1.2
    assert abs(float(np.mean(z))) < 0.2
    assert varies <= 1  # a constant rate: its halves agree (4σ) but for a rare draw


def test_a_rate_that_changes_over_the_record_is_said() -> None:
    """A crystal warming up: 60 ppm at the start, 15 ppm at the end of 400 s, at 30 Hz."""
    rng = np.random.default_rng(11)
    t = np.arange(12000) / 30.0
    rate = 60e-6 - 45e-6 * t / t[-1]
    stamp = EPOCH_S + t + np.cumsum(rate) / 30.0
    receive = EPOCH_S + t + 20e-3 + rng.exponential(1e-3, t.size)
    clock = measure_clock(np.rint(stamp * 1e9).astype(np.int64),
                          np.rint(receive * 1e9).astype(np.int64))
    assert clock.fit is not None
    assert clock.halves is not None
    assert clock.rate_varies
    first, second = clock.halves
    # each half's mean rate: 48.75 and 26.25 ppm
    assert first.rate_ppm == pytest.approx(48.75, abs=1.0)
    assert second.rate_ppm == pytest.approx(26.25, abs=1.0)
    assert clock.fit.rate_ppm == pytest.approx(37.5, abs=2.0)


def test_sixty_seconds_at_500_hz_within_one_ppm_at_p95() -> None:
    """Realistic transport: 0.1–3 ms fixed, exponential part, stalls, jitter ≤ 50 µs."""
    errors = []
    for seed in range(1001, 1101):
        rng = np.random.default_rng(seed)
        stamp, receive, rate, _ = _stream(seed, duration_s=60.0, rate_hz=500.0,
                                          jitter_s=rng.uniform(0.0, 50e-6))
        fit = measure_clock(stamp, receive).fit
        assert fit is not None
        errors.append(abs(fit.rate_ppm - rate))
    p95 = float(np.percentile(errors, 95))
    print(f'60 s at 500 Hz: rate error p95 {p95:.3f} ppm, max {max(errors):.3f} ppm')
    assert p95 < 1.0


def test_offset_is_the_least_latency_of_a_host_stamping_driver() -> None:
    """Stamps on the host's clock, received 2 ms + an exponential part later: offset 2 ms."""
    rng = np.random.default_rng(4)
    n = 6000
    stamp = np.int64(1_700_000_000 * 10**9) + np.arange(n, dtype=np.int64) * 10_000_000
    receive = stamp + 2_000_000 + np.rint(rng.exponential(300e3, n)).astype(np.int64)
    fit = measure_clock(stamp, receive, at_ns=int(stamp[0])).fit
    assert fit is not None
    assert abs(fit.rate_ppm) < 3.0 * fit.rate_sigma_ppm
    assert fit.offset_s == pytest.approx(2e-3, abs=20e-6)
    assert fit.offset_s >= 2e-3 - 1e-9  # the envelope never below the least latency
    # a constant latency is a line: exact to the rounding, σ 0
    exact = measure_clock(stamp, stamp + 310_000).fit
    assert exact is not None
    assert exact.rate_ppm == pytest.approx(0.0, abs=1e-9)
    assert exact.rate_sigma_ppm == 0.0
    assert exact.offset_s == pytest.approx(310e-6, abs=1e-12)


def test_log_time_equal_to_the_stamps_is_no_receive_clock() -> None:
    stamp, _, _, _ = _stream(2)
    clock = measure_clock(stamp, stamp)
    assert clock.fit is None
    assert clock.reason == SAME_CLOCK


def test_receive_times_logged_in_batches_are_no_receive_clock() -> None:
    """A simulated recorder logs at the sim clock's 100 ms ticks: 100 messages a log time."""
    stamp = np.arange(1, 10001, dtype=np.int64) * 1_000_000
    ticks = (stamp - 1) // 100_000_000 * 100_000_000  # the tick before each stamp
    clock = measure_clock(stamp, ticks)
    assert clock.fit is None
    assert clock.reason == BATCHED
    # a receive clock resolved to 1 µs at 1 kHz shares none
    fine = measure_clock(stamp, stamp + 250_000 + (np.arange(stamp.size) * 7919) % 1000)
    assert fine.fit is not None


def test_too_few_pairs_or_too_short_a_span_gives_no_rate() -> None:
    stamp, receive, _, _ = _stream(3, duration_s=30.0, rate_hz=100.0)
    few = measure_clock(stamp[:MIN_PAIRS - 1], receive[:MIN_PAIRS - 1])
    assert few.fit is None
    assert f'{MIN_PAIRS - 1} pairs' in few.reason
    short = measure_clock(stamp[:90], receive[:90])  # 0.89 s
    assert short.fit is None
    assert 'over 1 s' in short.reason
    assert measure_clock(stamp[:150], receive[:150]).fit is not None
    assert measure_clock([], []).fit is None
    with pytest.raises(ValueError, match='one length'):
        measure_clock(stamp[:10], receive[:9])


def test_host_clock_set_back_splits_the_stream() -> None:
    """The host's clock set back 2 s mid-flight: two segments, each side estimated."""
    stamp, receive, rate, fixed = _stream(7, duration_s=40.0, rate_hz=500.0, jitter_s=20e-6)
    half = stamp.size // 2
    stepped = receive.copy()
    stepped[half:] -= 2_000_000_000
    order = np.argsort(stepped, kind='stable')  # a bag's reader gives log-time order
    clock = measure_clock(stamp[order], stepped[order])
    assert len(clock.steps_back_s) == 1
    assert clock.steps_back_s[0] == pytest.approx(2.0, abs=0.01)
    assert len(clock.segments) == 2
    assert all(f is not None for f in clock.segments)
    assert [f.pairs for f in clock.segments if f is not None] == [half, stamp.size - half]
    assert clock.fit is not None
    for fit in (*clock.segments, clock.fit):
        assert fit is not None
        assert abs(fit.rate_ppm - rate) < 3.0 * fit.rate_sigma_ppm
    first, second = clock.segments
    assert first is not None
    assert second is not None
    assert second.offset_s < first.offset_s - 1.9  # its receive clock 2 s behind
    # the two sides' rates combined (inverse-variance): σ below either side's
    assert clock.fit.rate_sigma_ppm < min(first.rate_sigma_ppm, second.rate_sigma_ppm)
    assert clock.fit.offset_s == first.offset_s
    # the least latency less the board's lead, at the first receive time (r·t₀ ≤ 50 µs)
    assert first.offset_s == pytest.approx(fixed - AHEAD_S, abs=1e-4)


def test_a_stale_message_sent_again_is_no_clock_step() -> None:
    stamp, receive, rate, _ = _stream(8, duration_s=20.0, rate_hz=200.0, jitter_s=0.0)
    late = receive.copy()
    late[1000] += int(5 * STEP_BACK_S * 1e9)  # held 50 ms, then the next ones arrive before
    order = np.argsort(late, kind='stable')
    clock = measure_clock(stamp[order], late[order])
    assert clock.steps_back_s == ()
    assert len(clock.segments) == 1
    assert clock.fit is not None
    assert abs(clock.fit.rate_ppm - rate) < 3.0 * clock.fit.rate_sigma_ppm


def test_a_short_segment_after_a_step_is_said_and_the_rest_kept() -> None:
    stamp, receive, rate, _ = _stream(9, duration_s=20.0, rate_hz=200.0, jitter_s=10e-6)
    stepped = receive.copy()
    stepped[-100:] -= 1_000_000_000  # the last 0.5 s after the host clock was set back
    clock = measure_clock(stamp, stepped)
    assert len(clock.segments) == 2
    assert clock.segments[1] is None
    assert clock.reason.startswith('segment 2: 100 pairs over')
    assert clock.fit is not None
    assert clock.fit == clock.segments[0]
    assert abs(clock.fit.rate_ppm - rate) < 3.0 * clock.fit.rate_sigma_ppm


def test_a_clock_measured_a_block_at_a_time_is_the_same(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """Spans, minima and steps back found block by block: the values of one pass, as are
    those of pairs given out of stamp order."""
    stamp, receive, _, _ = _stream(7, duration_s=30.0, rate_hz=200.0)
    receive[len(receive) // 2:] -= int(0.5e9)  # the host clock set back
    whole = measure_clock(stamp, receive)
    monkeypatch.setattr(clock_module, 'BLOCK', 101)
    assert measure_clock(stamp, receive) == whole
    shuffled = np.random.default_rng(1).permutation(stamp.size)
    assert measure_clock(stamp[shuffled], receive[shuffled]) == whole
