"""The ``rollsf`` command line: options in, a call into :mod:`rollsf_ros.commands`, exit code.

One ``_add_<command>`` per subcommand (``run``, ``replay``, ``report``, ``params``,
``montecarlo``, ``budget``); the bodies are in :mod:`rollsf_ros.commands`. One entry point,
``main(argv) -> int``. A user error (bad option, bad value) prints one line
``rollsf: error: ...`` on stderr and returns 2; it never shows a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from rollsf_ros.errors import EXIT_USER_ERROR, PROG, UserError
from rollsf_ros.models.checks import RangeError, check_range, interval
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rollsf_ros.models.budget import BudgetInputs
    from rollsf_ros.run_config import RunConfig

class UsageError(UserError):
    """A user error of the command line: reported as one line on stderr, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def _number(lo: float, hi: float, *, lo_open: bool = False) -> Callable[[str], float]:
    """Argument type: a finite float in a range, by :func:`~rollsf_ros.models.checks.check_range`.

    argparse names the option (``argument --duration: must be ...``), so only the
    requirement of the range error is kept.
    """

    def parse(text: str) -> float:
        try:
            return check_range('', text, lo, hi, lo_open=lo_open)
        except RangeError as e:
            msg = f'must be {e.requirement}, got {text!r}'
            raise argparse.ArgumentTypeError(msg) from None

    return parse


_RATE_DPS = _number(0.0, 1e5, lo_open=True)
_RATE0_DPS = _number(0.0, 1e5)
_TIME_S = _number(0.0, 1e6, lo_open=True)
_PPM = _number(-1e5, 1e5)
_DPH = _number(0.0, 1e6)
_ARCMIN = _number(0.0, 600.0)


SIGINT_EXIT = 130
"""Exit code of a command stopped by Ctrl-C: 128 + SIGINT."""

EXIT_CODES = """exit codes:
  0    done
  2    user error (one line on stderr: a bad option, parameter or bag)
  3    run, replay, report: a lane produced nothing and was left out of the report
       (the rest of the report is printed and written); run, replay: a node raised
       (named with its sim time; the run went on without it)
  130  run, replay: interrupted by SIGINT (143: SIGTERM); the bag and report cover the
       flight up to the stop; report (or a run's report step): interrupted, no
       report.json written"""


def build_parser() -> argparse.ArgumentParser:
    """The ``rollsf`` parser with its subcommands."""
    parser = _Parser(
        prog=PROG,
        description='In-flight roll-gyro scale-factor correction '
        'from a roll-isolated gimbal (Khyzhniak & Cherniak 2024).',
        epilog=EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    _add_budget(sub)
    _add_run(sub)
    _add_replay(sub)
    _add_report(sub)
    _add_params(sub)
    _add_montecarlo(sub)
    return parser


def _add_config_options(p: argparse.ArgumentParser, *, duration: bool,
                        set_example: str = 'imu_simulator.spin_rate_dps=5400') -> None:
    """Add --config, --set (and --duration): the run configuration of a flight command."""
    p.add_argument('--config', type=Path, default=None, metavar='FILE',
                   help='ROS 2 parameters file (default: the embedded config/flight.yaml)')
    p.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                   help=f'override one parameter, e.g. {set_example}; NODE '
                   '/<lane>/sf_corrector or /<lane>/sins_integrator sets that lane only')
    if duration:
        p.add_argument('--duration', type=_TIME_S, default=None, metavar='S',
                       help='flight duration, s (same as --set imu_simulator.duration_s=S)')


def _config(args: argparse.Namespace, extra: Sequence[str] = ()) -> RunConfig:
    """The run configuration of --config, --set, --duration and `extra` overrides.

    Raises:
        UsageError: The file or a value is wrong (one line).
    """
    from rollsf_ros.param_spec import ParameterError
    from rollsf_ros.run_config import load_config

    try:
        return load_config(args.config, _sets(args, extra))
    except ParameterError as err:
        raise UsageError(str(err)) from err


def _sets(args: argparse.Namespace, extra: Sequence[str] = ()) -> list[str]:
    """The NODE.PARAM=VALUE overrides of --set, `extra` and --duration, in that order."""
    sets = [*args.set, *extra]
    if getattr(args, 'duration', None) is not None:
        sets.append(f'imu_simulator.duration_s={args.duration!r}')
    return sets


