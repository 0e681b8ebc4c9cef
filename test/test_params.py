"""The run configuration: a ROS 2 parameters file plus `--set NODE.PARAM=VALUE` overrides,
validated against the node parameter specs before any node starts (no ROS needed)."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import pytest
import yaml

from rollsf_ros.flight.lane import filter_config
from rollsf_ros.node_params import RECORDS, RecorderParams, check_records
from rollsf_ros.param_spec import ParameterError
from rollsf_ros.params import NODES, RUN
from rollsf_ros.run_config import default_config_path, load_config

if TYPE_CHECKING:
    from pathlib import Path


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'flight.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def error(path: Path | None = None, sets: tuple[str, ...] = ()) -> str:
    with pytest.raises(ParameterError) as err:
        load_config(path, sets)
    text = str(err.value)
    assert '\n' not in text  # one line: the CLI prints it after 'rollsf: error: '
    return text


def test_the_embedded_default_is_the_papers_scenario() -> None:
    config = load_config()
    assert config.source == str(default_config_path())
    assert config.lanes == ('raw', 'paper', 'kalman_aided')
    assert config.get('imu_simulator', 'spin_rate_dps') == 3600.0
    assert config.get('imu_simulator', 'roll_gyro_sf_error_ppm') == 600.0
    assert config.get('sf_corrector', 'period_s') == 5.0
    assert config.get('gimbal_simulator', 'encoder_cpr') == 2500
    # every node has every one of its parameters, and nothing else
    for node, specs in NODES.items():
        assert set(config.nodes[node]) == {s.name for s in specs}
    assert set(config.nodes['rollsf']) == {s.name for s in RUN}


def test_the_embedded_default_is_a_ros_parameters_file() -> None:
    doc = yaml.safe_load(default_config_path().read_text(encoding='utf-8'))
    specs = {**NODES, 'rollsf': RUN}
    for key, section in doc.items():
        assert set(section) == {'ros__parameters'}, key
        by_name = {s.name: s for s in specs[key.rsplit('/', 1)[-1]]}
        for name, value in section['ros__parameters'].items():
            # rcl reads the file as it is: a double must be written 12.0, not 12
            assert type(value) is type(by_name[name].default), (key, name)


def test_defaults_then_file_then_sets(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """
imu_simulator:
  ros__parameters:
    duration_s: 12.0
    profile: spin
/**/sf_corrector:
  ros__parameters:
    period_s: 2.0
/paper/sins_integrator:
  ros__parameters:
    coning: false
rollsf:
  ros__parameters:
    lanes: [raw, paper, paper_exact]
""",
    )
    config = load_config(path, ['imu_simulator.duration_s=30'])
    assert config.source == str(path)
    assert config.get('imu_simulator', 'duration_s') == 30.0  # --set wins over the file
    assert config.get('imu_simulator', 'profile') == 'spin'  # the file over the default
    assert config.get('imu_simulator', 'rate_hz') == 1000.0  # the default
    assert config.get('sf_corrector', 'period_s') == 2.0
    assert config.lane_params('paper_exact', 'sf_corrector')['period_s'] == 2.0  # /**/
    assert config.lane_params('paper_exact', 'sf_corrector')['method'] == 'paper_exact'
    # a lane's section is that lane's only
    assert config.lane_params('paper', 'sins_integrator')['coning'] is False
    assert config.lane_params('paper_exact', 'sins_integrator')['coning'] is True
    assert config.get('sins_integrator', 'coning') is True
    assert config.lanes == ('raw', 'paper', 'paper_exact')
    assert config.methods == {'raw': None, 'paper': 'paper', 'paper_exact': 'paper_exact'}


EXAMPLE = """
/**/sf_corrector:
  ros__parameters:
    period_s: 5.0
rollsf:
  ros__parameters:
    lanes: [raw, paper, paper_1s, kalman_aided]
/paper_1s/sf_corrector:
  ros__parameters:
    method: paper
    period_s: 1.0
