"""nodes/base.py and the parameter specs: declaration, validation, one-line messages."""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING, Any

import pytest
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from rollsf_ros.nodes.base import (
    Closable,
    Discovering,
    Failing,
    Finishable,
    GraphNode,
    Source,
    declare_parameters,
    descriptor,
    overrides,
    run_node,
    set_stamp,
    spin,
    stamp_ns,
)
from rollsf_ros.param_spec import ParameterError, ParamSpec
from rollsf_ros.params import NODES, RUN

if TYPE_CHECKING:
    from pathlib import Path

    from rclpy.context import Context

RATE = ParamSpec('rate_hz', 100.0, 'output rate', 'Hz', 1.0, 1000.0)
COUNT = ParamSpec('encoder_cpr', 2500, 'encoder cycles per revolution', 'CPR', 1, 1_000_000)
MODE = ParamSpec('method', 'paper', 'estimator', choices=('paper', 'paper_exact'))
FLAG = ParamSpec('coning', True, 'coning compensation')
VEC = ParamSpec('initial_velocity', [0.0, 0.0, 0.0], 'initial ENU velocity', 'm/s', size=3)
NAMES = ParamSpec('lanes', ['raw', 'paper'], 'lanes of the run')
SPECS = (RATE, COUNT, MODE, FLAG, VEC, NAMES)


@pytest.mark.parametrize(
    ('spec', 'value', 'text'),
    [
        (RATE, 12, 'n.rate_hz: expected a double, got the integer 12 (write 12.0)'),
        (RATE, 'fast', "n.rate_hz: expected a double, got 'fast'; allowed: 1.0 … 1000.0 Hz"),
        (RATE, True, 'n.rate_hz: expected a double, got True; allowed: 1.0 … 1000.0 Hz'),
        (RATE, math.nan, 'n.rate_hz must be a finite number in [1, 1000] Hz, got nan'),
        (RATE, -math.inf, 'n.rate_hz must be a finite number in [1, 1000] Hz, got -inf'),
        (RATE, 0.5, 'n.rate_hz must be in [1, 1000] Hz, got 0.5'),
        (RATE, 1000.5, 'n.rate_hz must be in [1, 1000] Hz, got 1000.5'),
        (COUNT, 0, 'n.encoder_cpr must be in [1, 1000000] CPR, got 0'),
        (
            COUNT,
            2500.0,
            'n.encoder_cpr: expected an integer, got 2500.0; allowed: 1 … 1000000 CPR',
        ),
        (COUNT, False, 'n.encoder_cpr: expected an integer, got False; allowed: 1 … 1000000 CPR'),
        (
            MODE,
            'kalman',
            "n.method = 'kalman' is not allowed; allowed: one of 'paper', 'paper_exact'",
        ),
        (MODE, 1, "n.method: expected a string, got 1; allowed: one of 'paper', 'paper_exact'"),
        (FLAG, 1, 'n.coning: expected a bool, got 1; allowed: a bool'),
        (FLAG, 'true', "n.coning: expected a bool, got 'true'; allowed: a bool"),
        (
            VEC,
            [0, 0.0, 0.0],
            'n.initial_velocity: expected a list of 3 doubles, got the integer 0 (write 0.0)',
        ),
        (VEC, [0.0, 0.0], 'n.initial_velocity: expected a list of 3 doubles, got 2: [0.0, 0.0]'),
        (
            VEC,
            [0.0, math.inf, 0.0],
            'n.initial_velocity = [0.0, inf, 0.0] holds a value that is not finite',
        ),
        (
            VEC,
            [True, 0.0, 0.0],
            'n.initial_velocity: expected a list of 3 doubles, got [True, 0.0, 0.0]',
        ),
        (VEC, 0.0, 'n.initial_velocity: expected a list of 3 doubles, got 0.0'),
        (NAMES, 'raw', "n.lanes: expected a list of strings, got 'raw'"),
        (NAMES, ['raw', 3], "n.lanes: expected a list of strings, got ['raw', 3]"),
    ],
)
def test_check_names_the_parameter_and_what_is_allowed(
    spec: ParamSpec, value: Any, text: str
) -> None:
    with pytest.raises(ParameterError) as err:
        spec.check('n', value)
    assert str(err.value) == text


@pytest.mark.parametrize(
    ('spec', 'value'),
    [
        (RATE, 1.0),
        (RATE, 1000.0),
        (COUNT, 1),
        (MODE, 'paper_exact'),
        (FLAG, False),
        (VEC, [1.0, -2.0, 3.5]),
        (NAMES, []),
        (NAMES, ['paper']),
    ],
)
def test_check_returns_a_good_value_unchanged(spec: ParamSpec, value: Any) -> None:
    assert spec.check('n', value) is value


