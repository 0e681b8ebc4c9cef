"""The bodies of the `rollsf` commands: check, spin, record, report, exit code.

`rollsf run` and `rollsf replay` differ only in the graph they spin (:mod:`rollsf_ros.graph`)
and in what they check first; everything after (the output folder's checks, the spin, an
interruption or a full disk, the report, the exit code) is one path,
:func:`_spin_record_report`. The parser (:mod:`rollsf_ros.cli`) turns options into the
arguments here; the mechanisms live below (:mod:`rollsf_ros.runner`,
:mod:`rollsf_ros.replay`, :mod:`rollsf_ros.report`, :mod:`rollsf_ros.montecarlo`). Each
command imports only its own: `rollsf report` does not load the flight models (scipy's
signal and integrate, ≈ 60 MB resident) nor rclpy.

A user error raises :class:`CommandError` (one line on stderr, exit code 2) before anything
is written; a run that ends early returns 130/143 (SIGINT/SIGTERM) or 2 (the disk filled),
with the bag and its report covering the flight up to the stop.
"""

from __future__ import annotations

import contextlib
import errno
import gc
import json
import os
import shutil
import signal
import site
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from rollsf_ros.bag import BagDamagedError, BagError
from rollsf_ros.bag.spill import give_back_freed
from rollsf_ros.errors import EXIT_USER_ERROR, PROG, UserError
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.report import build_report, format_table, write_outputs
from rollsf_ros.report.model import LANE_LEFT_OUT_EXIT
from rollsf_ros.report.table import skipped_line

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence

    from rollsf_ros.graph import NodeSpec
    from rollsf_ros.montecarlo.tasks import SfMode
    from rollsf_ros.report.model import Report
    from rollsf_ros.run_config import RunConfig
    from rollsf_ros.runner import GraphRun

SIGNAL_EXIT = {'SIGINT': 130, 'SIGTERM': 143}
"""Exit code of a run stopped by a signal: 128 + the signal number."""


class CommandError(UserError):
    """A user error: reported as one line on stderr, exit code 2, nothing written."""


def warn(text: str) -> None:
    """One warning line on stderr."""
    print(f'{PROG}: warning: {text}', file=sys.stderr)


def utc_stamp() -> str:
    """The current UTC time as used in default folder names, e.g. 20250131T142501Z."""
    return time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())


def default_run_dir(config: RunConfig) -> Path:
    """`bags/<profile>_<UTC time>` under the current directory."""
    return Path('bags') / f'{config.imu_simulator.profile}_{utc_stamp()}'


def default_replay_dir(bag: Path) -> Path:
    """`bags/<bag name>_replay_<UTC time>` under the current directory."""
    return Path('bags') / f'{bag.resolve().name}_replay_{utc_stamp()}'


def check_out_dir(out: Path) -> None:
    """Refuse an output folder that exists or cannot be created, before anything is written.

    Creates the missing parents (they are the user's choice of place) and probes the folder
    itself by creating and removing it, so a read-only place or a path under a file is
    refused here, not as a traceback from inside the recorder.

    Raises:
        CommandError: One line naming the folder and what to do.
    """
    try:  # exists() raises on a name the OS refuses (too long, a loop of links)
        if out.exists() or out.is_symlink():
            msg = f'{out} already exists: choose another --out'
            raise CommandError(msg)
        blocker = next((p for p in out.parents if p.exists() and not p.is_dir()), None)
        if blocker is not None:
            msg = f'{out}: {blocker} is a file, not a folder: choose an --out outside it'
            raise CommandError(msg)
        make_folder(out)
        out.rmdir()
    except OSError as err:
        msg = f'{out}: cannot create the folder ({err.strerror}): choose a writable --out'
        raise CommandError(msg) from err


def make_folder(folder: Path) -> None:
    """Create a folder and its missing parents; where the OS refuses one, none is left.

    Raises:
        OSError: The OS refused a folder (the parents made before it are removed).
    """
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        for made in (p for p in missing if p.is_dir()):  # deepest first
            made.rmdir()  # a refused place is left as it was
        raise


def check_report_dir(out: Path) -> None:
    """Refuse a report folder the OS will not let us write, before the report is computed.

    A folder that exists must be one we may write into; a new one is probed as by
    :func:`check_out_dir` (its missing parents are created).

    Raises:
        CommandError: One line naming the folder, the reason and the fix.
    """
    try:
        if out.is_dir():
            if not os.access(out, os.W_OK | os.X_OK):
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
            return
    except OSError as err:
        msg = f'{out}: cannot write the report ({err.strerror}): choose a writable --out'
        raise CommandError(msg) from err
    check_out_dir(out)


