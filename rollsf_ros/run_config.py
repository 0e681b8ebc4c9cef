"""The run configuration: a ROS 2 parameters file and `--set` overrides, validated.

:func:`load_config` reads the file's sections (the root, `/**/` and `/<lane>/<node>` ones)
and the overrides against the node tables (:mod:`rollsf_ros.params`) into a
:class:`RunConfig`: every node's parameters, and each lane's own. Nothing here imports
rclpy, so the CLI can check a configuration without ROS.
"""

from __future__ import annotations

import contextlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from rollsf_ros.bounded_yaml import LimitError, load_yaml, read_text
from rollsf_ros.errors import shown
from rollsf_ros.node_params import (
    GimbalSimulatorParams,
    ImuSimulatorParams,
    RecorderParams,
    SfCorrectorParams,
    SinsIntegratorParams,
)
from rollsf_ros.param_spec import ParameterError, ParamSpec, ParamValue
from rollsf_ros.params import LANE_NODES, NODES, RUN, SF_CORRECTOR

if TYPE_CHECKING:
    from collections.abc import Sequence

# Checked before anything is built: the most lanes (each is two nodes and a filter).
MAX_LANES = 16


def default_config_path() -> Path:
    """The embedded default configuration, `config/flight.yaml`.

    In the source tree when there is one; else the copy a wheel carries as package data
    (`rollsf_ros/data/flight.yaml`, put there by setup.py's build step); else where colcon
    installed it (`share/rollsf_ros/config`).
    """
    here = Path(__file__).resolve().parent
    in_tree = here.parent / 'config' / 'flight.yaml'
    if in_tree.is_file():
        return in_tree
    packaged = here / 'data' / 'flight.yaml'
    if packaged.is_file():
        return packaged
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('rollsf_ros')) / 'config' / 'flight.yaml'
    except (ImportError, LookupError, OSError):
        return in_tree


def _spec(node: str, name: str) -> ParamSpec:
    specs = RUN if node == 'rollsf' else NODES.get(node)
    if specs is None:
        msg = f'unknown node {shown(node)}: the nodes are {", ".join(["rollsf", *NODES])}'
        raise ParameterError(msg)
    for spec in specs:
        if spec.name == name:
            return spec
    names = ', '.join(s.name for s in specs)
    msg = f'{node} has no parameter {shown(name)}; its parameters are: {names}'
    raise ParameterError(msg)


WILDCARD_NAMESPACES = ('', '/', '**', '/**', '*', '/*')
"""Namespaces of a parameters-file key that match the node in every lane (`/**/sf_corrector`;
`/*/` matches one namespace token, which a lane is)."""
LANE_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')
"""A lane is a namespace: one ROS name token (no leading digit; `_` would hide its topics)."""
METHODS = next(s.choices for s in SF_CORRECTOR if s.name == 'method')
"""The sf_corrector methods: the names a lane may have without setting its method."""
RAW = 'raw'
"""The lane name that means no correction when nothing else is set."""


GRAPH_SECTIONS = ('/**', '**')
"""Parameters-file keys of the section every node reads (ROS 2's `/**:`)."""
GRAPH_WIDE = ('imu_mounting_rpy_deg',)
"""The parameters a `/**` section may set: one value for every node that declares them."""


def _graph_wide(name: str, value: Any, out: dict[tuple[str | None, str], dict[str, Any]]
                ) -> None:
    """A `/**` parameter, checked and given to every lane node (`/**/` of each)."""
    if name not in GRAPH_WIDE:
        msg = (f'/**: {name!r} is not a graph-wide parameter (the /** section sets '
               f'{", ".join(GRAPH_WIDE)}): set it in its node\'s section')
        raise ParameterError(msg)
    for node in LANE_NODES:
        out.setdefault((None, node), {})[name] = _spec(node, name).check('/**', value)


def _node_key(key: str) -> tuple[str | None, str]:
    """A parameters-file node key as (lane, node); lane None for the root or a wildcard.

    `sf_corrector`, `/sf_corrector`, `/**/sf_corrector` → (None, 'sf_corrector');
    `/paper_1s/sf_corrector` → ('paper_1s', 'sf_corrector').

    Raises:
        ParameterError: A namespace on a node that is not a lane's, or one that is not a
            lane name.
    """
    namespace, _, node = key.strip().rpartition('/')
    if namespace in WILDCARD_NAMESPACES:
        return None, node
    lane = namespace.removeprefix('/')
    if node not in LANE_NODES:
        msg = f'{shown(key)}: {node} runs in the root namespace: write {node} or /**/{node}'
        raise ParameterError(msg)
    if not LANE_NAME.fullmatch(lane):
        msg = (f'{shown(key)}: {shown(lane)} is not a lane name (a letter, then letters, '
               f'digits and _): write /<lane>/{node}')
        raise ParameterError(msg)
    return lane, node


