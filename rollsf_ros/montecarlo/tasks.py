"""The seed tasks of a Monte Carlo: one picklable task per flight, its seeds and its draws.

A flight's seeds come from a master seed (``SeedSequence(s).spawn(runs)[i]``) or from a
fixed seed list (flight ``s`` flies ``imu_simulator.seed = s``, ``gimbal_simulator.seed =
s + 1``: the headline statistics); from them its node seeds and roll-gyro SF
(:func:`flight_draws`) and its run configuration (:func:`flight_config`), the same in any
process. Nothing here imports rclpy.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    from rollsf_ros.run_config import RunConfig

__all__ = [
    'MAX_RUNS',
    'SF_MODES',
    'FlightDraws',
    'FlightTask',
    'MonteCarloError',
    'SfMode',
    'flight_config',
    'flight_draws',
    'flight_tasks',
]


SfMode = Literal['drawn', 'fixed']


SF_MODES: tuple[SfMode, ...] = ('drawn', 'fixed')
"""Roll-gyro SF per flight: drawn from the configured value read as 1σ, or fixed."""


MAX_RUNS = 100_000
"""Most flights one Monte Carlo takes (its JSON holds a row of ≈1 kB per flight)."""


_SEED_LIMIT = 2**31
"""Node seeds are integers in [0, 2³¹ − 1] (``imu_simulator.seed``)."""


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
    configured = task.config.imu_simulator.roll_gyro_sf_error_ppm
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
