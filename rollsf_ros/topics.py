"""The topic contract of the graph: names, message types, and the checks a bag must pass.

A leaf of the package: everything that names a topic (the graph description, the nodes,
the player, the replay's inspection, the report) takes the names from here, so nothing
needs the graph description or the report to know what a topic is called. It imports no
rclpy and reads no bag; :class:`Flight` only describes a bag another module inspected.
The checks raise :class:`rollsf_ros.bag.BagError`, imported when they fail: `rollsf_ros.bag`
imports rclpy's QoS types, which the graph description must not need.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.node_params import AIDED_METHODS, BIAS_METHODS

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

    from rollsf_ros.bag import TopicData

SENSOR_TOPICS: dict[str, str] = {
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/truth/imu': 'sensor_msgs/msg/Imu',
    '/truth/odom': 'nav_msgs/msg/Odometry',
    '/truth/roll': 'std_msgs/msg/Float64',
    '/gimbal/joint_states': 'sensor_msgs/msg/JointState',
    '/gimbal/imu': 'sensor_msgs/msg/Imu',
    '/gimbal/encoder_angle': 'std_msgs/msg/Float64',
    '/gimbal/residual_rate': 'std_msgs/msg/Float64',
}
"""Topics of the vehicle and gimbal simulators (what a player replays), with their types."""

LINK_PREFIX = '/link'
"""Where the simulators publish the streams a link carries to the host, the estimator's
inputs (:data:`ESTIMATOR_INPUTS`; host_link delivers them on their own names at their
receive times)."""

CORRECTOR_TOPICS: dict[str, str] = {
    'sf/correction': 'std_msgs/msg/Float64',
    'sf/error': 'std_msgs/msg/Float64',
}
BIAS_TOPICS: dict[str, str] = {'sf/bias': 'std_msgs/msg/Float64'}
"""Published (besides CORRECTOR_TOPICS) by a lane whose method removes a roll-gyro bias."""
AIDING_TOPICS: dict[str, str] = {
    'sf/roll_correction': 'std_msgs/msg/Float64',
    'sf/interval_end': 'std_msgs/msg/Float64',
}
"""Published by a lane whose method also resets the roll angle. `sf/interval_end` is the
stamp beside each result: the interval's end, s after the corrector's first IMU sample (a
Float64 like the results; exact to the ns over any flight), by which the lane's
integrator checks that it counts the results at the corrector's period."""
INTEGRATOR_TOPICS: dict[str, str] = {
    'sins/odom': 'nav_msgs/msg/Odometry',
    'sins/roll': 'std_msgs/msg/Float64',
}
COMMON_TOPICS: dict[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}

ESTIMATOR_INPUTS: dict[str, str] = {
    t: SENSOR_TOPICS[t] for t in ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
}
"""The streams the estimator side of the graph needs, with their types."""


INTERVAL_DIAGNOSTICS: dict[str, type] = {
    'interval': int, 't_start': float, 't_end': float, 'sf_error': float,
    'correction': float, 'reason': str, 'accepted': bool,
}
"""Key-values of every lane's per-interval status on /diagnostics, with their types (SI)."""
KALMAN_DIAGNOSTICS: dict[str, type] = {
    'bias': float, 'roll_correction': float, 'sf_sigma': float, 'bias_estimate': float,
    'bias_sigma': float, 'mean_rate': float, 'effective_sf_error': float,
    'effective_sf_sigma': float, 'sf_bias_correlation': float, 'separable': bool,
    'roll_error': float, 'roll_sigma': float, 'lane_roll_error': float, 'skipped': int,
    'nis': float, 'time_offset': float, 'time_offset_sigma': float,
    'time_offset_observed': bool, 'clock_drift': float, 'clock_drift_sigma': float,
    'drift_sf_correlation': float, 'drift_observed': bool, 'nis_inflation': float,
}
"""Added by a Kalman lane: fields of its interval estimate of the same names."""
GROUND_CALIBRATION_DIAGNOSTICS: dict[str, type] = {
    'ground_calibration_s': float, 'ground_sf_error': float, 'ground_sf_sigma': float,
    'ground_periods': int,
}
"""The gimbal board's pre-launch calibration of its platform gyro's SF (one status)."""
_DIAGNOSTIC_TYPES = {**INTERVAL_DIAGNOSTICS, **KALMAN_DIAGNOSTICS,
                     **GROUND_CALIBRATION_DIAGNOSTICS}


