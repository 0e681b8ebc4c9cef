#!/usr/bin/env python3
"""Offline throughput of each model and of the whole chain, on one core.

Measures, for a flight of ``--duration`` s at ``--rate`` Hz on the embedded default
configuration (`config/flight.yaml`): the truth generator for every flight profile, the
SIIMU02 IMU error model, the gimbal, the strapdown (one lane), the paper estimator, the
Kalman estimator, and ``simulate_offline`` (truth → IMU → gimbal → estimator → strapdown,
every default lane). Each is
warmed up once (numba compile or cache load, first-call caches), then timed ``--repeat``
times; the best time is reported (the least disturbed by other load on the machine).

A measurement, not a test: it prints PASS/FAIL against the target (whole chain ≥ 200×
real time) and exits 0 either way.

Usage::

    python benchmarks/bench_models.py [--duration 60] [--rate 1000] [--repeat 5]
"""

from __future__ import annotations

import os

# One core: numba's and the BLAS/OpenMP thread pools are sized when the libraries load, so
# this must come before numpy, scipy and numba are imported (OPENBLAS_CORETYPE, if set, is
# left alone: some platforms need it for OpenBLAS to load at all).
THREAD_VARIABLES = (
    'NUMBA_NUM_THREADS',
    'OMP_NUM_THREADS',
    'OPENBLAS_NUM_THREADS',
    'MKL_NUM_THREADS',
)
for _name in THREAD_VARIABLES:
    os.environ[_name] = '1'

import argparse  # noqa: E402
import functools  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING, Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numba  # noqa: E402
import numpy as np  # noqa: E402

from rollsf_ros.estimation.estimators import correction_schedule, paper_estimates  # noqa: E402
from rollsf_ros.flight.lane import gravity_model, make_estimator, nav_state  # noqa: E402
from rollsf_ros.flight.offline import lane_schedules, simulate_offline  # noqa: E402
from rollsf_ros.flight.prelaunch import initial_state_parameters  # noqa: E402
from rollsf_ros.flight.simulators import flight_profile, gimbal_config, imu_config  # noqa: E402
from rollsf_ros.models.gimbal import simulate_gimbal  # noqa: E402
from rollsf_ros.models.imu import simulate_imu  # noqa: E402
from rollsf_ros.models.profiles import make_truth  # noqa: E402
from rollsf_ros.models.strapdown import integrate  # noqa: E402
from rollsf_ros.models.units import DEG  # noqa: E402
from rollsf_ros.run_config import load_config  # noqa: E402

if TYPE_CHECKING:
    from collections.abc import Callable

    from rollsf_ros.run_config import RunConfig

PROFILES = ('spin', 'spin_decay', 'level_cruise', 'spin_cone', 'ballistic')
TARGET_RTF = 200.0
"""The whole offline chain must run at least this many times faster than real time."""


@dataclass(frozen=True)
class Result:
    """One benchmarked model."""

    name: str
    samples: int
    seconds: float
    duration_s: float

    @property
    def samples_per_s(self) -> float:
        return self.samples / self.seconds

    @property
    def real_time_factor(self) -> float:
        return self.duration_s / self.seconds


