"""Monte Carlo over flights: the offline chain with the sensor errors drawn per flight.

Each flight is one independent task: the run configuration with its own seeds, flown by
:func:`rollsf_ros.flight.offline.simulate_offline` (every lane the configuration names) and
reduced to a few numbers per lane. The tasks run in this process, on a process pool or on
Dask distributed; the results depend on none of these, nor on the order flights finish in.
A flight's seeds come from a master seed (``SeedSequence(s).spawn(runs)[i]``) or from a
fixed seed list (flight ``s`` flies ``imu_simulator.seed = s``, ``gimbal_simulator.seed =
s + 1``: the headline statistics). The draws, the metrics and the statistics are defined
in docs/results.md. Nothing here imports rclpy.
"""

from __future__ import annotations

import array
import dataclasses
import itertools
import json
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.flight.vehicle import mean_spin_rate
from rollsf_ros.models import metrics
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from rollsf_ros.flight.offline import Lane, OfflineRun
    from rollsf_ros.models.profiles import Truth
    from rollsf_ros.models.strapdown import Navigation
    from rollsf_ros.params import RunConfig

SfMode = Literal['drawn', 'fixed']
SF_MODES: tuple[SfMode, ...] = ('drawn', 'fixed')
"""Roll-gyro SF per flight: drawn from the configured value read as 1σ, or fixed."""

LOCAL_CLUSTER = 'local'
"""``scheduler`` value for a Dask LocalCluster started (and stopped) here."""

MAX_RUNS = 100_000
"""Most flights one Monte Carlo takes (its JSON holds a row of ≈1 kB per flight)."""

_WINDOW = 4
"""Tasks queued per pool worker at a time."""

_SEED_LIMIT = 2**31
"""Node seeds are integers in [0, 2³¹ − 1] (``imu_simulator.seed``)."""


@dataclass(frozen=True)
class Metric:
    """One per-lane figure of a flight.

    Attributes:
        key: Name in the JSON rows and summary.
        label: What it is, for tables and plots.
        unit: Unit of the value.
        definition: How it is computed (written into the JSON).
    """

    key: str
    label: str
    unit: str
    definition: str


METRICS: tuple[Metric, ...] = (
    Metric(
        'roll_error_deg',
        'final roll error',
        '°',
        'lane roll - true roll at the last sample, both unwrapped',
    ),
    Metric(
        'lateral_error_m',
        'lateral position error',
        'm',
        'horizontal position error at the last sample along z x u (left of the true '
        'track u, the true horizontal velocity direction)',
    ),
    Metric(
        'vertical_error_m',
        'vertical position error',
        'm',
        'up (ENU) position error at the last sample',
    ),
    Metric(
        'max_roll_error_after_first_deg',
        'max roll error after 1st corr.',
        '°',
        'max |lane roll - true roll| over the samples after the first accepted interval '
        '(raw lane: the whole flight)',
    ),
    Metric(
        'drift_left_pct',
        'drift left (max after 1st)',
        '%',
        '100*max_roll_error_after_first / max |raw roll error| over the same samples '
        '(drift removed = 100 - this)',
    ),
    Metric(
        'sf_residual_ppm',
        'SF residual',
        'ppm',
        'K_N*(1 + D1_eff) - 1, D1_eff = sum(measured dtheta_x)/sum(true dtheta_x) - 1 '
        'over the flight; for a lane with a bias b: sum(K*dtheta_x - b*dt)/sum(true '
        'dtheta_x) - 1 over the last correction period',
    ),
)
"""The figures summarised per lane (definitions in the module docstring)."""


class MonteCarloError(ValueError):
    """A Monte Carlo setting that cannot run (a user error), or a flight the models reject."""


@dataclass(frozen=True)
class FlightTask:
    """One flight of a Monte Carlo: everything a worker needs, picklable.

    Attributes:
        config: The run configuration shared by all flights.
        index: Flight number, 0-based.
        seed: This flight's child of the master SeedSequence.
        sf_mode: See ``SF_MODES``.
        listed: The flight's seed from a fixed seed list (None: drawn from ``seed``).
    """

    config: RunConfig
    index: int
    seed: np.random.SeedSequence
    sf_mode: SfMode
    listed: int | None = None


@dataclass(frozen=True)
class FlightDraws:
    """What a flight takes from its seed: the node seeds and the roll-gyro SF value.

    Attributes:
        imu_seed: ``imu_simulator.seed`` of the flight.
        gimbal_seed: ``gimbal_simulator.seed`` of the flight.
        roll_gyro_sf_error_ppm: ``imu_simulator.roll_gyro_sf_error_ppm`` of the flight.
    """

    imu_seed: int
    gimbal_seed: int
    roll_gyro_sf_error_ppm: float

    def sets(self) -> list[str]:
        """The ``--set`` overrides that make a single run fly this flight."""
        return [
            f'imu_simulator.seed={self.imu_seed}',
            f'gimbal_simulator.seed={self.gimbal_seed}',
            f'imu_simulator.roll_gyro_sf_error_ppm={self.roll_gyro_sf_error_ppm!r}',
        ]