def _add_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser(
        'run', help='fly the whole graph in one process, record it, report',
        description='Run the whole node graph (simulators, every lane, the recorder) in one '
        'process on the embedded default configuration or --config, record every topic to '
        'an MCAP bag, print the comparison table and write report.json and plots next to '
        'the bag.')
    _add_config_options(p, duration=True)
    p.add_argument('--out', type=Path, default=None, metavar='DIR',
                   help='bag folder to create (default: bags/<profile>_<UTC time>)')
    p.add_argument('--discoverable', action='store_true',
                   help='let other processes on the ROS domain see the run (ros2 topic echo, '
                   'Foxglove); by default discovery stays inside this process')
    p.add_argument('--no-progress', action='store_true', help='no progress line')
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    config = _config(args)
    from rollsf_ros.commands import run_flight

    return run_flight(config, args.out, progress=not args.no_progress,
                      discoverable=args.discoverable, fresh_image=args.own_process)


def _check_bag_path(bag: Path) -> None:
    """A bag path the OS refuses to look at (name too long, no permission): one line."""
    try:
        bag.stat()
    except FileNotFoundError:
        return  # the reader says so, naming what a bag is
    except OSError as err:
        msg = f'{bag}: cannot read the bag ({err.strerror}): give a readable BAG'
        raise UsageError(msg) from err


def _bag_error(err: Exception) -> UsageError:
    """A bag that cannot be used: one line naming the file; damage offers --allow-partial."""
    from rollsf_ros.bag import BagDamagedError

    text = str(err)
    if isinstance(err, BagDamagedError) and err.readable:
        text += f'; run again with --allow-partial to use those {err.readable} messages'
    return UsageError(text)


