"""ROS isolation for the tests: a random domain per test run, localhost discovery only,
and a fresh rclpy Context per test (so no test shares a graph or state with another)."""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rclpy.context import Context

# Set before any rclpy context is initialised (the middleware reads these at init), and
# inherited by the ROS processes a test starts. Other test runs on this machine (other
# developers, CI) pick their own domain, so their graphs do not mix with ours.
os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 100))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)  # deprecated spelling; would conflict
os.environ.pop('ROS_STATIC_PEERS', None)


@pytest.fixture
def ros_context() -> Iterator[Context]:
    """A fresh, initialised rclpy Context, shut down after the test."""
    # Imported here: the tests of the pure models never load rclpy.
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


def _real_bags_dir() -> Path | None:
    """``../shared/realbags`` beside the clone (a git worktree: beside its main clone)."""
    root = Path(__file__).resolve().parents[1]
    candidates = [root.parent / 'shared' / 'realbags']
    git = root / '.git'
    if git.is_file():  # a worktree: "gitdir: <clone>/.git/worktrees/<name>"
        gitdir = Path(git.read_text(encoding='utf-8').split(':', 1)[1].strip())
        candidates.append(gitdir.parents[2].parent / 'shared' / 'realbags')
    return next((c for c in candidates if (c / 'test1.bag').is_file()), None)


@pytest.fixture(scope='session')
def real_bags() -> Path:
    """The folder of the real ROS 1 bags (``../shared/realbags``); skip where absent."""
    found = _real_bags_dir()
    if found is None:
        pytest.skip('../shared/realbags (the real ROS 1 bags) is not beside the clone')
    return found
