"""The report's data model: the figures of a flight and of each lane, and report.json."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass
from typing import TYPE_CHECKING, Any

from rollsf_ros.params import SF_CORRECTOR

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

__all__ = [
    'EMPTY_IF_NONE',
    'GIMBAL_GYRO_RANGE_DPS',
    'LANE_LEFT_OUT_EXIT',
    'LISTED',
    'MAX_GAP_S',
    'OMITTED_IF_NONE',
    'PLOT_SERIES',
    'REPORT_TIMES_S',
    'SPIN_ENVELOPE_DPS',
    'Bridge',
    'BudgetFigures',
    'BudgetInputsUsed',
    'Estimate',
    'Floor',
    'Interval',
    'LaneBudget',
    'LaneReport',
    'Report',
    'plain',
]


REPORT_TIMES_S = (10.0, 60.0, 120.0)
"""Times at which errors are tabulated, where the flight reaches them."""


GIMBAL_GYRO_RANGE_DPS = float(
    next(s.default for s in SF_CORRECTOR if s.name == 'gimbal_gyro_range_dps')  # type: ignore[arg-type]
)
"""Platform MEMS range (GYPRO4300, ±300 °/s): |rate| at or above it counts as saturated."""
SPIN_ENVELOPE_DPS = (1800.0, 5400.0)
"""The spin rates the method is built and measured for (5–15 Hz, docs/results.md), °/s."""

MAX_GAP_S = float(
    next(s.default for s in SF_CORRECTOR if s.name == 'max_gap_s')  # type: ignore[arg-type]
)
"""Longest gap of a stream that the estimator bridges (and the SINS − GS figure with it)."""

LISTED = 10
"""Gaps and saturation spans listed one by one in report.json (the rest are counted)."""

LANE_LEFT_OUT_EXIT = 3
"""Exit code of `rollsf run | replay | report` when a lane produced nothing and had to be
left out of the report (the rest of the report is still written)."""


OMITTED_IF_NONE = 'omitted_if_none'
"""A record field's metadata key: the field is left out of report.json when it is None."""
EMPTY_IF_NONE = 'empty_if_none'
"""A record field's metadata key: the field is written ``{}`` in report.json when None."""


@dataclass(frozen=True, slots=True)
class Interval:
    """One correction interval of a lane, as `/diagnostics` and the lane's topics say it.

    Attributes:
        index: Interval number, from 1 (the n-th K published is the n-th interval's).
        t_end_s: Its end, corrector time s (the flight's t0, to a sample); None: not said.
        correction: The K published for it (held from the previous one when rejected).
        sf_error_ppm: Its Δ1 estimate (`sf/error`), ppm.
        accepted: Its verdict; None where `/diagnostics` did not say it.
        reason: Why it was rejected ('' when accepted or not said).
        bias_dph: The roll-gyro bias the lane published for it (`sf/bias`), °/h; None (left
            out of report.json) for a lane that publishes none.
        t_start_s: Its start, corrector time s; None: not said.
        filter: A Kalman lane's figures of it, as `/diagnostics` carries them
            (:data:`rollsf_ros.topics.KALMAN_DIAGNOSTICS`, SI units); None (left out of
            report.json) for another lane.
        spin_rate_dps: The roll gyro's mean rate over it, °/s.
        residual_rate_dps: The platform MEMS's mean |ω_n| over it, °/s.
        eq7_printed_ppm: Eq. (7) with the paper's printed inputs, ppm.
        eq7_corrected_ppm: Eq. (7) worst case with the datasheet's, ppm.
        simulated_dk_ppm: Its own estimate applied on it, against the truth, ppm
            (:func:`rollsf_ros.report.budget.interval_budget`).
    """

    index: int
    t_end_s: float | None = None
    correction: float = 1.0
    sf_error_ppm: float = math.nan
    accepted: bool | None = None
    reason: str = ''
    bias_dph: float | None = field(default=None, metadata={OMITTED_IF_NONE: True})
    t_start_s: float | None = None
    filter: Mapping[str, Any] | None = field(default=None, metadata={OMITTED_IF_NONE: True})
    spin_rate_dps: float = math.nan
    residual_rate_dps: float = math.nan
    eq7_printed_ppm: float = math.nan
    eq7_corrected_ppm: float = math.nan
    simulated_dk_ppm: float = math.nan

    @property
    def span_s(self) -> tuple[float, float] | None:
        """Its (start, end), corrector time s; None where either is not known."""
        if self.t_start_s is None or self.t_end_s is None:
            return None
        return float(self.t_start_s), float(self.t_end_s)