@dataclass(frozen=True)
class RunConfig:
    """The validated parameters of a run.

    Attributes:
        nodes: By node: the root and `/**/` values (what every lane starts from).
        lanes: The lanes, in order.
        source: The parameters file read.
        lanes_nodes: By lane, then by lane node (`sf_corrector`, `sins_integrator`): the
            lane's own parameters, its `/<lane>/<node>` sections over the `/**/` ones. A
            lane without correction has no `sf_corrector`.
    """

    nodes: dict[str, dict[str, Any]]
    lanes: tuple[str, ...]
    source: str
    lanes_nodes: dict[str, dict[str, dict[str, Any]]]

    def get(self, node: str, name: str) -> Any:
        """One parameter value of a root node (or the `/**/` value of a lane node)."""
        return self.nodes[node][name]

    def lane_params(self, lane: str, node: str) -> dict[str, Any]:
        """A lane node's parameters.

        Raises:
            KeyError: Not a lane of the run, or its `sf_corrector` when it has none.
        """
        return self.lanes_nodes[lane][node]

    @property
    def imu_simulator(self) -> ImuSimulatorParams:
        """imu_simulator's parameters."""
        return ImuSimulatorParams.of(self.nodes['imu_simulator'])

    @property
    def gimbal_simulator(self) -> GimbalSimulatorParams:
        """gimbal_simulator's parameters (as configured: the pre-launch's not added)."""
        return GimbalSimulatorParams.of(self.nodes['gimbal_simulator'])

    @property
    def recorder(self) -> RecorderParams:
        """The recorder's parameters."""
        return RecorderParams.of(self.nodes['recorder'])

    def corrector(self, lane: str) -> SfCorrectorParams:
        """A corrected lane's sf_corrector parameters.

        Raises:
            KeyError: Not a lane of the run, or a lane without correction.
        """
        return SfCorrectorParams.of(self.lanes_nodes[lane]['sf_corrector'])

    def integrator(self, lane: str) -> SinsIntegratorParams:
        """A lane's sins_integrator parameters.

        Raises:
            KeyError: Not a lane of the run.
        """
        return SinsIntegratorParams.of(self.lanes_nodes[lane]['sins_integrator'])

    def method(self, lane: str) -> str | None:
        """The sf_corrector method of a lane; None for a lane without correction."""
        corrector = self.lanes_nodes[lane].get('sf_corrector')
        return None if corrector is None else str(corrector['method'])

    def period(self, lane: str) -> float:
        """The paper's Δt of a lane, s: the window its figures are taken over.

        Its corrector's `period_s` (an aided lane's too, which corrects more often:
        :attr:`SfCorrectorParams.correction_period_s`); for a lane without correction the
        `/**/` one, as for the others.
        """
        corrector = self.lanes_nodes[lane].get('sf_corrector', self.nodes['sf_corrector'])
        return SfCorrectorParams.of(corrector).period_s

    @property
    def methods(self) -> dict[str, str | None]:
        """Each lane's method (None: no correction), in lane order."""
        return {lane: self.method(lane) for lane in self.lanes}

    @property
    def corrected(self) -> tuple[str, ...]:
        """The lanes with a sf_corrector."""
        return tuple(lane for lane in self.lanes if self.method(lane) is not None)


