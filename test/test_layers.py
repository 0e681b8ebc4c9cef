"""Imports run one way: cli → commands → mechanisms → contracts → models, never back.

Every import of every module of the package is read from its source (module level, inside
functions and under TYPE_CHECKING alike), so a lazy import cannot hide a cycle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'rollsf_ros'

LAYERS: tuple[tuple[str, ...], ...] = (
    ('rollsf_ros', 'rollsf_ros.errors', 'rollsf_ros.bounded_yaml', 'rollsf_ros.text_columns',
     'rollsf_ros.lane_metrics', 'rollsf_ros.models'),
    ('rollsf_ros.estimation',),
    ('rollsf_ros.node_params', 'rollsf_ros.param_spec'),
    ('rollsf_ros.params', 'rollsf_ros.qos'),
    ('rollsf_ros.run_config',),
    ('rollsf_ros.bag', 'rollsf_ros.flight'),
    ('rollsf_ros.topics',),
    ('rollsf_ros.nodes', 'rollsf_ros.graph'),
    ('rollsf_ros.replay', 'rollsf_ros.report', 'rollsf_ros.runner', 'rollsf_ros.montecarlo',
     'rollsf_ros.budget_tables'),
    ('rollsf_ros.commands',),
    ('rollsf_ros.cli',),
    ('rollsf_ros.run_report',),
)
"""Lowest first. A module may import only from a lower layer, or from its own package
(models.*, estimation.* or nodes.* among themselves) without a cycle. The graph
description sits under the runner, which spins its NodeSpecs."""

RCLPY_FREE = ('rollsf_ros.cli', 'rollsf_ros.graph', 'rollsf_ros.topics', 'rollsf_ros.params',
              'rollsf_ros.param_spec', 'rollsf_ros.run_config',
              'rollsf_ros.flight.offline', 'rollsf_ros.errors', 'rollsf_ros.commands',
              'rollsf_ros.budget_tables', 'rollsf_ros.run_report')
"""Modules that import without rclpy: the parser, the graph description, the contract, the
commands (`rollsf report`, `params`, `montecarlo` need no ROS graph; run and replay import
the runner when they spin one), the offline chain, the budget tables and the fresh image
a run's report is made in."""


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = path.relative_to(ROOT).with_suffix('').parts
        name = '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)
        found[name] = path
    return found


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """The package modules a file imports, resolved to module names."""
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith('rollsf_ros'))
        elif isinstance(node, ast.ImportFrom) and (node.module or '').startswith('rollsf_ros'):
            base = node.module or ''
            for alias in node.names:
                sub = f'{base}.{alias.name}'
                out.add(sub if sub in MODULES else base)
    return out


def _layer(module: str) -> int:
    best = None
    for rank, layer in enumerate(LAYERS):
        for prefix in layer:
            if module == prefix or (prefix != 'rollsf_ros' and module.startswith(prefix + '.')):
                best = rank
    assert best is not None, f'{module} has no layer: add it to LAYERS'
    return best


def _package(module: str) -> str:
    return module.rsplit('.', 1)[0] if module.count('.') >= 2 else module


GRAPH = {m: _imports(p) - {m} for m, p in MODULES.items()}


def test_every_module_has_a_layer_and_the_layers_hold() -> None:
    wrong = []
    for module, imported in GRAPH.items():
        for target in imported:
            assert target in MODULES, f'{module} imports {target}, which does not exist'
            same_package = _package(module) == _package(target) != 'rollsf_ros'
            if _layer(target) >= _layer(module) and not same_package:
                wrong.append(f'{module} (layer {_layer(module)}) imports {target} '
                             f'(layer {_layer(target)})')
    assert not wrong, '\n'.join(sorted(wrong))


def test_the_imports_have_no_cycle() -> None:
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(module: str) -> None:
        state[module] = 1
        path.append(module)
        for target in sorted(GRAPH[module]):
            if state.get(target) == 1:
                cycle = [*path[path.index(target):], target]
                pytest.fail('import cycle: ' + ' → '.join(cycle))
            if target not in state:
                visit(target)
        path.pop()
        state[module] = 2

    for module in sorted(GRAPH):
        if module not in state:
            visit(module)


def test_the_layer_test_sees_lazy_imports() -> None:
    # commands imports the mechanisms; graph imports the contract, not replay any more
    assert {'rollsf_ros.runner', 'rollsf_ros.replay', 'rollsf_ros.report'} <= GRAPH[
        'rollsf_ros.commands']
    assert 'rollsf_ros.replay' not in GRAPH['rollsf_ros.graph']
    assert 'rollsf_ros.topics' in GRAPH['rollsf_ros.graph']


def _loaded(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, '-c', code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)


@pytest.mark.parametrize('module', RCLPY_FREE)
def test_module_imports_without_rclpy(module: str) -> None:
    proc = _loaded(f'import sys, {module}; print("rclpy" in sys.modules)')
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == 'False', f'{module} imports rclpy'


def test_reading_a_bag_and_its_report_do_not_import_rclpy() -> None:
    bag = ROOT / 'bags' / 'paper_3600'
    proc = _loaded('import sys, rollsf_ros.report\n'
                   'from rollsf_ros.bag import read_bag\n'
                   f'assert len(read_bag({str(bag)!r})["/imu/data"]) > 0\n'
                   'print("rclpy" in sys.modules)')
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == 'False'
