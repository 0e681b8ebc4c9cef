"""The environment is locked: requirements.lock pins everything setup.py declares.

A fresh machine installs from the lock (tools/bootstrap.sh), so a release of numpy, mypy or
a ros-jazzy wheel after the lock was written changes nothing until tools/lock.sh is run.
"""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / 'requirements.lock'
EXTRAS = ('ros', 'test')  # what tools/bootstrap.sh installs: '.[ros,test]'


def _pins() -> dict[str, Version]:
    pins: dict[str, Version] = {}
    for line in LOCK.read_text().splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition('==')
        assert sep, f'requirements.lock: {line!r} is not pinned with =='
        pins[canonicalize_name(name)] = Version(version)
    return pins


def _declared() -> list[Requirement]:
    """setup.py's install_requires and every extra bootstrap installs, from its metadata."""
    found = []
    for text in metadata.requires('rollsf_ros') or []:
        req = Requirement(text)
        if req.marker is None or any(req.marker.evaluate({'extra': e}) for e in EXTRAS):
            found.append(req)
    return found


def test_every_declared_requirement_is_pinned_within_its_range() -> None:
    pins = _pins()
    declared = _declared()
    assert {canonicalize_name(r.name) for r in declared} >= {'numpy', 'numba', 'rosbags',
                                                            'ros-jazzy-rclpy', 'mypy'}
    for req in declared:
        name = canonicalize_name(req.name)
        assert name in pins, f'{req.name} is declared in setup.py but not in requirements.lock'
        assert req.specifier.contains(pins[name], prereleases=True), (
            f'requirements.lock pins {req.name}=={pins[name]}, outside setup.py\'s {req}')


def test_bootstrap_installs_from_the_lock() -> None:
    script = (ROOT / 'tools' / 'bootstrap.sh').read_text()
    installs = [ln for ln in script.splitlines() if re.search(r'pip install', ln)]
    assert installs
    assert all('-c requirements.lock' in ln for ln in installs), installs


@pytest.mark.skipif(Path(sys.prefix).resolve() != (ROOT / '.venv').resolve(),
                    reason='not the project venv that tools/bootstrap.sh made')
def test_the_project_venv_holds_the_locked_versions() -> None:
    wrong = []
    for name, version in _pins().items():
        try:
            installed = Version(metadata.version(name))
        except metadata.PackageNotFoundError:
            wrong.append(f'{name} missing')
            continue
        if installed != version:
            wrong.append(f'{name} {installed} (lock {version})')
    assert not wrong, 'run bash tools/bootstrap.sh: ' + ', '.join(wrong)
