"""The node graph of a run: which nodes, in which namespaces, with which parameters.

One description serves both ways of running the graph: the in-process runner
(`rollsf run`) instantiates these nodes in one executor, and `launch/flight.launch.py`
turns the same list into `launch_ros` Node actions, so the two cannot drift apart.
Nothing here imports rclpy or reads a bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

from rollsf_ros.flight.checks import check_flight
from rollsf_ros.flight.prelaunch import (
    aligned_initial_state,
    corrector_prelaunch_parameters,
    gimbal_parameters,
)
from rollsf_ros.flight.simulators import link_parameters
from rollsf_ros.params import TRANSPORT_PARAMETERS
from rollsf_ros.topics import COMMON_TOPICS, LINK_PREFIX, lane_topics, run_topics

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.run_config import RunConfig
    from rollsf_ros.topics import Flight

PACKAGE = 'rollsf_ros'
PRELAUNCH_PRIORS = ('initial_roll_sigma_deg', 'gimbal_bias_calibration_dph')
"""sf_corrector parameters a replay takes from the bag's pre-launch statuses
(:func:`rollsf_ros.replay.inspect_flight` finds them)."""
INITIAL_STATE = ('initial_attitude', 'initial_velocity', 'initial_position', 'initial_roll',
                 'imu_period_s',
                 'initial_time', 'initial_time_ns')
"""The integrators' initial navigation state parameters."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph.

    Args:
        executable: Console script and module name under `rollsf_ros.nodes`.
        name: Node name.
        namespace: Node namespace ('/' or '/<lane>').
        parameters: Parameter values (ROS types: float for doubles).
        remappings: Topic remappings (from, to), as `--ros-args -r from:=to`.
    """

    executable: str
    name: str
    namespace: str = '/'
    parameters: dict[str, Any] = field(default_factory=dict)
    remappings: tuple[tuple[str, str], ...] = ()

    @property
    def ros_args(self) -> list[str]:
        """The node's remappings as command-line arguments (`-r from:=to` each)."""
        return [arg for old, new in self.remappings for arg in ('-r', f'{old}:={new}')]

    @property
    def fqn(self) -> str:
        """Fully qualified node name."""
        return f'{self.namespace.rstrip("/")}/{self.name}'


def estimator_nodes(config: RunConfig, initial_state: dict[str, Any],
                    stream: dict[str, Any] | None = None,
                    priors: dict[str, Any] | None = None) -> list[NodeSpec]:
    """The lanes: a sins_integrator per lane, and a sf_corrector for every corrected lane.

    Each lane's nodes run in its namespace with the lane's own parameters
    (:meth:`RunConfig.lane_params`: its method, its period).

    Args:
        config: The run configuration.
        initial_state: The integrators' initial navigation state parameters
            (`initial_attitude`, `initial_velocity`, `initial_position`, `initial_roll`,
            `initial_time`), the same for every lane.
        stream: What the source says of /imu/data (`imu_sample_kind` of a live run's
            simulator), set on every lane's nodes.
        priors: What a live run's pre-launch tells every corrector
            (:func:`rollsf_ros.flight.prelaunch.corrector_prelaunch_parameters`).

    Returns:
        The lane nodes, in the order they should be created.
    """
    stream = stream or {}
    nodes: list[NodeSpec] = []
    for lane in config.lanes:
        integrator = {**config.lane_params(lane, 'sins_integrator'), **initial_state, **stream,
                      'use_sim_time': True}
        if config.method(lane) is not None:
            corrector = {**config.lane_params(lane, 'sf_corrector'), **(priors or {}),
                         **stream, 'use_sim_time': True}
            nodes.append(NodeSpec('sf_corrector', 'sf_corrector', f'/{lane}', corrector))
        nodes.append(NodeSpec('sins_integrator', 'sins_integrator', f'/{lane}', integrator))
    return nodes


def _readers(config: RunConfig) -> int:
    """Readers of /imu/data: each lane's integrator, each corrector, the recorder."""
    return len(config.lanes) + len(config.corrected) + 1


def flight_nodes(config: RunConfig, out_dir: Path) -> list[NodeSpec]:
    """The whole graph of a live run: simulators, lanes and the recorder.

    Args:
        config: The run configuration.
        out_dir: The bag folder the recorder writes (must not exist yet).

    Returns:
        Every node of the run; the simulator first, the recorder last.
    """
    check_flight(config)
    imu = config.imu_simulator
    gimbal = {**gimbal_parameters(config).values(), 'use_sim_time': True}
    # As separate processes the simulator starts once every reader of /imu/data is there.
    source = NodeSpec('imu_simulator', 'imu_simulator', '/',
                      {**config.nodes['imu_simulator'], 'wait_for_readers': _readers(config)})
    boards = [source, NodeSpec('gimbal_simulator', 'gimbal_simulator', '/', gimbal)]
    if linked(config):
        boards = link_nodes(source, boards[1], config)
    nodes = [
        *boards,
        *estimator_nodes(config, aligned_initial_state(imu),
                         {'imu_sample_kind': imu.imu_sample_kind},
                         corrector_prelaunch_parameters(imu, config.gimbal_simulator)),
        recorder_node(config, out_dir, run_topics(config.methods)),
    ]
    return nodes