REPORT_JSON = 'report.json'


def write_report(report: Report, out: Path) -> list[Path]:
    """Write report.json and the plots so that an interruption leaves no report.json half done.

    Everything is written into a staging folder inside `out`, then moved in by rename: the
    plots first, report.json last, an older report.json taken away before the first plot
    replaces one of its own, with SIGINT and SIGTERM held back while the files move. So a
    Ctrl-C or SIGTERM leaves the old report whole (it came while computing) or the new one
    whole (it came as the files moved: it lands after); a full disk while moving, new
    plots and no report.json; never a new report.json without its plots.

    Raises:
        OSError: A file cannot be written (the staging folder is removed).
    """
    out.mkdir(parents=True, exist_ok=True)
    stage: Path | None = None
    try:
        with _signals_held():  # not between making the staging folder and owning it
            stage = Path(tempfile.mkdtemp(prefix=f'.{REPORT_JSON}.partial-', dir=out))
        staged = write_outputs(report, stage)
        # Moved in and cleaned up with Ctrl-C held: a signal then lands after the report
        # is whole, never between its files or with the staging folder left behind.
        with _signals_held():
            (out / REPORT_JSON).unlink(missing_ok=True)
            written = []
            for path in sorted(staged, key=lambda p: p.name == REPORT_JSON):
                path.replace(out / path.name)
                written.append(out / path.name)
            shutil.rmtree(stage, ignore_errors=True)
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
    return sorted(written, key=lambda p: p.name != REPORT_JSON)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered on leaving) around a few file operations.

    By Python's handlers, not the thread's signal mask: a process with other threads (numpy,
    numba, compression) has the signal delivered to one of them, and Python then raises
    KeyboardInterrupt in the main thread all the same, mid-operation. Off the main thread
    nothing is held (no Python handler runs there).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda signum, _frame: caught.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            signal.raise_signal(caught[0])  # now, by the handler in force again


def _spin_record_report(
    specs: Sequence[NodeSpec],
    out: Path,
    *,
    done: Callable[[float, float, float, int], str],
    progress: bool,
    discoverable: bool = False,
    warnings: Sequence[str] = (),
    draw: str | None = None,
    mounting: Sequence[float] = (0.0, 0.0, 0.0),
    fresh_image: bool = False,
) -> int:
    """The one path of `run` and `replay`: spin the graph, then report on the bag it wrote.

    Args:
        specs: The graph (its source first, its recorder writing `out` last).
        out: The bag folder, checked by :func:`check_out_dir`.
        done: The summary line from (sim s, wall s, real-time factor, messages).
        progress: Show the progress line on stderr.
        discoverable: Let other processes on the ROS domain see the run.
        warnings: Lines to show once the graph ran (not before: a node that rejects its
            parameters must leave one error line alone).
        draw: The seeds the flight drew its sensor errors from, for the report's footer
            (None: not known).
        mounting: The graph's ``imu_mounting_rpy_deg``, for the report's `/imu/data`.
        fresh_image: The process is the command's own (the `rollsf` command line): the
            report is made by a fresh interpreter in its place (:func:`_exec_report`).

    Returns:
        0; 3 when a lane produced nothing (left out of the report) or a node raised (named
        on stderr, the run went on without it); 130/143 when a signal
        stopped the run; 2 when the recorder stopped (disk full).

    Raises:
        CommandError: A node rejected its parameters, or the bag could not be created.
    """
    # rclpy only here: `rollsf report`, `params` and `montecarlo` run without a ROS graph
    from rollsf_ros.runner import ForeignGraphError, progress_bar, spin_graph

    try:
        run = spin_graph(specs, progress=progress_bar() if progress else None,
                         discoverable=discoverable)
    except (ParameterError, BagError, ForeignGraphError) as err:
        raise CommandError(str(err)) from err
    _run_summary(run, done, warnings)
    outcome = RunOutcome.of(run, out, draw=draw, mounting=mounting)
    del run
    if fresh_image:
        _exec_report(outcome)  # returns only where the platform cannot
    # The destroyed graph (its nodes, in reference cycles through their callbacks, and with
    # them the DDS participant) freed now rather than kept beside the report's arrays.
    gc.collect()
    return report_run(outcome)


