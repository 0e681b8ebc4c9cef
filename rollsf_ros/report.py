"""The report of a flight, computed from its bag alone: table, report.json and plots.

`rollsf run`, `rollsf replay` and `rollsf report` all call :func:`build_report` on a bag, so
a report says only what the recorded messages show. Lanes are found by their topics
(`/<lane>/sins/odom`, `/<lane>/sf/correction`).

- With the truth topics (a simulated flight) the lanes are compared with the truth: roll,
  cross-track and vertical error, and the residual SF error against the true roll-gyro SF
  error, which is measured from `/imu/data` against `/truth/imu` (the effective one: SF
  plus bias over the mean spin), not taken from a config.
- Without them (a real flight) the report gives what can be known from the sensors: K and
  Δ1 per correction interval (`/<lane>/sf/*`, with the verdict of each interval from
  `/diagnostics`), the SINS − GS roll difference over time (the raw roll gyro integrated
  from `/imu/data` against the GS roll reference ∫ω_n dt − encoder, METHOD.md Fig. 2; and
  each lane's roll against the same reference), stamp gaps, platform MEMS saturation and
  every warning on `/diagnostics`. A simulated flight gets these too.

Roll angles are compared as the unwrapped Float64 rolls the nodes publish
(`/truth/roll`, `/<lane>/sins/roll`, index-aligned with the odometry of the same node): a
quaternion sampled at 10 Hz cannot be unwrapped at a 10 Hz spin.
"""

from __future__ import annotations

import ast
import json
import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag import BagDamagedError, BagError, read_bag
from rollsf_ros.models.budget import (
    PAPER_ENCODER_ERROR_DEG,
    PAPER_GRAVITY,
    PAPER_GS_BIAS_DPS,
    PAPER_GS_SF_ERROR_AS_PRINTED,
    BudgetInputs,
    corrected_sins_roll_error,
    correction_error,
    correction_error_worst_case,
    gs_bias,
    gs_rate_floor,
    gs_roll_error,
    lateral_position_error_as_printed,
    position_error_from_roll,
)
from rollsf_ros.models.estimators import GAP_FACTOR, gs_roll
from rollsf_ros.models.rotation import quat_to_rpy
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM
from rollsf_ros.params import SF_CORRECTOR
from rollsf_ros.topics import ESTIMATOR_INPUTS, check_stamps, check_types

if TYPE_CHECKING:
    from pathlib import Path

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData

REPORT_TIMES_S = (10.0, 60.0, 120.0)
"""Times at which errors are tabulated, where the flight reaches them."""

GIMBAL_GYRO_RANGE_DPS = float(
    next(s.default for s in SF_CORRECTOR if s.name == 'gimbal_gyro_range_dps')  # type: ignore[arg-type]
)
"""Platform MEMS range (GYPRO4300, ±300 °/s): |rate| at or above it counts as saturated."""

LISTED = 10
"""Gaps and saturation spans listed one by one in report.json (the rest are counted)."""


@dataclass
class LaneReport:
    """One lane, against the truth where the bag has it.

    Attributes:
        name: Lane name (its namespace).
        roll_error_deg: Roll error (lane − truth), °, at the report times.
        lateral_error_m: Horizontal cross-track position error, m, at the report times.
        vertical_error_m: Up position error, m, at the report times.
        final_roll_error_deg: Roll error at the last common sample, °.
        final_correction: The last K the lane published (1 for an uncorrected lane).
        residual_sf_error_ppm: K_final·(1 + Δ1_true) − 1 (− bias_final/ω̄ for a lane that
            removes a bias): the SF error left over the flight, ppm, with Δ1_true the
            whole flight's effective one (see `rate_error_ppm` for the last interval).
        drift_removed_pct: Share of the raw lane's final roll drift this lane removes, %.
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
            final_roll_error_deg, rate_error_ppm (residual SF error) and
            drift_removed_pct; magnitudes (worst case); `basis` says what was used and
            `inputs` the flight's measured inputs (see :func:`lane_budget`).
    """

    name: str
    roll_error_deg: dict[str, float] = field(default_factory=dict)
    lateral_error_m: dict[str, float] = field(default_factory=dict)
    vertical_error_m: dict[str, float] = field(default_factory=dict)
    final_roll_error_deg: float = math.nan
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
        lost_messages: Published − recorded over all topics (None for a bag alone).
        truth: Whether the bag has the truth topics.
        t0_s: Stamp of the flight start (the first gimbal reading, or the first truth), s.
        partial: True when the bag was damaged and only its readable part was used.
        sins_minus_gs: SINS − GS roll difference: for `imu` (the raw roll gyro, open loop)
            and each lane, the final value and the values at the report times, °; for
            `imu` also the SF error it implies over the whole flight, ppm.
        gaps: Per sensor stream: stamp steps above 1.5 sample periods (count, missing
            samples, the first few with their flight time).
        saturation: Platform MEMS gyro samples at or above its range.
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
    roll_error_series: dict[str, tuple[Any, Any]] = field(default_factory=dict, repr=False)
    """Per lane (flight time s, roll error °), for the plots; not in report.json."""
    sins_minus_gs_series: dict[str, tuple[Any, Any]] = field(default_factory=dict, repr=False)
    """Per `imu`/lane (flight time s, SINS − GS roll °), for the plots; not in report.json."""
    residual_rate_series: tuple[Any, Any] | None = field(default=None, repr=False)
    """(flight time s, platform MEMS rate ω_n °/s) from `/gimbal/imu`, for the plots."""

    def to_json(self) -> str:
        """The report as JSON (NaN written as null)."""
        doc = asdict(self)
        del doc['roll_error_series'], doc['sins_minus_gs_series'], doc['residual_rate_series']
        return json.dumps(_finite(doc), indent=2, sort_keys=False)


# ------------------------------------------------------------------------------- report