def test_descriptor_carries_unit_range_and_choices() -> None:
    d = descriptor(RATE)
    assert (d.name, d.description, d.dynamic_typing) == ('rate_hz', 'output rate [Hz]', False)
    assert [(r.from_value, r.to_value) for r in d.floating_point_range] == [(1.0, 1000.0)]
    assert not d.integer_range
    d = descriptor(COUNT)
    assert [(r.from_value, r.to_value) for r in d.integer_range] == [(1, 1_000_000)]
    assert descriptor(MODE).additional_constraints == 'one of: paper, paper_exact'
    d = descriptor(FLAG)
    assert not d.floating_point_range
    assert not d.integer_range
    assert d.description == 'coning compensation'


ALL_SPECS = [(node, s) for node, specs in {**NODES, 'rollsf': RUN}.items() for s in specs]


@pytest.mark.parametrize(('node', 'spec'), ALL_SPECS, ids=[f'{n}.{s.name}' for n, s in ALL_SPECS])
def test_every_declared_parameter_is_consistent(node: str, spec: ParamSpec) -> None:
    # the default passes its own check (range, choices, list size)
    assert spec.check(node, spec.default) == spec.default
    assert spec.description
    # human units only in names that say so, SI otherwise (the project's convention)
    suffix_units = {
        '_hz': 'Hz',
        '_s': 's',
        '_dps': '°/s',
        '_deg': '°',
        '_ppm': 'ppm',
        '_arcmin': 'arcmin',
        '_mps': 'm/s',
    }
    for suffix, unit in suffix_units.items():
        if spec.name.endswith(suffix):
            assert spec.unit == unit, spec.name
    if isinstance(spec.default, int | float) and not isinstance(spec.default, bool):
        # every number has a range
        assert spec.low is not None
        assert spec.high is not None


def test_declare_parameters_gives_the_defaults_and_overrides(ros_context: Context) -> None:
    node = GraphNode(
        'n',
        context=ros_context,
        parameter_overrides=[
            Parameter('rate_hz', value=250.0),
            Parameter('method', value='paper_exact'),
            Parameter('initial_velocity', value=[1.0, 2.0, 3.0]),
        ],
    )
    try:
        values = declare_parameters(node, SPECS)
        assert values == {
            'rate_hz': 250.0,
            'encoder_cpr': 2500,
            'method': 'paper_exact',
            'coning': True,
            'initial_velocity': [1.0, 2.0, 3.0],
            'lanes': ['raw', 'paper'],
        }
        # declared with the ROS types of the defaults and the descriptor
        assert node.get_parameter('encoder_cpr').type_ == Parameter.Type.INTEGER
        assert node.get_parameter('initial_velocity').type_ == Parameter.Type.DOUBLE_ARRAY
        (desc,) = node.describe_parameters(['rate_hz'])
        assert desc.type == ParameterType.PARAMETER_DOUBLE
        assert desc.description == 'output rate [Hz]'
        assert desc.floating_point_range[0].to_value == 1000.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ('given', 'text'),
    [
        (
            Parameter('rate_hz', value=12),
            'n.rate_hz: expected a double, got the integer 12 (write 12.0)',
        ),
        (
            Parameter('rate_hz', value=5000.0),
            'n.rate_hz must be in [1, 1000] Hz, got 5000.0',
        ),
        (
            Parameter('rate_hz', value=math.nan),
            'n.rate_hz must be a finite number in [1, 1000] Hz, got nan',
        ),
        (Parameter('encoder_cpr', value='many'), "n.encoder_cpr: expected an integer, got 'many'"),
        (
            Parameter('encoder_cpr', value=-1),
            'n.encoder_cpr must be in [1, 1000000] CPR, got -1',
        ),
        (Parameter('method', value='kalman'), "n.method = 'kalman' is not allowed"),
        (Parameter('coning', value=1), 'n.coning: expected a bool, got 1'),
        (
            Parameter('initial_velocity', value=[1, 2, 3]),
            'n.initial_velocity: expected a list of 3 doubles, got the integer 1 (write 1.0)',
        ),
        (
            Parameter('initial_velocity', value=[1.0]),
            'n.initial_velocity: expected a list of 3 doubles, got 1: [1.0]',
        ),
        (
            Parameter('rate', value=100.0),
            "n has no parameter 'rate'; its parameters are: rate_hz, "
            'encoder_cpr, method, coning, initial_velocity, lanes',
        ),
    ],
)
def test_declare_parameters_rejects_a_bad_override(
    ros_context: Context, given: Parameter, text: str
) -> None:
    node = GraphNode('n', context=ros_context, parameter_overrides=[given])
    try:
        with pytest.raises(ParameterError) as err:
            declare_parameters(node, SPECS)
        assert str(err.value).startswith(text)
        assert '\n' not in str(err.value)
    finally:
        node.destroy_node()


def test_builtin_parameters_are_not_unknown(ros_context: Context) -> None:
    node = GraphNode(
        'n',
        context=ros_context,
        parameter_overrides=overrides({'use_sim_time': True, 'rate_hz': 10.0}),
    )
    try:
        assert declare_parameters(node, SPECS)['rate_hz'] == 10.0
        assert node.get_parameter('use_sim_time').value is True
    finally:
        node.destroy_node()


