"""host_link in a graph: a link that does not fly the simulators' schedule stops the run."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from rollsf_ros.graph import flight_nodes, linked
from rollsf_ros.run_config import load_config
from rollsf_ros.runner import spin_graph

FREE_CLOCKS = Path(__file__).resolve().parents[2] / 'config' / 'free_clocks.yaml'


def test_shipped_configurations_fly_without_a_link_but_free_clocks() -> None:
    config = Path(__file__).resolve().parents[2] / 'config'
    for path in sorted(config.glob('*.yaml')):
        flagged = linked(load_config(path))
        assert flagged == (path.name == 'free_clocks.yaml'), path.name


def test_a_link_on_other_parameters_than_the_simulators_stops_the_run(tmp_path: Path) -> None:
    config = load_config(FREE_CLOCKS, ['imu_simulator.duration_s=2.0'])
    specs = flight_nodes(config, tmp_path / 'bag')
    # the link told another gimbal seed: its schedule's stamps (jitter, losses) are not
    # the ones the gimbal board sends
    specs = [replace(s, parameters={**s.parameters, 'gimbal.seed': 99})
             if s.name == 'host_link' else s for s in specs]
    run = spin_graph(specs)
    failure = run.extra.get('failure', '')
    assert failure.startswith('host_link: /link/gimbal/'), failure
    assert 'do not fly the same parameters' in failure