@dataclass(frozen=True)
class Estimate:
    """A Kalman lane's last accepted interval in report units, and what may be said of it.

    Attributes:
        sf_error_ppm_sigma: 1σ of its SF error, ppm.
        bias_dph: Its roll-gyro bias estimate, °/h.
        bias_dph_sigma: Its 1σ, °/h.
        effective_sf_error_ppm: Δ1 + b/ω: what the lane's drift rate is made of, ppm.
        effective_sf_error_ppm_sigma: Its 1σ, ppm.
        mean_rate_dps: The mean spin it was estimated at, °/s.
        sf_bias_correlation: Correlation of the SF and bias estimates.
        separable: Whether SF and bias were separately observable.
        roll_sigma_deg: The filter's roll 1σ, °.
        nis: Its normalised innovation squared.
        statement: What may be said of SF and bias, in words.
        timing_statement: What it could see of the gimbal's time offset and clock drift.
    """

    sf_error_ppm_sigma: float
    bias_dph: float
    bias_dph_sigma: float
    effective_sf_error_ppm: float
    effective_sf_error_ppm_sigma: float
    mean_rate_dps: float
    sf_bias_correlation: float
    separable: bool
    roll_sigma_deg: float
    nis: float
    statement: str
    timing_statement: str


@dataclass(frozen=True)
class Floor:
    """One term of what limits an aided lane, alone, at the flight's end (datasheet 1σ).

    Attributes:
        final_roll_error_deg: The roll error it makes, °.
        final_lateral_error_m: The cross-track position error, m.
        final_vertical_error_m: The up position error, m.
    """

    final_roll_error_deg: float
    final_lateral_error_m: float
    final_vertical_error_m: float


@dataclass(frozen=True)
class BudgetFigures:
    """A lane's analytic budget, one variant (as printed or corrected): magnitudes.

    Attributes:
        roll_error_deg: Roll error at the report times reached, °.
        lateral_error_m: Cross-track position error there, m.
        vertical_error_m: Up position error there, m.
        final_roll_error_deg: Roll error at the flight's end, °.
        final_lateral_error_m: Cross-track error there, m.
        final_vertical_error_m: Up error there, m.
        rate_error_ppm: The residual SF error (eq. 7, the GS floor or Δ1), ppm.
        drift_removed_pct: ``100·(1 − final roll / the raw lane's)``, %.
        floors: An aided lane's limits, term by term (empty for another kind).
    """

    roll_error_deg: dict[str, float]
    lateral_error_m: dict[str, float]
    vertical_error_m: dict[str, float]
    final_roll_error_deg: float
    final_lateral_error_m: float
    final_vertical_error_m: float
    rate_error_ppm: float
    drift_removed_pct: float
    floors: dict[str, Floor]


@dataclass(frozen=True)
class BudgetInputsUsed:
    """The flight's measured inputs and the datasheet figures a lane's budget used.

    Attributes:
        kind: 'raw', 'paper', 'kalman' or 'kalman_aided'.
        sf_error_ppm: The true effective roll-gyro SF error Δ1, ppm.
        spin_rate_dps: Mean spin ω, °/s.
        swept_deg: True angle swept over the flight, °.
        residual_rate_dps: Mean platform |ω_n| used, °/s.
        period_s: Correction period Δt, s (NaN for raw).
        first_correction_s: End of the first accepted interval T, s (inf: none).
        duration_s: Flight duration, s.
        gs_bias_dph: Datasheet GS bias, °/h.
        gs_sf_error_ppm: Datasheet platform MEMS SF error, ppm.
        encoder_error_arcmin: Datasheet encoder error, ′.
    """

    kind: str
    sf_error_ppm: float
    spin_rate_dps: float
    swept_deg: float
    residual_rate_dps: float
    period_s: float
    first_correction_s: float
    duration_s: float
    gs_bias_dph: float
    gs_sf_error_ppm: float
    encoder_error_arcmin: float