def best_time(run: Callable[[], Any], repeat: int) -> float:
    """Warm up once, then the best wall time of `repeat` calls."""
    run()
    best = float('inf')
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def cases(config: RunConfig) -> list[tuple[str, Callable[[], Any]]]:
    """The benchmarked calls, each a closure over inputs prepared (untimed) here."""
    imu = config.imu_simulator
    gim = config.gimbal_simulator
    corrector = config.corrector('paper')  # the paper's lane is timed
    sins = config.integrator('paper').with_values(initial_state_parameters(imu))
    profile = flight_profile(imu)
    truth = make_truth(profile)
    imu_cfg = imu_config(imu)
    measured = simulate_imu(
        truth.delta_theta, truth.delta_v, truth.dt, imu_cfg, np.random.default_rng(imu.seed)
    )
    lateral = np.hypot(truth.specific_force_b[:, 1], truth.specific_force_b[:, 2])
    gimbal_cfg = gimbal_config(gim)
    gimbal = simulate_gimbal(
        truth.omega_b[:, 0], lateral, truth.dt, gimbal_cfg, np.random.default_rng(gim.seed)
    )
    rate_x = measured.delta_theta[:, 0] / truth.dt
    limit = corrector.gimbal_gyro_range_dps * DEG

    def estimator() -> Any:
        estimates = paper_estimates(
            truth.t,
            rate_x,
            gimbal.residual_rate,
            gimbal.encoder_angle,
            corrector.period_s,
            'paper',
            dt=truth.dt,
            residual_rate_limit=limit,
        )
        return correction_schedule(truth.t, estimates)

    def kalman_estimator() -> Any:
        est = make_estimator(corrector.with_values({'method': 'kalman_aided'}), truth.dt)
        return lane_schedules(
            truth.t, est.update_arrays(truth.t, rate_x, gimbal.residual_rate, gimbal.encoder_angle)
        )

    k = estimator()
    gravity = gravity_model(sins)

    def strapdown() -> Any:
        return integrate(
            nav_state(sins),
            measured.delta_theta,
            measured.delta_v,
            truth.dt,
            gravity=gravity,
            coning=sins.coning,
            sculling=sins.sculling,
            roll_scale=k,
        )

    out: list[tuple[str, Callable[[], Any]]] = []
    for name in PROFILES:
        fp = replace(
            profile,
            profile=name,
            spin_rate_end_dps=imu.spin_rate_end_dps if name == 'spin_decay' else None,
        )
        out.append((f'make_truth ({name})', functools.partial(make_truth, fp)))
    out += [
        (
            f'imu ({imu.imu_model})',
            lambda: simulate_imu(
                truth.delta_theta,
                truth.delta_v,
                truth.dt,
                imu_cfg,
                np.random.default_rng(imu.seed),
            ),
        ),
        (
            'gimbal',
            lambda: simulate_gimbal(
                truth.omega_b[:, 0],
                lateral,
                truth.dt,
                gimbal_cfg,
                np.random.default_rng(gim.seed),
            ),
        ),
        ('strapdown (integrate, 1 lane)', strapdown),
        ('paper estimator (+ K schedule)', estimator),
        ('kalman estimator (+ schedules)', kalman_estimator),
        (
            f'simulate_offline ({", ".join(config.lanes)})',
            lambda: simulate_offline(config),
        ),
    ]
    return out


def environment() -> str:
    threads = ', '.join(f'{v}={os.environ.get(v)}' for v in THREAD_VARIABLES)
    return (
        f'single core: {threads} (numba threads: {numba.get_num_threads()}); '
        f'{os.cpu_count()} CPUs on the machine\n'
        f'python {platform.python_version()}, numpy {np.__version__}, '
        f'numba {numba.__version__}, {platform.machine()}'
    )


def table(results: list[Result]) -> str:
    head = f'{"model":<34} {"samples":>9} {"seconds":>9} {"samples/s":>12} {"RTF":>9}'
    lines = [head, '-' * len(head)]
    for r in results:
        lines.append(
            f'{r.name:<34} {r.samples:>9d} {r.seconds:>9.5f} '
            f'{r.samples_per_s:>12,.0f} {r.real_time_factor:>8.0f}×'
        )
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=60.0, help='flight duration, s')
    parser.add_argument('--rate', type=float, default=1000.0, help='IMU rate, Hz')
    parser.add_argument('--repeat', type=int, default=5, help='timed runs per model (best)')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error('--repeat must be >= 1')
    config = load_config(
        sets=[
            f'imu_simulator.duration_s={float(args.duration)!r}',
            f'imu_simulator.rate_hz={float(args.rate)!r}',
        ]
    )
    duration = config.get('imu_simulator', 'duration_s')
    print(
        f'bench_models: {duration:g} s flight at {config.get("imu_simulator", "rate_hz"):g} Hz, '
        f'default config ({config.source}), best of {args.repeat} after one warm-up'
    )
    print(environment())
    results: list[Result] = []
    samples = round(duration * config.get('imu_simulator', 'rate_hz')) + 1
    for name, run in cases(config):
        results.append(Result(name, samples, best_time(run, args.repeat), duration))
    print()
    print(table(results))
    chain = results[-1]
    parts = {r.name: r.seconds for r in results}
    lanes = len(config.lanes)
    corrected = len(config.corrected)
    truth_name = f'make_truth ({config.get("imu_simulator", "profile")})'
    imu_name = results[len(PROFILES)].name
    summed = (
        parts[truth_name]
        + parts[imu_name]
        + parts['gimbal']
        + lanes * parts['strapdown (integrate, 1 lane)']
        + sum(
            parts[
                'kalman estimator (+ schedules)'
                if str(config.method(lane)).startswith('kalman')
                else 'paper estimator (+ K schedule)'
            ]
            for lane in config.corrected
        )
    )
    print(
        f"\nsum of the chain's parts ({truth_name[12:-1]} truth, IMU, gimbal, "
        f'{corrected} estimator, {lanes} strapdown): {summed:.4f} s; '
        f'simulate_offline: {chain.seconds:.4f} s'
    )
    verdict = 'PASS' if chain.real_time_factor >= TARGET_RTF else 'FAIL'
    print(
        f'whole chain real-time factor: {chain.real_time_factor:.0f}× '
        f'(target ≥ {TARGET_RTF:.0f}×) {verdict}'
    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