def flight_tasks(
    config: RunConfig,
    runs: int,
    seed: int,
    sf_mode: SfMode = 'drawn',
    seeds: Sequence[int] | None = None,
) -> list[FlightTask]:
    """The tasks of a Monte Carlo, one per flight.

    Args:
        config: The run configuration.
        runs: Number of flights, 1 … ``MAX_RUNS`` (ignored with ``seeds``).
        seed: Master seed, an integer >= 0 (ignored with ``seeds``).
        sf_mode: See ``SF_MODES``.
        seeds: A fixed seed list (module docs), or None.

    Returns:
        ``runs`` tasks, flight i seeded by ``SeedSequence(seed).spawn(runs)[i]``; with
        ``seeds``, one task per listed seed, in order.

    Raises:
        MonteCarloError: ``runs``, ``seed``, ``seeds`` or ``sf_mode`` out of range.
    """
    if seeds is not None:
        listed = list(seeds)
        bad = [v for v in listed
               if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < _SEED_LIMIT - 1]
        if not listed or len(listed) > MAX_RUNS or bad or len(set(listed)) != len(listed):
            msg = (f'seeds must be 1 … {MAX_RUNS} distinct integers in 0 … {_SEED_LIMIT - 2}, '
                   f'got {listed[:5]!r}{" …" if len(listed) > 5 else ""}')
            raise MonteCarloError(msg)
        if sf_mode not in SF_MODES:
            msg = f'sf_mode must be one of {", ".join(SF_MODES)}, got {sf_mode!r}'
            raise MonteCarloError(msg)
        return [FlightTask(config, i, np.random.SeedSequence(v), sf_mode, v)
                for i, v in enumerate(listed)]
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        msg = f'runs must be an integer in 1 … {MAX_RUNS}, got {runs!r}'
        raise MonteCarloError(msg)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        msg = f'seed must be an integer >= 0, got {seed!r}'
        raise MonteCarloError(msg)
    if sf_mode not in SF_MODES:
        msg = f'sf_mode must be one of {", ".join(SF_MODES)}, got {sf_mode!r}'
        raise MonteCarloError(msg)
    children = np.random.SeedSequence(seed).spawn(runs)
    return [FlightTask(config, i, child, sf_mode) for i, child in enumerate(children)]


def flight_draws(task: FlightTask) -> FlightDraws:
    """The node seeds and roll-gyro SF of a flight, from its SeedSequence.

    Args:
        task: The flight.

    Returns:
        The flight's draws (the same for the same task, in any process).
    """
    # A fresh copy: spawning advances a SeedSequence's child counter.
    seq = np.random.SeedSequence(task.seed.entropy, spawn_key=task.seed.spawn_key)
    imu_ss, gimbal_ss, sf_ss = seq.spawn(3)
    if task.listed is not None:
        imu_seed, gimbal_seed = task.listed, task.listed + 1
    else:
        imu_seed = int(imu_ss.generate_state(1, np.uint32)[0]) % _SEED_LIMIT
        gimbal_seed = int(gimbal_ss.generate_state(1, np.uint32)[0]) % _SEED_LIMIT
    configured = float(task.config.nodes['imu_simulator']['roll_gyro_sf_error_ppm'])
    if task.sf_mode == 'drawn':
        sf = abs(configured) * float(np.random.default_rng(sf_ss).standard_normal())
    else:
        sf = configured
    return FlightDraws(imu_seed=imu_seed, gimbal_seed=gimbal_seed, roll_gyro_sf_error_ppm=sf)


def flight_config(config: RunConfig, draws: FlightDraws) -> RunConfig:
    """The run configuration of one flight: ``config`` with the flight's draws set."""
    nodes = dict(config.nodes)
    nodes['imu_simulator'] = {
        **config.nodes['imu_simulator'],
        'seed': draws.imu_seed,
        'roll_gyro_sf_error_ppm': draws.roll_gyro_sf_error_ppm,
    }
    nodes['gimbal_simulator'] = {**config.nodes['gimbal_simulator'], 'seed': draws.gimbal_seed}
    return dataclasses.replace(config, nodes=nodes)


def track_frame_errors(truth: Truth, nav: Navigation, k: int = -1) -> tuple[float, float, float]:
    """Position error at sample ``k`` in the true track frame.

    The track direction u is the true horizontal velocity; where the vehicle does not move
    horizontally, the horizontal displacement since t0, and failing that north.

    Args:
        truth: The truth.
        nav: A lane's navigation solution on the same samples.
        k: Sample index.

    Returns:
        (along-track, cross-track positive left of the track, up) errors, m.
    """
    err = np.asarray(nav.pos_n[k] - truth.pos_n[k], dtype=np.float64)
    u = metrics.track_direction(truth.vel_n[k], truth.pos_n[k] - truth.pos_n[0])[0]
    along = float(err[0] * u[0] + err[1] * u[1])
    lateral = float(metrics.cross_track(err, u)[0])
    return along, lateral, float(err[2])


def effective_sf_error(run: OfflineRun) -> float:
    """Δ1_eff = Σ measured Δθx / Σ true Δθx − 1 over the flight (fraction; NaN at no spin)."""
    return metrics.effective_sf_error(
        run.vehicle.measured.delta_theta[:, 0], run.vehicle.truth.delta_theta[:, 0]
    )