def _add_replay(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser(
        'replay', help='re-run the estimator lanes on a recorded flight, record, report',
        description='Replay a recorded flight (a bag of `rollsf run`, or a real vehicle\'s '
        '/imu/data, /gimbal/joint_states and /gimbal/imu recorded with `ros2 bag record`) '
        'through the estimator side of the graph (sf_corrector and sins_integrator lanes, '
        'recorder) in one process, as fast as the graph keeps up. Writes a new bag with the '
        'layout of a live run and the report beside it. The lanes compute from stamps only: '
        'a bag of `rollsf run` replayed with the same parameters gives the same K.')
    p.add_argument('bag', type=Path, metavar='BAG', help='the recorded flight (bag folder)')
    _add_config_options(p, duration=False, set_example='sf_corrector.period_s=2.0')
    p.add_argument('--lanes', nargs='+', default=None, metavar='LANE',
                   help='lanes to run (same as --set "rollsf.lanes=[...]"), e.g. raw paper; '
                   'a lane not named after a method sets its /<lane>/sf_corrector.method')
    p.add_argument('--out', type=Path, default=None, metavar='DIR',
                   help='bag folder to create (default: bags/<BAG name>_replay_<UTC time>)')
    p.add_argument('--allow-partial', action='store_true',
                   help='replay the readable part of a truncated or corrupt bag')
    _add_remap(p)
    p.add_argument('--no-progress', action='store_true', help='no progress line')
    p.set_defaults(func=_replay)


def _add_remap(p: argparse.ArgumentParser) -> None:
    p.add_argument('--remap', action='append', default=[], metavar='FROM:=TO',
                   help='read the recorded topic FROM as the contract\'s TO (as ros2 bag play '
                   '--remap), e.g. /vn100/imu:=/imu/data; repeat for each topic')


def _remaps(args: argparse.Namespace) -> dict[str, str]:
    from rollsf_ros.topics import parse_remaps

    try:
        return parse_remaps(args.remap)
    except ValueError as err:
        msg = f'--remap: {err}'
        raise UsageError(msg) from err


SIMULATORS = ('imu_simulator', 'gimbal_simulator')
"""Nodes a replay does not run: the bag holds what they published."""


def _replay(args: argparse.Namespace) -> int:
    from rollsf_ros.bag import BagError

    for item in args.set:
        node = item.partition('.')[0]
        if node in SIMULATORS:
            msg = (f'--set {item!r}: a replay does not run the {node}, the bag holds what it '
                   f'published; set it on `{PROG} run` and replay that bag')
            raise UsageError(msg)
    _check_bag_path(args.bag)
    lanes = [] if args.lanes is None else [f'rollsf.lanes=[{", ".join(args.lanes)}]']
    config = _config(args, lanes)
    from rollsf_ros.commands import run_replay

    try:
        return run_replay(config, args.bag, args.out, allow_partial=args.allow_partial,
                          progress=not args.no_progress, remap=_remaps(args),
                          fresh_image=args.own_process)
    except BagError as err:
        raise _bag_error(err) from err


def _add_report(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser(
        'report', help='the report and plots of any bag',
        description='Compute the report of a bag alone (the code `run` and `replay` use): with '
        'the truth topics the full comparison table; without them (a real flight) what the '
        'sensors show: K and Δ1 per interval, the SINS − GS roll difference over time, stamp '
        'gaps, platform gyro saturation, rejected intervals. Prints the table, writes '
        'report.json and the plots. A lane or stream that stops short of the flight is '
        'said so and its end figures are left out; exit code 3 when a lane produced '
        'nothing.')
    p.add_argument('bag', type=Path, metavar='BAG', help='the bag folder')
    p.add_argument('--out', type=Path, default=None, metavar='DIR',
                   help='folder for report.json and the plots (default: the bag folder)')
    p.add_argument('--allow-partial', action='store_true',
                   help='report on the readable part of a truncated or corrupt bag')
    _add_remap(p)
    p.set_defaults(func=_report)


def _report(args: argparse.Namespace) -> int:
    from rollsf_ros.bag import BagError
    from rollsf_ros.commands import report_bag

    _check_bag_path(args.bag)
    try:
        return report_bag(args.bag, args.out, allow_partial=args.allow_partial,
                          remap=_remaps(args))
    except BagError as err:
        raise _bag_error(err) from err


def _add_params(sub: argparse._SubParsersAction[_Parser]) -> None:
    p = sub.add_parser(
        'params', help="write the parameters file of the run's graph, for ros2 run",
        description='Write the ROS 2 parameters file of every node of the graph `rollsf run` '
        'would start with this configuration: each node under its full name, the lanes '
        '(/<lane>/sf_corrector, /<lane>/sins_integrator) with the initial state of the flight, '
        'so that `ros2 run rollsf_ros <node> --ros-args [-r __ns:=/<lane>] --params-file FILE` '
        'starts the nodes as separate processes exactly as the in-process run does.')
    _add_config_options(p, duration=True)
    p.add_argument('--out', type=Path, default=None, metavar='FILE',
                   help='file to write (default: print it)')
    p.set_defaults(func=_params)


def _params(args: argparse.Namespace) -> int:
    config = _config(args)
    from rollsf_ros.commands import write_params

    return write_params(config, args.out)


def _integer(low: int, high: int) -> Callable[[str], int]:
    """Argument type: an integer in [low, high]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
            check_range('', value, low, high)
        except ValueError:  # a RangeError too
            msg = f'must be an integer in {interval(low, high)}, got {text!r}'
            raise argparse.ArgumentTypeError(msg) from None
        return value

    return parse


def _add_montecarlo(sub: argparse._SubParsersAction[_Parser]) -> None:
    from rollsf_ros.montecarlo.tasks import MAX_RUNS, SF_MODES

    p = sub.add_parser(
        'montecarlo',
        help='many flights offline with the sensor errors drawn, statistics',
        description='Fly the configuration offline (no ROS: the vectorised chain, every lane '
        'of rollsf.lanes) over N flights, each with its own IMU, gimbal MEMS and encoder '
        'errors drawn from their 1σ figures, and print per lane the mean, σ and 95th '
        'percentile of the final roll error, lateral and vertical position error and SF '
        'residual; write montecarlo.json and histograms into --out. The flights run on a '
        'process pool, or on Dask distributed with --dask / --scheduler.',
    )
    p.add_argument(
        '--runs',
        type=_integer(1, MAX_RUNS),
        default=100,
        metavar='N',
        help='number of flights (default %(default)s)',
    )
    _add_config_options(p, duration=True)
    p.add_argument(
        '--seed',
        type=_integer(0, 2**63 - 1),
        default=1,
        metavar='S',
        help='master seed; flight i uses SeedSequence(S).spawn(N)[i] (default %(default)s)',
    )
    p.add_argument(
        '--seeds',
        type=_seed_list,
        default=None,
        metavar='LIST',
        help='a fixed seed list instead of --runs/--seed, e.g. 1..20 or 1,4,9: flight s '
        'flies imu_simulator.seed=s, gimbal_simulator.seed=s+1 (the headline statistics)',
    )
    p.add_argument(
        '--sf-mode',
        choices=SF_MODES,
        default='drawn',
        help='roll-gyro SF per flight: drawn (default; imu_simulator.'
        'roll_gyro_sf_error_ppm read as 1σ, zero mean) or fixed at that value',
    )
    p.add_argument(
        '--workers',
        type=_integer(1, 4096),
        default=None,
        metavar='W',
        help='worker processes (default: the CPU count; 1: in this process)',
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        '--dask',
        action='store_true',
        help='run on a Dask LocalCluster of W worker processes (needs the dask extra)',
    )
    where.add_argument(
        '--scheduler',
        default=None,
        metavar='ADDRESS',
        help='run on the Dask scheduler at ADDRESS, e.g. tcp://host:8786 '
        '(rollsf_ros installed on its workers)',
    )
    p.add_argument(
        '--out',
        type=Path,
        default=None,
        metavar='DIR',
        help='folder to create (default: montecarlo/<UTC time>)',
    )
    p.add_argument('--no-progress', action='store_true', help='no progress line')
    p.set_defaults(func=_montecarlo)


def _seed_list(text: str) -> list[int]:
    """Argument type: seeds as ``a..b`` (inclusive) and/or a comma list of integers."""
    seeds: list[int] = []
    try:
        for part in text.split(','):
            lo, sep, hi = part.strip().partition('..')
            seeds += list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
    except ValueError:
        seeds = []
    if not seeds or min(seeds) < 0 or max(seeds) > 2**31 - 2 or len(set(seeds)) != len(seeds):
        msg = f'must be distinct seeds 0 … {2**31 - 2} as a..b or a,b,c, got {text!r}'
        raise argparse.ArgumentTypeError(msg)
    return seeds


def _montecarlo(args: argparse.Namespace) -> int:
    from rollsf_ros.commands import run_montecarlo
    from rollsf_ros.montecarlo.runners import LOCAL_CLUSTER

    config = _config(args)
    return run_montecarlo(
        config, args.out, runs=args.runs, seed=args.seed, sf_mode=args.sf_mode,
        workers=args.workers, scheduler=LOCAL_CLUSTER if args.dask else args.scheduler,
        progress=sys.stderr.isatty() and not args.no_progress, config_sets=_sets(args),
        seeds=args.seeds)


def _add_budget(sub: argparse._SubParsersAction[_Parser]) -> None:
    from rollsf_ros.models import budget as bd  # scipy: not before main's try

    d = bd.BudgetInputs()
    p = sub.add_parser(
        'budget',
        help="the paper's error budget (Tables 2, 3/4, eq. 7), as printed and corrected",
        description="The paper's analytic error budget: Table 2 (SINS roll and position "
        'error), Table 3/4 (GS roll error) and the headline correction error δK (eq. 7), '
        "each as printed (the paper's inputs and arithmetic) beside corrected. The options "
        "set the corrected inputs; the as-printed columns always use the paper's.",
    )
    p.add_argument('--json', action='store_true', help='print JSON instead of text')
    _add_budget_sins(p, d)
    _add_budget_gs(p, d)
    _add_budget_headline(p, d)
    p.set_defaults(func=_budget)



def _add_budget_sins(p: argparse.ArgumentParser, d: BudgetInputs) -> None:
    """The options of Table 2: the SINS's scale-factor error, the roll rate, the times."""
    p.add_argument(
        '--sf-error-ppm',
        type=_PPM,
        default=d.sf_error / PPM,
        metavar='PPM',
        help='SINS roll-gyro scale-factor error (default %(default)g)',
    )
    p.add_argument(
        '--spin-rate-dps',
        type=_RATE_DPS,
        default=d.spin_rate / DEG,
        metavar='DPS',
        help='roll rate of Table 2, °/s (default %(default)g)',
    )
    p.add_argument(
        '--times-s',
        type=_TIME_S,
        nargs='+',
        default=list(d.times),
        metavar='S',
        help='flight times of Tables 2 and 3, s (default 10 60 120)',
    )


def _add_budget_gs(p: argparse.ArgumentParser, d: BudgetInputs) -> None:
    """The options of Table 3/4: the platform MEMS, the encoder, Δt and a non-ideal GS."""
    p.add_argument(
        '--gs-bias-repeatability-dph',
        type=_DPH,
        default=d.gs_bias_repeatability / DEG_PER_HOUR,
        metavar='DPH',
        help='platform MEMS bias repeatability, °/h (default %(default)g)',
    )
    p.add_argument(
        '--gs-bias-stability-dph',
        type=_DPH,
        default=d.gs_bias_stability / DEG_PER_HOUR,
        metavar='DPH',
        help='platform MEMS in-run bias stability, °/h (default %(default)g)',
    )
    p.add_argument(
        '--gs-sf-error-ppm',
        type=_PPM,
        default=d.gs_sf_error / PPM,
        metavar='PPM',
        help='platform MEMS scale-factor error (default %(default)g)',
    )
    p.add_argument(
        '--encoder-error-arcmin',
        type=_ARCMIN,
        default=d.encoder_error / ARCMIN,
        metavar='ARCMIN',
        help='encoder position error amplitude, arcmin (default %(default)g)',
    )
    p.add_argument(
        '--period-s',
        type=_TIME_S,
        default=d.period,
        metavar='S',
        help='correction period Δt, s (default %(default)g)',
    )
    p.add_argument(
        '--residual-rate-dps',
        type=_RATE0_DPS,
        default=d.residual_rate / DEG,
        metavar='DPS',
        help='uncompensated platform rate ω_n of a non-ideal GS, °/s (default %(default)g)',
    )


def _add_budget_headline(p: argparse.ArgumentParser, d: BudgetInputs) -> None:
    """The option of the headline correction error δK (eq. 7): its roll rates."""
    p.add_argument(
        '--headline-spin-rates-dps',
        type=_RATE_DPS,
        nargs='+',
        default=[w / DEG for w in d.headline_spin_rates],
        metavar='DPS',
        help='roll rates of the δK cases, °/s (default 900 3600)',
    )

def _budget(args: argparse.Namespace) -> int:
    from rollsf_ros.budget_tables import aided_budgets, format_aided_budget, format_budget
    from rollsf_ros.models import budget as bd  # scipy: not before main's try

    try:
        inputs = bd.BudgetInputs(
            sf_error=args.sf_error_ppm * PPM,
            spin_rate=args.spin_rate_dps * DEG,
            times=tuple(args.times_s),
            gs_bias_repeatability=args.gs_bias_repeatability_dph * DEG_PER_HOUR,
            gs_bias_stability=args.gs_bias_stability_dph * DEG_PER_HOUR,
            gs_sf_error=args.gs_sf_error_ppm * PPM,
            encoder_error=args.encoder_error_arcmin * ARCMIN,
            period=args.period_s,
            residual_rate=args.residual_rate_dps * DEG,
            headline_spin_rates=tuple(w * DEG for w in args.headline_spin_rates_dps),
        )
    except ValueError as err:
        raise UsageError(str(err)) from err
    result = bd.paper_budget(inputs)
    aided = aided_budgets(tuple(args.times_s))
    if args.json:
        doc = {**result.to_dict(),
               'aided': {k: dataclasses.asdict(v) for k, v in aided.items()}}
        print(json.dumps(doc, indent=2, ensure_ascii=False))
    else:
        print(format_budget(result))
        print('\n'.join(['', *format_aided_budget(aided)]))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``rollsf``; return the exit code (``EXIT_CODES``: 0 ok, 2 user error, 3 ...).

    Args:
        argv: The arguments; None: this process's command line, and the process is then
            the command's own (a run's report may take its place: a fresh image).
    """

    def command() -> int:
        parser = build_parser()
        args = parser.parse_args(argv)
        if args.command is None:
            msg = f'a command is required (choose from: {", ".join(_commands(parser))})'
            raise UsageError(msg)
        args.own_process = argv is None
        code: int = args.func(args)
        return code

    return guarded(command)


def guarded(command: Callable[[], int]) -> int:
    """A command's exit code, with a user error, Ctrl-C or a closed pipe as one line.

    Args:
        command: The command's body.

    Returns:
        Its exit code; 2 for a user error (one line on stderr), 130 for Ctrl-C.
    """
    try:
        code = command()
    except UserError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return EXIT_USER_ERROR
    except SystemExit as err:  # --help / --version: argparse exits 0
        return err.code if isinstance(err.code, int) else 0
    except KeyboardInterrupt:
        # Ctrl-C outside a graph's spin (which stops cleanly by itself): reading a bag,
        # computing a report. What was not finished is not written (commands.write_report).
        print(f'\n{PROG}: interrupted (SIGINT): what was not finished is not written',
              file=sys.stderr)
        return SIGINT_EXIT
    except BrokenPipeError:
        # Output piped into e.g. `head`: not an error; silence the flush at exit.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    return code


def _commands(parser: argparse.ArgumentParser) -> list[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices)
    return []


if __name__ == '__main__':
    raise SystemExit(main())
