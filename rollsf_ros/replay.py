"""`rollsf replay`: a recorded flight through the estimator side of the graph, again.

The player publishes the bag's sensor streams with their original stamps; the lanes
(sf_corrector + sins_integrator) and a recorder run with it in one process, and the new
bag has the layout of a live run, with the report beside it. Everything downstream computes
from stamps (the n-th K applies to the samples stamped in (t_n, t_{n+1}]; the corrector
pairs the streams by stamp), so replaying a bag of `rollsf run` with the same parameters
reproduces every K of the live run and the lanes' roll to rounding.

The integrators start from the bag's first `/truth/odom` (a simulated flight: the perfect
transfer alignment of the live run) or else from the configuration
(`sins_integrator.initial_*`); their initial time is always the first gimbal stamp t0.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag import BagDamagedError, BagError, read_bag, read_raw
from rollsf_ros.graph import SENSOR_TOPICS
from rollsf_ros.models.rotation import quat_rotate, quat_to_rpy
from rollsf_ros.report import ESTIMATOR_INPUTS, check_stamps, check_types

if TYPE_CHECKING:
    from rollsf_ros.params import RunConfig

INITIAL_STATE_TOPICS = ('/truth/odom', '/truth/roll')


@dataclass(frozen=True)
class Flight:
    """What a replay needs to know about a recorded flight before it starts.

    Attributes:
        bag: The bag.
        topics: The sensor topics the bag has (what the player publishes), with types.
        t0_ns: The first gimbal stamp: the flight start, ns.
        initial_state: The integrators' initial state parameters from the truth, without
            `initial_time` when the bag has no truth (empty then but for the time).
        partial: The bag is damaged and only its readable part is used.
        counts: Messages per sensor topic.
    """

    bag: Path
    topics: dict[str, str]
    t0_ns: int
    initial_state: dict[str, Any] = field(default_factory=dict)
    partial: bool = False
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def has_truth(self) -> bool:
        """Whether the initial state comes from the truth."""
        return 'initial_attitude' in self.initial_state


def inspect_flight(bag: Path, *, allow_partial: bool = False) -> Flight:
    """Check that a bag can be replayed and find its start and initial state.

    Args:
        bag: The bag folder (or .mcap file).
        allow_partial: Use the readable part of a damaged bag.

    Returns:
        The flight.

    Raises:
        BagError: Unreadable bag (:class:`BagDamagedError` when damaged and not
            ``allow_partial``), a needed topic missing or of another type, stamps that
            go backwards, or no gimbal reading.
    """
    partial = False
    try:
        types = _types(bag, allow_partial=False)
    except BagDamagedError:
        if not allow_partial:
            raise
        types, partial = _types(bag, allow_partial=True), True
    check_types(types, bag)
    missing = [t for t in ESTIMATOR_INPUTS if t not in types]
    if missing:
        msg = (
            f'{bag}: the estimator needs {", ".join(missing)}, which the bag does not have '
            f'(it has: {", ".join(sorted(types)) or "no topics"})'
        )
        raise BagError(msg)
    wanted = [*ESTIMATOR_INPUTS, *(t for t in INITIAL_STATE_TOPICS if t in types)]
    data = read_bag(bag, wanted, allow_partial=partial)
    check_stamps(data, bag)
    joint = data['/gimbal/joint_states']
    if not len(joint) or not len(data['/imu/data']):
        empty = '/gimbal/joint_states' if not len(joint) else '/imu/data'
        msg = f'{bag}: no message on {empty}: nothing to replay'
        raise BagError(msg)
    t0_ns = int(
        min(
            joint['stamp_ns'][0],
            data['/gimbal/imu']['stamp_ns'][0]
            if len(data['/gimbal/imu'])
            else joint['stamp_ns'][0],
        )
    )
    state: dict[str, Any] = {'initial_time': t0_ns * 1e-9, 'initial_time_ns': t0_ns}
    odom = data.get('/truth/odom')
    if odom is not None and len(odom):
        state.update(_truth_state(odom, data.get('/truth/roll')))
    topics = {t: ty for t, ty in types.items() if t in SENSOR_TOPICS}
    counts = {t: len(data[t]) for t in ESTIMATOR_INPUTS}
    return Flight(
        bag=bag, topics=topics, t0_ns=t0_ns, initial_state=state, partial=partial, counts=counts
    )


def _types(bag: Path, *, allow_partial: bool) -> dict[str, str]:
    """Topic -> type of every topic of a bag (a complete bag: no message is read)."""
    return read_raw(bag, [], allow_partial=allow_partial).available


def _truth_state(odom: Any, roll: Any) -> dict[str, Any]:
    """Initial state from the first truth odometry: pose, ENU velocity, unwrapped roll."""
    q = np.asarray(odom['orientation'][0], dtype=np.float64)  # [w, x, y, z]
    q = q / np.linalg.norm(q)
    # Odometry twist is in the body (child) frame: rotate it into ENU.
    vel_n = quat_rotate(q, np.asarray(odom['linear_velocity'][0], dtype=np.float64))
    first_roll = float(roll['data'][0]) if roll is not None and len(roll) else math.nan
    euler_roll = float(quat_to_rpy(q)[0])
    # /truth/roll is the unwrapped roll the live run started from; it agrees with the
    # orientation's Euler roll modulo whole turns.
    initial_roll = first_roll if math.isfinite(first_roll) else euler_roll
    return {
        'initial_attitude': [float(v) for v in q],
        'initial_velocity': [float(v) for v in vel_n],
        'initial_position': [float(v) for v in odom['position'][0]],
        'initial_roll': initial_roll,
    }


def default_out_dir(bag: Path) -> Path:
    """`bags/<bag name>_replay_<UTC time>` under the current directory."""
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    return Path('bags') / f'{bag.resolve().name}_replay_{stamp}'


def run_replay(
    config: RunConfig,
    bag: Path,
    out_dir: Path | None = None,
    *,
    allow_partial: bool = False,
    progress: bool = True,
) -> int:
    """`rollsf replay`: the player and the estimator lanes in one process, recorded, reported.

    Args:
        config: The run configuration (lanes, sf_corrector, sins_integrator sections).
        bag: The recorded flight.
        out_dir: The new bag folder (default: :func:`default_out_dir`).
        allow_partial: Replay the readable part of a damaged bag.
        progress: Show the progress line on stderr.

    Returns:
        Exit code: 0; 2 for a user error (one line on stderr, naming the file); 3 when a
        lane produced nothing (left out of the report); 130/143
        when interrupted by SIGINT/SIGTERM (the new bag then covers the replay so far).

    Raises:
        BagError: The bag cannot be replayed (the CLI turns it into one line and exit 2).
    """
    from rollsf_ros.graph import replay_nodes
    from rollsf_ros.params import ParameterError
    from rollsf_ros.report import build_report, format_table, write_outputs
    from rollsf_ros.runner import progress_bar, spin_graph

    out = out_dir or default_out_dir(bag)
    if out.exists():
        print(f'rollsf: error: {out} exists already: choose another --out', file=sys.stderr)
        return 2
    flight = inspect_flight(bag, allow_partial=allow_partial)
    if flight.partial:
        print(
            f'rollsf: warning: {bag}: damaged; replaying the readable part '
            f'({sum(flight.counts.values())} sensor messages)',
            file=sys.stderr,
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        run = spin_graph(
            replay_nodes(config, bag, out, flight), progress=progress_bar() if progress else None
        )
    except ParameterError as err:
        print(f'rollsf: error: {err}', file=sys.stderr)
        return 2
    if run.interrupted:
        print(
            f'\ninterrupted at t = {run.sim_s:.3f} s: the bag holds every message '
            'received up to the stop',
            file=sys.stderr,
        )
    print(
        f'replayed {bag} into {out} ({sum(run.published.values())} messages, '
        f'{run.sim_s:.2f} s of flight in {run.wall_s:.2f} s wall, '
        f'real-time factor {run.real_time_factor:.2f})'
    )
    report = build_report(out, published=run.published)
    print(format_table(report))
    for path in write_outputs(report, out):
        print(f'wrote {path}')
    if not run.interrupted:
        return report.exit_code  # 3: a lane produced nothing
    return 143 if run.extra.get('signal') == 'SIGTERM' else 130


__all__ = ['Flight', 'default_out_dir', 'inspect_flight', 'run_replay']