@dataclass(frozen=True)
class RunOutcome:
    """What the report of a run needs of its spin, as plain values (it crosses an exec).

    Args:
        out: The bag folder.
        published: Messages published per topic during the run.
        mounting: The graph's ``imu_mounting_rpy_deg``.
        draw: The seeds of the flight's sensor errors, for the footer (None: not known).
        failure: What stopped the run early (a node's one-line reason), or None.
        foreign: The failure was a publisher outside the run.
        interrupted: A signal or a failure stopped the run early.
        signal: The name of the signal that stopped it, or None.
        lost_node: A node raised and the run went on without it.
    """

    out: str
    published: dict[str, int]
    mounting: list[float]
    draw: str | None
    failure: str | None
    foreign: bool
    interrupted: bool
    signal: str | None
    lost_node: bool

    @classmethod
    def of(cls, run: GraphRun, out: Path, *, draw: str | None,
           mounting: Sequence[float]) -> RunOutcome:
        """The outcome of a finished spin."""
        signal_name = run.extra.get('signal')
        return cls(out=str(out), published=dict(run.published),
                   mounting=[float(x) for x in mounting], draw=draw,
                   failure=run.extra.get('failure'), foreign=bool(run.extra.get('foreign')),
                   interrupted=run.interrupted,
                   signal=None if signal_name is None else str(signal_name),
                   lost_node=bool(run.dead))

    def to_json(self) -> str:
        """The outcome as one JSON object."""
        return json.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str) -> RunOutcome:
        """The outcome :meth:`to_json` wrote."""
        return cls(**json.loads(text))


def report_run(outcome: RunOutcome) -> int:
    """The report of a run's bag, printed and written beside it; the run's exit code.

    Args:
        outcome: The finished spin.

    Returns:
        As :func:`_spin_record_report`.
    """
    report, error = _report_bag(outcome)
    if error is not None:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        return EXIT_USER_ERROR
    assert report is not None  # no error: the report was built
    if not outcome.interrupted:
        # 3: a lane produced nothing, or a node raised (a run that lost a node is not done)
        return report.exit_code or (LANE_LEFT_OUT_EXIT if outcome.lost_node else 0)
    return SIGNAL_EXIT.get(str(outcome.signal), 130)


REPORT_MODULE = 'rollsf_ros.run_report'
"""The entry the run's process becomes for its report (:func:`report_command`)."""

HELD_ACROSS_EXEC = frozenset({signal.SIGINT, signal.SIGTERM})
"""Signals blocked from the exec until the report's image unblocks them."""


def report_command(fd: int) -> tuple[list[str], dict[str, str]]:
    """The command line and environment of the fresh image that reports a run.

    It runs this copy of rollsf_ros whatever the working directory holds: ``-P`` keeps
    the directory off the front of ``sys.path``, and a copy outside the interpreter's site
    directories (a source checkout) goes first on ``PYTHONPATH``. One in a site directory
    is found there; on ``PYTHONPATH`` it would go before the standard library.

    Args:
        fd: The in-memory file holding the run's outcome (:class:`RunOutcome`).
    """
    env = dict(os.environ)
    root = Path(__file__).resolve().parents[1]
    sites = {Path(p).resolve() for p in (*site.getsitepackages(), site.getusersitepackages())}
    if root not in sites:
        env['PYTHONPATH'] = os.pathsep.join(p for p in (str(root), env.get('PYTHONPATH')) if p)
    return [sys.executable, '-P', '-m', REPORT_MODULE, str(fd)], env


def _exec_report(outcome: RunOutcome) -> None:
    """Replace this process by a fresh interpreter that makes the run's report.

    What the graph leaves resident (rclpy and the DDS libraries, the flight models, an
    hour's heap that the allocator keeps) is then not under the report: a run needs the
    larger of the graph's memory and its report's, not their sum. The same process (its
    pid, its signals, its exit code) goes on; the outcome is handed over in an anonymous
    in-memory file, so nothing is left on disk. Returns only where the platform has no
    such file or refuses the exec (the report is then made here).

    Args:
        outcome: The finished spin.
    """
    if not hasattr(os, 'memfd_create'):
        return
    fd = os.memfd_create('rollsf-run-outcome', 0)  # inherited across the exec
    try:
        with open(fd, 'w', encoding='utf-8', closefd=False) as handover:
            handover.write(outcome.to_json())
        os.lseek(fd, 0, os.SEEK_SET)
        os.set_inheritable(fd, True)
        command, env = report_command(fd)
        sys.stdout.flush()
        sys.stderr.flush()
        # Ctrl-C and SIGTERM held across the exec (the mask is kept): the new image takes
        # them once its handlers are in place (run_report), never in its imports
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, HELD_ACROSS_EXEC)
        try:
            os.execve(command[0], command, env)
        finally:  # only when the exec was refused
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
    except OSError:
        os.close(fd)


