"""launch/flight.launch.py: `launch` is not on PyPI, so what can be checked here is checked.

The file compiles, builds its node list from `rollsf_ros.graph.flight_nodes` (the same
description `rollsf run` runs in one process), and run against minimal stand-ins for the
`launch`/`launch_ros` API it uses, it yields one Node action per node of the graph with the
graph's names, namespaces and parameters.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path
from typing import Any, ClassVar

import pytest

from rollsf_ros.graph import flight_nodes
from rollsf_ros.run_config import load_config

LAUNCH = Path(__file__).resolve().parents[1] / 'launch' / 'flight.launch.py'


class _Recorded:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration:
    values: ClassVar[dict[str, str]] = {}

    def __init__(self, name: str) -> None:
        self.name = name

    def perform(self, _context: Any) -> str:
        return self.values.get(self.name, '')


@pytest.fixture
def launch_module(monkeypatch: pytest.MonkeyPatch) -> types.ModuleType:
    stubs = {
        'launch': {'LaunchDescription': _Recorded},
        'launch.actions': {'DeclareLaunchArgument': _Recorded, 'OpaqueFunction': _Recorded},
        'launch.substitutions': {'LaunchConfiguration': _LaunchConfiguration},
        'launch_ros': {},
        'launch_ros.actions': {'Node': _Recorded},
    }
    for name, attrs in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('flight_launch', LAUNCH)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_launch_file_starts_the_graph_of_rollsf_run(launch_module: types.ModuleType,
                                                   tmp_path: Path) -> None:
    description = launch_module.generate_launch_description()
    (opaque,) = [a for a in description.args[0] if 'function' in a.kwargs]
    _LaunchConfiguration.values = {'out': str(tmp_path / 'bag'),
                                   'set': 'imu_simulator.duration_s=5.0'}
    actions = opaque.kwargs['function'](None)
    expected = flight_nodes(load_config(sets=['imu_simulator.duration_s=5.0']), tmp_path / 'bag')
    assert [(a.kwargs['executable'], a.kwargs['name'], a.kwargs['namespace'])
            for a in actions] == [(s.executable, s.name, s.namespace) for s in expected]
    assert [a.kwargs['parameters'] for a in actions] == [[s.parameters] for s in expected]
    assert all(a.kwargs['package'] == 'rollsf_ros' for a in actions)


def test_launch_file_runs_two_lanes_of_one_method(launch_module: types.ModuleType,
                                                  tmp_path: Path) -> None:
    description = launch_module.generate_launch_description()
    (opaque,) = [a for a in description.args[0] if 'function' in a.kwargs]
    sets = ['rollsf.lanes=[paper,paper_1s]', '/paper_1s/sf_corrector.method=paper',
            '/paper_1s/sf_corrector.period_s=1.0']
    _LaunchConfiguration.values = {'out': str(tmp_path / 'bag'), 'set': ' '.join(sets)}
    actions = opaque.kwargs['function'](None)
    by_name = {(a.kwargs['namespace'], a.kwargs['name']): a.kwargs['parameters'][0]
               for a in actions}
    assert by_name[('/paper_1s', 'sf_corrector')]['period_s'] == 1.0
    assert by_name[('/paper_1s', 'sf_corrector')]['method'] == 'paper'
    assert by_name[('/paper_1s', 'sins_integrator')]['correction_period_s'] == 1.0
    assert by_name[('/paper', 'sf_corrector')]['period_s'] == 5.0