def build_report(
    bag: Path,
    *,
    published: dict[str, int] | None = None,
    allow_partial: bool = False,
    gimbal_gyro_range_dps: float = GIMBAL_GYRO_RANGE_DPS,
) -> Report:
    """Compute the report of a bag.

    Args:
        bag: The bag folder.
        published: Messages published per topic during the run (None for a bag alone).
        allow_partial: Report on the readable part of a damaged bag instead of raising.
        gimbal_gyro_range_dps: Platform MEMS range for the saturation count, °/s.

    Returns:
        The report.

    Raises:
        BagError: The bag cannot be read, has a graph topic with another type, sensor
            stamps that go backwards, or nothing to report on.
    """
    partial = False
    try:
        data = read_bag(bag)
    except BagDamagedError:
        if not allow_partial:
            raise
        data = read_bag(bag, allow_partial=True)
        partial = True
    check_types({t: td.msgtype for t, td in data.items()}, bag)
    check_stamps(data, bag)
    lanes = _lanes(data)
    if not lanes and not any(t in data for t in ESTIMATOR_INPUTS):
        msg = (
            f'{bag}: nothing to report: no lane (/<lane>/sins/odom) and none of '
            f'{", ".join(ESTIMATOR_INPUTS)}'
        )
        raise BagError(msg)

    truth = data.get('/truth/odom')
    has_truth = truth is not None and len(truth) > 0
    t0, duration = _flight_span(data)
    true_sf = _true_sf_error(data)
    roll_truth = _roll(data, '/truth/odom', '/truth/roll') if has_truth else None
    reports: dict[str, LaneReport] = {}
    series: dict[str, tuple[Any, Any]] = {}
    final_raw = math.nan
    for name in lanes:
        lane = LaneReport(name=name)
        _intervals(lane, data, t0)
        odom = data[f'/{name}/sins/odom']
        if has_truth and roll_truth is not None and len(odom):
            assert truth is not None
            roll_lane = _roll(data, f'/{name}/sins/odom', f'/{name}/sins/roll')
            ia, ib = _matched(odom['stamp_ns'], truth['stamp_ns'])
            t = odom['stamp'][ia]
            roll_err = (roll_lane[ia] - roll_truth[ib]) / DEG
            dpos = odom['position'][ia] - truth['position'][ib]
            # Cross-track: horizontal error perpendicular to the true horizontal track.
            heading = _track_direction(truth['position'][ib])
            lateral = -dpos[:, 0] * heading[:, 1] + dpos[:, 1] * heading[:, 0]
            series[name] = (t - t0, roll_err)
            lane.roll_error_deg = _at_times(t, roll_err, t0)
            lane.lateral_error_m = _at_times(t, lateral, t0)
            lane.vertical_error_m = _at_times(t, dpos[:, 2], t0)
            lane.final_roll_error_deg = float(roll_err[-1]) if len(roll_err) else math.nan
            first = next(
                (
                    iv['t_end_s']
                    for iv in lane.intervals
                    if iv['accepted'] and iv['t_end_s'] is not None
                ),
                None,
            )
            after = t - t0 > first + 1e-9 if first is not None else np.full(len(t), name == 'raw')
            if after.any():
                lane.max_roll_error_after_first_deg = float(np.nanmax(np.abs(roll_err[after])))
            if name == 'raw':
                final_raw = lane.final_roll_error_deg
        if math.isfinite(true_sf):
            lane.residual_sf_error_ppm = (lane.final_correction * (1.0 + true_sf) - 1.0) / PPM
            spin = _mean_spin(data, duration)
            if lane.final_bias_dph and math.isfinite(spin) and spin != 0.0:
                # the bias the lane subtracts, as a scale error at the flight's mean spin
                lane.residual_sf_error_ppm -= lane.final_bias_dph * DEG_PER_HOUR / spin / PPM
        reports[name] = lane
    spin = _mean_spin(data, duration)
    residual_rate = _window_mean(data.get('/gimbal/imu'), -math.inf, math.inf, absolute=True)
    swept = _swept_angle(data, t0)
    for lane in reports.values():
        lane.rate_error_ppm = _rate_error(data, lanes_window(reports, lane, t0))
        _interval_budget(lane, data, t0)
        if math.isfinite(final_raw) and final_raw != 0.0:
            lane.drift_removed_pct = 100.0 * (
                1.0 - abs(lane.final_roll_error_deg) / abs(final_raw)
            )
        if math.isfinite(true_sf) and math.isfinite(spin) and spin != 0.0:
            ivs = [
                iv
                for iv in lane.intervals
                if iv.get('t_start_s') is not None and iv.get('t_end_s') is not None
            ]
            first = next((iv['t_end_s'] for iv in ivs if iv['accepted']), math.inf)
            period = (
                float(np.median([iv['t_end_s'] - iv['t_start_s'] for iv in ivs]))
                if ivs
                else math.nan
            )
            # ω_n of the intervals whose K the lane applied (a rejected interval sets none)
            used = [iv['residual_rate_dps'] for iv in ivs
                    if iv['accepted'] and math.isfinite(iv['residual_rate_dps'])]
            lane.budget = lane_budget(
                _lane_kind(lane, data),
                sf_error=true_sf,
                spin_rate=spin,
                residual_rate=float(np.mean(used)) * DEG if used else residual_rate,
                period=period,
                first_correction=first,
                duration=duration,
                swept=swept,
            )
    counts = {
        topic: {'recorded': len(td), 'published': (published or {}).get(topic)}
        for topic, td in sorted(data.items())
    }
    lost = None
    if published is not None:
        lost = sum(max(0, n - (len(data[t]) if t in data else 0)) for t, n in published.items())
    difference, difference_series = _sins_minus_gs(data, lanes, t0, gimbal_gyro_range_dps * DEG)
    return Report(
        bag=str(bag),
        duration_s=duration,
        mean_spin_rate_dps=_mean_spin(data, duration) / DEG,
        true_sf_error_ppm=true_sf / PPM if math.isfinite(true_sf) else math.nan,
        lanes=reports,
        message_counts=counts,
        rejections=_rejections(data),
        lost_messages=lost,
        truth=has_truth,
        t0_s=t0,
        partial=partial,
        sins_minus_gs=difference,
        gaps=_gaps(data, t0),
        saturation=_saturation(data, t0, gimbal_gyro_range_dps * DEG),
        roll_error_series=series,
        sins_minus_gs_series=difference_series,
        residual_rate_series=_residual_rate_series(data, t0),
    )


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def _lanes(topics: dict[str, TopicData] | set[str]) -> list[str]:
    names = sorted(
        t.split('/')[1] for t in topics if t.endswith('/sins/odom') and t.count('/') == 3
    )
    return sorted(names, key=lambda n: (n != 'raw', n))