def _run_summary(run: GraphRun, done: Callable[[float, float, float, int], str],
                 warnings: Sequence[str]) -> None:
    """Print the warnings, the stop, the summary line and the nodes that raised.

    Args:
        run: The finished spin.
        done: The summary line from (sim s, wall s, real-time factor, messages).
        warnings: Lines to show once the graph ran.
    """
    for text in warnings:
        warn(text)
    failure = run.extra.get('failure')
    if run.interrupted and failure is None:
        print(f'\ninterrupted at t = {run.sim_s:.3f} s: the bag holds every message '
              'received up to the stop', file=sys.stderr)
    print(done(run.sim_s, run.wall_s, run.real_time_factor, sum(run.published.values())))
    for gone in run.dead:
        print(f'{PROG}: node {gone["node"]} raised at t = {gone["sim_s"]:.3f} s and the run went '
              f'on without it: {gone["error"]}', file=sys.stderr)


def _report_bag(outcome: RunOutcome) -> tuple[Report | None, str | None]:
    """The report on the bag the run wrote, printed and written beside it.

    Args:
        outcome: The finished spin (its message counts, whether a node stopped it, and why).

    Returns:
        The report (None when the bag gave none), and the error line (None: none).
    """
    failure, out = outcome.failure, Path(outcome.out)
    error = None
    fix = 'free space or choose another --out'
    give_back_freed()  # a process's policy: the report's long temporaries unmapped once freed
    try:
        report = build_report(out, published=outcome.published,
                              imu_mounting_rpy_deg=outcome.mounting)
    except BagError as err:
        # Only a recorder that stopped early leaves a bag without a report: one it could
        # not finish (damaged), or one with nothing in it (a disk full from the start).
        error = f'{failure or err}; {fix}'
        if isinstance(err, BagDamagedError):
            error += f'; `{PROG} report {out} --allow-partial` reads what was written'
        return None, error
    print(format_table(report, draw=outcome.draw))
    try:
        written = write_report(report, out)
    except OSError as err:
        written = []
        error = f'{out}: report.json and plots not written ({err.strerror}); {fix}'
    for path in written:
        print(f'wrote {path}')
    if failure is not None:
        stopped = f'{failure}: the bag and its report cover the flight up to there'
        if error is not None:
            stopped += '; report.json and plots not written'
        error = stopped if outcome.foreign else f'{stopped}; {fix}'
    return report, error


def run_flight(config: RunConfig, out_dir: Path | None = None, *, progress: bool = True,
               discoverable: bool = False, fresh_image: bool = False) -> int:
    """`rollsf run`: the whole graph in one process, recorded, then the report.

    Args:
        config: The run configuration.
        out_dir: The bag folder to create (default: :func:`default_run_dir`).
        progress: Show the progress line on stderr.
        discoverable: Let other processes on the ROS domain see the run's topics.
        fresh_image: Make the report in a fresh process image (the command's own process).

    Returns:
        The exit code of :func:`_spin_record_report`.

    Raises:
        CommandError: A configuration the models reject, or an unusable `out_dir`.
    """
    from rollsf_ros.flight.checks import period_warning
    from rollsf_ros.graph import flight_nodes

    out = out_dir or default_run_dir(config)
    try:
        specs = flight_nodes(config, out)
    except ParameterError as err:
        raise CommandError(str(err)) from err
    check_out_dir(out)
    text = period_warning(config, config.imu_simulator.duration_s)

    def done(sim: float, wall: float, rtf: float, messages: int) -> str:
        return (f'recorded {out} ({messages} messages, {sim:.2f} s simulated in {wall:.2f} s '
                f'wall, real-time factor {rtf:.2f})')

    draw = (f'imu_simulator.seed {config.imu_simulator.seed}, '
            f'gimbal_simulator.seed {config.gimbal_simulator.seed}')
    return _spin_record_report(specs, out, done=done, progress=progress,
                               discoverable=discoverable, warnings=[text] if text else [],
                               draw=draw, fresh_image=fresh_image)