def diagnostic_text(value: object) -> str:
    """A /diagnostics value as text, the one format every node writes.

    ``true``/``false``, an integer, a float that reads back exactly (``repr``: ``nan`` and
    ``inf`` too), or the string itself.
    """
    if isinstance(value, bool | np.bool_):
        return 'true' if value else 'false'
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return str(value)


def diagnostic_values(pairs: Iterable[tuple[str, str]]) -> dict[str, Any]:
    """Key-values of a status read back: the keys above typed, any other kept as text.

    A value that does not parse as its key's type is kept as text too. Bags recorded before
    this format wrote Python ``repr()`` (``True``, ``'gap'``), which reads back the same.
    """
    out: dict[str, Any] = {}
    for key, text in pairs:
        kind = _DIAGNOSTIC_TYPES.get(key)
        value: Any = text
        if kind is bool and text.lower() in ('true', 'false'):
            value = text.lower() == 'true'
        elif kind is str and len(text) >= 2 and text[0] == text[-1] and text[0] in '\'"':
            value = text[1:-1]
        elif kind is int or kind is float:
            try:
                value = kind(text)
            except ValueError:
                value = text
        out[key] = value
    return out


def corrector_topics(method: str) -> dict[str, str]:
    """Topics (relative to the lane's namespace) the sf_corrector of a method publishes."""
    topics = dict(CORRECTOR_TOPICS)
    if method in BIAS_METHODS:
        topics.update(BIAS_TOPICS)
    if method in AIDED_METHODS:
        topics.update(AIDING_TOPICS)
    return topics


def lane_topics(lane: str, method: str | None) -> dict[str, str]:
    """Resolved topics a lane publishes, with their types.

    Args:
        lane: The lane (its namespace).
        method: Its sf_corrector's method; None for a lane without correction.
    """
    topics = {f'/{lane}/{t}': ty for t, ty in INTEGRATOR_TOPICS.items()}
    if method is not None:
        topics.update({f'/{lane}/{t}': ty for t, ty in corrector_topics(method).items()})
    return topics


def run_topics(lanes: Iterable[str] | Mapping[str, str | None], *, sensors: bool = True
               ) -> dict[str, str]:
    """Every topic of a run (what the recorder records), with its type.

    Args:
        lanes: Each lane's method (None: no correction), e.g. `RunConfig.methods`; or lane
            names alone, each then its own method (`raw`: none).
        sensors: Include the simulators' topics.
    """
    methods = lanes if isinstance(lanes, Mapping) else {
        lane: None if lane == 'raw' else lane for lane in lanes}
    topics = dict(COMMON_TOPICS)
    if sensors:
        topics.update(SENSOR_TOPICS)
    for lane, method in methods.items():
        topics.update(lane_topics(lane, method))
    return topics


def imu_remap_hint(types: Mapping[str, str]) -> str:
    """How a bag whose IMU stream has another name maps onto `/imu/data` ('' if none).

    Args:
        types: The bag's topics and their types.
    """
    if '/imu/data' in types:
        return ''
    imus = sorted(t for t, ty in types.items() if ty == SENSOR_TOPICS['/imu/data'])
    if not imus:
        return ''
    return f'; its IMU stream maps onto the contract with --remap {imus[0]}:=/imu/data'


def expected_type(topic: str) -> str | None:
    """The message type the graph uses on a topic (None: not a topic of the graph)."""
    if topic in SENSOR_TOPICS:
        return SENSOR_TOPICS[topic]
    if topic in COMMON_TOPICS:
        return COMMON_TOPICS[topic]
    parts = topic.split('/')
    if len(parts) >= 4 and parts[0] == '':
        rest = '/'.join(parts[2:])
        return (
            INTEGRATOR_TOPICS.get(rest)
            or CORRECTOR_TOPICS.get(rest)
            or BIAS_TOPICS.get(rest)
            or AIDING_TOPICS.get(rest)
        )
    return None


def check_types(types: dict[str, str], bag: Path | str) -> None:
    """Every topic of the graph found in a bag must have the graph's type.

    Raises:
        BagError: Naming each topic with another type, and the type expected.
    """
    wrong = [
        f'{t} is {ty}, expected {want}'
        for t, ty in sorted(types.items())
        if (want := expected_type(t)) is not None and ty != want
    ]
    if wrong:
        from rollsf_ros.bag import BagError

        msg = f'{bag}: wrong message type: {"; ".join(wrong)}'
        raise BagError(msg)


