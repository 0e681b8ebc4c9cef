"""The in-process graph (`rollsf run`) with a node that raises mid-flight: the run names it
and its sim time, goes on without it, and the report says which lane stopped short."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from rollsf_ros.commands import run_flight
from rollsf_ros.nodes import sins_integrator
from rollsf_ros.nodes.sins_integrator import SinsIntegrator
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from pathlib import Path

    import pytest

CRASH_NS = 1_500_000_000


class CrashingIntegrator(SinsIntegrator):
    """The paper lane's integrator with a bug that shows at t = 1.5 s."""

    def _on_imu(self, data: Any) -> None:
        if self.get_namespace() == '/paper' and self._read_imu(data)[0] > CRASH_NS:
            msg = 'integrator bug'
            raise RuntimeError(msg)
        super()._on_imu(data)


def test_a_node_that_raises_is_named_and_the_run_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(sins_integrator, 'NODE_CLASS', CrashingIntegrator)
    config = load_config(sets=['imu_simulator.duration_s=3.0', 'rollsf.lanes=[raw, paper]',
                               'sf_corrector.period_s=1.0'])
    code = run_flight(config, tmp_path / 'bag', progress=False)
    out = capfd.readouterr()
    assert code == 3, out.err
    # the source's sim time when it raised: at most a credit window (64 samples) ahead
    said = re.search(r'node /paper/sins_integrator raised at t = (\d+\.\d+) s and the run went '
                     r'on without it: RuntimeError: integrator bug', out.err)
    assert said, out.err
    assert 1.5 <= float(said[1]) <= 1.6
    assert 'INCOMPLETE lane paper: /paper/sins/odom ends at 1.50' in out.out
    assert 'INCOMPLETE lane raw' not in out.out