def run_replay(config: RunConfig, bag: Path, out_dir: Path | None = None, *,
               allow_partial: bool = False, progress: bool = True,
               remap: dict[str, str] | None = None, fresh_image: bool = False) -> int:
    """`rollsf replay`: the player and the estimator lanes in one process, recorded, reported.

    Args:
        config: The run configuration (lanes, sf_corrector, sins_integrator sections).
        bag: The recorded flight.
        out_dir: The new bag folder (default: :func:`default_replay_dir`).
        allow_partial: Replay the readable part of a damaged bag.
        progress: Show the progress line on stderr.
        remap: Recorded topic -> contract topic (a bag with topic names of its own).
        fresh_image: Make the report in a fresh process image (the command's own process).

    Returns:
        The exit code of :func:`_spin_record_report`.

    Raises:
        BagError: The bag cannot be replayed (the CLI turns it into one line and exit 2).
        CommandError: An unusable `out_dir`.
    """
    from rollsf_ros.flight.checks import period_warning
    from rollsf_ros.graph import replay_nodes
    from rollsf_ros.replay import inspect_flight

    out = out_dir or default_replay_dir(bag)
    try:
        taken = out.exists()
    except OSError:  # a name the OS refuses: check_out_dir says so
        taken = True
    if taken:  # before the bag is read: the cheap refusal first
        check_out_dir(out)
    flight = inspect_flight(bag, allow_partial=allow_partial, remap=remap,
                            gimbal=bool(config.corrected),
                            joint_name=config.nodes['sf_corrector']['gimbal_joint_name'])
    check_out_dir(out)
    warnings = [f'{bag}: damaged; replaying the readable part '
                f'({sum(flight.counts.values())} sensor messages): {flight.damage}'
                ] if flight.partial else []
    if flight.skipped:
        warnings.append(f'{bag}: {skipped_line(flight.skipped)}')
    if (text := period_warning(config, flight.duration_s)) is not None:
        warnings.append(text)

    def done(sim: float, wall: float, rtf: float, messages: int) -> str:
        return (f'replayed {bag} into {out} ({messages} messages, {sim:.2f} s of flight in '
                f'{wall:.2f} s wall, real-time factor {rtf:.2f})')

    return _spin_record_report(replay_nodes(config, bag, out, flight), out, done=done,
                               progress=progress, warnings=warnings,
                               mounting=config.nodes['sins_integrator']['imu_mounting_rpy_deg'],
                               fresh_image=fresh_image)


def report_bag(bag: Path, out_dir: Path | None = None, *, allow_partial: bool = False,
               remap: dict[str, str] | None = None) -> int:
    """`rollsf report`: the report and plots of a bag alone.

    Args:
        bag: The bag folder (or .mcap file).
        out_dir: Where report.json and the plots go (default: the bag folder).
        allow_partial: Report on the readable part of a damaged bag.
        remap: Recorded topic -> contract topic (a bag with topic names of its own).

    Returns:
        0; 3 when a lane produced nothing (left out of the report).

    Raises:
        BagError: The bag cannot be read (the CLI turns it into one line and exit 2).
        CommandError: The report cannot be written.
    """
    out = out_dir or (bag if bag.is_dir() else bag.parent)
    check_report_dir(out)
    give_back_freed()
    report = build_report(bag, allow_partial=allow_partial, remap=remap)
    print(format_table(report))
    try:
        written = write_report(report, out)
    except OSError as err:
        msg = f'{out}: cannot write the report ({err.strerror}): choose a writable --out'
        raise CommandError(msg) from err
    for path in written:
        print(f'wrote {path}')
    return report.exit_code  # 3: a lane produced nothing


def write_params(config: RunConfig, out: Path | None) -> int:
    """`rollsf params`: the parameters file of every node of a run's graph.

    The file a separate-process start needs: each node under its full name, the lanes'
    integrators with the initial state of the flight (its alignment at t0), so that
    `ros2 run rollsf_ros <node> --ros-args -r __ns:=/<lane> --params-file FILE` starts each
    node as `rollsf run` would. The recorder's `output_dir` is left out: a recorder started
    from the file names a new `bags/<UTC time>` folder each time (or `-p output_dir:=DIR`).

    Args:
        config: The run configuration.
        out: The file to write (None: stdout).

    Returns:
        0.

    Raises:
        CommandError: A configuration the models reject, or a file that cannot be written.
    """
    from rollsf_ros.graph import flight_nodes, parameters_file

    try:
        specs = flight_nodes(config, default_run_dir(config))
    except ParameterError as err:
        raise CommandError(str(err)) from err
    specs = [
        replace(s, parameters={k: v for k, v in s.parameters.items() if k != 'output_dir'})
        for s in specs
    ]
    text = parameters_file(specs)
    if out is None:
        print(text, end='')
        return 0
    try:
        make_folder(out.parent)
        with out.open('x', encoding='utf-8') as f:
            f.write(text)
    except FileExistsError as err:
        msg = f'{out} already exists: choose another --out'
        raise CommandError(msg) from err
    except OSError as err:
        msg = f'{out}: cannot write the parameters file ({err.strerror}): choose another --out'
        raise CommandError(msg) from err
    print(f'wrote {out}')
    return 0