def sf_residual(run: OfflineRun, lane: Lane, period_s: float) -> float:
    """The roll-rate scale error a lane leaves at the end of the flight (fraction).

    Args:
        run: The flight.
        lane: One of its lanes.
        period_s: Correction period, s (the window of a lane that removes a bias).

    Returns:
        ``K_N·(1 + Δ1_eff) − 1``; for a lane with a ``bias`` array (rad/s per sample), the
        effective error ``Σ(K·Δθx − b·dt)/Σ Δθx,true − 1`` over the last ``period_s``.
    """
    bias = getattr(lane, 'bias', None)
    k = np.asarray(lane.correction, dtype=np.float64)
    if bias is None:
        return float(k[-1]) * (1.0 + effective_sf_error(run)) - 1.0
    truth = run.vehicle.truth
    window = truth.t > truth.t[-1] - period_s
    b = np.broadcast_to(np.asarray(bias, dtype=np.float64), truth.t.shape)
    return metrics.applied_rate_error(
        k[window],
        run.vehicle.measured.delta_theta[window, 0],
        b[window],
        truth.dt,
        truth.delta_theta[window, 0],
    )


def flight_metrics(run: OfflineRun, period_s: float | Mapping[str, float]
                   ) -> dict[str, dict[str, Any]]:
    """The per-lane figures of one flight (``METRICS``, plus the final K).

    Args:
        run: The flight.
        period_s: Correction period, s; by lane when lanes differ (``RunConfig.period``).

    Returns:
        By lane name: the value of each metric key and ``final_correction``.
    """
    truth = run.vehicle.truth
    out: dict[str, dict[str, Any]] = {}
    raw = run.lanes.get('raw')
    raw_err = (np.abs(raw.navigation.roll - truth.roll) / DEG if raw is not None else None)
    for name, lane in run.lanes.items():
        nav = lane.navigation
        _, lateral, vertical = track_frame_errors(truth, nav)
        err = np.abs(nav.roll - truth.roll) / DEG
        after = after_first_correction(truth.t, lane)
        worst = float(np.max(err[after])) if after.any() else math.nan
        raw_worst = (float(np.max(raw_err[after]))
                     if raw_err is not None and after.any() else math.nan)
        out[name] = {
            'roll_error_deg': float(nav.roll[-1] - truth.roll[-1]) / DEG,
            'max_roll_error_after_first_deg': worst,
            'drift_left_pct': 100.0 * worst / raw_worst
            if math.isfinite(raw_worst) and raw_worst > 0.0 else math.nan,
            'lateral_error_m': lateral,
            'vertical_error_m': vertical,
            'sf_residual_ppm': sf_residual(
                run, lane, period_s[name] if isinstance(period_s, Mapping) else period_s) / PPM,
            'final_correction': float(lane.correction[-1]),
        }
        z = roll_consistency(run, lane)
        if z is not None:
            out[name]['roll_z'] = z
            out[name]['nis_inflation'] = float(
                getattr(lane.estimates[-1], 'nis_inflation', 1.0)) if lane.estimates else 1.0
    return out


def after_first_correction(t: NDArray[np.float64], lane: Lane) -> NDArray[np.bool_]:
    """Samples after the lane's first accepted interval (every sample for the raw lane)."""
    if lane.name == 'raw':
        return np.ones(t.shape, dtype=bool)
    first = next((e.t_end for e in lane.estimates if e.accepted), None)
    if first is None:
        return np.zeros(t.shape, dtype=bool)
    return np.asarray(t > first + 1e-9)


def roll_consistency(run: OfflineRun, lane: Lane) -> list[float] | None:
    """Normalised roll errors e/σ at the ends of an aided lane's accepted intervals.

    The values of :func:`roll_z_by_interval`, in interval order; None for a lane without
    aiding.
    """
    return list(roll_z_by_interval(run, lane).values()) if lane.aids else None


def roll_z_by_interval(run: OfflineRun, lane: Lane) -> dict[int, float]:
    """Normalised roll error e/σ of each accepted interval whose reset lands in the flight.

    e: the lane's true roll error at the first sample after the reset (the aid acts there),
    less what the filter expects to be left of it (the part a step limit held back on
    purpose: ``roll_error_left``, 0 without one); σ: the filter's
    ``roll_sigma`` at that interval's end.

    Returns:
        Interval index → z.
    """
    truth = run.vehicle.truth
    err = lane.navigation.roll - truth.roll
    z: dict[int, float] = {}
    for e in lane.estimates:
        sigma = getattr(e, 'roll_sigma', math.nan)
        if not e.accepted or not math.isfinite(sigma) or sigma <= 0.0:
            continue
        i = int(np.searchsorted(truth.t, e.t_end, side='right'))
        if i < len(truth.t):
            z[e.index] = (float(err[i]) - getattr(e, 'roll_error_left', 0.0)) / sigma
    return z


