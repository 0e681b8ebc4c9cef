"""The GS reference on the IMU's stamps, and lost IMU samples bridged: closed-form checks.

A known motion: the body rolls by γ(t) = ω0·t + A·sin(Ω t) (3600 °/s with a wobble), the
platform turns by φ(t) = B·sin(Ω_p t); the SINS reads the average roll rate over each
1 ms sample; the encoder reads φ − γ at its own instants (2 kHz, stamped late), the
platform gyro the average of φ̇ over its own 2 ms. At each IMU stamp the aligned GS roll
(∫ω_n − θ) must be the true γ, whatever the streams' rates, offsets and losses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.bag import TopicData
from rollsf_ros.estimation.alignment import GsAligner
from rollsf_ros.estimation.gimbal_readings import (
    encoder_turns,
    platform_angle_at,
    platform_angle_steps,
)
from rollsf_ros.estimation.imu_bridge import ImuBridge, IntervalAverage, lost_samples
from rollsf_ros.estimation.intervals import GAP
from rollsf_ros.models.units import DEG
from rollsf_ros.report.pairing import at, bridged_intervals, gs_reference

W0 = 3600.0 * DEG
A, OMEGA = 0.5, 2.0 * math.pi * 0.7  # wobble of the spin: ±0.5 rad at 0.7 Hz
B, OMEGA_P = 0.002, 2.0 * math.pi * 3.0  # the platform's residual motion
T = 2.0


def gamma(t: np.ndarray) -> np.ndarray:
    out: np.ndarray = W0 * t + A * np.sin(OMEGA * t)
    return out


def phi(t: np.ndarray) -> np.ndarray:
    out: np.ndarray = B * np.sin(OMEGA_P * t)
    return out


def streams(*, enc_hz: float = 2000.0, gyro_hz: float = 500.0, late_ns: int = 310_000,
            imu_lost: tuple[int, ...] = (), gimbal_lost: tuple[float, float] | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """IMU stamps and average rates; encoder and gyro stamps and readings."""
    imu_ns = np.arange(1, round(T * 1000) + 1, dtype=np.int64) * 1_000_000
    t = imu_ns * 1e-9
    rate = (gamma(t) - gamma(t - 1e-3)) / 1e-3
    keep = np.ones(imu_ns.size, dtype=bool)
    keep[list(imu_lost)] = False
    enc_t = np.arange(round(T * enc_hz) + 1) / enc_hz
    gyro_t = np.arange(round(T * gyro_hz) + 1) / gyro_hz
    enc = np.mod(phi(enc_t) - gamma(enc_t), 2.0 * math.pi)  # a wrapped reading
    gyro = np.concatenate(([0.0], np.diff(phi(gyro_t)) * gyro_hz))
    enc_ns = np.round(enc_t * 1e9).astype(np.int64) + late_ns
    gyro_ns = np.round(gyro_t * 1e9).astype(np.int64) + late_ns
    if gimbal_lost is not None:
        lo, hi = gimbal_lost
        enc_keep = ~((enc_t >= lo) & (enc_t < hi))
        gyro_keep = ~((gyro_t >= lo) & (gyro_t < hi))
        enc_ns, enc, gyro_ns, gyro = enc_ns[enc_keep], enc[enc_keep], gyro_ns[gyro_keep], \
            gyro[gyro_keep]
    return imu_ns[keep], rate[keep], enc_ns, enc, gyro_ns, gyro


def align(chunk: int = 10, offset_s: float = 310e-6, **kw: object) -> tuple[GsAligner, ...]:
    imu_ns, rate, enc_ns, enc, gyro_ns, gyro = streams(**kw)  # type: ignore[arg-type]
    al = GsAligner(time_offset_s=offset_s, max_gap_s=0.1, timeout_s=1.0,
                   gyro_range=300.0 * DEG)
    outs = []
    e = g = 0
    for s in range(0, imu_ns.size, chunk):
        al.add_imu(imu_ns[s:s + chunk], rate[s:s + chunk])
        last = imu_ns[min(s + chunk, imu_ns.size) - 1]
        while e < enc_ns.size and enc_ns[e] <= last + 310_000:
            al.add_encoder(int(enc_ns[e]), float(enc[e]))
            e += 1
        while g < gyro_ns.size and gyro_ns[g] <= last + 310_000:
            al.add_gyro(int(gyro_ns[g]), float(gyro[g]))
            g += 1
        outs.append(al.pop())
    outs.append(al.pop(final=True))
    return al, *outs  # type: ignore[return-value]


def joined(outs: tuple[object, ...]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([getattr(o, k) for o in outs])
            for k in ('stamp_ns', 'roll_rate', 'residual_rate', 'encoder_angle', 'flags')}


def gs_error(out: dict[str, np.ndarray], dt: float = 1e-3) -> np.ndarray:
    """Aligned GS roll minus the true roll swept, rad, at each IMU stamp."""
    t = out['stamp_ns'] * 1e-9
    platform = np.cumsum(out['residual_rate'] * dt)
    gs = platform - out['encoder_angle']
    truth = gamma(t) - phi(0.0 * t) + 0.0
    err: np.ndarray = (gs - gs[0]) - (truth - truth[0])
    return err


def test_gs_reference_on_the_imu_stamps_is_the_true_roll() -> None:
    # encoder 2 kHz and gyro 500 Hz, 310 µs late, the offset calibrated: the aligned GS roll
    # is the true one to 2e-6 rad (the platform's curvature within a 2 ms gyro window,
    # B·Ω_p²·h²/8 ≈ 3e-7 rad, and the wobble's within a 0.5 ms encoder interval)
    _, *outs = align()
    out = joined(tuple(outs))
    assert out['stamp_ns'][0] == 0  # t0: one IMU interval before the first sample
    assert np.all(np.diff(out['stamp_ns']) == 1_000_000)
    assert np.all(out['flags'] == 0)
    assert np.max(np.abs(gs_error(out))) < 2e-6


def test_a_time_offset_left_after_the_calibration_is_omega_times_it() -> None:
    # calibrated 260 µs for a true 310: the reading is 50 µs old, ω·50 µs of roll
    _, *outs = align(offset_s=260e-6)
    err = gs_error(joined(tuple(outs)))
    t = np.arange(err.size) * 1e-3
    omega = W0 + A * OMEGA * np.cos(OMEGA * t)
    expected = -(omega - omega[0]) * 50e-6  # the constant part is the zero offset
    # the interpolation's own 2e-6 rad, and the second order of the offset
    assert np.max(np.abs(err - expected)) < 4e-6


@pytest.mark.parametrize('chunk', [1, 7, 10, 1000])
def test_batches_of_any_size_give_the_same_samples(chunk: int) -> None:
    _, *ref = align(chunk=10)
    _, *got = align(chunk=chunk)
    a, b = joined(tuple(ref)), joined(tuple(got))
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True), k


def test_lost_samples_and_a_gimbal_burst_are_bridged() -> None:
    # 3 IMU samples lost and a 50 ms gimbal burst (180° of spin: the unwrap must use the
    # SINS): every IMU stamp keeps a GS reference. Its error is the platform's motion the
    # gyro did not see, bridged by a straight rate: at most |φ̈|·gap²/8 (2.2e-4 rad for this
    # platform's 3 Hz, ±0.11° test motion; a real platform's is far smaller)
    lost = (500, 501, 502)
    al, *outs = align(imu_lost=lost, gimbal_lost=(1.2, 1.25))
    out = joined(tuple(outs))
    assert np.all(np.diff(out['stamp_ns']) == 1_000_000)  # the lost stamps rebuilt
    assert al.bridge.bridged == 3
    assert np.all(out['flags'] == 0)
    bound = B * OMEGA_P**2 * 0.052**2 / 8.0
    err = gs_error(out)
    assert np.max(np.abs(err)) < bound
    assert np.max(np.abs(err[: 1150])) < 2e-6  # before the burst: the synchronous error


def test_a_gap_longer_than_the_limit_has_no_gs_reference() -> None:
    al, *outs = align(gimbal_lost=(1.0, 1.3))
    out = joined(tuple(outs))
    t = out['stamp_ns'] * 1e-9
    inside = (t > 1.0 + 1e-3) & (t < 1.29)
    assert np.all(out['flags'][inside] & GAP)
    assert np.all(np.isnan(out['encoder_angle'][inside]))
    assert not np.any(out['flags'][t < 0.99] & GAP)
    assert al.counters.gimbal_gaps > 0


def test_a_dead_gimbal_is_given_up_on_after_the_timeout() -> None:
    imu_ns, rate, enc_ns, enc, gyro_ns, gyro = streams()
    al = GsAligner(time_offset_s=310e-6, max_gap_s=0.1, timeout_s=0.5, gyro_range=300 * DEG)
    stop = 1_000_000_000  # the gimbal dies at 1 s
    for ns, v in zip(enc_ns, enc, strict=True):
        if ns < stop:
            al.add_encoder(int(ns), float(v))
    for ns, v in zip(gyro_ns, gyro, strict=True):
        if ns < stop:
            al.add_gyro(int(ns), float(v))
    n = 0
    for s in range(0, imu_ns.size, 10):
        al.add_imu(imu_ns[s:s + 10], rate[s:s + 10])
        n += len(al.pop())
    # not final: the stamps after the gimbal died came out anyway, without GS, once 0.5 s
    # of IMU samples had come in with no gimbal reading
    assert n >= imu_ns.size - 10
    assert al.counters.silent_since_ns is not None
    assert abs(al.counters.silent_since_ns * 1e-9 - 1.0) < 0.01


def test_instantaneous_samples_become_interval_averages() -> None:
    # a rate linear in time: the trapezoid of the samples at the interval ends is exact
    t = np.arange(0, 11) * 1e-3
    inst = (2.0 + 30.0 * t)[:, None]
    avg = IntervalAverage()
    out = np.concatenate([avg.push(inst[:4]), avg.push(inst[4:])])
    assert out[0, 0] == inst[0, 0]  # nothing before the first: it stands for itself
    assert out[1:, 0] == pytest.approx(2.0 + 30.0 * (t[1:] - 0.5e-3), abs=1e-12)


def test_a_bridged_vector_fixed_in_space_keeps_its_length_and_direction() -> None:
    # gravity seen by a body spinning at 3600 °/s: (0, g cos φ, −g sin φ); 2 samples lost
    w, g, dt = W0, 9.81, 1e-3
    k = np.arange(1, 8)
    phis = w * k * dt
    rows = np.column_stack([np.full(k.size, w), np.zeros(k.size), np.zeros(k.size),
                            np.zeros(k.size), g * np.cos(phis), -g * np.sin(phis)])
    stamps = (k * 1_000_000).astype(np.int64)
    keep = np.array([True, True, False, False, True, True, True])
    out = ImuBridge(0.1).push(stamps[keep], rows[keep])
    assert np.array_equal(out.stamp_ns, stamps)
    assert out.samples == pytest.approx(rows, abs=1e-9)
    assert list(out.bridged) == [False, False, True, True, False, False, False]


# ------------------------------------------------- the rules, as the report uses them


def test_lost_samples_in_a_step() -> None:
    dt = 1_000_000
    assert [lost_samples(s, dt) for s in (1_000_000, 1_400_000, 1_500_000)] == [0, 0, 0]
    assert lost_samples(1_600_000, dt) == 1  # round(1.6) − 1
    assert lost_samples(2_000_000, dt) == 1
    assert lost_samples(50_400_000, dt) == 49


def test_the_encoder_keeps_its_turns_across_half_a_turn_lost() -> None:
    # a still platform on a body at 3600 °/s, read every 0.5 ms with a 50 ms hole (half a
    # turn, where the nearest-turn unwrap is a coin toss): θ + γ_B stays 0
    t = np.concatenate((np.arange(0, 0.2, 5e-4), np.arange(0.25, 0.4, 5e-4)))
    g = W0 * t
    raw = np.mod(-g, 2.0 * math.pi)
    turns = np.concatenate(([0.0], encoder_turns(np.diff(raw), np.diff(g))))
    assert np.max(np.abs(raw - 2.0 * math.pi * turns + g - raw[0])) < 1e-9
    nearest = np.unwrap(raw)
    assert np.max(np.abs(nearest + g - raw[0])) > 1.0  # what the SINS guide is for


def test_a_lost_gyro_sample_is_bridged_with_the_mean_rate() -> None:
    h = 2_000_000
    ns = np.array([0, 2, 4, 8, 10], dtype=np.int64) * 1_000_000  # the sample at 6 ms lost
    rate = np.array([0.0, 1.0, 1.0, 3.0, 3.0])
    inc, cover = platform_angle_steps(np.diff(ns), rate[:-1], rate[1:], h)
    assert cover.tolist() == [h] * 4
    # the lost 2 ms at the mean (1 + 3)/2, then the closing sample's own 2 ms at 3
    assert inc == pytest.approx([2e-3, 2e-3, 2e-3 * 2.0 + 2e-3 * 3.0, 6e-3], abs=1e-15)
    p = np.concatenate(([0.0], np.cumsum(inc)))
    c = np.concatenate(([0], cover))
    at = platform_angle_at(ns, rate, p, c, np.array([5, 6, 7, 12], dtype=np.int64) * 1_000_000)
    assert at == pytest.approx([4e-3 + 2e-3, 14e-3 - 6e-3, 14e-3 - 3e-3, 20e-3 + 6e-3], abs=1e-15)


def _topic(name: str, ns: np.ndarray, **arrays: np.ndarray) -> TopicData:
    return TopicData(name, 'x', ns, {'stamp_ns': ns, **arrays})


def test_the_report_reads_the_gs_reference_as_the_estimator_aligns_it() -> None:
    # the same streams (3 IMU samples lost, a 50 ms gimbal burst, the gyro's stamps
    # jittered ±20 µs, no time offset: a bag has none) through the report's GS reference and
    # the estimator's aligner: the same platform angle over every IMU interval and the same
    # encoder angle at every IMU stamp, to rounding
    imu_ns, rate, enc_ns, enc, gyro_ns, gyro = streams(
        late_ns=0, imu_lost=(500, 501, 502), gimbal_lost=(1.2, 1.25))
    gyro_ns = gyro_ns + np.random.default_rng(1).integers(-20_000, 20_000, gyro_ns.size)
    al = GsAligner(time_offset_s=0.0, max_gap_s=0.1, timeout_s=1.0, gyro_range=300.0 * DEG)
    al.add_imu(imu_ns, rate)
    for ns, v in zip(enc_ns, enc, strict=True):
        al.add_encoder(int(ns), float(v))
    for ns, v in zip(gyro_ns, gyro, strict=True):
        al.add_gyro(int(ns), float(v))
    out = al.pop(final=True)
    zeros = np.zeros(imu_ns.size)
    imu = _topic('/imu/data', imu_ns, angular_velocity=np.column_stack((rate, zeros, zeros)))
    g0 = np.zeros(gyro_ns.size)
    gimu = _topic('/gimbal/imu', gyro_ns, angular_velocity=np.column_stack((gyro, g0, g0)))
    joint = _topic('/gimbal/joint_states', enc_ns, position=enc)
    iv, bridged = bridged_intervals(imu, 0.1)
    gs = gs_reference(gimu, joint, iv, 300.0 * DEG, 0.1)
    assert gs is not None
    assert np.count_nonzero(bridged) == 3
    assert np.array_equal(iv.end_ns, out.stamp_ns[1:])
    ok = gs.valid(iv) & (out.flags[1:] == 0)
    assert np.count_nonzero(ok) >= iv.end_ns.size - 2  # the edges, outside the gimbal's span
    phi = platform_angle_at(gs.gyro_ns, gs.gyro_rate, gs.phi, gs.gyro_cover, out.stamp_ns)
    theta = at(gs.enc_ns, gs.level, out.stamp_ns) - gs.sins_roll(out.stamp_ns)
    assert np.diff(phi)[ok] == pytest.approx(out.residual_rate[1:][ok] * 1e-3, abs=1e-12)
    assert theta[1:][ok] == pytest.approx(out.encoder_angle[1:][ok], abs=1e-9)


def test_the_bridge_in_batches_of_any_size_gives_the_same_samples() -> None:
    # holes of every length (one long), repeated and backward stamps, at 1 kHz
    rng = np.random.default_rng(5)
    stamps = np.arange(1, 3001, dtype=np.int64) * 1_000_000
    keep = rng.random(stamps.size) > 0.05
    keep[1500:1560] = False  # a 60 ms hole: longer than the 50 ms limit
    t = stamps[keep]
    t = np.insert(t, [10, 200, 201], [t[9], t[150], t[199] - 500_000])  # repeated, backwards
    rows = np.column_stack([np.full(t.size, 62.8), rng.normal(size=(t.size, 5))])

    def pushed(chunk: int) -> tuple[list[np.ndarray], tuple[int, ...]]:
        bridge = ImuBridge(0.05)
        out = [bridge.push(t[s:s + chunk], rows[s:s + chunk]) for s in range(0, t.size, chunk)]
        fields = [np.concatenate([getattr(o, k) for o in out])
                  for k in ('stamp_ns', 'samples', 'bridged', 'long_gap')]
        return fields, (bridge.gaps, bridge.bridged, bridge.long_gaps, bridge.backwards)

    whole, counts = pushed(t.size)
    assert np.array_equal(whole[0], np.arange(1, 3001) * 1_000_000)  # every stamp, once
    assert counts[1:] == (np.count_nonzero(~keep), 1, 3)  # bridged, long gaps, backwards
    assert np.count_nonzero(whole[3]) == 61  # the long hole's 60 samples and the one after
    for chunk in (1, 2, 7, 500):
        fields, got = pushed(chunk)
        assert got == counts
        for a, b in zip(fields, whole, strict=True):
            assert a.tobytes() == b.tobytes(), chunk