def run_montecarlo(config: RunConfig, out_dir: Path | None, *, runs: int, seed: int,
                   sf_mode: SfMode, workers: int | None, scheduler: str | None,
                   progress: bool, config_sets: Sequence[str],
                   seeds: Sequence[int] | None = None) -> int:
    """`rollsf montecarlo`: the offline chain over many drawn flights, statistics, files.

    Args:
        config: The run configuration.
        out_dir: The folder to create (default: `montecarlo/<UTC time>`).
        runs: Number of flights.
        seed: Master seed.
        sf_mode: `drawn` or `fixed` roll-gyro SF.
        workers: Worker processes (None: the CPU count).
        scheduler: A Dask scheduler address, :data:`montecarlo.runners.LOCAL_CLUSTER`, or None.
        progress: Show a progress line on stderr.
        config_sets: The --set overrides, for the workers to rebuild the configuration.
        seeds: A fixed seed list (one flight per seed; `runs` and `seed` ignored), or None.

    Returns:
        0, or 130 when interrupted (the flights finished kept in flights.jsonl).

    Raises:
        CommandError: An unusable `out_dir` or a configuration the flights cannot run.
    """
    from rollsf_ros.flight.checks import check_flight
    from rollsf_ros.montecarlo import plots as montecarlo_plots
    from rollsf_ros.montecarlo import runners as montecarlo_runners
    from rollsf_ros.montecarlo.tasks import MonteCarloError
    from rollsf_ros.montecarlo.text import format_summary

    try:
        check_flight(config)
    except ParameterError as err:
        raise CommandError(str(err)) from err
    out = out_dir or Path('montecarlo') / utc_stamp()
    check_out_dir(out)
    out.mkdir(parents=True)

    def show(done: int, total: int) -> None:
        print(f'\rmontecarlo: {done}/{total} flights', end='', file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr)

    # the flights stream to disk as they come (the parent holds none), montecarlo.json
    # is then written from there; the stream is kept only when the campaign stops early
    rows = out / 'flights.jsonl'
    try:
        result = montecarlo_runners.run_montecarlo(
            config, runs=runs, seed=seed, sf_mode=sf_mode, workers=workers, scheduler=scheduler,
            progress=show if progress else None, config_sets=config_sets, seeds=seeds,
            store=rows)
    except MonteCarloError as err:
        _keep_flights(out, rows)
        raise CommandError(str(err)) from err
    except KeyboardInterrupt:
        kept = _keep_flights(out, rows)
        print(f'\n{PROG}: montecarlo interrupted; {kept}', file=sys.stderr)
        return SIGNAL_EXIT['SIGINT']
    print(format_summary(result))
    files = montecarlo_plots.write_outputs(result, out)
    rows.unlink()
    print(f'wrote {files[0]} and {len(files) - 1} histograms in {out}')
    return 0


def _keep_flights(out: Path, rows: Path) -> str:
    """After a campaign that stopped early: its finished flights kept, or nothing left."""
    for extra in (rows.with_name(rows.name + '.z'),):
        extra.unlink(missing_ok=True)
    done = sum(1 for _ in rows.open(encoding='utf-8')) if rows.exists() else 0
    if not done:
        rows.unlink(missing_ok=True)
        if not any(out.iterdir()):
            out.rmdir()
        return 'nothing written'
    return f'the {done} flights finished are in {rows} (one JSON row a line)'


__all__ = ['EXIT_USER_ERROR', 'REPORT_JSON', 'CommandError', 'check_out_dir', 'check_report_dir',
           'default_replay_dir', 'default_run_dir', 'make_folder', 'report_bag', 'run_flight',
           'run_montecarlo', 'run_replay', 'write_params', 'write_report']