def simulate_flight(task: FlightTask) -> dict[str, Any]:
    """Fly one Monte Carlo flight offline: the worker function of every scheduler.

    Args:
        task: The flight.

    Returns:
        The flight's row: index, draws, the errors drawn by the models, per-lane metrics.

    Raises:
        MonteCarloError: The models reject the flight (message names the flight).
    """
    draws = flight_draws(task)
    try:
        run = simulate_offline(flight_config(task.config, draws))
    except ValueError as err:
        msg = f'flight {task.index}: {err}'
        raise MonteCarloError(msg) from err
    gyro = run.vehicle.imu.gyro_drawn
    return {
        'index': task.index,
        'imu_seed': draws.imu_seed,
        'gimbal_seed': draws.gimbal_seed,
        'roll_gyro_sf_error_ppm': draws.roll_gyro_sf_error_ppm,
        'drawn': {
            'roll_gyro_bias_dph': float(gyro.turn_on_bias[0]) / DEG_PER_HOUR,
            'effective_sf_error_ppm': effective_sf_error(run) / PPM,
            'mems_bias_dph': float(run.gimbal.mems_bias) / DEG_PER_HOUR,
            'mems_sf_error_ppm': float(run.gimbal.mems_scale_factor_error) / PPM,
        },
        'mean_spin_rate_dps': mean_spin_rate(run.vehicle.truth) / DEG,
        'lanes': flight_metrics(run, {n: task.config.period(n) for n in task.config.lanes}),
        'reproduce': ' '.join(f'--set {s}' for s in draws.sets()),
        **({'listed_seed': task.listed} if task.listed is not None else {}),
    }


def statistics(values: Sequence[float]) -> dict[str, float | int]:
    """Summary of one metric over the flights (finite values only; ``n`` counts them).

    Args:
        values: One value per flight.

    Returns:
        n, nonfinite, mean, std (n − 1), rms, mean_abs, median_abs, p95_abs, max_abs.
    """
    x = np.asarray(values, dtype=np.float64)
    finite = x[np.isfinite(x)]
    n = int(finite.size)
    nan = math.nan
    if n == 0:
        return {
            'n': 0,
            'nonfinite': int(x.size),
            'mean': nan,
            'std': nan,
            'rms': nan,
            'mean_abs': nan,
            'median_abs': nan,
            'p95_abs': nan,
            'max_abs': nan,
        }
    a = np.abs(finite)
    return {
        'n': n,
        'nonfinite': int(x.size - n),
        'mean': float(np.mean(finite)),
        'std': float(np.std(finite, ddof=1)) if n > 1 else 0.0,
        'rms': float(np.sqrt(np.mean(finite**2))),
        'mean_abs': float(np.mean(a)),
        'median_abs': float(np.median(a)),
        'p95_abs': float(np.percentile(a, 95.0)),
        'max_abs': float(np.max(a)),
    }


def summarize(rows: Sequence[dict[str, Any]], lanes: Sequence[str]) -> dict[str, Any]:
    """Statistics per lane and metric over the flight rows (in index order).

    A lane with roll consistency figures (``roll_z``) also gets ``consistency``.
    """
    ordered = sorted(rows, key=lambda r: int(r['index']))
    out: dict[str, Any] = {}
    for lane in lanes:
        out[lane] = {m.key: statistics([r['lanes'][lane][m.key] for r in ordered])
                     for m in METRICS}
        if all('roll_z' in r['lanes'][lane] for r in ordered) and ordered:
            out[lane]['consistency'] = consistency(
                [r['lanes'][lane]['roll_z'] for r in ordered],
                [r['lanes'][lane]['nis_inflation'] for r in ordered])
    return out


COVERAGE_SIGMA = 2.0
"""Coverage is the share of |e| within this many of the filter's 1σ (95.45 % if honest)."""


def consistency(z: Sequence[Sequence[float]], inflation: Sequence[float]) -> dict[str, Any]:
    """Pooled roll consistency of a lane: NEES, coverage, divergence, NIS inflation.

    Args:
        z: Per flight, e/σ at each accepted interval end (:func:`roll_consistency`).
        inflation: Per flight, the filter's final ``nis_inflation``.

    Returns:
        n (interval ends), nees (mean of z²), coverage_pct (share of |z| ≤
        ``COVERAGE_SIGMA``), max_abs_z, nonfinite (non-finite z: a diverged filter),
        flights_inflated (flights whose filter inflated its covariance), max_inflation.
    """
    return pooled_consistency(np.array([v for row in z for v in row], dtype=np.float64),
                              inflation)


def pooled_consistency(flat: NDArray[np.float64], inflation: Sequence[float]) -> dict[str, Any]:
    """:func:`consistency` of the e/σ of every flight one after the other."""
    ok = flat[np.isfinite(flat)]
    return {
        'n': int(ok.size),
        'nees': float(np.mean(ok**2)) if ok.size else math.nan,
        'coverage_pct': 100.0 * float(np.mean(np.abs(ok) <= COVERAGE_SIGMA))
        if ok.size else math.nan,
        'coverage_sigma': COVERAGE_SIGMA,
        'max_abs_z': float(np.max(np.abs(ok))) if ok.size else math.nan,
        'nonfinite': int(flat.size - ok.size),
        'flights_inflated': int(sum(1 for v in inflation if v > 1.0)),
        'max_inflation': float(max(inflation)) if inflation else 1.0,
    }


