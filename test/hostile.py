"""Running `rollsf` as a hostile user would: a subprocess bounded in time and memory.

A case passes when the command refuses its input as a user error should: exit 2 (or 130),
one line on stderr, no traceback, within the time and memory bounds of issue 21.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable

ROOT = Path(__file__).resolve().parents[1]
MEMORY_BYTES = 500 * 2**20
"""Memory a case may take: issue 21's 500 MB, of resident memory (peak RSS), and of address
space (RLIMIT_AS) where the command refuses before it imports rclpy (which maps ≈800 MB of
address space it never touches)."""
ROS_ADDRESS_SPACE = 2 * 2**30
"""Address space of a command that imports rclpy: a runaway stops here, not at the swap."""
TIME = Path('/usr/bin/time')
SOURCE = ROOT / 'bags' / 'gimbal_friction'
"""A shipped flight, 7 s: the bag the hostile bags are made from."""
CPU_S = 10.0
"""CPU time (user + system) a case may take: issue 21's 10 s, judged on the time the process
used, which does not depend on how loaded the machine is."""
TIMEOUT_S = 60.0
"""Wall time after which a case fails as a hang (it does not stall the test run)."""


@dataclass(frozen=True)
class Outcome:
    """What one bounded `rollsf` run did."""

    code: int
    stdout: str
    stderr: str
    wall_s: float
    peak_rss: int
    cpu_s: float

    def refused(self, code: int = 2) -> str:
        """Assert a one-line refusal with `code` and no traceback; return that line."""
        assert self.code == code, (self.code, self.stderr[-2000:])
        assert 'Traceback' not in self.stderr, self.stderr[-2000:]
        assert self.peak_rss < MEMORY_BYTES, self.peak_rss
        assert self.cpu_s < CPU_S, self.cpu_s
        lines = self.stderr.strip().splitlines()
        errors = [x for x in lines if x.startswith('rollsf: error: ')]
        assert len(errors) == 1, lines
        return errors[0].removeprefix('rollsf: error: ')


def rollsf(*argv: str, cwd: Path | None = None, address_space: int | None = MEMORY_BYTES,
           timeout: float = TIMEOUT_S) -> Outcome:
    """Run `python -m rollsf_ros.cli ARGV` in a subprocess under the bounds of issue 21.

    Args:
        argv: The command line after `rollsf`.
        cwd: Working directory (default: the repository root).
        address_space: RLIMIT_AS, bytes (None: none; :data:`ROS_ADDRESS_SPACE` for a
            command that gets as far as importing rclpy).
        timeout: Wall seconds before the case fails as a hang.

    Returns:
        What it did, with its peak resident memory and CPU time (GNU time's %M %U %S).
    """
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'OPENBLAS_NUM_THREADS': '1',
           'NUMBA_NUM_THREADS': '1'}

    def bounded() -> None:
        if address_space is not None:
            resource.setrlimit(resource.RLIMIT_AS, (address_space, address_space))

    with tempfile.NamedTemporaryFile('r', suffix='.rss') as rss:
        start = time.perf_counter()
        done = subprocess.run(
            [str(TIME), '-q', '-f', '%M %U %S', '-o', rss.name, sys.executable, '-m',
             'rollsf_ros.cli', *argv], cwd=cwd or ROOT, env=env, capture_output=True,
            text=True, timeout=timeout, check=False,
            preexec_fn=bounded,
        )
        wall = time.perf_counter() - start
        used = (rss.read().strip().splitlines() or [''])[-1].split()
    kib, user, system = (float(x) for x in used) if len(used) == 3 else (0.0, 0.0, 0.0)
    return Outcome(done.returncode, done.stdout, done.stderr, wall, int(kib) * 1024,
                   user + system)


def derive_bag(dst: Path, edit: Callable[[str, int, int, bytes], tuple[int, bytes]]) -> Path:
    """A copy of the shipped flight, (log time, bytes) of each message through `edit`."""
    from rollsf_ros import qos
    from rollsf_ros.bag import BagWriter, read_raw

    raw = read_raw(SOURCE)
    index: dict[str, int] = {}
    with BagWriter(dst) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            i = index[topic] = index.get(topic, -1) + 1
            bag.write(topic, *edit(topic, i, log_ns, data))
    return dst
