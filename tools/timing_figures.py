"""The figures of docs/timing.md: real sensor timing against the synchronous flight.

Every figure is a statistic over a fixed seed list (the IMU seed i, the gimbal seed i + 1,
i = 1 … N), on the offline chain (`rollsf_ros.flight.offline.simulate_offline`), which the graph
equals bit for bit (test/test_graph_estimators.py).

Usage: python tools/timing_figures.py [--seeds N] [--duration S]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from rollsf_ros.flight.offline import OfflineRun, simulate_offline
from rollsf_ros.lane_metrics import worst_roll_error
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.montecarlo.metrics import after_first_correction, sf_residual
from rollsf_ros.montecarlo.statistics import statistics
from rollsf_ros.run_config import load_config

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / 'config' / 'real_timing.yaml'
SYNCHRONOUS = [
    'imu_simulator.drop_fraction=0.0', 'imu_simulator.burst_duration_s=0.0',
    'gimbal_simulator.encoder_rate_hz=0.0', 'gimbal_simulator.gyro_rate_hz=0.0',
    'gimbal_simulator.stamp_latency_s=0.0', 'gimbal_simulator.stamp_jitter_s=0.0',
    'gimbal_simulator.drop_fraction=0.0', 'gimbal_simulator.burst_duration_s=0.0',
    'sf_corrector.gimbal_time_offset_s=0.0', 'sf_corrector.encoder_fit_window_s=0.0',
]
HOLD_RAMP = ['imu_simulator.profile=spin_decay', 'imu_simulator.spin_ramp=hold_ramp',
             'imu_simulator.spin_hold_s=20.0', 'imu_simulator.spin_rate_end_dps=1800.0',
             'imu_simulator.duration_s=30.0']


def fly(seed: int, duration: float, sets: list[str]) -> OfflineRun:
    """config/real_timing.yaml with this seed pair, duration and settings, offline."""
    return simulate_offline(load_config(REAL, [
        f'imu_simulator.seed={seed}', f'gimbal_simulator.seed={seed + 1}',
        f'imu_simulator.duration_s={duration}', *sets]))


RATE_WINDOW_S = 10.0
"""The rate error's window: the flight's last 10 s."""


def lane_figures(run: OfflineRun, name: str) -> tuple[float, float, float]:
    """Final roll error °, largest after the first correction °, rate error ppm.

    As Monte Carlo defines them (:mod:`rollsf_ros.lane_metrics`); the rate error
    :func:`~rollsf_ros.montecarlo.metrics.sf_residual` over the last ``RATE_WINDOW_S``.
    """
    truth = run.vehicle.truth
    lane = run.lanes[name]
    err = (lane.navigation.roll - truth.roll) / DEG
    worst = worst_roll_error(err, after_first_correction(truth.t, lane))
    return float(err[-1]), worst, sf_residual(run, lane, RATE_WINDOW_S) / PPM


def stats(values: list[float]) -> str:
    """Median, p95 and worst of |values| (:func:`rollsf_ros.montecarlo.statistics.statistics`)."""
    s = statistics(values)
    return f'median {s["median_abs"]:.4g}, p95 {s["p95_abs"]:.4g}, worst {s["max_abs"]:.4g}'


def main() -> None:
    """Print every figure."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--duration', type=float, default=60.0)
    args = parser.parse_args()
    seeds = range(1, args.seeds + 1)
    dk, raw_dev, best_max, best_rate, zero_max = [], [], [], [], []
    for seed in seeds:
        real = fly(seed, args.duration, [])
        sync = fly(seed, args.duration, SYNCHRONOUS)
        zero = fly(seed, args.duration, ['sf_corrector.gimbal_time_offset_s=0.0'])
        k_real = [e.correction for e in real.lanes['paper'].estimates]
        k_sync = [e.correction for e in sync.lanes['paper'].estimates]
        dk.append(float(np.max(np.abs(np.subtract(k_real, k_sync)))) / PPM)
        raw_real, raw_sync = (lane_figures(r, 'raw')[0] for r in (real, sync))
        raw_dev.append(100.0 * (raw_real - raw_sync) / raw_sync)
        _, worst, rate = lane_figures(real, 'kalman_aided')
        best_max.append(worst)
        best_rate.append(rate)
        zero_max.append(lane_figures(zero, 'kalman_aided')[1])
    print(f'config/real_timing.yaml, {args.duration} s, seeds 1..{args.seeds} '
          '(IMU seed i, gimbal seed i+1), against the same flight on one clock:')
    print(f'  paper lane, largest |K_real - K_sync| over the intervals, ppm: {stats(dk)}')
    print(f'  raw lane final roll error, real vs synchronous, %: {stats(raw_dev)}')
    print(f'  kalman_aided largest roll error after the first correction, deg: '
          f'{stats(best_max)}')
    print(f'  kalman_aided roll-rate error over the last 10 s, ppm: {stats(best_rate)}')
    print(f'  the same with gimbal_time_offset_s = 0 (310 us left, constant spin), largest '
          f'roll error after the first correction, deg: {stats(zero_max)}')
    drift = fly(1, args.duration, ['gimbal_simulator.clock_drift_ppm=20.0'])
    _, worst, rate = lane_figures(drift, 'kalman_aided')
    print(f'20 ppm gimbal clock drift, constant spin, seed 1: kalman_aided rate error '
          f'{rate:.2f} ppm, largest roll error {worst:.3f} deg (the drift is an SF error)')
    decay = ['imu_simulator.profile=spin_decay', 'imu_simulator.spin_rate_end_dps=1800.0',
             'imu_simulator.spin_ramp=exponential', 'gimbal_simulator.clock_drift_ppm=20.0',
             'sf_corrector.gimbal_clock_drift_sigma_ppm=50.0']
    last = fly(1, args.duration, decay).lanes['kalman_aided'].estimates[-1]
    print(f'20 ppm drift on a 3600 -> 1800 deg/s exponential decay, drift state (50 ppm '
          f'prior), seed 1: drift {last.clock_drift / PPM:.1f} +- '
          f'{last.clock_drift_sigma / PPM:.1f} ppm, corr with the SF '
          f'{last.drift_sf_correlation:.3f}, observed {last.drift_observed}')
    nees, sig = [], []
    rng = np.random.default_rng(2026)
    for seed in range(1, 51):
        residual = float(rng.normal(0.0, 100e-6))
        run = fly(seed, 30.0, [*HOLD_RAMP, f'sf_corrector.gimbal_time_offset_s='
                                            f'{310e-6 - residual!r}'])
        est = run.lanes['kalman_aided'].estimates[-1]
        nees.append((est.time_offset - residual) ** 2 / est.time_offset_sigma**2)
        sig.append(est.time_offset_sigma)
    print(f'time offset on a 20 s hold then a ramp 3600 -> 1800 deg/s in 10 s, 50 runs '
          f'(the calibration error drawn from the 100 us prior): mean NEES '
          f'{np.mean(nees):.3f} (chi-square 95 % for 50 runs: 0.65 .. 1.43), sigma median '
          f'{np.median(sig) * 1e6:.1f} us')
    if not math.isfinite(float(np.mean(nees))):
        raise SystemExit(1)


if __name__ == '__main__':
    main()