@dataclass(frozen=True)
class LaneBudget:
    """A lane's analytic error budget (:func:`rollsf_ros.report.budget.lane_budget`).

    Attributes:
        printed: The paper's inputs and arithmetic.
        corrected: Unrounded datasheet values, the formulas done right.
        basis: What was used, in words.
        inputs: The flight's measured inputs and the datasheet's.
    """

    printed: BudgetFigures
    corrected: BudgetFigures
    basis: str
    inputs: BudgetInputsUsed


@dataclass(frozen=True)
class Bridge:
    """One span an aided lane carried on its corrected SINS: its budget beside what happened.

    Attributes:
        t_start_s: Start of the span (its first rejected interval), flight time s.
        t_end_s: Its end, s.
        intervals: Rejected intervals in it.
        reasons: Their reasons, each once.
        angle_deg: Roll angle swept over it, °.
        saturated_s: Time the platform gyro was at its range in it, s.
        sf_term_deg: 1σ of the SF left times the angle, °.
        bias_term_deg: 1σ of the bias left times the time, °.
        sf_bias_correlation: Their correlation at the span's start.
        walk_term_deg: The roll gyro's ARW over the time, °.
        budget_deg: The budget 1σ of the roll error growth, °.
        truth_deg: The Euler roll error growth from the truth, ° (NaN without).
        filter_deg: The growth as the filter saw it, after the GS re-anchor, °.
    """

    t_start_s: float
    t_end_s: float
    intervals: int
    reasons: list[str]
    angle_deg: float
    saturated_s: float
    sf_term_deg: float
    bias_term_deg: float
    sf_bias_correlation: float
    walk_term_deg: float
    budget_deg: float
    truth_deg: float
    filter_deg: float


@dataclass
class LaneReport:
    """One lane, against the truth where the bag has it.

    Attributes:
        name: Lane name (its namespace).
        roll_error_deg: Roll error (lane − truth), °, at the report times.
        lateral_error_m: Horizontal cross-track position error, m, at the report times.
        vertical_error_m: Up position error, m, at the report times.
        final_roll_error_deg: Roll error at the last common sample, °.
        final_lateral_error_m: Cross-track position error there, m.
        final_vertical_error_m: Up position error there, m.
        final_correction: The last K the lane published (1 for an uncorrected lane).
        residual_sf_error_ppm: K_final·(1 + Δ1_true) − 1 (− bias_final/ω̄ for a lane that
            removes a bias): the SF error left over the flight, ppm, with Δ1_true the
            whole flight's effective one (see `rate_error_ppm` for the last interval).
        drift_removed_pct: ``100·(1 − max_roll_error_after_first_deg / the raw lane's)``,
            %: the share of the raw lane's largest roll drift that this lane's largest
            roll error after its first correction removes (not from the last sample).
        intervals: Per correction interval (:class:`Interval`): index, end, K, Δ1
            estimate, accepted, and why not (from `/diagnostics`, where recorded).
        rejected_intervals: How many intervals were rejected (K held).
        final_bias_dph: The last roll-gyro bias the lane published (`sf/bias`), °/h.
        rate_error_ppm: Effective roll-rate error over the last complete interval:
            Σ(K·ω_x − bias)·dt over ∫ω_true dt − 1, with the K and bias the lane applied
            there, from `/imu/data` and `/truth/imu`, ppm.
        max_roll_error_after_first_deg: Largest |roll error| after the lane's first
            accepted correction (every sample of an uncorrected lane:
            :func:`rollsf_ros.lane_metrics.after_first_correction`), °.
        estimate: For a lane that estimates SF and bias (Kalman): its last accepted
            interval's figures (:class:`Estimate`); None, ``{}`` in report.json, for
            another lane.
        budget: The analytic error budget of the lane for the same figures, with the
            truth's Δ1 only (:class:`LaneBudget`, from
            :func:`rollsf_ros.report.budget.lane_budget`); None, ``{}`` in report.json,
            without the truth.
        bridges: For an aided lane, each span of rejected intervals it carried on its
            corrected SINS (:class:`Bridge`, from
            :func:`rollsf_ros.report.budget.bridged_spans`).
        span_s: Flight time of the lane's first and last output (`sins/odom`), s.
        incomplete: Where the lane (or a stream its figures need) stops short of the
            flight: ``reason`` and ``span`` (flight time s); the figures judged at the
            flight's end are then left out (NaN, null in report.json).
    """

    name: str
    roll_error_deg: dict[str, float] = field(default_factory=dict)
    lateral_error_m: dict[str, float] = field(default_factory=dict)
    vertical_error_m: dict[str, float] = field(default_factory=dict)
    final_roll_error_deg: float = math.nan
    final_lateral_error_m: float = math.nan
    final_vertical_error_m: float = math.nan
    final_correction: float = 1.0
    residual_sf_error_ppm: float = math.nan
    drift_removed_pct: float = math.nan
    intervals: list[Interval] = field(default_factory=list)
    rejected_intervals: int = 0
    final_bias_dph: float = 0.0
    rate_error_ppm: float = math.nan
    max_roll_error_after_first_deg: float = math.nan
    estimate: Estimate | None = field(default=None, metadata={EMPTY_IF_NONE: True})
    budget: LaneBudget | None = field(default=None, metadata={EMPTY_IF_NONE: True})
    bridges: list[Bridge] = field(default_factory=list)
    span_s: list[float] | None = None
    incomplete: dict[str, Any] | None = None