def load_config(path: Path | None = None, sets: Sequence[str] = ()) -> RunConfig:
    """Read a ROS 2 parameters file and `NODE.PARAM=VALUE` overrides into a RunConfig.

    A lane node's parameters come from its `/<lane>/<node>` section over the `/**/` one
    (whatever their order in the file); on each level a `--set` over the file.

    Args:
        path: The parameters file; the embedded default when None.
        sets: Overrides, each `NODE.PARAM=VALUE` with VALUE in YAML syntax; NODE may be
            `/<lane>/sf_corrector` or `/<lane>/sins_integrator` (that lane only).

    Returns:
        Every node's parameters: defaults, then the file, then the overrides.

    Raises:
        ParameterError: The file is missing or malformed, or a name or value is invalid.
    """
    path = path or default_config_path()
    doc = _read_document(path)
    values: dict[str, dict[str, Any]] = {
        node: {s.name: s.default for s in specs} for node, specs in NODES.items()
    }
    values['rollsf'] = {s.name: s.default for s in RUN}
    given = _file_values(path, doc)
    from_sets = _set_values(sets)
    for (lane, node), params in [*given.items(), *from_sets.items()]:
        if lane is None:
            values[node].update(params)
    lanes = _run_lanes(values['rollsf']['lanes'], from_sets)
    wildcard = {node: {**given.get((None, node), {}), **from_sets.get((None, node), {})}
                for node in LANE_NODES}
    if 'method' in wildcard['sf_corrector']:
        msg = ('sf_corrector.method is set for every lane: a method is a lane\'s own, set it '
               'under /<lane>/sf_corrector (or name the lane after it)')
        raise ParameterError(msg)
    lanes_nodes: dict[str, dict[str, dict[str, Any]]] = {}
    for lane in lanes:
        own = {node: {**given.get((lane, node), {}), **from_sets.get((lane, node), {})}
               for node in LANE_NODES}
        lanes_nodes[lane] = _lane_nodes(lane, values, wildcard, own)
    return RunConfig(nodes=values, lanes=lanes, source=str(path), lanes_nodes=lanes_nodes)


_Given = dict[tuple[str | None, str], dict[str, Any]]
"""Values given, by (lane, or None for the root and `/**/`, node) then by name."""


def _read_document(path: Path) -> dict[Any, Any]:
    """The parameters file as a mapping of sections.

    Raises:
        ParameterError: Unreadable, over the reader's limits, not YAML, or not a mapping.
    """
    try:
        doc = load_yaml(read_text(path))
    except OSError as err:
        msg = f'{path}: cannot read the configuration ({err.strerror}): give a readable --config'
        raise ParameterError(msg) from err
    except LimitError as err:
        msg = f'{path}: not read as a configuration: {err}'
        raise ParameterError(msg) from err
    except yaml.YAMLError as err:
        msg = f'{path}: not valid YAML ({str(err).splitlines()[0]})'
        raise ParameterError(msg) from err
    if not isinstance(doc, dict):
        msg = f'{path}: expected a ROS 2 parameters file (NODE: ros__parameters: ...)'
        raise ParameterError(msg)
    return doc


def _file_values(path: Path, doc: dict[Any, Any]) -> _Given:
    """What the file's sections give, checked (a lane's section beats `/**/` later).

    Raises:
        ParameterError: A section without ros__parameters, an unknown node or name, or a
            wrong value; the message names the file.
    """
    given: _Given = {}
    for key, section in doc.items():
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        try:
            if not isinstance(params, dict):
                msg = f'section {shown(key)} has no ros__parameters mapping'
                raise ParameterError(msg)
            if str(key).strip() in GRAPH_SECTIONS:
                for name, value in params.items():
                    _graph_wide(str(name), value, given)
                continue
            lane, node = _node_key(str(key))
            for name, value in params.items():
                spec = _spec(node, str(name))
                given.setdefault((lane, node), {})[spec.name] = spec.check(node, value)
        except ParameterError as err:
            msg = f'{path}: {err}'  # which file said it
            raise ParameterError(msg) from err
    return given


def _set_values(sets: Sequence[str]) -> _Given:
    """What the `NODE.PARAM=VALUE` overrides give, checked.

    Raises:
        ParameterError: Not of that form, an unknown node or name, or a wrong value.
    """
    from_sets: _Given = {}
    for item in sets:
        target, sep, text = item.partition('=')
        key, dot, name = target.partition('.')
        if not sep or not dot:
            msg = (f'--set {shown(item)}: expected NODE.PARAM=VALUE, e.g. '
                   'imu_simulator.duration_s=12.0')
            raise ParameterError(msg)
        graph = key.strip() in GRAPH_SECTIONS
        if graph and name not in GRAPH_WIDE:
            _graph_wide(name, None, from_sets)  # the error: not a graph-wide parameter
        lane, node = (None, LANE_NODES[-1]) if graph else _node_key(key)
        spec = _spec(node, name)
        value = _set_value(item, spec, text)
        if graph:
            _graph_wide(name, value, from_sets)
            continue
        where = node if lane is None else f'/{lane}/{node}'
        from_sets.setdefault((lane, node), {})[name] = spec.check(where, value)
    return from_sets