"""


def test_two_lanes_of_one_method_side_by_side(tmp_path: Path) -> None:
    config = load_config(write(tmp_path, EXAMPLE))
    assert config.methods == {'raw': None, 'paper': 'paper', 'paper_1s': 'paper',
                              'kalman_aided': 'kalman_aided'}
    assert config.corrected == ('paper', 'paper_1s', 'kalman_aided')
    assert config.period('paper_1s') == 1.0
    assert config.period('paper') == 5.0
    assert config.period('raw') == 5.0
    # the lane's integrator takes its corrector's period, and its method's extra inputs
    sins = config.lane_params('paper_1s', 'sins_integrator')
    assert (sins['correction_period_s'], sins['use_correction'], sins['use_bias']) == (
        1.0, True, False)
    aided = config.lane_params('kalman_aided', 'sins_integrator')
    assert aided['use_bias'] is aided['use_roll_aiding'] is True
    assert config.lane_params('raw', 'sins_integrator')['use_correction'] is False
    assert 'sf_corrector' not in config.lanes_nodes['raw']


def test_a_lane_section_beats_the_wildcard_whatever_the_order(tmp_path: Path) -> None:
    text = """
/paper_1s/sf_corrector:
  ros__parameters:
    method: paper
    period_s: 1.0
/**/sf_corrector:
  ros__parameters:
    period_s: 2.0
rollsf:
  ros__parameters:
    lanes: [paper, paper_1s]