@dataclass
class MonteCarloResult:
    """A finished Monte Carlo.

    Attributes:
        config: The run configuration (before the per-flight draws).
        runs: Number of flights.
        seed: Master seed.
        sf_mode: See ``SF_MODES``.
        flights: One row per flight, by index (see :func:`simulate_flight`).
        summary: By lane and metric, :func:`statistics`.
        workers: Worker processes used (1: in this process).
        scheduler: 'in-process', 'process-pool', 'dask-local' or the Dask address.
        wall_s: Wall time of the flights, s.
        config_sets: The ``--set`` overrides behind ``config``, for the record.
        seeds: The fixed seed list flown (None: drawn from the master seed).
    """

    config: RunConfig
    runs: int
    seed: int
    sf_mode: SfMode
    flights: Sequence[dict[str, Any]]
    summary: dict[str, Any]
    workers: int
    scheduler: str
    wall_s: float
    config_sets: tuple[str, ...] = ()
    seeds: tuple[int, ...] | None = None
    created_utc: str = field(
        default_factory=lambda: time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())
    )
    store: FlightStore | None = None
    """Where the rows are when they were streamed to disk (``flights`` then reads them)."""

    def values(self, lane: str, key: str) -> NDArray[np.float64]:
        """One metric of one lane over the flights, in index order."""
        if self.store is not None:
            return self.store.values(lane, key)
        return _values(self.flights, lane, key)

    def draws_summary(self) -> dict[str, Any]:
        """Statistics of the per-flight draws (roll-gyro SF and the errors drawn)."""
        if self.store is not None:
            return {key: statistics(self.store.draws[key]) for key in self.store.draws}
        first = self.flights[0]['drawn'] if self.flights else {}
        return {'roll_gyro_sf_error_ppm': statistics(
                    [f['roll_gyro_sf_error_ppm'] for f in self.flights]),
                **{key: statistics([f['drawn'][key] for f in self.flights]) for key in first}}

    @property
    def flights_per_second(self) -> float:
        """Throughput."""
        return self.runs / self.wall_s if self.wall_s > 0 else math.inf

    def to_dict(self, *, with_flights: bool = True) -> dict[str, Any]:
        """Everything, JSON-ready (non-finite numbers as null); ``flights`` empty if asked."""
        imu = self.config.nodes['imu_simulator']
        doc = {
            'tool': 'rollsf montecarlo',
            'config': {
                'source': self.config.source,
                'sets': list(self.config_sets),
                'lanes': list(self.config.lanes),
                'parameters': self.config.nodes,
                'lane_parameters': self.config.lanes_nodes,  # each lane's own: its method
            },
            'runs': self.runs,
            'seeds': {
                'master': self.seed,
                'derivation': 'flight i: numpy.random.SeedSequence(master).spawn(runs)[i]'
                '.spawn(3) -> imu_simulator.seed, gimbal_simulator.seed (first uint32 mod '
                '2**31 each), roll-gyro SF draw (default_rng(...).standard_normal())',
            }
            if self.seeds is None
            else {
                'list': list(self.seeds),
                'derivation': 'listed seed s: imu_simulator.seed = s, gimbal_simulator.seed '
                '= s + 1, roll-gyro SF draw default_rng(SeedSequence(s).spawn(3)[2])',
            },
            'sf_mode': self.sf_mode,
            'roll_gyro_sf_error_ppm': {
                'configured': imu['roll_gyro_sf_error_ppm'],
                'meaning': '1σ of a zero-mean normal draw per flight'
                if self.sf_mode == 'drawn'
                else 'fixed value of every flight',
            },
            'metrics': {
                m.key: {'label': m.label, 'unit': m.unit, 'definition': m.definition}
                for m in METRICS
            },
            'headline': {
                lane: {
                    m.key: {k: stats[m.key][k] for k in ('median_abs', 'p95_abs', 'max_abs')}
                    for m in METRICS
                }
                for lane, stats in self.summary.items()
            },
            'summary': self.summary,
            'draws_summary': self.draws_summary(),
            'flights': list(self.flights) if with_flights else [],
            'execution': {
                'workers': self.workers,
                'scheduler': self.scheduler,
                'wall_time_s': self.wall_s,
                'flights_per_second': self.flights_per_second,
                'created_utc': self.created_utc,
            },
        }
        return _finite(doc)  # type: ignore[no-any-return]

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON (UTF-8 text)."""
        return json.dumps(self.to_dict(), indent=1, ensure_ascii=False, allow_nan=False)

    def write_json(self, path: Path) -> None:
        """:meth:`to_json` into a file, the flights streamed one by one (none held)."""
        head = json.dumps(self.to_dict(with_flights=False), indent=1, ensure_ascii=False,
                          allow_nan=False)
        before, after = head.split('\n "flights": [],\n', 1)
        with path.open('w', encoding='utf-8') as out:
            out.write(before + '\n "flights": [')
            for i, row in enumerate(self.flights):
                text = json.dumps(_finite(row), indent=1, ensure_ascii=False, allow_nan=False)
                out.write((',\n' if i else '\n') + '\n'.join('  ' + line
                                                             for line in text.split('\n')))
            out.write(('\n ' if len(self.flights) else '') + '],\n' + after + '\n')


def _finite(value: Any) -> Any:
    """Replace NaN/inf by None, recursively (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


Progress = Callable[[int, int], None]
"""Called with (flights done, flights total) as flights finish."""


def run_montecarlo(
    config: RunConfig,
    *,
    runs: int,
    seed: int = 1,
    sf_mode: SfMode = 'drawn',
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    config_sets: Sequence[str] = (),
    seeds: Sequence[int] | None = None,
    store: Path | None = None,
) -> MonteCarloResult:
    """Fly ``runs`` flights of ``config`` with the errors drawn per flight; summarise.

    Args:
        config: The run configuration; its lanes are the methods compared.
        runs: Number of flights.
        seed: Master seed (see the module docstring for the derivation).
        sf_mode: See ``SF_MODES``.
        workers: Worker processes (default ``os.cpu_count()``, at most ``runs``); 1 runs
            the flights in this process. With ``scheduler='local'``, the Dask workers.
        scheduler: None for the local process pool; ``'local'`` for a Dask LocalCluster
            started here; else the address of a Dask scheduler (``tcp://host:8786``).
        progress: Called as flights finish.
        config_sets: The overrides behind ``config``, recorded in the JSON.
        seeds: A fixed seed list (module docs): one flight per seed, ``runs`` and ``seed``
            ignored.
        store: A file to stream the flight rows to as they come (:class:`FlightStore`),
            none held here; None: the rows are held in ``flights``.

    Returns:
        The flights and their statistics.

    Raises:
        MonteCarloError: A bad setting, Dask missing or unreachable, or a flight the models
            reject.
    """
    tasks = flight_tasks(config, runs, seed, sf_mode, seeds)
    runs = len(tasks)
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        msg = f'workers must be an integer >= 1, got {workers!r}'
        raise MonteCarloError(msg)
    workers = min(workers, runs)
    sink = FlightStore(store) if store is not None else None
    rows: list[dict[str, Any]] = []
    take: Callable[[dict[str, Any]], None] = rows.append if sink is None else sink.add
    start = time.perf_counter()
    try:
        if scheduler is not None:
            workers = _run_dask(tasks, scheduler, workers, take, progress)
            where = 'dask-local' if scheduler == LOCAL_CLUSTER else f'dask {scheduler}'
        elif workers == 1:
            where = 'in-process'
            for done, task in enumerate(tasks, 1):
                take(simulate_flight(task))
                if progress is not None:
                    progress(done, runs)
        else:
            _run_pool(tasks, workers, take, progress)
            where = 'process-pool'
    finally:
        if sink is not None:
            sink.close()
    wall = time.perf_counter() - start
    rows.sort(key=lambda r: int(r['index']))
    flights: Sequence[dict[str, Any]] = rows if sink is None else sink.flights()
    return MonteCarloResult(
        config=config,
        runs=runs,
        seed=seed,
        sf_mode=sf_mode,
        flights=flights,
        # the lanes the chain flew
        summary=summarize(rows, list(rows[0]['lanes'])) if sink is None else sink.summary(),
        workers=workers,
        scheduler=where,
        wall_s=wall,
        config_sets=tuple(config_sets),
        seeds=tuple(seeds) if seeds is not None else None,
        store=sink,
    )


def _run_pool(tasks: Sequence[FlightTask], workers: int, take: Callable[[dict[str, Any]], None],
              progress: Progress | None) -> None:
    """The flights on a spawn-context process pool (safe with any parent threads).

    At most ``_WINDOW`` tasks per worker are queued at a time, so that memory stays flat
    however many flights there are; each row goes to ``take`` as it comes.
    """
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context('spawn'),
        initializer=_ignore_sigint,
    )
    queue = iter(tasks)
    done_count = 0
    try:
        pending = {
            pool.submit(simulate_flight, t) for t in itertools.islice(queue, _WINDOW * workers)
        }
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                take(future.result())  # a flight's error propagates from here
                done_count += 1
                task = next(queue, None)
                if task is not None:
                    pending.add(pool.submit(simulate_flight, task))
            if progress is not None:
                progress(done_count, len(tasks))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent, which cancels the queue and waits."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_dask(tasks: Sequence[FlightTask], scheduler: str, workers: int,
              take: Callable[[dict[str, Any]], None], progress: Progress | None) -> int:
    """The same task function on Dask distributed; the worker count.

    ``_WINDOW`` tasks per worker are submitted at a time and each result is released as it
    is taken, so that neither this process nor the scheduler holds the campaign.
    """
    try:
        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_completed
    except ImportError as err:
        msg = (
            'Dask is not installed: pip install "dask[distributed]>=2024.1" '
            '(the rollsf_ros[dask] extra)'
        )
        raise MonteCarloError(msg) from err
    import logging

    cluster = None
    try:
        if scheduler == LOCAL_CLUSTER:
            cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
    except OSError as err:
        msg = f'cannot reach the Dask scheduler {scheduler!r}: {err}'
        raise MonteCarloError(msg) from err
    try:
        count = len(client.scheduler_info().get('workers', {})) or workers
        queue = iter(tasks)
        # pure=False: every flight runs (no key deduplication, no tokenising configs).
        running = dask_completed([client.submit(simulate_flight, t, pure=False)
                                  for t in itertools.islice(queue, _WINDOW * count)])
        for done, future in enumerate(running, 1):
            take(future.result())  # a flight's error propagates from here
            future.release()
            task = next(queue, None)
            if task is not None:
                running.add(client.submit(simulate_flight, task, pure=False))
            if progress is not None:
                progress(done, len(tasks))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return count


