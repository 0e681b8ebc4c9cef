"""Each node's parameters as a frozen, typed record: what the factories and the nodes take.

One record per node, one field per row of the node's `ParamSpec` table in
:mod:`rollsf_ros.params`, which stays the one source of every name's type, default, range,
meaning and error message. The records are written out here, not made from the tables at
import time, so that mypy sees each field's type; `rollsf_ros.params` checks at import that
each record's fields are its table's names and types, in order (a field added to one and not
the other fails every import). A record is built from validated values only
(:meth:`NodeParams.of`): a run's configuration (:class:`rollsf_ros.run_config.RunConfig`) or a
node's declared parameters. The ROS side (parameters files, `--set`, the nodes' overrides)
keeps the names and the plain values.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from itertools import zip_longest
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, Self

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

__all__ = [
    'AIDED_METHODS',
    'BIAS_METHODS',
    'RECORDS',
    'GimbalSimulatorParams',
    'ImuSimulatorParams',
    'NodeParams',
    'RecorderParams',
    'SfCorrectorParams',
    'SinsIntegratorParams',
    'Spec',
    'check_records',
    'field_type',
]

BIAS_METHODS = ('kalman', 'kalman_aided')
"""Methods that also estimate and remove a roll-gyro bias: their lanes publish `sf/bias`."""
AIDED_METHODS = ('kalman_aided',)
"""Methods that also reset the lane's roll angle: their lanes publish `sf/roll_correction`."""


@dataclass(frozen=True, kw_only=True)
class NodeParams:
    """What every node's record shares: built from a node's validated values by name."""

    node: ClassVar[str]
    """The node whose parameters these are (its key in `rollsf_ros.params.NODES`)."""

    @classmethod
    def of(cls, values: Mapping[str, Any]) -> Self:
        """The record of a node's validated values (lists become tuples).

        Raises:
            KeyError: A parameter of the node missing, or a name it does not have.
        """
        names = [f.name for f in fields(cls)]
        missing = [name for name in names if name not in values]
        unknown = sorted(set(values) - set(names))
        if missing or unknown:
            msg = f'{cls.node}: parameters missing {missing}, unknown {unknown}'
            raise KeyError(msg)
        return cls(**{name: tuple(values[name]) if isinstance(values[name], list)
                      else values[name] for name in names})

    def with_values(self, values: Mapping[str, Any]) -> Self:
        """This record with some values replaced (by parameter name).

        For values the flight computes (the pre-launch's priors, the initial state): they
        are not checked against the parameters' ranges here.

        Raises:
            KeyError: A name the node does not have.
        """
        return self.of({**self.values(), **values})

    def values(self) -> dict[str, Any]:
        """The values by parameter name, as ROS takes them (tuples as lists)."""
        return {f.name: list(v) if isinstance(v := getattr(self, f.name), tuple) else v
                for f in fields(self)}


@dataclass(frozen=True, kw_only=True)
class ImuSimulatorParams(NodeParams):
    """imu_simulator's parameters.

    Their units, ranges and meaning: :data:`rollsf_ros.params.IMU_SIMULATOR`.
    """

    node: ClassVar[str] = 'imu_simulator'

    profile: str
    rate_hz: float
    duration_s: float
    spin_rate_dps: float
    spin_rate_end_dps: float
    spin_ramp: str
    spin_hold_s: float
    speed_mps: float
    heading_deg: float
    elevation_deg: float
    maneuver_g: float
    maneuver_start_s: float
    maneuver_duration_s: float
    maneuver_period_s: float
    cone_half_angle_deg: float
    cone_rate_hz: float
    gravity_model: str
    latitude_deg: float
    alignment: str
    prelaunch_s: float
    launcher_azimuth_sigma_deg: float
    two_position_index_deg: float
    imu_model: str
    roll_gyro_sf_error_ppm: float
    gyro_noise_scale: float
    gyro_g_sensitivity_dph_per_g: float
    seed: int
    imu_sample_kind: str
    drop_fraction: float
    burst_start_s: float
    burst_duration_s: float
    transport_latency_s: float
    transport_random_s: float
    stall_start_s: float
    stall_duration_s: float
    output_rate_hz: float
    publish_clock: bool
    real_time_factor: float
    wait_for_readers: int
    start_delay_s: float


@dataclass(frozen=True, kw_only=True)
class GimbalSimulatorParams(NodeParams):
    """gimbal_simulator's parameters.

    Their units, ranges and meaning: :data:`rollsf_ros.params.GIMBAL_SIMULATOR`.
    """

    node: ClassVar[str] = 'gimbal_simulator'

    encoder_cpr: int
    encoder_error_arcmin: float
    gyro_noise_scale: float
    gyro_sf_error_ppm: float
    friction_scale: float
    g_sensitivity_dph_per_g: float
    rate_modulation_dps: float
    rate_modulation_period_s: float
    ground_calibration_s: float
    prelaunch_s: float
    launcher_earth_rate_dph: float
    launch_bias_shift_dph: float
    bias_calibration_sigma_dph: float
    seed: int
    output_rate_hz: float
    encoder_rate_hz: float
    gyro_rate_hz: float
    stamp_latency_s: float
    stamp_jitter_s: float
    clock_drift_ppm: float
    drop_fraction: float
    burst_start_s: float
    burst_duration_s: float
    transport_latency_s: float
    transport_random_s: float
    stall_start_s: float
    stall_duration_s: float


