"""Running `rollsf` as a hostile user would: a subprocess bounded in time and memory.

A case passes when the command refuses its input as a user error should: exit 2 (or 130),
one line on stderr, no traceback, within the time and memory bounds of issue 21.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MEMORY_BYTES = 500 * 2**20
"""Address space a case may take (RLIMIT_AS): issue 21's 500 MB."""
TIMEOUT_S = 10.0
"""Wall time a case may take: issue 21's 10 s (a hang fails the test, it does not stall it)."""


@dataclass(frozen=True)
class Outcome:
    """What one bounded `rollsf` run did."""

    code: int
    stdout: str
    stderr: str
    wall_s: float

    def refused(self, code: int = 2) -> str:
        """Assert a one-line refusal with `code` and no traceback; return that line."""
        assert self.code == code, (self.code, self.stderr[-2000:])
        assert 'Traceback' not in self.stderr, self.stderr[-2000:]
        lines = self.stderr.strip().splitlines()
        errors = [x for x in lines if x.startswith('rollsf: error: ')]
        assert len(errors) == 1, lines
        return errors[0].removeprefix('rollsf: error: ')


def _bounded() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def rollsf(*argv: str, cwd: Path | None = None, memory: bool = True,
           timeout: float = TIMEOUT_S) -> Outcome:
    """Run `python -m rollsf_ros.cli ARGV` in a subprocess under the bounds of issue 21.

    Args:
        argv: The command line after `rollsf`.
        cwd: Working directory (default: the repository root).
        memory: Bound the address space to :data:`MEMORY_BYTES` (off for a graph run:
            DDS maps large shared-memory segments of address space it never touches).
        timeout: Wall seconds before the case fails as a hang.
    """
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'OPENBLAS_NUM_THREADS': '1',
           'NUMBA_NUM_THREADS': '1'}
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, '-m', 'rollsf_ros.cli', *argv], cwd=cwd or ROOT, env=env,
        capture_output=True, text=True, timeout=timeout, check=False,
        preexec_fn=_bounded if memory else None,
    )
    return Outcome(done.returncode, done.stdout, done.stderr, time.perf_counter() - start)