class FlightStore:
    """A campaign's flight rows on disk as they come, and the figures its statistics need.

    Rows arrive in any order; they are written as JSON lines in index order (the few that
    come early wait, at most the scheduler's window), and from each one only the numbers
    the summary is made of are kept: 8 bytes per flight, lane and metric (and the roll
    consistency's e/σ in a binary file beside). The summary is :func:`summarize`'s, bit
    for bit (the same values in the same order through the same functions).

    Args:
        path: The JSON-lines file to write (created; a ``.z`` file beside it is removed
            on :meth:`close`).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._out = path.open('w', encoding='utf-8')
        self._z_path = path.with_name(path.name + '.z')
        self._z_out = self._z_path.open('wb')
        self._waiting: dict[int, dict[str, Any]] = {}
        self.count = 0
        self.lanes: list[str] = []
        self._metrics: dict[tuple[str, str], array.array[float]] = {}
        self.draws: dict[str, array.array[float]] = {}
        # per lane: e/σ offsets in the .z file (start, count) per flight, NIS inflations
        self._z: dict[str, list[tuple[int, int]] | None] = {}
        self._inflation: dict[str, array.array[float]] = {}
        self._z_written = 0

    def add(self, row: dict[str, Any]) -> None:
        """Take one flight's row (:func:`simulate_flight`), in any order."""
        self._waiting[int(row['index'])] = row
        while self.count in self._waiting:
            self._write(self._waiting.pop(self.count))

    def _write(self, row: dict[str, Any]) -> None:
        self._out.write(json.dumps(_finite(row), ensure_ascii=False, allow_nan=False) + '\n')
        if not self.count:
            self.lanes = list(row['lanes'])
            self._z = {lane: [] for lane in self.lanes}
        self.count += 1
        for lane in self.lanes:
            figures = row['lanes'][lane]
            for m in METRICS:
                self._metrics.setdefault((lane, m.key), array.array('d')).append(figures[m.key])
            spans = self._z[lane]
            if spans is not None and 'roll_z' in figures:
                z = np.asarray(figures['roll_z'], dtype=np.float64)
                self._z_out.write(z.tobytes())
                spans.append((self._z_written, z.size))
                self._z_written += z.size
                self._inflation.setdefault(lane, array.array('d')).append(
                    figures['nis_inflation'])
            else:
                self._z[lane] = None  # a flight without: no consistency for the lane
        draws = {'roll_gyro_sf_error_ppm': row['roll_gyro_sf_error_ppm'], **row['drawn']}
        for key, value in draws.items():
            self.draws.setdefault(key, array.array('d')).append(value)

    def close(self) -> None:
        """Flush the files.

        The rows still waiting for an earlier one (a flight failed) are not written: the
        file holds flights 0 … count − 1.
        """
        self._out.close()
        self._z_out.close()

    def values(self, lane: str, key: str) -> NDArray[np.float64]:
        """One metric of one lane over the flights, in index order."""
        return np.asarray(self._metrics[(lane, key)], dtype=np.float64)

    def summary(self) -> dict[str, Any]:
        """:func:`summarize` of the rows written."""
        out: dict[str, Any] = {}
        z_all = np.fromfile(self._z_path, dtype=np.float64) if self._z_written else np.zeros(0)
        for lane in self.lanes:
            out[lane] = {m.key: statistics(self._metrics[(lane, m.key)]) for m in METRICS}
            spans = self._z[lane]
            if spans is not None and self.count:
                flat = (np.concatenate([z_all[a:a + n] for a, n in spans]) if spans
                        else np.zeros(0))
                out[lane]['consistency'] = pooled_consistency(flat, list(self._inflation[lane]))
        self._z_path.unlink(missing_ok=True)
        return out

    def flights(self) -> StoredFlights:
        """The rows, read back from the file when iterated."""
        return StoredFlights(self.path, self.count)


