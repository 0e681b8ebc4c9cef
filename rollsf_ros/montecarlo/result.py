"""A finished Monte Carlo and its JSON: the result, and the flight rows streamed to disk.

:class:`MonteCarloResult` holds the flights (or reads them back from a
:class:`FlightStore`) and their statistics, and writes ``montecarlo.json`` row by row.
Nothing here imports rclpy.
"""

from __future__ import annotations

import array
import itertools
import json
import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.montecarlo.metrics import METRICS
from rollsf_ros.montecarlo.statistics import pooled_consistency, statistics
from rollsf_ros.montecarlo.tasks import SfMode

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from rollsf_ros.run_config import RunConfig

__all__ = [
    'FlightStore',
    'MonteCarloResult',
    'StoredFlights',
]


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


def _values(rows: Sequence[dict[str, Any]], lane: str, key: str) -> NDArray[np.float64]:
    return np.array([r['lanes'][lane][key] for r in rows], dtype=np.float64)
