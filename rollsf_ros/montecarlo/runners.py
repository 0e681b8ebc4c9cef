"""The flights of a Monte Carlo run: in this process, on a process pool or on Dask.

Each flight is one independent task (:mod:`.tasks`), flown by
:func:`rollsf_ros.flight.offline.simulate_offline` (every lane the configuration names) and
reduced to a row of figures (:func:`simulate_flight`, :mod:`.metrics`); the results depend
neither on the scheduler nor on the order flights finish in. Nothing here imports rclpy.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any

from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.flight.vehicle import mean_spin_rate
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.montecarlo.metrics import effective_sf_error, flight_metrics
from rollsf_ros.montecarlo.result import FlightStore, MonteCarloResult
from rollsf_ros.montecarlo.statistics import summarize
from rollsf_ros.montecarlo.tasks import (
    FlightTask,
    MonteCarloError,
    SfMode,
    flight_config,
    flight_draws,
    flight_tasks,
)

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.run_config import RunConfig

__all__ = [
    'LOCAL_CLUSTER',
    'Progress',
    'run_montecarlo',
    'simulate_flight',
]


LOCAL_CLUSTER = 'local'
"""``scheduler`` value for a Dask LocalCluster started (and stopped) here."""


_WINDOW = 4
"""Tasks queued per pool worker at a time."""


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
        seed: Master seed (:mod:`rollsf_ros.montecarlo.tasks` says how a flight's seeds derive).
        sf_mode: See ``SF_MODES``.
        workers: Worker processes (default ``os.cpu_count()``, at most ``runs``); 1 runs
            the flights in this process. With ``scheduler='local'``, the Dask workers.
        scheduler: None for the local process pool; ``'local'`` for a Dask LocalCluster
            started here; else the address of a Dask scheduler (``tcp://host:8786``).
        progress: Called as flights finish.
        config_sets: The overrides behind ``config``, recorded in the JSON.
        seeds: A fixed seed list (:mod:`.tasks`): one flight per seed, ``runs`` and ``seed``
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
    workers = _worker_count(workers, runs)
    sink = FlightStore(store) if store is not None else None
    rows: list[dict[str, Any]] = []
    take: Callable[[dict[str, Any]], None] = rows.append if sink is None else sink.add
    start = time.perf_counter()
    try:
        workers, where = _fly(tasks, scheduler, workers, take, progress)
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


def _worker_count(workers: int | None, runs: int) -> int:
    """The workers asked for (None: one a CPU), checked, at most one a flight.

    Raises:
        MonteCarloError: Not an integer of at least 1.
    """
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        msg = f'workers must be an integer >= 1, got {workers!r}'
        raise MonteCarloError(msg)
    return min(workers, runs)


def _fly(tasks: Sequence[FlightTask], scheduler: str | None, workers: int,
         take: Callable[[dict[str, Any]], None], progress: Progress | None) -> tuple[int, str]:
    """The flights on the scheduler asked for, each row to ``take`` as it comes.

    Args:
        tasks: The flights.
        scheduler: None: this process (one worker) or the process pool; else Dask's.
        workers: The workers (:func:`_worker_count`).
        take: Where each flight's row goes.
        progress: Called as flights finish.

    Returns:
        The workers that flew them (Dask's may differ from those asked for), and where.
    """
    if scheduler is not None:
        workers = _run_dask(tasks, scheduler, workers, take, progress)
        return workers, 'dask-local' if scheduler == LOCAL_CLUSTER else f'dask {scheduler}'
    if workers == 1:
        for done, task in enumerate(tasks, 1):
            take(simulate_flight(task))
            if progress is not None:
                progress(done, len(tasks))
        return workers, 'in-process'
    _run_pool(tasks, workers, take, progress)
    return workers, 'process-pool'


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
