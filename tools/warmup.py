"""Compile the numba kernels once, so that the first `rollsf run` runs at full speed.

The models' kernels are compiled on first use and cached next to their modules
(``cache=True``); on a fresh clone that first use costs tens of seconds of a run. This runs
every kernel the way the commands call it: the offline chain (Monte Carlo's path) with
every estimator method, and a half-second flight of the in-process graph with its report
(the nodes' chunked calls), written into a temporary folder and deleted.
`tools/bootstrap.sh` runs it; it prints one line.
"""

from __future__ import annotations

import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.graph import flight_nodes
from rollsf_ros.params import NODES
from rollsf_ros.report import build_report
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph

METHODS = next(s.choices for s in NODES['sf_corrector'] if s.name == 'method')
SETS = (
    'imu_simulator.duration_s=0.5',
    'sf_corrector.period_s=0.2',  # so that intervals close and every estimator kernel runs
    f'rollsf.lanes=[raw, {", ".join(METHODS)}]',
)


def main() -> int:
    """Run the kernels; return 0."""
    start = time.perf_counter()
    config = load_config(sets=SETS)
    simulate_offline(config)
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        bag = Path(tmp) / 'bag'
        run = spin_graph(flight_nodes(config, bag))
        build_report(bag, published=run.published)
    print(f'warmup: numba kernels compiled and cached in {time.perf_counter() - start:.1f} s',
          file=sys.stderr)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