@dataclass
class Report:
    """Everything the comparison table, report.json and the plots show.

    Attributes:
        bag: The bag reported on.
        duration_s: Flight duration, s.
        mean_spin_rate_dps: Mean roll rate (true where the bag has the truth, else as the
            roll gyro measured it), °/s.
        true_sf_error_ppm: Effective true roll-gyro SF error (NaN without truth), ppm.
        lanes: Per lane.
        message_counts: Per topic: recorded, and published (None for a bag alone).
        rejections: Every WARN/ERROR status on `/diagnostics`: node and message.
        ground_calibration: The gimbal board's pre-launch SF calibration of its platform
            gyro, as it said it on `/diagnostics` (ppm; empty: none said).
        lost_messages: Published − recorded over all topics (None for a bag alone).
        truth: Whether the bag has the truth topics.
        t0_s: Stamp of the flight start (the first gimbal reading, or the first truth), s.
        partial: True when the bag was damaged and only its readable part was used.
        sins_minus_gs: SINS − GS roll difference: for `imu` (the raw roll gyro, open loop)
            and each lane, the final value and the values at the report times, °; for
            `imu` also the SF error it implies over the whole flight, ppm, the IMU
            intervals left out (``excluded_samples``: the GS reference not known there)
            and the lost IMU samples bridged (``bridged_samples``), as the lanes bridge
            them (see :func:`rollsf_ros.report.metrics.sins_minus_gs`).
        gaps: Per sensor stream: stamp steps above 1.5 sample periods (count, missing
            samples, the first few with their flight time).
        saturation: Platform MEMS gyro samples at or above its range.
        flight_s: The flight's span, flight time s: what `/imu/data` covers, joined with
            `/clock`'s span.
        true_sf_span_s: The span over which `/imu/data` and `/truth/imu` were compared for
            the true SF error, flight time s.
        streams: Per stamped stream: count, span, median rate, stamp-step jitter, offset on
            `/imu/data`'s grid, gaps, and ``incomplete`` where it stops short of the
            flight (see :func:`rollsf_ros.report.streams.stream_timing`).
        left_out: Lanes left out of the report because they produced nothing: lane → why.
        skipped: Per topic, messages left out and not used, by fault: ``log_time``,
            ``nanosec``, ``negative_sec`` (``--allow-partial``) and ``nonfinite`` IMU
            samples (see :mod:`rollsf_ros.bag.screen`).
        cannot_judge: What the data cannot support, one statement each (no gimbal
            reference, a spin outside the method's envelope or too slow): the figures it
            would need are left out (:func:`rollsf_ros.report.build.sf_judgement`).
    """

    bag: str
    duration_s: float
    mean_spin_rate_dps: float
    true_sf_error_ppm: float
    lanes: dict[str, LaneReport]
    message_counts: dict[str, dict[str, int | None]]
    rejections: list[dict[str, Any]]
    lost_messages: int | None
    truth: bool = False
    t0_s: float = math.nan
    partial: bool = False
    sins_minus_gs: dict[str, dict[str, Any]] = field(default_factory=dict)
    gaps: dict[str, dict[str, Any]] = field(default_factory=dict)
    saturation: dict[str, Any] = field(default_factory=dict)
    ground_calibration: dict[str, Any] = field(default_factory=dict)
    flight_s: list[float] | None = None
    true_sf_span_s: list[float] | None = None
    streams: dict[str, dict[str, Any]] = field(default_factory=dict)
    left_out: dict[str, str] = field(default_factory=dict)
    skipped: dict[str, dict[str, int]] = field(default_factory=dict)
    cannot_judge: list[str] = field(default_factory=list)
    roll_error_series: dict[str, tuple[Any, Any]] = field(default_factory=dict, repr=False)
    """Per lane (flight time s, roll error °), for the plots (decimated,
    :func:`~rollsf_ros.report.plots.plot_series`); not in report.json."""
    sins_minus_gs_series: dict[str, tuple[Any, Any]] = field(default_factory=dict, repr=False)
    """Per `imu`/lane (flight time s, SINS − GS roll °), for the plots (decimated); not in
    report.json."""
    residual_rate_series: tuple[Any, Any] | None = field(default=None, repr=False)
    """(flight time s, platform MEMS rate ω_n °/s) from `/gimbal/imu`, for the plots
    (decimated)."""

    @property
    def exit_code(self) -> int:
        """0, or ``LANE_LEFT_OUT_EXIT`` when a lane produced nothing and was left out."""
        return LANE_LEFT_OUT_EXIT if self.left_out else 0

    def to_json(self) -> str:
        """The report as JSON (NaN written as null; the plots' series left out)."""
        return json.dumps(plain(self), indent=2, sort_keys=False)

    def write_json(self, path: Path) -> None:
        """Write :meth:`to_json` and a newline to a file, encoded as it goes.

        The same bytes, without the text whole in memory (the encoder's pieces of a one-hour
        flight's report, its 36 000 intervals, would be millions of strings), and each list
        of records made plain as the encoder reaches each one, not the whole tree first.
        """
        with path.open('w', encoding='utf-8') as out:
            json.dump(plain(self, lazy=True), out, indent=2, sort_keys=False)
            out.write('\n')