class StoredFlights(Sequence[dict[str, Any]]):
    """Flight rows in a JSON-lines file, read one at a time when iterated (none held).

    Non-finite figures read back as None (JSON's null), as in ``montecarlo.json``.
    """

    def __init__(self, path: Path, count: int) -> None:
        self.path = path
        self._count = count

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[dict[str, Any]]:
        with self.path.open(encoding='utf-8') as rows:
            for _, line in zip(range(self._count), rows, strict=False):
                yield json.loads(line)

    def __getitem__(self, index: Any) -> Any:
        if isinstance(index, slice):
            return list(itertools.islice(iter(self), *index.indices(self._count)))
        i = range(self._count)[index]
        return next(itertools.islice(iter(self), i, None))


# ---------------------------------------------------------------------------------------
# Text and files.


def _fmt(value: float | None, sig: int = 4) -> str:
    """A number to ``sig`` significant figures ('—' when missing)."""
    if value is None or not math.isfinite(value):
        return '—'
    if value == 0.0:
        return '0'
    mag = math.floor(math.log10(abs(value)))
    if mag >= 6 or mag < -3:
        return f'{value:.{sig - 1}e}'
    return f'{value:.{max(0, sig - 1 - mag)}f}'


def describe_flight(config: RunConfig) -> str:
    """One line: the flight every Monte Carlo run flies."""
    imu = config.nodes['imu_simulator']
    return (
        f'{imu["profile"]} {imu["duration_s"]:g} s at {imu["spin_rate_dps"]:g} °/s, '
        f'{imu["rate_hz"]:g} Hz, IMU {imu["imu_model"]}, '
        f'Δt = {", ".join(f"{p:g}" for p in sorted({config.period(n) for n in config.lanes}))} s'
    )


def describe_seeds(result: MonteCarloResult) -> str:
    """The flights' seeds in a few words (a list as ``a..b`` when it is a range)."""
    if result.seeds is None:
        return f'master seed {result.seed}'
    v = list(result.seeds)
    if len(v) > 2 and v == list(range(v[0], v[0] + len(v))):
        listed = f'{v[0]}..{v[-1]}'
    else:
        listed = ','.join(str(x) for x in v)
    return f'seeds {listed} (IMU s, gimbal s + 1)'


