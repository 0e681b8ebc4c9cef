"""`rollsf run` frees its graph before the report: no node, no context left beside it."""

from __future__ import annotations

import weakref
from typing import TYPE_CHECKING, Any

from rollsf_ros import commands, runner
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from pathlib import Path

    import pytest


def test_the_graph_is_freed_before_the_report(tmp_path: Path,
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    made: list[weakref.ref[Any]] = []
    create, build = runner.create_nodes, commands.build_report

    def create_nodes(*args: Any, **kwargs: Any) -> list[Any]:
        nodes = create(*args, **kwargs)
        made.extend(weakref.ref(x) for x in (*nodes, nodes[0].context))
        return nodes

    left: list[Any] = []

    def build_report(*args: Any, **kwargs: Any) -> Any:
        left.extend(x for ref in made if (x := ref()) is not None)
        return build(*args, **kwargs)

    monkeypatch.setattr(runner, 'create_nodes', create_nodes)
    monkeypatch.setattr(commands, 'build_report', build_report)
    config = load_config(sets=['imu_simulator.duration_s=1.0'])
    assert commands.run_flight(config, tmp_path / 'bag', progress=False) == 0
    assert len(made) > 2
    assert not left, [type(x).__name__ for x in left]