def _set_value(item: str, spec: ParamSpec, text: str) -> Any:
    """An override's VALUE read as YAML, as a command line means it for the spec's type.

    Args:
        item: The whole `NODE.PARAM=VALUE`, for the message.
        spec: The parameter's spec.
        text: VALUE.

    Raises:
        ParameterError: Not YAML, or over the reader's limits.
    """
    try:
        value = load_yaml(text)
    except LimitError as err:
        msg = f'--set {shown(item)}: {err}'
        raise ParameterError(msg) from err
    except yaml.YAMLError as err:
        msg = f'--set {shown(item)}: the value is not valid YAML'
        raise ParameterError(msg) from err
    if isinstance(spec.default, float) and _is_int(value):
        value = float(value)  # on the command line 12 means 12.0
    elif isinstance(spec.default, float) and isinstance(value, str):
        with contextlib.suppress(ValueError):
            value = float(value)  # YAML 1.1 reads 1e-3 (no dot) and nan as strings
    elif _is_float_list(spec.default) and isinstance(value, list):
        value = [float(v) if _is_int(v) else v for v in value]  # [1, 0] means [1.0, 0.0]
    return value


def _run_lanes(given_lanes: list[str], from_sets: _Given) -> tuple[str, ...]:
    """The run's lanes (`rollsf.lanes`), checked, and every lane a --set names among them.

    Raises:
        ParameterError: A lane twice, none or more than MAX_LANES, one that is not a lane
            name, or a --set for a lane that is not run.
    """
    lanes = tuple(given_lanes)
    if len(set(lanes)) != len(lanes) or not 1 <= len(lanes) <= MAX_LANES:
        msg = (f'rollsf.lanes = {shown(list(lanes))}: give each lane once, at least one'
               f' and at most {MAX_LANES}')
        raise ParameterError(msg)
    for lane in lanes:
        if not LANE_NAME.fullmatch(lane):
            msg = (f'rollsf.lanes: {shown(lane)} is not a lane name (a namespace: a letter, then '
                   'letters, digits and _)')
            raise ParameterError(msg)
    # A section for a lane that is not run is kept for another --lanes; a --set is not.
    for set_lane, node in from_sets:
        if set_lane is not None and set_lane not in lanes:
            msg = (f'--set /{set_lane}/{node}: {shown(set_lane)} is not a lane of this run '
                   f'(rollsf.lanes: {", ".join(lanes)})')
            raise ParameterError(msg)
    return lanes


def _lane_nodes(lane: str, values: dict[str, dict[str, Any]],
                wildcard: dict[str, dict[str, Any]], own: dict[str, dict[str, Any]]
                ) -> dict[str, dict[str, Any]]:
    """One lane's sf_corrector (when corrected) and sins_integrator parameters.

    Args:
        lane: The lane.
        values: Every node's root and `/**/` values.
        wildcard: What the `/**/` sections and --sets gave, by lane node.
        own: What the lane's own sections and --sets gave, by lane node.

    Raises:
        ParameterError: A corrected lane without a method, or an integrator period that
            is not its corrector's.
    """
    integrator = {**values['sins_integrator'], **own['sins_integrator']}
    explicit = {**wildcard['sins_integrator'], **own['sins_integrator']}
    corrected = explicit.get('use_correction', lane != RAW)
    if not corrected:
        return {'sins_integrator': {**integrator, 'use_correction': False}}
    corrector = {**values['sf_corrector'], **own['sf_corrector']}
    if 'method' not in own['sf_corrector']:
        if lane not in METHODS:
            msg = (f'rollsf.lanes: lane {shown(lane)} has no method: set one under /{lane}/'
                   f'sf_corrector (method: paper) or --set /{lane}/sf_corrector.method=paper;'
                   f' the methods are {", ".join(METHODS)}')
            raise ParameterError(msg)
        corrector['method'] = lane
    typed = SfCorrectorParams.of(corrector)
    period = typed.correction_period_s
    if 'correction_period_s' in explicit and explicit['correction_period_s'] != period:
        name = 'aiding_period_s' if typed.aided else 'period_s'
        msg = (f'/{lane}/sins_integrator.correction_period_s = '
               f'{explicit["correction_period_s"]} s is not its corrector\'s {name} = '
               f'{period} s: leave it out, the lane\'s integrator takes its corrector\'s')
        raise ParameterError(msg)
    integrator.update(use_correction=True, correction_period_s=period,
                      use_bias=typed.estimates_bias, use_roll_aiding=typed.aided)
    return {'sf_corrector': corrector, 'sins_integrator': integrator}


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_float_list(default: ParamValue) -> bool:
    return isinstance(default, list) and bool(default) and isinstance(default[0], float)