def test_overrides_have_the_ros_types_of_their_values() -> None:
    params = overrides({'a': 1.0, 'b': 2, 'c': 'x', 'd': True, 'e': [1.0, 2.0], 'f': ['p']})
    assert [(p.name, p.type_) for p in params] == [
        ('a', Parameter.Type.DOUBLE),
        ('b', Parameter.Type.INTEGER),
        ('c', Parameter.Type.STRING),
        ('d', Parameter.Type.BOOL),
        ('e', Parameter.Type.DOUBLE_ARRAY),
        ('f', Parameter.Type.STRING_ARRAY),
    ]


def test_graph_node_counts_and_resolves_in_its_namespace(ros_context: Context) -> None:
    node = GraphNode('sf_corrector', context=ros_context, namespace='/paper')
    try:
        assert node.resolve('sf/correction') == '/paper/sf/correction'
        assert node.resolve('/imu/data') == '/imu/data'
        assert not node.published
        assert not node.received
        assert not node.rejected
        node.received['/imu/data'] += 1
        assert node.received['/imu/data'] == 1
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    'ns', [0, 1, 999_999_999, 1_000_000_000, 1_500_000_001, 3_600 * 1_000_000_000 + 7]
)
def test_stamps_round_trip_in_integer_nanoseconds(ns: int) -> None:
    t = Time()
    set_stamp(t, ns)
    assert 0 <= t.nanosec < 1_000_000_000
    assert t.sec * 1_000_000_000 + t.nanosec == ns
    assert stamp_ns(t) == ns


def test_run_node_reports_a_parameter_error_in_one_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    def factory() -> GraphNode:
        msg = 'imu_simulator.duration_s must be in [0.01, 7200] s, got -1.0'
        raise ParameterError(msg)

    assert run_node(factory, args=['--ros-args']) == 2
    err = capsys.readouterr().err
    assert err.splitlines() == [
        'error: imu_simulator.duration_s must be in [0.01, 7200] s, got -1.0'
    ]


def test_run_node_reports_a_bad_parameters_file_in_one_line(
    tmp_path: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('imu_simulator:\n  ros__parameters: [\n', encoding='utf-8')
    assert (
        run_node(
            lambda: pytest.fail('no node without its parameters'),
            args=['--ros-args', '--params-file', str(bad)],
        )
        == 2
    )
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1
    assert re.match(r'error: .+', lines[0])


EMPTY = ParamSpec('topics', [], 'topics to record')


@pytest.mark.parametrize(('given', 'want'), [(None, []), (['/imu/data'], ['/imu/data'])])
def test_an_empty_list_default_takes_a_string_list(
    ros_context: Context, given: list[str] | None, want: list[str]
) -> None:
    # rclpy types an empty-list default byte[]: declared by type, a string list is taken
    given_params = [] if given is None else [Parameter('topics', value=given)]
    node = GraphNode('n', context=ros_context, parameter_overrides=given_params)
    try:
        assert declare_parameters(node, (EMPTY,)) == {'topics': want}
    finally:
        node.destroy_node()


def test_the_runner_refuses_a_graph_that_does_not_start_with_its_source(
    tmp_path: Path) -> None:
    from rollsf_ros.graph import NodeSpec
    from rollsf_ros.runner import spin_graph

    spec = NodeSpec('recorder', 'recorder', '/', {'output_dir': str(tmp_path / 'bag'),
                                                  'topics': ['/imu/data']})
    with pytest.raises(TypeError, match='the first node of a graph must be its source '
                       r'\(imu_simulator, player\), not /recorder'):
        spin_graph([spec])


def test_the_sources_and_the_lanes_meet_the_runner_contract(ros_context: Context) -> None:
    from rollsf_ros.nodes.imu_simulator import ImuSimulator
    from rollsf_ros.nodes.sf_corrector import SfCorrector
    from rollsf_ros.nodes.sins_integrator import SinsIntegrator

    made = [ImuSimulator(context=ros_context,
                         parameter_overrides=[Parameter('duration_s', value=0.05)]),
            SfCorrector(context=ros_context), SinsIntegrator(context=ros_context)]
    try:
        source, corrector, integrator = made
        assert isinstance(source, Source)
        assert not isinstance(corrector, Source)
        assert isinstance(corrector, Finishable)
        assert isinstance(integrator, Finishable)
        assert not any(isinstance(n, Closable | Failing | Discovering) for n in made)
    finally:
        for node in made:
            node.destroy_node()


def test_a_publish_cut_by_the_shutdown_ends_the_spin_cleanly(ros_context: Context) -> None:
    """SIGINT shuts the context down while a callback runs: its publish then fails, and the
    node stops as asked (exit 0), not with that error's traceback."""
    from rclpy.node import Node
    from std_msgs.msg import Float64

    node = Node('cut', context=ros_context)
    pub = node.create_publisher(Float64, 'cut', 10)
    published = []

    def at_signal() -> None:
        ros_context.shutdown()  # what rclpy's SIGINT handler does
        published.append(True)
        pub.publish(Float64(data=1.0))

    node.create_timer(0.01, at_signal)
    spin(node)  # returns: no RCLError
    assert published
    assert not ros_context.ok()