@dataclass(frozen=True, kw_only=True)
class SfCorrectorParams(NodeParams):
    """sf_corrector's parameters.

    Their units, ranges and meaning: :data:`rollsf_ros.params.SF_CORRECTOR`.
    """

    node: ClassVar[str] = 'sf_corrector'

    period_s: float
    aiding_period_s: float
    max_roll_step_deg: float
    method: str
    gimbal_gyro_range_dps: float
    encoder_cpr: int
    encoder_harmonics: int
    imu_sample_kind: str
    imu_time_base: str
    imu_time_base_window_s: float
    imu_mounting_rpy_deg: tuple[float, ...]
    gimbal_joint_name: str
    gimbal_time_offset_s: float
    gimbal_time_offset_sigma_s: float
    gimbal_clock_drift_sigma_ppm: float
    gimbal_clock: str
    gimbal_stamp_jitter_s: float
    encoder_fit_window_s: float
    sf_error_ppm: float
    bias_dph: float
    bias_instability_dph: float
    angle_random_walk_deg_rt_h: float
    gimbal_bias_dph: float
    gimbal_bias_instability_dph: float
    gimbal_angle_random_walk_deg_rt_h: float
    gimbal_bias_margin: float
    gimbal_sf_error_ppm: float
    encoder_error_arcmin: float
    initial_roll_sigma_deg: float
    gimbal_bias_calibration_dph: float
    launch_bias_shift_dph: float
    nis_gate: float
    max_gap_s: float
    input_timeout_s: float
    input_wall_timeout_s: float

    @property
    def aided(self) -> bool:
        """Whether the lane's roll is reset too (its method is an aided one)."""
        return self.method in AIDED_METHODS

    @property
    def estimates_bias(self) -> bool:
        """Whether the method also removes a roll-gyro bias."""
        return self.method in BIAS_METHODS

    @property
    def correction_period_s(self) -> float:
        """The period at which the corrector closes its intervals and publishes, s.

        The paper's Δt (`period_s`) for every method but an aided one, which corrects at
        `aiding_period_s`: its filter's interval, and the `correction_period_s` its lane's
        sins_integrator counts the results at.
        """
        return self.aiding_period_s if self.aided else self.period_s


@dataclass(frozen=True, kw_only=True)
class SinsIntegratorParams(NodeParams):
    """sins_integrator's parameters.

    Their units, ranges and meaning: :data:`rollsf_ros.params.SINS_INTEGRATOR`.
    """

    node: ClassVar[str] = 'sins_integrator'

    output_rate_hz: float
    use_correction: bool
    use_bias: bool
    use_roll_aiding: bool
    correction_period_s: float
    imu_sample_kind: str
    imu_time_base: str
    imu_time_base_window_s: float
    imu_period_s: float
    imu_mounting_rpy_deg: tuple[float, ...]
    correction_wait_s: float
    input_wall_timeout_s: float
    coning: bool
    sculling: bool
    gravity_model: str
    latitude_deg: float
    initial_attitude: tuple[float, ...]
    initial_velocity: tuple[float, ...]
    initial_position: tuple[float, ...]
    initial_roll: float
    initial_time: float
    initial_time_ns: int


@dataclass(frozen=True, kw_only=True)
class RecorderParams(NodeParams):
    """recorder's parameters.

    Their units, ranges and meaning: :data:`rollsf_ros.params.RECORDER`.
    """

    node: ClassVar[str] = 'recorder'

    output_dir: str
    topics: tuple[str, ...]
    compression: str
    discovery_period_s: float
    min_free_mib: float


RECORDS: dict[str, type[NodeParams]] = {record.node: record for record in (
    ImuSimulatorParams, GimbalSimulatorParams, SfCorrectorParams, SinsIntegratorParams,
    RecorderParams)}
"""Each node's record, by node."""


class Spec(Protocol):
    """What a record is checked against: a `rollsf_ros.param_spec.ParamSpec`."""

    @property
    def name(self) -> str:
        """The parameter's name."""
        ...

    @property
    def default(self) -> object:
        """Its default, whose Python type is the parameter's."""
        ...


def field_type(spec: Spec) -> str:
    """The type of a parameter's record field, as written: `float`, `tuple[str, ...]`."""
    names = {bool: 'bool', int: 'int', float: 'float', str: 'str'}
    default = spec.default
    if isinstance(default, list):
        return f'tuple[{names[type(default[0])] if default else "str"}, ...]'
    return names[type(default)]


def check_records(tables: Mapping[str, Sequence[Spec]]) -> None:
    """Each node's record has its table's names and types, in order.

    Args:
        tables: Each node's parameter specs (`rollsf_ros.params.NODES`).

    Raises:
        TypeError: A record and its table disagree (names the first difference).
    """
    for node, specs in tables.items():
        want = [(s.name, field_type(s)) for s in specs]
        got = [(f.name, str(f.type)) for f in fields(RECORDS[node])]
        if got != want:
            table, record = next((w, g) for w, g in zip_longest(want, got) if w != g)
            msg = (f'{RECORDS[node].__name__} is not params.{node.upper()} (the same names '
                   f'and types, in order): the table has {table or "nothing"} where the record '
                   f'has {record or "nothing"}')
            raise TypeError(msg)