def _matched(
    a: NDArray[np.int64], b: NDArray[np.int64]
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Indices of the stamps common to a and b."""
    _, ia, ib = np.intersect1d(a, b, assume_unique=False, return_indices=True)
    return ia, ib


def _at_times(t: NDArray[np.float64], values: NDArray[np.float64], t0: float) -> dict[str, float]:
    out: dict[str, float] = {}
    if len(t) < 2:
        return out
    step = float(np.median(np.diff(t)))
    for when in REPORT_TIMES_S:
        i = int(np.searchsorted(t, t0 + when - 1e-9))
        if i < len(t) and abs(t[i] - (t0 + when)) < 0.5 * max(step, 1e-9):
            out[f'{when:g}'] = float(values[i])
    return out


def _roll(data: dict[str, TopicData], odom_topic: str, roll_topic: str) -> NDArray[np.float64]:
    """Unwrapped roll at each odometry message: the node's Float64 roll where recorded."""
    odom = data[odom_topic]
    roll = data.get(roll_topic)
    n = len(odom)
    if roll is not None and len(roll) and abs(len(roll) - n) <= 1:
        # Published right after each odometry message: index-aligned; an interrupted run
        # may have recorded one of a pair only.
        out = np.full(n, np.nan)
        m = min(n, len(roll))
        out[:m] = roll['data'][:m]
        return out
    return np.unwrap(quat_to_rpy(odom['orientation'])[0])


def _flight_span(data: dict[str, TopicData]) -> tuple[float, float]:
    """Flight start stamp t0 and duration, s: from the truth, else the gimbal, else the IMU."""
    for topic in ('/truth/odom', '/gimbal/joint_states', '/gimbal/imu', '/imu/data'):
        td = data.get(topic)
        if td is not None and len(td):
            t = td['stamp']
            return float(t[0]), float(t[-1] - t[0])
    return math.nan, math.nan


def _mean_spin(data: dict[str, TopicData], duration: float) -> float:
    """Mean roll rate, rad/s: the true one where recorded, else the roll gyro's."""
    for topic in ('/truth/imu', '/imu/data'):
        td = data.get(topic)
        if td is not None and len(td) >= 2:
            t, w = td['stamp'], td['angular_velocity'][:, 0]
            if topic == '/truth/imu':  # instantaneous rates: trapezoid
                return float(np.trapezoid(w, t) / (t[-1] - t[0]))
            return float(np.sum(w[1:] * np.diff(t)) / (t[-1] - t[0]))  # interval averages
    return math.nan


def _track_direction(pos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit horizontal direction of travel at each sample (east, north)."""
    d = np.gradient(pos[:, :2], axis=0) if len(pos) > 1 else np.array([[1.0, 0.0]])
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    out = np.where(norm > 0, d / np.where(norm > 0, norm, 1.0), np.array([[1.0, 0.0]]))
    return np.asarray(out, dtype=np.float64)


def _true_sf_error(data: dict[str, TopicData]) -> float:
    """Effective roll-gyro SF error: ∫measured ω_x / ∫true ω_x − 1 over the flight."""
    meas, true = data.get('/imu/data'), data.get('/truth/imu')
    if meas is None or true is None or len(meas) < 2 or len(true) < 2:
        return math.nan
    dt = np.diff(meas['stamp'])
    t_true = true['stamp']
    w_true = true['angular_velocity'][:, 0]
    swept_true = float(np.trapezoid(w_true, t_true))
    w_meas = meas['angular_velocity'][:, 0]
    swept_meas = float(np.sum(w_meas[1:] * dt) + w_meas[0] * (meas['stamp'][0] - t_true[0]))
    return swept_meas / swept_true - 1.0 if swept_true != 0 else math.nan


def _status_values(status: dict[str, Any]) -> dict[str, Any]:
    """A DiagnosticStatus's key/values, parsed back from the repr() the nodes write."""
    out: dict[str, Any] = {}
    for kv in status.get('values', []):
        text = str(kv.get('value', ''))
        try:
            out[str(kv.get('key'))] = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            out[str(kv.get('key'))] = text
    return out


def _level(status: dict[str, Any]) -> int:
    level = status.get('level', 0)
    return int(level[0]) if isinstance(level, bytes | bytearray) else int(level)


def _intervals(lane: LaneReport, data: dict[str, TopicData], t0: float) -> None:
    """K and Δ1 per interval from the lane's topics, with each interval's verdict."""
    k_topic = data.get(f'/{lane.name}/sf/correction')
    if k_topic is None or not len(k_topic):
        return
    ks = k_topic['data']
    e_topic = data.get(f'/{lane.name}/sf/error')
    errs = e_topic['data'] if e_topic is not None else np.full(len(ks), math.nan)
    verdicts: dict[int, dict[str, Any]] = {}
    diag = data.get('/diagnostics')
    corrector = f'/{lane.name}/sf_corrector'
    for msg in diag.messages if diag is not None else ():
        for status in msg.get('status', []):
            if status.get('name') != corrector:
                continue
            values = _status_values(status)
            if isinstance(values.get('interval'), int):
                verdicts[values['interval']] = {'level': _level(status), **values}
    lane.final_correction = float(ks[-1])
    for i, k in enumerate(ks):
        # The n-th K is the n-th interval's (a rejected interval is published with K held).
        verdict = verdicts.get(i + 1, {})
        t_end = verdict.get('t_end')
        entry: dict[str, Any] = {
            'index': i + 1,
            # The corrector reports interval times from its t0 (the first gimbal sample).
            't_end_s': float(t_end) if isinstance(t_end, float) else None,
            'correction': float(k),
            'sf_error_ppm': float(errs[i]) / PPM if i < len(errs) else math.nan,
            'accepted': verdict['level'] == 0 if verdict else None,
            'reason': verdict.get('reason') or '',
        }
        lane.intervals.append(entry)
    lane.rejected_intervals = sum(iv['accepted'] is False for iv in lane.intervals)
    b_topic = data.get(f'/{lane.name}/sf/bias')
    if b_topic is not None and len(b_topic):
        for iv, b in zip(lane.intervals, b_topic['data'], strict=False):
            iv['bias_dph'] = float(b) / DEG_PER_HOUR
        lane.final_bias_dph = float(b_topic['data'][-1]) / DEG_PER_HOUR
    for iv in lane.intervals:
        verdict = verdicts.get(iv['index'], {})
        iv['t_start_s'] = (
            float(verdict['t_start']) - t0 if isinstance(verdict.get('t_start'), float) else None
        )
        if 'accepted' in verdict:
            iv['accepted'] = bool(verdict['accepted'])
        if 'separable' in verdict:
            iv['filter'] = {k: verdict.get(k) for k in FILTER_FIELDS}
    last = next((iv for iv in reversed(lane.intervals) if iv['accepted'] and 'filter' in iv), None)
    if last is not None:
        lane.estimate = _estimate(last['filter'])


FILTER_FIELDS = (
    'sf_sigma',
    'bias_estimate',
    'bias_sigma',
    'mean_rate',
    'effective_sf_error',
    'effective_sf_sigma',
    'sf_bias_correlation',
    'separable',
    'roll_correction',
    'roll_sigma',
    'skipped',
    'nis',
)
"""Kalman-interval fields read back from the corrector's /diagnostics key-values."""


def _estimate(f: dict[str, Any]) -> dict[str, Any]:
    """The filter's figures of an interval in report units, and what may be said of them."""

    def num(key: str, scale: float) -> float:
        v = f.get(key)
        return float(v) / scale if isinstance(v, int | float) else math.nan

    out: dict[str, Any] = {
        'sf_error_ppm_sigma': num('sf_sigma', PPM),
        'bias_dph': num('bias_estimate', DEG_PER_HOUR),
        'bias_dph_sigma': num('bias_sigma', DEG_PER_HOUR),
        'effective_sf_error_ppm': num('effective_sf_error', PPM),
        'effective_sf_error_ppm_sigma': num('effective_sf_sigma', PPM),
        'mean_rate_dps': num('mean_rate', DEG),
        'sf_bias_correlation': num('sf_bias_correlation', 1.0),
        'separable': bool(f.get('separable')),
        'roll_sigma_deg': num('roll_sigma', DEG),
        'nis': num('nis', 1.0),
    }
    if out['separable']:
        out['statement'] = (
            f'SF and bias separately observable (corr {out["sf_bias_correlation"]:.2f}): '
            f'bias {_fmt(out["bias_dph"])} ± {_fmt(out["bias_dph_sigma"])} °/h (1σ, '
            'including the GS bias it cannot be told from)'
        )
    else:
        out['statement'] = (
            f'SF and bias not separately observable (corr {out["sf_bias_correlation"]:.3f}; '
            'constant spin: only their sum is): effective SF error '
            f'{_fmt(out["effective_sf_error_ppm"])} ± {_fmt(out["effective_sf_error_ppm_sigma"])}'
            f' ppm (1σ) at {_fmt(out["mean_rate_dps"])} °/s'
        )
    return out


def lanes_window(
    reports: dict[str, LaneReport], lane: LaneReport, t0: float
) -> tuple[float, float, float, float] | None:
    """The last complete interval (flight time start, end) and the K, bias applied there.

    The lane's own intervals; for a lane without any (raw) those of another lane, with
    K = 1, bias = 0. None when no interval is known.
    """
    ivs = lane.intervals or next((r.intervals for r in reports.values() if r.intervals), [])
    if not ivs or ivs[-1].get('t_start_s') is None or ivs[-1].get('t_end_s') is None:
        return None
    k, bias = 1.0, 0.0
    if lane.intervals and len(ivs) >= 2:
        k = float(ivs[-2]['correction'])
        bias = float(ivs[-2].get('bias_dph', 0.0)) * DEG_PER_HOUR
    return t0 + float(ivs[-1]['t_start_s']), t0 + float(ivs[-1]['t_end_s']), k, bias


def _rate_error(
    data: dict[str, TopicData], window: tuple[float, float, float, float] | None
) -> float:
    """Effective roll-rate error over a window, ppm: Σ(K·ω_x − bias)·dt / ∫ω_true dt − 1.

    One function for the lane's last interval (the K and bias it applied there,
    :func:`lanes_window`) and for each interval's own estimate on its own interval
    (`simulated_dk_ppm`, the δK eq. 7 bounds). NaN without the truth.

    Args:
        data: The bag's topics (`/imu/data`, `/truth/imu`).
        window: Stamps (start, end] in s, and the K and bias (rad/s) applied there.

    Returns:
        The rate error, ppm (NaN where it cannot be computed).
    """
    meas, true = data.get('/imu/data'), data.get('/truth/imu')
    if window is None or meas is None or true is None or len(meas) < 2 or len(true) < 2:
        return math.nan
    start, end, k, bias = window
    tm = meas['stamp']
    inside = (tm > start + 1e-9) & (tm <= end + 1e-9)
    if inside.sum() < 2:
        return math.nan
    dt = float(np.median(np.diff(tm)))
    applied = float(np.sum(k * meas['angular_velocity'][inside, 0] - bias) * dt)
    tt = true['stamp']
    span = (tt >= start - 1e-9) & (tt <= end + 1e-9)  # instantaneous rates: trapezoid
    swept = float(np.trapezoid(true['angular_velocity'][span, 0], tt[span]))
    return (applied / swept - 1.0) / PPM if swept != 0.0 else math.nan


def _window_mean(
    td: TopicData | None, start: float, end: float, *, absolute: bool = False
) -> float:
    """Mean of angular_velocity.x (|·| if absolute) over the samples stamped in (start, end]."""
    if td is None or not len(td):
        return math.nan
    t = td['stamp']
    inside = (t > start + 1e-9) & (t <= end + 1e-9)
    w = td['angular_velocity'][inside, 0]
    w = w[np.isfinite(w)]
    if not w.size:
        return math.nan
    return float(np.mean(np.abs(w) if absolute else w))


INTERVAL_BUDGET_FIELDS = (
    'spin_rate_dps',
    'residual_rate_dps',
    'eq7_printed_ppm',
    'eq7_corrected_ppm',
    'simulated_dk_ppm',
)
"""Per-interval eq. (7) figures added by :func:`_interval_budget`."""


def _interval_budget(lane: LaneReport, data: dict[str, TopicData], t0: float) -> None:
    """Eq. (7) beside the simulation, per interval of a corrected lane.

    ω_x is the roll gyro's mean over the interval, ω_n the platform MEMS's mean |ω_n|
    (`/gimbal/imu`), Δt the interval's length. As printed: the paper's rounded Δ0GS and
    Δenc and its 280·10⁻³ MEMS SF error; corrected: eq. (7) worst case (2·Δenc), unrounded
    datasheet values. With the truth, `simulated_dk_ppm` is the interval's own estimate
    applied on its own interval (for a rejected interval, whose K was held, the estimate
    it did not publish: K = 1/(1 + Δ1 estimate)).
    """
    imu, gimu = data.get('/imu/data'), data.get('/gimbal/imu')
    datasheet = BudgetInputs()
    bias_gs = gs_bias(datasheet.gs_bias_repeatability, datasheet.gs_bias_stability)
    for iv in lane.intervals:
        for key in INTERVAL_BUDGET_FIELDS:
            iv[key] = math.nan
        if iv.get('t_start_s') is None or iv.get('t_end_s') is None:
            continue
        start, end = t0 + float(iv['t_start_s']), t0 + float(iv['t_end_s'])
        period = end - start
        omega = _window_mean(imu, start, end)
        residual = _window_mean(gimu, start, end, absolute=True)
        iv['spin_rate_dps'] = omega / DEG
        iv['residual_rate_dps'] = residual / DEG
        if period > 0.0 and math.isfinite(omega) and omega != 0.0 and math.isfinite(residual):
            iv['eq7_printed_ppm'] = (
                correction_error(
                    omega / DEG,
                    period,
                    PAPER_GS_BIAS_DPS,
                    PAPER_GS_SF_ERROR_AS_PRINTED,
                    residual / DEG,
                    PAPER_ENCODER_ERROR_DEG,
                )
                / PPM
            )
            iv['eq7_corrected_ppm'] = (
                correction_error_worst_case(
                    omega,
                    period,
                    bias_gs,
                    datasheet.gs_sf_error,
                    residual,
                    datasheet.encoder_error,
                )
                / PPM
            )
        k = float(iv['correction'])
        if iv['accepted'] is False:
            k = 1.0 / (1.0 + float(iv['sf_error_ppm']) * PPM)
        bias = float(iv.get('bias_dph', 0.0)) * DEG_PER_HOUR
        iv['simulated_dk_ppm'] = _rate_error(data, (start, end, k, bias))


def _lane_kind(lane: LaneReport, data: dict[str, TopicData]) -> str:
    """The lane's kind of budget: raw, paper (eqs. 1-3), kalman, kalman_aided (roll reset)."""
    if not lane.intervals:
        return 'raw'
    if f'/{lane.name}/sf/roll_correction' in data:
        return 'kalman_aided'
    if any('filter' in iv for iv in lane.intervals):
        return 'kalman'
    return 'paper'


POSITION_BASIS = (
    " Every position budget is the paper's Fig. 3 picture (roll axis level, gravity "
    'mis-resolved by the roll error), so it applies to level flight; on another profile it '
    'is only an order of magnitude.'
)

BUDGET_BASIS = {
    'raw': (
        'no correction: residual SF = the true effective Δ1; roll eq. (4) Δ1·ω·t (ω·t: the '
        'true angle swept). Printed: lateral Table 2 arithmetic g·Δ1·ω[°/s]·t³ (g = '
        f"{PAPER_GRAVITY}, ω the mean spin, no 1/6), vertical 0 (the paper's small-angle "
        'model, cos φ = 1); corrected: ∬g·sin, ∬g·(1 − cos) of Δ1·θ(t) (position_error_exact '
        'at a constant spin).'
    ),
    'paper': (
        'eqs. 1-3, no roll reset: roll Δ1·ω·T over the first accepted interval (end T), then '
        'δK·ω·(t − T); δK = eq. (7) with the mean |ω_n| of the accepted intervals, the '
        "flight's mean ω, Δt = the interval length. "
        f'Printed: Δ0GS = {PAPER_GS_BIAS_DPS:g} °/s, ΔSF_GS = '
        f'{PAPER_GS_SF_ERROR_AS_PRINTED:g}, Δenc = {PAPER_ENCODER_ERROR_DEG:g}° (once); '
        'corrected: worst case, hypot(10, 7) °/h, 280 ppm, 2·20′. Positions: ∬g·sin, '
        '∬g·(1 − cos) of that roll history.'
    ),
    'kalman': (
        'Kalman over every sample, no roll reset: residual SF = the GS floor Δ0GS/ω '
        f'(printed Δ0GS = {PAPER_GS_BIAS_DPS:g} °/s, corrected hypot(10, 7) °/h; encoder '
        'harmonics fitted, ω_n term not counted); roll Δ1·ω·T, then floor·ω·(t − T). '
        'Positions: ∬g·sin, ∬g·(1 − cos) of that roll history.'
    ),
    'kalman_aided': (
        'Kalman with the roll reset from the GS: residual SF = the GS floor Δ0GS/ω; roll '
        'Δ1·ω·t until the first reset T, then the GS roll error eq. (9): printed '
        f'{PAPER_GS_BIAS_DPS:g} °/s·t + {PAPER_ENCODER_ERROR_DEG:g}° (Δenc as the paper '
        'counts it), corrected hypot(10, 7) °/h·t (the filter fits the encoder harmonics, '
        'so Δenc is left out). Positions: ∬g·sin, ∬g·(1 − cos) of that roll history.'
    ),
}
"""What each kind of lane's budget is made of (report.json `budget.basis`)."""

BUDGET_GRID = 4001
"""Time steps of the numerical double integral of a lane's roll-error history."""


def lane_budget(
    kind: str,
    *,
    sf_error: float,
    spin_rate: float,
    residual_rate: float,
    period: float,
    first_correction: float,
    duration: float,
    swept: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> dict[str, Any]:
    """The analytic error budget of one lane, as printed and corrected.

    The formulas are :mod:`rollsf_ros.models.budget`'s; this gathers the flight's inputs
    (all from the bag) and the datasheet figures (``BudgetInputs`` defaults, the paper's
    rounded ``PAPER_*`` for the printed variant). Values are magnitudes: the worst case.
    Eq. (4)'s ω·t is the true angle swept (``swept``), so that a varying spin is budgeted
    right; eq. (7)'s ω (δK, the GS floor) is the flight's mean spin.

    Args:
        kind: 'raw', 'paper', 'kalman' or 'kalman_aided' (what the lane's budget is).
        sf_error: The flight's true effective roll-gyro SF error Δ1.
        spin_rate: Mean roll rate ω, rad/s.
        residual_rate: Mean |ω_n| of the platform MEMS over the lane's accepted intervals
            (over the flight for a lane without any), rad/s.
        period: Correction period Δt, s (NaN for raw).
        first_correction: End of the first accepted interval T, flight time s (inf: none).
        duration: Flight duration, s.
        swept: (flight time s, true angle swept rad) from the start; None: ω·t.

    Returns:
        {'printed': {...}, 'corrected': {...}, 'basis': str, 'inputs': {...}}.

    Raises:
        ValueError: An unknown kind.
    """
    if kind not in BUDGET_BASIS:
        msg = f'kind must be one of {", ".join(BUDGET_BASIS)}, got {kind!r}'
        raise ValueError(msg)
    datasheet = BudgetInputs()
    bias_gs = gs_bias(datasheet.gs_bias_repeatability, datasheet.gs_bias_stability)
    times = [w for w in REPORT_TIMES_S if w <= duration + 1e-3]
    t_eval = np.array([*times, duration])
    omega_dps = spin_rate / DEG
    residual_dps = residual_rate / DEG if math.isfinite(residual_rate) else 0.0
    grid = np.linspace(0.0, max([duration, *times]), BUDGET_GRID)
    knots = [*t_eval, *([first_correction] if first_correction <= grid[-1] else [])]
    grid = np.union1d(grid, knots)
    at = np.searchsorted(grid, t_eval)

    def theta(t: Any) -> Any:
        """The angle swept by flight time t, rad."""
        if swept is None:
            return abs(spin_rate) * np.asarray(t, dtype=np.float64)
        return np.interp(t, swept[0], np.abs(swept[1]))

    theta_grid = theta(grid)
    theta_first = float(theta(first_correction)) if math.isfinite(first_correction) else math.inf
    raw_final = abs(sf_error) * float(theta(duration)) / DEG
    out: dict[str, Any] = {}
    for variant in ('printed', 'corrected'):
        printed = variant == 'printed'
        if kind == 'raw':
            rate = sf_error
        elif kind == 'paper' and printed:
            rate = correction_error(
                omega_dps,
                period,
                PAPER_GS_BIAS_DPS,
                PAPER_GS_SF_ERROR_AS_PRINTED,
                residual_dps,
                PAPER_ENCODER_ERROR_DEG,
            )
        elif kind == 'paper':
            rate = correction_error_worst_case(
                spin_rate,
                period,
                bias_gs,
                datasheet.gs_sf_error,
                residual_dps * DEG,
                datasheet.encoder_error,
            )
        else:
            rate = (
                gs_rate_floor(PAPER_GS_BIAS_DPS, omega_dps)
                if printed
                else gs_rate_floor(bias_gs, spin_rate)
            )
        phi = corrected_sins_roll_error(sf_error, rate, theta_grid, theta_first)
        if kind == 'kalman_aided':
            gs = (
                gs_roll_error(PAPER_GS_BIAS_DPS * DEG, grid, PAPER_ENCODER_ERROR_DEG * DEG)
                if printed
                else gs_roll_error(bias_gs, grid, 0.0)
            )
            phi = np.where(grid < first_correction, phi, gs)
        lat_grid, vert_grid = position_error_from_roll(grid, phi)
        roll, lat, vert = phi[at] / DEG, lat_grid[at], vert_grid[at]
        if kind == 'raw' and printed:
            # Table 2's arithmetic (ω in °/s as rad/s, no 1/6) and no vertical error (the
            # small-angle model of eq. 8 has cos φ = 1).
            lat = np.abs(lateral_position_error_as_printed(sf_error, omega_dps, t_eval))
            vert = np.zeros_like(t_eval)
        keys = [f'{w:g}' for w in times]
        out[variant] = {
            'roll_error_deg': dict(zip(keys, map(float, roll[:-1]), strict=True)),
            'lateral_error_m': dict(zip(keys, map(float, lat[:-1]), strict=True)),
            'vertical_error_m': dict(zip(keys, map(float, vert[:-1]), strict=True)),
            'final_roll_error_deg': float(roll[-1]),
            'rate_error_ppm': float(rate) / PPM,
            'drift_removed_pct': (
                100.0 * (1.0 - float(roll[-1]) / raw_final) if raw_final else math.nan
            ),
        }
    out['basis'] = BUDGET_BASIS[kind] + POSITION_BASIS
    out['inputs'] = {
        'kind': kind,
        'sf_error_ppm': sf_error / PPM,
        'spin_rate_dps': omega_dps,
        'swept_deg': float(theta(duration)) / DEG,
        'residual_rate_dps': residual_dps,
        'period_s': period,
        'first_correction_s': first_correction,
        'duration_s': duration,
        'gs_bias_dph': bias_gs / DEG_PER_HOUR,
        'gs_sf_error_ppm': datasheet.gs_sf_error / PPM,
        'encoder_error_arcmin': datasheet.encoder_error / ARCMIN,
    }
    return out


def _swept_angle(
    data: dict[str, TopicData], t0: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """True roll angle swept from the start, (flight time s, rad), from `/truth/imu`."""
    true = data.get('/truth/imu')
    if true is None or len(true) < 2:
        return None
    t, w = true['stamp'], true['angular_velocity'][:, 0]
    swept = np.concatenate(([0.0], np.cumsum(0.5 * np.diff(t) * (w[1:] + w[:-1]))))
    return t - t0, swept


def _rejections(data: dict[str, TopicData]) -> list[dict[str, Any]]:
    diag = data.get('/diagnostics')
    out: list[dict[str, Any]] = []
    if diag is None:
        return out
    for msg in diag.messages:
        for status in msg.get('status', []):
            if _level(status) > 0:
                out.append({'node': status.get('name'), 'message': status.get('message')})
    return out


def _sins_minus_gs(
    data: dict[str, TopicData], lanes: list[str], t0: float, limit: float
) -> tuple[dict[str, dict[str, Any]], dict[str, tuple[Any, Any]]]:
    """SINS − GS roll over the flight: the raw roll gyro's, and each lane's.

    The GS roll is :func:`gs_roll` over the paired gimbal readings (stamps common to the
    encoder and the platform gyro). The raw SINS roll is Σ ω_x·dt of the IMU samples at the
    same stamps. The difference is accumulated sample by sample from t0, leaving out the
    samples where the GS reference is not valid or the SINS increment unknown: platform
    gyro at or above its range ``limit`` (the clipped rate misses the platform's motion),
    a non-finite reading, no IMU sample at that stamp (a gap). Its end value over the SINS
    angle of the same samples is the SF error the flight shows (eq. 2 over the flight).
    A lane's roll (its unwrapped Euler roll, equal to the integrated roll rate while pitch
    and yaw stay small) is compared at its output stamps the same way, from the raw
    difference at its first output, leaving out the output steps that hold such samples.
    """
    imu, joint, gimu = (data.get(t) for t in ESTIMATOR_INPUTS)
    if imu is None or joint is None or gimu is None or len(joint) < 2 or len(gimu) < 2:
        return {}, {}
    ij, ig = _matched(joint['stamp_ns'], gimu['stamp_ns'])
    if len(ij) < 2:
        return {}, {}
    stamps = joint['stamp_ns'][ij]
    encoder = joint['position'][ij]
    residual = gimu['angular_velocity'][ig, 0]
    rate = np.zeros(len(stamps))
    present = np.zeros(len(stamps), dtype=bool)
    ia, ib = _matched(stamps, imu['stamp_ns'])
    rate[ia] = imu['angular_velocity'][ib, 0]
    present[ia] = True
    dt = float(np.median(np.diff(stamps))) * 1e-9
    good_encoder = np.isfinite(encoder)
    # A lost encoder reading spoils the increments on both sides of it.
    spoiled = ~good_encoder | np.concatenate(([False], ~good_encoder[:-1]))
    with np.errstate(invalid='ignore'):
        valid = present & np.isfinite(rate) & np.isfinite(residual) & ~spoiled
        valid &= ~(np.abs(residual) >= limit)
    valid[0] = True  # t0: the reference; no increment ends there
    last_good = np.maximum.accumulate(np.where(good_encoder, np.arange(len(encoder)), 0))
    gs = gs_roll(np.where(np.isfinite(residual), residual, 0.0), encoder[last_good], dt)
    d_gs = np.diff(gs, prepend=gs[0])
    d_sins = np.where(valid, rate, 0.0) * dt
    d_sins[0] = 0.0
    diff = np.cumsum(np.where(valid, d_sins - d_gs, 0.0))
    t = stamps * 1e-9
    swept = float(np.sum(d_sins))
    excluded = int(np.count_nonzero(~valid))
    summary: dict[str, dict[str, Any]] = {
        'imu': {
            'final_deg': float(diff[-1]) / DEG,
            'at_deg': _at_times(t, diff / DEG, t0),
            'apparent_sf_error_ppm': float(diff[-1]) / swept / PPM if swept else math.nan,
            'excluded_samples': excluded,
        }
    }
    series: dict[str, tuple[Any, Any]] = {'imu': (t - t0, diff / DEG)}
    invalid_before = np.cumsum(~valid)
    for name in lanes:
        odom = data[f'/{name}/sins/odom']
        if not len(odom):
            continue
        roll = _roll(data, f'/{name}/sins/odom', f'/{name}/sins/roll')
        il, igs = _matched(odom['stamp_ns'], stamps)
        if not len(il):
            continue
        step = np.diff(roll[il]) - np.diff(gs[igs])
        clean = np.diff(invalid_before[igs]) == 0
        lane_diff = diff[igs[0]] + np.concatenate(([0.0], np.cumsum(np.where(clean, step, 0.0))))
        tl = odom['stamp'][il]
        summary[name] = {
            'final_deg': float(lane_diff[-1]) / DEG,
            'at_deg': _at_times(tl, lane_diff / DEG, t0),
        }
        series[name] = (tl - t0, lane_diff / DEG)
    return summary, series


def _residual_rate_series(data: dict[str, TopicData], t0: float) -> tuple[Any, Any] | None:
    """Platform MEMS rate ω_n (°/s) against flight time, from `/gimbal/imu` (for the plot).

    The measured (clipped) rate: the bag has no true platform rate (`/gimbal/residual_rate`
    mirrors the same reading at the output rate).
    """
    gimu = data.get('/gimbal/imu')
    if gimu is None or len(gimu) < 2:
        return None
    return gimu['stamp'] - t0, gimu['angular_velocity'][:, 0] / DEG


def _gaps(data: dict[str, TopicData], t0: float) -> dict[str, dict[str, Any]]:
    """Stamp steps above GAP_FACTOR sample periods, per sensor stream."""
    out: dict[str, dict[str, Any]] = {}
    for topic in ESTIMATOR_INPUTS:
        td = data.get(topic)
        if td is None or len(td) < 3:
            continue
        ns = td['stamp_ns']
        steps = np.diff(ns)
        period = float(np.median(steps))
        where = np.flatnonzero(steps > GAP_FACTOR * period)
        missing = np.rint(steps[where] / period).astype(np.int64) - 1
        out[topic] = {
            'count': int(where.size),
            'missing_samples': int(missing.sum()),
            'sample_period_s': period * 1e-9,
            'first': [
                {'t_s': float(ns[i]) * 1e-9 - t0, 'missing': int(m)}
                for i, m in zip(where[:LISTED], missing[:LISTED], strict=True)
            ],
        }
    return out


def _saturation(data: dict[str, TopicData], t0: float, limit: float) -> dict[str, Any]:
    """Platform MEMS samples at or above its range, and the spans they form."""
    gimu = data.get('/gimbal/imu')
    if gimu is None or not len(gimu):
        return {}
    rate = gimu['angular_velocity'][:, 0]
    t = gimu['stamp']
    hit = np.abs(rate) >= limit
    edges = np.diff(np.concatenate(([0], hit.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return {
        'range_dps': limit / DEG,
        'samples': int(hit.sum()),
        'share_pct': 100.0 * float(hit.mean()),
        'max_abs_rate_dps': float(np.nanmax(np.abs(rate))) / DEG,
        'span_count': int(starts.size),
        'spans': [
            {'t_start_s': float(t[a]) - t0, 't_end_s': float(t[b]) - t0}
            for a, b in zip(starts[:LISTED], ends[:LISTED], strict=True)
        ],
    }


# ------------------------------------------------------------------------------- output


def format_table(report: Report) -> str:
    """The comparison table and the sensor summary printed at the end of a command."""
    head = f'bag {report.bag}: {report.duration_s:.1f} s, spin {report.mean_spin_rate_dps:.0f} °/s'
    if report.truth:
        head += f', true roll-gyro SF error {report.true_sf_error_ppm:.1f} ppm'
    else:
        head += ' (measured); no truth topics: what the sensors show'
    if report.partial:
        head += ' [PARTIAL: only the readable part of a damaged bag]'
    lines = [head]
    if report.truth:
        lines += _grid(_truth_rows(report))
        if any(lane.budget for lane in report.lanes.values()):
            lines.append(
                'budget rows: analytic magnitudes (worst case) from the error budget, as printed '
                "(the paper's inputs and arithmetic) and corrected; what each uses: report.json "
                'lanes.<lane>.budget.basis. rate err: measured over the last interval; budget: '
                'the residual SF error (eq. 7 / GS floor)'
            )
    for lane in report.lanes.values():
        said = []
        if math.isfinite(lane.rate_error_ppm):
            said.append(f'roll-rate error over the last interval {_fmt(lane.rate_error_ppm)} ppm')
        if math.isfinite(lane.max_roll_error_after_first_deg):
            when = ' after the first correction' if lane.intervals else ''
            said.append(f'max |roll error|{when} {_fmt(lane.max_roll_error_after_first_deg)}°')
        if lane.estimate:
            said.append(lane.estimate['statement'])
        if said:
            lines.append(f'{lane.name}: ' + '; '.join(said))
    for lane in report.lanes.values():
        if lane.intervals:
            lines.append(f'{lane.name}: K per correction interval')
            kalman = any('filter' in iv for iv in lane.intervals)
            columns = ['interval', 'end s', 'K', 'Δ1 ppm']
            if kalman:
                columns += ['bias °/h', 'Δ1+b/ω ppm', '1σ ppm', 'roll corr °']
            columns += ['|ω_n| °/s', 'eq7 printed ppm', 'eq7 corr ppm', 'sim δK ppm']
            rows = [[*columns, 'verdict']]
            for iv in lane.intervals:
                verdict = (
                    '—'
                    if iv['accepted'] is None
                    else 'accepted'
                    if iv['accepted']
                    else f'rejected: {iv["reason"]}, K held'
                )
                f = iv.get('filter') or {}
                if f.get('skipped'):
                    verdict += f' ({f["skipped"]} samples not used)'
                row = [
                    str(iv['index']),
                    _fmt(iv['t_end_s']),
                    f'{iv["correction"]:.6f}',
                    _fmt(iv['sf_error_ppm']),
                ]
                if kalman:
                    # Δ1 and bias alone only where observable; their sum always.
                    sep = bool(f.get('separable'))
                    row = [
                        *row[:3],
                        _fmt(iv['sf_error_ppm']) if sep else 'not obs.',
                        _fmt(iv.get('bias_dph')) if sep else 'not obs.',
                        _fmt(_num(f.get('effective_sf_error')) / PPM),
                        _fmt(_num(f.get('effective_sf_sigma')) / PPM),
                        _fmt(_num(f.get('roll_correction')) / DEG),
                    ]
                row += [
                    _fmt(iv.get('residual_rate_dps')),
                    _fmt(iv.get('eq7_printed_ppm')),
                    _fmt(iv.get('eq7_corrected_ppm')),
                    _fmt(iv.get('simulated_dk_ppm')),
                ]
                rows.append([*row, verdict])
            lines += ['  ' + line for line in _grid(rows)]
    imu = report.sins_minus_gs.get('imu')
    if imu:
        lanes = ', '.join(
            f'{n} {_fmt(v["final_deg"])}°' for n, v in report.sins_minus_gs.items() if n != 'imu'
        )
        left_out = imu.get('excluded_samples', 0)
        lines.append(
            f'SINS − GS roll at the end: raw roll gyro {_fmt(imu["final_deg"])}° '
            f'(apparent SF error {_fmt(imu["apparent_sf_error_ppm"])} ppm'
            + (
                f'; {left_out} samples left out: GS reference saturated or IMU sample missing'
                if left_out
                else ''
            )
            + ')'
            + (f'; lanes: {lanes}' if lanes else '')
        )
    gaps = ', '.join(
        f'{t} {g["count"]} ({g["missing_samples"]} samples)'
        for t, g in report.gaps.items()
        if g['count']
    )
    lines.append(f'stamp gaps: {gaps or "none"}')
    sat = report.saturation
    if sat:
        lines.append(
            f'platform gyro saturation (|ω_n| ≥ {sat["range_dps"]:g} °/s): '
            f'{sat["samples"]} samples ({sat["share_pct"]:.2f} %) in '
            f'{sat["span_count"]} spans, max {sat["max_abs_rate_dps"]:.1f} °/s'
        )
    if report.lost_messages is not None:
        lines.append(f'messages lost: {report.lost_messages}')
    if report.rejections:
        lines.append(f'rejections/warnings on /diagnostics: {len(report.rejections)}')
    return '\n'.join(lines)


def _truth_rows(report: Report) -> list[list[str]]:
    """The lanes against the truth; under each, its budget as printed and corrected."""
    times = [f'{t:g}' for t in REPORT_TIMES_S]
    head = (
        ['lane']
        + [f'roll {t}s °' for t in times]
        + ['roll end °']
        + [f'lat {t}s m' for t in times]
        + [f'vert {t}s m' for t in times]
        + ['K final', 'SF left ppm', 'rate err ppm', 'drift removed %']
    )
    rows = [head]
    for lane in report.lanes.values():
        row = [lane.name]
        row += [_fmt(lane.roll_error_deg.get(t)) for t in times]
        row.append(_fmt(lane.final_roll_error_deg))
        for table in (lane.lateral_error_m, lane.vertical_error_m):
            row += [_fmt(table.get(t)) for t in times]
        row += [
            f'{lane.final_correction:.6f}',
            _fmt(lane.residual_sf_error_ppm),
            _fmt(lane.rate_error_ppm),
            _fmt(lane.drift_removed_pct),
        ]
        rows.append(row)
        for variant, label in (
            ('printed', '  budget as printed'),
            ('corrected', '  budget corrected'),
        ):
            b = lane.budget.get(variant)
            if not b:
                continue
            row = [label]
            row += [_fmt(b['roll_error_deg'].get(t)) for t in times]
            row.append(_fmt(b['final_roll_error_deg']))
            for key in ('lateral_error_m', 'vertical_error_m'):
                row += [_fmt(b[key].get(t)) for t in times]
            row += ['', '', _fmt(b['rate_error_ppm']), _fmt(b['drift_removed_pct'])]
            rows.append(row)
    return rows


def _num(value: Any) -> float:
    return float(value) if isinstance(value, int | float) else math.nan


def _grid(rows: list[list[str]]) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return [
        '  '.join(
            c.ljust(w) if i == 0 and c.startswith(' ') else c.rjust(w)
            for i, (c, w) in enumerate(zip(r, widths, strict=True))
        ).rstrip()
        for r in rows
    ]


def _fmt(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return '—'
    mag = abs(value)
    if mag >= 1000:
        return f'{value:.4g}'
    if mag >= 1:
        return f'{value:.3f}'
    return f'{value:.3g}'


def write_outputs(report: Report, out_dir: Path) -> list[Path]:
    """Write report.json and the PNG plots.

    Args:
        report: The report.
        out_dir: Folder to write into (the bag folder for run and replay); created if needed.

    Returns:
        The files written.
    """
    import matplotlib as mpl

    mpl.use('Agg')
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / 'report.json']
    written[0].write_text(report.to_json() + '\n', encoding='utf-8')

    def save(fig: Any, ax: Any, name: str) -> None:
        ax.grid(True, which='both', alpha=0.3)
        ax.legend()
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path)
        plt.close(fig)
        written.append(path)

    if report.roll_error_series:
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        for name, (t, err) in report.roll_error_series.items():
            ax.semilogy(t, np.maximum(np.abs(err), 1e-6), label=name)
        ax.set_xlabel('flight time, s')
        ax.set_ylabel('|roll error|, °')
        ax.set_title('Roll error per lane (against the truth)')
        save(fig, ax, 'roll_error.png')
    corrected = {n: lane for n, lane in report.lanes.items() if lane.intervals}
    if corrected:
        fig, (ax_k, ax_d) = plt.subplots(2, 1, figsize=(8, 7.5), dpi=110, sharex=True)
        _correction_panels(report, corrected, ax_k, ax_d)
        ax_d.set_xlabel('correction interval')
        ax_k.grid(True, which='both', alpha=0.3)
        ax_k.legend(fontsize='small')
        save(fig, ax_d, 'correction.png')
    if report.residual_rate_series is not None:
        t, rate = report.residual_rate_series
        limit = float(report.saturation.get('range_dps', GIMBAL_GYRO_RANGE_DPS))
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        tp, rp = _decimated(np.asarray(t), np.asarray(rate), PLOT_POINTS)
        ax.plot(tp, rp, lw=0.8, label='platform MEMS rate ω_n (/gimbal/imu, measured)')
        for sign in (1.0, -1.0):
            ax.axhline(
                sign * limit,
                color='r',
                ls='--',
                lw=1,
                label=f'±{limit:g} °/s range (saturation)' if sign > 0 else None,
            )
        for i, (a, b) in enumerate(_spans(np.abs(np.asarray(rate)) >= limit)):
            ax.axvspan(t[a], t[b], color='r', alpha=0.15, label='saturated' if i == 0 else None)
        ax.set_xlabel('flight time, s')
        ax.set_ylabel('ω_n, °/s')
        ax.set_title('Residual platform rate (the bag has no true platform rate: measured only)')
        save(fig, ax, 'residual_rate.png')
    if report.sins_minus_gs_series:
        fig, ax = plt.subplots(figsize=(8, 4.5), dpi=110)
        for name, (t, diff) in report.sins_minus_gs_series.items():
            label = 'raw roll gyro (open loop)' if name == 'imu' else f'lane {name}'
            ax.plot(t, diff, label=label)
        for i, span in enumerate(report.saturation.get('spans', [])):
            ax.axvspan(
                span['t_start_s'],
                span['t_end_s'],
                color='r',
                alpha=0.15,
                label='platform gyro saturated (left out)' if i == 0 else None,
            )
        ax.set_xlabel('flight time, s')
        ax.set_ylabel('SINS − GS roll, °')
        ax.set_title('SINS roll minus the gyrostabilizer roll reference')
        save(fig, ax, 'sins_minus_gs.png')
    return written


PLOT_POINTS = 200_000
"""Above this many samples a series is decimated for plotting (min/max per bucket)."""


def _decimated(
    t: NDArray[np.float64], y: NDArray[np.float64], points: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """At most ``points`` samples: each bucket's min and max (peaks and saturation stay)."""
    if len(t) <= points:
        return t, y
    size = -(-2 * len(t) // points)  # two samples per bucket
    n = len(t) // size * size
    tb, yb = t[:n].reshape(-1, size), y[:n].reshape(-1, size)
    lo, hi = np.nanargmin(yb, axis=1), np.nanargmax(yb, axis=1)
    rows = np.arange(len(tb))
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    tt = np.column_stack((tb[rows, first], tb[rows, second])).ravel()
    yy = np.column_stack((yb[rows, first], yb[rows, second])).ravel()
    return np.concatenate((tt, t[n:])), np.concatenate((yy, y[n:]))


def _spans(hit: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of each run of True."""
    edges = np.diff(np.concatenate(([0], hit.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def _correction_panels(report: Report, lanes: dict[str, LaneReport], ax_k: Any, ax_d: Any) -> None:
    """K − 1 (top) and Δ1 (bottom) per interval, with their uncertainty.

    For a lane that also removes a bias the top panel is its effective factor K − b/ω − 1
    (ω the interval's mean rate), comparable with the true 1/(1 + Δ1) − 1.

    Error bars: the filter's 1σ for a Kalman lane (`effective_sf_sigma` for K and, where SF
    and bias are separable, `sf_sigma` for Δ1; otherwise the effective SF error Δ1 + b/ω
    with its σ); the eq. (7) corrected worst-case bound for the paper's estimator (not a
    σ). Rejected intervals are crossed; values off the scale of the accepted ones are drawn
    at its edge, with their value.
    """
    offsets = np.linspace(-0.15, 0.15, len(lanes)) if len(lanes) > 1 else np.zeros(1)
    limits: dict[Any, list[float]] = {ax_k: [], ax_d: []}
    drawn: list[tuple[Any, float, float, str]] = []
    for off, (name, lane) in zip(offsets, lanes.items(), strict=True):
        kalman = any('filter' in iv for iv in lane.intervals)
        x = np.array([iv['index'] for iv in lane.intervals], dtype=float) + off
        k_ppm, k_err, d_ppm, d_err = [], [], [], []
        effective = False
        biased = any('bias_dph' in iv for iv in lane.intervals)
        for iv in lane.intervals:
            f = iv.get('filter') or {}
            # a lane that also subtracts a bias applies K − b/ω as its effective factor
            omega = _num(f.get('mean_rate'))
            slope = (iv.get('bias_dph', 0.0) * DEG_PER_HOUR / omega
                     if biased and math.isfinite(omega) and omega != 0.0 else 0.0)
            k_ppm.append((iv['correction'] - slope - 1.0) / PPM)
            if kalman:
                sigma = _num(f.get('effective_sf_sigma')) / PPM
                k_err.append(sigma)
                if f.get('separable'):
                    d_ppm.append(iv['sf_error_ppm'])
                    d_err.append(_num(f.get('sf_sigma')) / PPM)
                else:
                    effective = True
                    d_ppm.append(_num(f.get('effective_sf_error')) / PPM)
                    d_err.append(sigma)
            else:
                bound = _num(iv.get('eq7_corrected_ppm'))
                k_err.append(bound)
                d_ppm.append(iv['sf_error_ppm'])
                d_err.append(bound)
        what = '1σ (filter)' if kalman else 'eq. (7) bound'
        d_label = 'Δ1 (+ b/ω where not separable)' if effective else 'Δ1'
        k_label = 'K − b/ω − 1' if biased else 'K − 1'
        for ax, y, err, label in ((ax_k, k_ppm, k_err, k_label), (ax_d, d_ppm, d_err, d_label)):
            ya, ea = np.array(y, dtype=float), np.nan_to_num(np.array(err, dtype=float))
            ok = np.array([iv['accepted'] is not False for iv in lane.intervals])
            ax.errorbar(
                x[ok],
                ya[ok],
                yerr=ea[ok],
                fmt='o-',
                capsize=4,
                ms=5,
                label=f'{name}: {label} ± {what}',
            )
            limits[ax] += [*(ya[ok] - ea[ok]), *(ya[ok] + ea[ok])]
            for xi, yi in zip(x[~ok], ya[~ok], strict=True):
                drawn.append((ax, float(xi), float(yi), name))
    if math.isfinite(report.true_sf_error_ppm):
        true_k = (1.0 / (1.0 + report.true_sf_error_ppm * PPM) - 1.0) / PPM
        ax_k.axhline(true_k, color='k', ls='--', lw=1, label='1/(1 + Δ1 true) − 1')
        ax_d.axhline(report.true_sf_error_ppm, color='k', ls='--', lw=1, label='Δ1 true')
        limits[ax_k].append(true_k)
        limits[ax_d].append(report.true_sf_error_ppm)
    for ax, values in limits.items():
        finite = [v for v in values if math.isfinite(v)]
        if finite:
            lo, hi = min(finite), max(finite)
            pad = max(0.15 * (hi - lo), 5.0)
            ax.set_ylim(lo - pad, hi + pad)
    labelled: set[tuple[Any, str]] = set()
    for ax, xi, yi, name in drawn:
        lo, hi = ax.get_ylim()
        shown = min(max(yi, lo), hi)
        tag = None if (ax, name) in labelled else f'{name}: rejected (K held)'
        labelled.add((ax, name))
        ax.plot([xi], [shown], 'rx', ms=10, mew=2, label=tag)
        if shown != yi:
            ax.annotate(
                f'{yi:.4g} (off scale)',
                (xi, shown),
                textcoords='offset points',
                xytext=(5, -8 if shown == hi else 8),
                va='top' if shown == hi else 'bottom',
                rotation=90,  # neighbouring intervals' labels side by side, not overlapping
                fontsize='small',
                color='r',
            )
    from matplotlib.ticker import MaxNLocator

    ax_d.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_k.set_ylabel('K − 1, ppm')
    ax_d.set_ylabel('SF error, ppm')
    ax_k.set_title('Correction coefficient K and SF error per interval, with uncertainty')
