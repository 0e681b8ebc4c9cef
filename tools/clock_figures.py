"""The figures of docs/timing.md, "Free-running clocks": each stream's clock from the host.

Each sensor stream's clock rate against the host's receive times, measured as the report
measures it from a bag (:func:`rollsf_ros.estimation.clock.measure_clock` on each message's
stamp and receive time), against the rate flown, over a fixed seed list (the IMU seed i,
the gimbal seed i + 1) and gimbal clocks across ±50 ppm, on the offline chain's streams
(`rollsf_ros.flight.offline.sensor_streams`), whose receive times the graph's recorder
logs to the ns (test/test_graph_estimators.py).

Usage: python tools/clock_figures.py [--seeds 1..20] [--duration S] [--slow]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from rollsf_ros.estimation.clock import measure_clock
from rollsf_ros.flight.offline import sensor_streams
from rollsf_ros.flight.vehicle import simulate_vehicle
from rollsf_ros.montecarlo.statistics import statistics
from rollsf_ros.run_config import load_config

ROOT = Path(__file__).resolve().parents[1]
FREE = ROOT / 'config' / 'free_clocks.yaml'
DRIFTS = (-50.0, -20.0, 20.0, 50.0)
SLOW = [  # a link of a few ms with a longer stall, on both boards
    'imu_simulator.transport_latency_s=0.001', 'imu_simulator.transport_random_s=0.0005',
    'gimbal_simulator.transport_latency_s=0.002', 'gimbal_simulator.transport_random_s=0.001',
    'gimbal_simulator.stall_duration_s=0.05',
]


def stream_errors(seed: int, drift: float, duration: float, sets: list[str]
                  ) -> dict[str, tuple[float, float]]:
    """Per stream, (measured − flown rate, its stated 1σ), ppm, of one flight."""
    config = load_config(FREE, [
        f'imu_simulator.seed={seed}', f'gimbal_simulator.seed={seed + 1}',
        f'imu_simulator.duration_s={duration}', f'gimbal_simulator.clock_drift_ppm={drift}',
        *sets])
    _, s = sensor_streams(config, simulate_vehicle(config.imu_simulator))
    out = {}
    for topic, stamp, receive, flown in (
            ('/imu/data', s.imu_ns, s.imu_receive_ns, 0.0),
            ('/gimbal/joint_states', s.encoder_ns, s.encoder_receive_ns, drift),
            ('/gimbal/imu', s.gyro_ns, s.gyro_receive_ns, drift)):
        fit = measure_clock(stamp, receive).fit
        assert fit is not None, topic
        out[topic] = (fit.rate_ppm - flown, fit.rate_sigma_ppm)
    return out


def main() -> None:
    """Print the figures over the seeds and gimbal clocks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seeds', default='1..20')
    parser.add_argument('--duration', type=float, default=60.0)
    parser.add_argument('--slow', action='store_true', help='the few-ms link (SLOW)')
    args = parser.parse_args()
    lo, _, hi = args.seeds.partition('..')
    seeds = list(range(int(lo), int(hi or lo) + 1))
    rows: dict[str, list[tuple[float, float]]] = {}
    for drift in DRIFTS:
        for seed in seeds:
            for topic, pair in stream_errors(seed, drift, args.duration,
                                             SLOW if args.slow else []).items():
                rows.setdefault(topic, []).append(pair)
    print(f'{len(seeds)} seeds ({args.seeds}) × gimbal clocks {DRIFTS} ppm, {args.duration:g} s'
          f'{", slow link" if args.slow else ""}: |measured − flown| rate, ppm')
    print(f'{"stream":<22} {"median":>8} {"p95":>8} {"worst":>8} {"1σ median":>10} {"max |z|":>8}')
    for topic, pairs in rows.items():
        err = statistics([e for e, _ in pairs])
        sigma = statistics([s for _, s in pairs])
        z = max(abs(e) / s for e, s in pairs)
        print(f'{topic:<22} {err["median_abs"]:8.3f} {err["p95_abs"]:8.3f} '
              f'{err["max_abs"]:8.3f} {sigma["median_abs"]:10.3f} {z:8.2f}')


if __name__ == '__main__':
    main()
