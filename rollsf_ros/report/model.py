"""The report's data model: the figures of a flight and of each lane, and report.json."""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

from rollsf_ros.params import SF_CORRECTOR

__all__ = [
    'GIMBAL_GYRO_RANGE_DPS',
    'LANE_LEFT_OUT_EXIT',
    'LISTED',
    'MAX_GAP_S',
    'REPORT_TIMES_S',
    'SPIN_ENVELOPE_DPS',
    'LaneReport',
    'Report',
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
        intervals: Per correction interval: index, end (flight time, s), K, Δ1 estimate
            (ppm), accepted, and why not (from `/diagnostics`, where recorded).
        rejected_intervals: How many intervals were rejected (K held).
        final_bias_dph: The last roll-gyro bias the lane published (`sf/bias`), °/h.
        rate_error_ppm: Effective roll-rate error over the last complete interval:
            Σ(K·ω_x − bias)·dt over ∫ω_true dt − 1, with the K and bias the lane applied
            there, from `/imu/data` and `/truth/imu`, ppm.
        max_roll_error_after_first_deg: Largest |roll error| after the lane's first
            accepted correction (the whole flight for the raw lane), °.
        estimate: For a lane that estimates SF and bias (Kalman): its last accepted
            interval's figures (1σ from the filter) and whether SF and bias were
            separately observable; `statement` says it in words.
        budget: The analytic error budget of the lane for the same figures (with the
            truth's Δ1 only): `printed` (the paper's inputs and arithmetic) and
            `corrected` (unrounded datasheet values, the formulas done right), each with
            roll_error_deg/lateral_error_m/vertical_error_m at the report times,
            final_roll_error_deg/final_lateral_error_m/final_vertical_error_m,
            rate_error_ppm (residual SF error) and drift_removed_pct; magnitudes (worst
            case); `basis` says what was used and `inputs` the flight's measured inputs
            (see :func:`lane_budget`).
        bridges: For an aided lane, each span of rejected intervals it carried on its
            corrected SINS: span (flight time s), angle swept, the budget 1σ of the SF and
            bias left times angle and time, and what happened (the roll error growth from
            the truth, and as the filter saw it after the GS re-anchor); see
            :func:`rollsf_ros.report.budget.bridged_spans`.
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
    intervals: list[dict[str, Any]] = field(default_factory=list)
    rejected_intervals: int = 0
    final_bias_dph: float = 0.0
    rate_error_ppm: float = math.nan
    max_roll_error_after_first_deg: float = math.nan
    estimate: dict[str, Any] = field(default_factory=dict)
    budget: dict[str, Any] = field(default_factory=dict)
    bridges: list[dict[str, Any]] = field(default_factory=list)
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
    """Per lane (flight time s, roll error °), for the plots; not in report.json."""
    sins_minus_gs_series: dict[str, tuple[Any, Any]] = field(default_factory=dict, repr=False)
    """Per `imu`/lane (flight time s, SINS − GS roll °), for the plots; not in report.json."""
    residual_rate_series: tuple[Any, Any] | None = field(default=None, repr=False)
    """(flight time s, platform MEMS rate ω_n °/s) from `/gimbal/imu`, for the plots."""

    @property
    def exit_code(self) -> int:
        """0, or ``LANE_LEFT_OUT_EXIT`` when a lane produced nothing and was left out."""
        return LANE_LEFT_OUT_EXIT if self.left_out else 0

    def to_json(self) -> str:
        """The report as JSON (NaN written as null)."""
        doc = asdict(self)
        del doc['roll_error_series'], doc['sins_minus_gs_series'], doc['residual_rate_series']
        return json.dumps(_finite(doc), indent=2, sort_keys=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value