PER_MESSAGE_CLOCK_HZ = 1e9
"""The player's /clock rate that steps it to every message's log time before the message."""


def measures_clocks(config: RunConfig) -> bool:
    """Whether a lane measures the gimbal's clock against the host's receive times."""
    return any(config.corrector(lane).gimbal_clock == 'measured' for lane in config.corrected)


def linked(config: RunConfig) -> bool:
    """Whether the boards' messages reach the host over a link (host_link in the graph).

    So when either simulator has a transport latency or a stall, or a lane measures the
    gimbal's clock against the host's receive times: the graph must then deliver each
    message at its receive time. Otherwise the graph is as it always was.
    """
    boards = (config.imu_simulator, config.gimbal_simulator)
    carried = any(getattr(board, name) != 0.0 for board in boards
                  for name in TRANSPORT_PARAMETERS if name != 'stall_start_s')
    return carried or measures_clocks(config)


def link_nodes(imu: NodeSpec, gimbal: NodeSpec, config: RunConfig) -> list[NodeSpec]:
    """The boards with their sensor streams remapped onto the link, and the host_link.

    The link delivers them on the contract topics at their receive times and is the host's
    clock (the simulator publishes no /clock), so every node's callbacks and the
    recorder's log times are receive times.
    """
    def onto_link(spec: NodeSpec, topics: tuple[str, ...], **parameters: Any) -> NodeSpec:
        return replace(spec, parameters={**spec.parameters, **parameters},
                       remappings=tuple((t, f'{LINK_PREFIX}{t}') for t in topics))

    return [
        onto_link(imu, ('/imu/data',), publish_clock=False, wait_for_readers=1),
        onto_link(gimbal, ('/gimbal/joint_states', '/gimbal/imu')),
        NodeSpec('host_link', 'host_link', '/',
                 link_parameters(config.imu_simulator, config.gimbal_simulator)),
    ]


def recorder_node(config: RunConfig, out_dir: Path, topics: dict[str, str]) -> NodeSpec:
    """The recorder of a run: the configuration's recorder parameters, the run's topics.

    It records exactly the run's topics into the run's bag folder.
    """
    return NodeSpec('recorder', 'recorder', '/', {
        **config.nodes['recorder'],
        'output_dir': str(out_dir),
        'topics': sorted(topics),
        'use_sim_time': True,
    })


def parameters_file(specs: list[NodeSpec]) -> str:
    """A ROS 2 parameters file (YAML) holding every node's parameters under its full name.

    For starting the graph's nodes as separate processes without `launch`:
    `ros2 run rollsf_ros <executable> --ros-args -r __ns:=<ns> --params-file FILE`.
    """
    import yaml

    class _NoAliases(yaml.SafeDumper):
        def ignore_aliases(self, data: Any) -> bool:
            return True  # rcl's parser rejects YAML anchors

    doc = {spec.fqn: {'ros__parameters': spec.parameters} for spec in specs}
    # what a file cannot hold: the nodes' remappings, said as their command lines
    said = ''.join(f'# {spec.fqn}: ros2 run {PACKAGE} {spec.executable} --ros-args '
                   f'{" ".join(spec.ros_args)} --params-file FILE\n'
                   for spec in specs if spec.remappings)
    return said + str(yaml.dump(doc, Dumper=_NoAliases, sort_keys=False))


def replay_nodes(config: RunConfig, bag: Path, out_dir: Path, flight: Flight
                 ) -> list[NodeSpec]:
    """The graph of a replay: the player, the lanes and the recorder.

    Args:
        config: The run configuration (lanes, sf_corrector and sins_integrator sections).
        bag: The recorded flight.
        out_dir: The new bag folder (must not exist yet).
        flight: The bag's inspection (:func:`rollsf_ros.replay.inspect_flight`).

    Returns:
        Every node of the replay; the player first (the source), the recorder last. The
        recorder records the topics of a live run that the bag can provide: the sensor
        topics it has, `/clock`, `/diagnostics` and every lane's outputs.
    """
    # lanes that measure the gimbal's clock need each message's receive time: the log time
    per_message = {'clock_rate_hz': PER_MESSAGE_CLOCK_HZ} if measures_clocks(config) else {}
    player = NodeSpec('player', 'player', '/', {
        **per_message,
        'bag': str(bag),
        'topics': sorted(flight.topics),
        'allow_partial': flight.partial or flight.allow_partial,
        # an empty list has no ROS type: [''] is "none" (the player skips empty rules)
        'remap': [f'{old}:={new}' for old, new in sorted(flight.remap.items())] or [''],
        'wait_for_readers': _readers(config),
    })
    # What the bag knows of the initial state; the rest is each lane's own parameters.
    state = {k: v for k, v in flight.initial_state.items() if k in INITIAL_STATE}
    topics = {**COMMON_TOPICS, **flight.topics}
    for lane, method in config.methods.items():
        topics.update(lane_topics(lane, method))
    priors = {k: v for k, v in flight.initial_state.items() if k in PRELAUNCH_PRIORS}
    return [player, *estimator_nodes(config, state, priors=priors),
            recorder_node(config, out_dir, topics)]