def usable_stamps(
    data: dict[str, TopicData], bag: Path | str
) -> tuple[dict[str, TopicData], dict[str, dict[str, int]]]:
    """Every stamped sensor stream without its repeated and backward stamps.

    A message whose header stamp does not pass every earlier one is dropped (a repeat of
    the message before it, same stamp and same data, is merged into it); the rest of the
    stream is used, in stamp order, as the lanes use it.

    Returns:
        The data with those messages left out, and per stream that had any: ``repeated``
        (same stamp as the last kept one), ``merged`` (of those, identical to it) and
        ``backwards`` (stamped before it).

    Raises:
        BagError: A stream that cannot be used at all: messages, but fewer than two with
            increasing stamps.
    """
    from rollsf_ros.bag.spill import release
    from rollsf_ros.estimation.timebase import ascending, increasing

    out = dict(data)
    dropped: dict[str, dict[str, int]] = {}
    for topic in SENSOR_TOPICS:
        td = data.get(topic)
        if td is None or 'stamp_ns' not in td.arrays or len(td) < 2:
            continue
        ns = td['stamp_ns']
        usable = ascending(ns, strict=True)  # a block at a time, then released
        release([ns])
        if usable:
            continue
        keep = increasing(ns)
        if np.count_nonzero(keep) < 2:
            from rollsf_ros.bag import BagError

            msg = (f'{bag}: {topic} cannot be used: its {len(td)} messages have fewer than two '
                   f'increasing header stamps (all at {ns[0] * 1e-9:.9f} s or earlier): '
                   'the driver does not stamp them')
            raise BagError(msg)
        before = np.concatenate(([ns[0]], np.maximum.accumulate(ns)[:-1]))
        repeat = ~keep & (ns == before)
        kept = np.maximum.accumulate(np.where(keep, np.arange(len(ns)), 0))
        same = repeat.copy()
        for key, values in td.arrays.items():
            if key == 'stamp' or key.endswith('_ns'):
                continue
            rows = values.reshape(len(ns), -1)
            same &= np.all((rows == rows[kept]) | (np.isnan(rows) & np.isnan(rows[kept])),
                           axis=1)
        out[topic] = dataclasses.replace(td, log_time_ns=td.log_time_ns[keep],
                                         arrays={k: v[keep] for k, v in td.arrays.items()})
        dropped[topic] = {'repeated': int(repeat.sum()), 'merged': int(same.sum()),
                          'backwards': int(np.count_nonzero(~keep & ~repeat))}
    return out, dropped


@dataclass(frozen=True)
class Flight:
    """What a replay needs to know about a recorded flight before it starts.

    Attributes:
        bag: The bag.
        topics: The sensor topics the bag has (what the player publishes), with types.
        t0_ns: The flight start, one IMU sample interval before the first IMU sample, ns.
        initial_state: The integrators' initial state parameters from the truth, without
            `initial_time` when the bag has no truth (empty then but for the time).
        partial: The bag is damaged and only its readable part is used.
        counts: Messages per sensor topic.
        t_end_ns: The last stamp of the estimator's inputs: the flight end, ns (0: unknown).
        damage: When ``partial``, what is damaged and lost, on one line.
        remap: Recorded topic -> the contract topic it is played under.
        skipped: Per topic, messages left out by the fault of their times (allow_partial).
        allow_partial: The user allowed a partial replay (damage, or such messages skipped).
    """

    bag: Path
    topics: dict[str, str]
    t0_ns: int
    initial_state: dict[str, Any] = field(default_factory=dict)
    partial: bool = False
    counts: dict[str, int] = field(default_factory=dict)
    t_end_ns: int = 0
    damage: str = ''
    remap: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, dict[str, int]] = field(default_factory=dict)
    allow_partial: bool = False

    @property
    def has_truth(self) -> bool:
        """Whether the initial state comes from the truth."""
        return 'initial_attitude' in self.initial_state

    @property
    def duration_s(self) -> float:
        """Flight span from t0 to the last input stamp, s (0 when the end is unknown)."""
        return max(0.0, (self.t_end_ns - self.t0_ns) * 1e-9)


def parse_remaps(rules: Iterable[str]) -> dict[str, str]:
    """``FROM:=TO`` rules (``ros2 bag play --remap``) as recorded topic -> new topic.

    Raises:
        ValueError: A rule without ``:=``, a name that is not absolute, or a recorded
            topic given twice.
    """
    out: dict[str, str] = {}
    for rule in rules:
        old, sep, new = rule.partition(':=')
        if not sep or not old.startswith('/') or not new.startswith('/'):
            msg = f'{rule!r} is not FROM:=TO with two absolute topic names (e.g. /imu:=/imu/data)'
            raise ValueError(msg)
        if old in out:
            msg = f'{old} is remapped twice'
            raise ValueError(msg)
        out[old] = new
    return out