PLOT_SERIES = ('roll_error_series', 'sins_minus_gs_series', 'residual_rate_series')
"""The fields of a :class:`Report` for the plots only, not in report.json."""


def plain(value: Any, *, lazy: bool = False) -> Any:
    """A record as report.json writes it: dicts and lists, NaN and ±inf as None.

    A record's fields in their order, but the plots' series (``PLOT_SERIES``); a field
    marked ``OMITTED_IF_NONE`` left out when None, one marked ``EMPTY_IF_NONE`` written
    ``{}``. With ``lazy``, a list is a :class:`_PlainList` (for :func:`json.dump` only).
    """
    if is_dataclass(value) and not isinstance(value, type):
        out: dict[str, Any] = {}
        for f in fields(value):
            v = getattr(value, f.name)
            if f.name in PLOT_SERIES or (v is None and f.metadata.get(OMITTED_IF_NONE)):
                continue
            out[f.name] = ({} if v is None and f.metadata.get(EMPTY_IF_NONE)
                           else plain(v, lazy=lazy))
        return out
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):  # a dict, or a held status' key-values
        return {k: plain(v, lazy=lazy) for k, v in value.items()}
    if isinstance(value, list):
        return _PlainList(value) if lazy else [plain(v) for v in value]
    return value  # a tuple as it is, as dataclasses.asdict kept it


class _PlainList(list[Any]):
    """A list whose items are made plain as they are iterated, one at a time.

    As :func:`json.dump` encodes them: its encoder (with ``indent``, the pure-Python one)
    iterates a list.
    """

    def __iter__(self) -> Iterator[Any]:
        return (plain(v, lazy=True) for v in super().__iter__())