"""
    config = load_config(write(tmp_path, text))
    assert config.period('paper_1s') == 1.0  # before the wildcard in the file, still first
    assert config.period('paper') == 2.0
    config = load_config(write(tmp_path, text.replace('/**/', '/*/')))
    assert (config.period('paper_1s'), config.period('paper')) == (1.0, 2.0)


def test_set_one_lane() -> None:
    config = load_config(sets=['rollsf.lanes=[paper, paper_1s]',
                               '/paper_1s/sf_corrector.method=paper',
                               '/paper_1s/sf_corrector.period_s=1',
                               'sf_corrector.period_s=4.0'])
    assert config.period('paper_1s') == 1.0  # the lane's own over the wildcard's --set
    assert config.period('paper') == 4.0
    assert config.lane_params('paper_1s', 'sins_integrator')['correction_period_s'] == 1.0
    # an integrator set to no correction is a raw lane, whatever its name
    plain = load_config(sets=['rollsf.lanes=[raw, nocone]',
                              '/nocone/sins_integrator.use_correction=false',
                              '/nocone/sins_integrator.coning=false'])
    assert plain.methods == {'raw': None, 'nocone': None}


def test_set_accepts_an_integer_for_a_double() -> None:
    config = load_config(
        sets=['imu_simulator.duration_s=12', 'sins_integrator.initial_velocity=[1, 0, 0]']
    )
    value = config.get('imu_simulator', 'duration_s')
    assert value == 12.0
    assert type(value) is float  # a ROS double parameter, as declared
    assert config.get('sins_integrator', 'initial_velocity') == [1.0, 0.0, 0.0]
    assert {type(v) for v in config.get('sins_integrator', 'initial_velocity')} == {float}


def test_set_reads_exponents_yaml_would_leave_as_strings() -> None:
    # YAML 1.1 reads `1e-3` (no dot) as a string; on the command line it is a number
    assert (
        load_config(sets=['imu_simulator.spin_rate_end_dps=1e3']).get(
            'imu_simulator', 'spin_rate_end_dps'
        )
        == 1000.0
    )
    assert error(sets=('imu_simulator.duration_s=nan',)) == (
        'imu_simulator.duration_s must be a finite number in [0.01, 7200] s, got nan'
    )


def test_set_keeps_integers_integers() -> None:
    assert error(sets=('gimbal_simulator.encoder_cpr=2500.5',)) == (
        'gimbal_simulator.encoder_cpr: expected an integer, got 2500.5; allowed: 1 … 1000000 CPR'
    )
    assert load_config(sets=['rollsf.lanes=[paper]']).lanes == ('paper',)


@pytest.mark.parametrize(
    ('item', 'text'),
    [
        (
            'duration_s=12.0',
            "--set 'duration_s=12.0': expected NODE.PARAM=VALUE, e.g. "
            'imu_simulator.duration_s=12.0',
        ),
        (
            'imu_simulator.duration_s',
            "--set 'imu_simulator.duration_s': expected NODE.PARAM=VALUE",
        ),
        (
            'imu_sim.duration_s=12.0',
            "unknown node 'imu_sim': the nodes are rollsf, imu_simulator, "
            'gimbal_simulator, sf_corrector, sins_integrator, recorder',
        ),
        (
            'imu_simulator.duration=12.0',
            "imu_simulator has no parameter 'duration'; its "
            'parameters are: profile, rate_hz, duration_s,',
        ),
        (
            'imu_simulator.duration_s=[1',
            "--set 'imu_simulator.duration_s=[1': the value is not valid YAML",
        ),
        (
            'imu_simulator.duration_s=abc',
            "imu_simulator.duration_s: expected a double, got 'abc'; allowed: 0.01 … 7200.0 s",
        ),
        (
            'imu_simulator.duration_s=-5',
            'imu_simulator.duration_s must be in [0.01, 7200] s, got -5.0',
        ),
        (
            'imu_simulator.profile=corkscrew',
            "imu_simulator.profile = 'corkscrew' is not allowed; "
            "allowed: one of 'spin', 'spin_decay', 'level_cruise', 'spin_cone', 'ballistic'",
        ),
        (
            'sins_integrator.initial_attitude=[1.0, 0.0]',
            'sins_integrator.initial_attitude: expected a list of 4 doubles, got 2: [1.0, 0.0]',
        ),
        (
            'rollsf.lanes=[raw, ekf]',
            "rollsf.lanes: lane 'ekf' has no method: set one under /ekf/sf_corrector (method: "
            'paper) or --set /ekf/sf_corrector.method=paper; the methods are paper, '
            'paper_exact, kalman, kalman_aided',
        ),
        (
            'rollsf.lanes=[raw, 1s]',
            "rollsf.lanes: '1s' is not a lane name (a namespace: a letter, then letters, "
            'digits and _)',
        ),
        (
            'sf_corrector.method=kalman',
            'sf_corrector.method is set for every lane: a method is a lane\'s own, set it under '
            '/<lane>/sf_corrector (or name the lane after it)',
        ),
        (
            '/fast/sf_corrector.period_s=1.0',
            "--set /fast/sf_corrector: 'fast' is not a lane of this run (rollsf.lanes: raw, "
            'paper, kalman_aided)',
        ),
        (
            '/paper/sins_integrator.correction_period_s=1.0',
            '/paper/sins_integrator.correction_period_s = 1.0 s is not its corrector\'s '
            "period_s = 5.0 s: leave it out, the lane's integrator takes its corrector's",
        ),
        (
            '/paper/imu_simulator.duration_s=1.0',
            "'/paper/imu_simulator': imu_simulator runs in the root namespace: write "
            'imu_simulator or /**/imu_simulator',
        ),
        (
            'rollsf.lanes=[paper, paper]',
            "rollsf.lanes = ['paper', 'paper']: give each lane once, at least one",
        ),
        ('rollsf.lanes=[]', 'rollsf.lanes = []: give each lane once, at least one'),
    ],
)
def test_a_bad_set_is_one_line_naming_the_parameter(item: str, text: str) -> None:
    assert error(sets=(item,)).startswith(text)


def test_a_missing_file(tmp_path: Path) -> None:
    path = tmp_path / 'nowhere.yaml'
    assert error(path) == (f'{path}: cannot read the configuration (No such file or directory): '
                          'give a readable --config')


@pytest.mark.parametrize(
    ('text', 'message'),
    [
        ('imu_simulator: [\n', 'not valid YAML (while parsing a flow node)'),
        ('- imu_simulator\n', 'expected a ROS 2 parameters file (NODE: ros__parameters: ...)'),
        ('', 'expected a ROS 2 parameters file (NODE: ros__parameters: ...)'),
        (
            'imu_simulator:\n  duration_s: 12.0\n',
            "section 'imu_simulator' has no ros__parameters mapping",
        ),
        (
            'imu_sim:\n  ros__parameters:\n    duration_s: 12.0\n',
            "unknown node 'imu_sim': the nodes are rollsf, imu_simulator,",
        ),
        (
            'imu_simulator:\n  ros__parameters:\n    duraton_s: 12.0\n',
            "imu_simulator has no parameter 'duraton_s'; its parameters are: profile, rate_hz,",
        ),
        (
            'imu_simulator:\n  ros__parameters:\n    duration_s: 12\n',
            'imu_simulator.duration_s: expected a double, got the integer 12 (write 12.0)',
        ),
        (
            'gimbal_simulator:\n  ros__parameters:\n    friction_scale: .nan\n',
            'gimbal_simulator.friction_scale must be a finite number in [0, 10000], got nan',
        ),
        (
            '/**/sins_integrator:\n  ros__parameters:\n    initial_position: [0, 0, 0]\n',
            'sins_integrator.initial_position: expected a list of 3 doubles, got the integer 0 '
            '(write 0.0)',
        ),
    ],
)
def test_a_bad_file_is_one_line_naming_the_file_and_parameter(
    tmp_path: Path, text: str, message: str
) -> None:
    path = write(tmp_path, text)
    assert error(path).startswith(f'{path}: {message}')


@pytest.mark.parametrize(
    ('lanes', 'message'),
    [
        ('[raw, ekf]', "rollsf.lanes: lane 'ekf' has no method: set one under /ekf/sf_corrector"),
        ('raw', "rollsf.lanes: expected a list of strings, got 'raw'"),
        ('[raw, raw]', "rollsf.lanes = ['raw', 'raw']: give each lane once, at least one"),
    ],
)
def test_a_bad_lane_in_the_file(tmp_path: Path, lanes: str, message: str) -> None:
    path = write(tmp_path, f'rollsf:\n  ros__parameters:\n    lanes: {lanes}\n')
    assert message in error(path)


def test_each_nodes_record_has_its_tables_names_types_and_defaults() -> None:
    check_records(NODES)  # also at every import of rollsf_ros.params
    for node, specs in NODES.items():
        defaults = {s.name: s.default for s in specs}
        record = RECORDS[node].of(defaults)
        assert record.values() == defaults  # and back to what ROS takes (lists)
        assert [type(v) for v in record.values().values()] == [type(v) for v in defaults.values()]


def test_a_record_that_is_not_its_tables_fails_the_import(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    specs = NODES['recorder']
    monkeypatch.setitem(NODES, 'recorder', specs[:-1])
    with pytest.raises(TypeError, match=r"RecorderParams .* nothing where the record has \('min"):
        check_records(NODES)
    renamed = (*specs[:-1], dataclasses.replace(specs[-1], name='min_free_mb'))
    monkeypatch.setitem(NODES, 'recorder', renamed)
    with pytest.raises(TypeError, match="'min_free_mb', 'float'"):
        check_records(NODES)
    retyped = (*specs[:-1], dataclasses.replace(specs[-1], default=1))
    monkeypatch.setitem(NODES, 'recorder', retyped)
    with pytest.raises(TypeError, match="'min_free_mib', 'int'"):
        check_records(NODES)


def test_a_record_takes_its_nodes_names_only() -> None:
    values = load_config().nodes['recorder']
    with pytest.raises(KeyError, match=r"missing \['topics'\]"):
        RecorderParams.of({k: v for k, v in values.items() if k != 'topics'})
    with pytest.raises(KeyError, match=r"unknown \['use_sim_time'\]"):
        RecorderParams.of({**values, 'use_sim_time': True})
    with pytest.raises(KeyError, match=r"unknown \['topic'\]"):
        load_config().recorder.with_values({'topic': ['/imu/data']})


def test_one_correction_period_for_the_corrector_its_filter_and_its_integrator() -> None:
    config = load_config(sets=['sf_corrector.aiding_period_s=0.2'])
    for lane, period in (('paper', 5.0), ('kalman_aided', 0.2)):
        assert config.corrector(lane).correction_period_s == period
        assert config.integrator(lane).correction_period_s == period
        assert filter_config(config.corrector(lane)).period_s == period
    assert config.period('kalman_aided') == 5.0  # the window its figures are taken over
