"""The report of `rollsf run` and `rollsf replay`, in the fresh image their process becomes.

Once the graph has flown, the run's process replaces itself by
``python -P -m rollsf_ros.run_report FD`` (:func:`rollsf_ros.commands.report_command`), FD an
in-memory file holding the spin's outcome; this entry reads it and makes the report as
the run would have (:func:`rollsf_ros.commands.report_run`): the same lines, files and
exit code, without the graph's libraries and heap resident beneath it.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import TYPE_CHECKING

from rollsf_ros.cli import guarded
from rollsf_ros.commands import HELD_ACROSS_EXEC, RunOutcome, report_run

if TYPE_CHECKING:
    from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Read the outcome from the file descriptor given, report; return the exit code."""
    args = sys.argv[1:] if argv is None else argv
    fd = int(args[0])
    with os.fdopen(fd, encoding='utf-8') as handover:
        outcome = RunOutcome.from_json(handover.read())

    def report() -> int:
        # a Ctrl-C held since the exec lands here, as one during the report would
        signal.pthread_sigmask(signal.SIG_UNBLOCK, HELD_ACROSS_EXEC)
        return report_run(outcome)

    return guarded(report)


if __name__ == '__main__':
    raise SystemExit(main())