def format_summary(result: MonteCarloResult) -> str:
    """The per-lane table: median, p95 and worst of |x| of every metric; consistency."""
    sf = result.config.nodes['imu_simulator']['roll_gyro_sf_error_ppm']
    mode = (
        f'roll-gyro SF drawn per flight, N(0, ({abs(sf):g} ppm)²)'
        if result.sf_mode == 'drawn'
        else f'roll-gyro SF fixed at {sf:g} ppm'
    )
    head = [['lane', 'metric', 'unit', 'median |x|', 'p95 |x|', 'worst |x|']]
    body = []
    for lane, stats in result.summary.items():
        for i, m in enumerate(METRICS):
            s = stats[m.key]
            body.append(
                [
                    lane if i == 0 else '',
                    m.label,
                    m.unit,
                    _fmt(s['median_abs']),
                    _fmt(s['p95_abs']),
                    _fmt(s['max_abs']),
                ]
            )
    checks = []
    for lane, stats in result.summary.items():
        c = stats.get('consistency')
        if c:
            checks.append(
                f'  {lane}: roll NEES {_fmt(c["nees"], 3)}, |e| ≤ {c["coverage_sigma"]:g}σ in '
                f'{_fmt(c["coverage_pct"], 3)} % of {c["n"]} interval ends (95.4 % if '
                f'honest), max |e|/σ {_fmt(c["max_abs_z"], 3)}, {c["nonfinite"]} non-finite; '
                f'NIS inflation in {c["flights_inflated"]} of {result.runs} '
                f'flights (max ×{_fmt(c["max_inflation"], 3)})'
            )
    lines = [
        f'Monte Carlo: {result.runs} flights, {describe_seeds(result)}, '
        f'{describe_flight(result.config)}',
        f'  {mode}; other IMU, MEMS and encoder errors drawn from their 1σ figures',
        *_grid(head, body, left=3),
        '  of |x| over the flights: median, 95th percentile, worst; at the last sample '
        'unless said;',
        '  drift left = 100 % − drift removed, from the max after the 1st correction.',
        *checks,
        f'  {result.runs} flights in {result.wall_s:.1f} s ({result.scheduler}, '
        f'{result.workers} worker{"s" if result.workers > 1 else ""}).',
    ]
    return '\n'.join(lines)


def _grid(head: Sequence[Sequence[str]], body: Sequence[Sequence[str]], left: int) -> list[str]:
    """Aligned columns: the first ``left`` left-aligned, the rest right-aligned."""
    rows = [*head, *body]
    widths = [max(len(r[c]) for r in rows) for c in range(len(rows[0]))]
    return [
        '  '.join(
            s.ljust(w) if c < left else s.rjust(w)
            for c, (s, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in rows
    ]


def write_outputs(result: MonteCarloResult, out_dir: Path) -> list[Path]:
    """Write ``montecarlo.json`` and one histogram PNG per metric into ``out_dir``.

    Args:
        result: The Monte Carlo.
        out_dir: An existing folder.

    Returns:
        The files written.
    """
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    path = out_dir / 'montecarlo.json'
    result.write_json(path)
    written = [path]
    lanes = list(result.summary)
    bins = int(np.clip(np.sqrt(result.runs) * 2, 10, 60))
    for m in METRICS:
        # One panel per lane: the lanes differ by orders of magnitude (raw vs corrected).
        fig, axes = plt.subplots(
            len(lanes), 1, figsize=(8, 1.2 + 2.2 * len(lanes)), dpi=100, squeeze=False
        )
        for ax, lane in zip(axes[:, 0], lanes, strict=True):
            values = result.values(lane, m.key)
            s = result.summary[lane][m.key]
            finite = values[np.isfinite(values)]
            # one bin for a figure equal in every flight but for rounding (the raw lane's
            # drift left: 100 % ± 1e-14), which numpy cannot split into bins
            spread = finite.size > 0 and np.ptp(finite) > 1e-9 * max(1.0, np.abs(finite).max())
            ax.hist(finite, bins=bins if spread else 1, color='tab:blue', alpha=0.8)
            for sign in (-1.0, 1.0):
                if s['p95_abs'] is not None and math.isfinite(s['p95_abs']):
                    ax.axvline(sign * s['p95_abs'], color='k', ls='--', lw=1)
            ax.set_title(
                f'{lane}: mean {_fmt(s["mean"])}, σ {_fmt(s["std"])}, '
                f'p95 |x| {_fmt(s["p95_abs"])} {m.unit}',
                fontsize=9,
            )
            ax.set_ylabel('flights')
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel(f'{m.label}, {m.unit} (dashed: ±p95 of |x|)')
        fig.suptitle(
            f'{m.label}: {result.runs} flights, {describe_flight(result.config)}', fontsize=10
        )
        fig.tight_layout()
        png = out_dir / f'hist_{m.key}.png'
        fig.savefig(png)
        plt.close(fig)
        written.append(png)
    return written


def _values(rows: Sequence[dict[str, Any]], lane: str, key: str) -> NDArray[np.float64]:
    return np.array([r['lanes'][lane][key] for r in rows], dtype=np.float64)
