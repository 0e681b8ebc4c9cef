"""The report of a bag: reads it, checks its contract and assembles the figures.

Orchestration only: the figures are computed in :mod:`.metrics`, :mod:`.streams`,
:mod:`.diagnostics` and :mod:`.budget`. What is judged here is only whether a figure may
be given: a lane or a stream that stops short of the flight (:mod:`.streams`) has the
figures judged at the flight's end left out, with the reason, never given at its own
last sample; a lane that produced nothing is left out and sets the exit code.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag import BagDamagedError, BagError, read_bag
from rollsf_ros.bag.screen import BagStampError
from rollsf_ros.bag.spill import release_mapped
from rollsf_ros.estimation.estimators import DEFAULT_MIN_SWEPT_ANGLE
from rollsf_ros.estimation.timebase import ascending
from rollsf_ros.lane_metrics import drift_removed_pct, reference_lane
from rollsf_ros.models.rotation import mounting_dcm
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.budget import bridged_spans, budget_of, interval_budget, lane_kind
from rollsf_ros.report.diagnostics import (
    ground_calibration,
    held_diagnostics,
    lane_from_topics,
    rejections,
)
from rollsf_ros.report.metrics import (
    FlightWindows,
    flight_span,
    is_corrected,
    lane_names,
    lane_truth,
    lanes_window,
    mean_spin,
    residual_rate_series,
    saturation,
    sins_minus_gs,
    swept_angle,
    true_sf_error,
    unwrapped_roll,
)
from rollsf_ros.report.model import (
    GIMBAL_GYRO_RANGE_DPS,
    MAX_GAP_S,
    SPIN_ENVELOPE_DPS,
    LaneReport,
    Report,
)
from rollsf_ros.report.pairing import blockwise, long_empty
from rollsf_ros.report.plots import plot_series
from rollsf_ros.report.samples import FINITE, report_columns, skipped_messages
from rollsf_ros.report.streams import (
    EARLY_PERIODS,
    flight_window,
    stream_clocks,
    stream_timing,
)
from rollsf_ros.topics import (
    ESTIMATOR_INPUTS,
    SENSOR_TOPICS,
    check_types,
    imu_remap_hint,
    usable_stamps,
)

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData


__all__ = [
    'FINAL_FIGURES',
    'build_report',
    'sf_judgement',
    'short_k_stream',
]


def build_report(
    bag: Path,
    *,
    published: dict[str, int] | None = None,
    allow_partial: bool = False,
    gimbal_gyro_range_dps: float = GIMBAL_GYRO_RANGE_DPS,
    remap: dict[str, str] | None = None,
    imu_mounting_rpy_deg: Sequence[float] = (0.0, 0.0, 0.0),
) -> Report:
    """Compute the report of a bag.

    Args:
        bag: The bag folder.
        published: Messages published per topic during the run (None for a bag alone).
        allow_partial: Report on the readable part of a damaged bag instead of raising.
        gimbal_gyro_range_dps: Platform MEMS range for the saturation count, °/s.
        remap: Recorded topic -> contract topic (a bag with topic names of its own).
        imu_mounting_rpy_deg: The IMU's mounting body ← IMU (the graph's
            ``imu_mounting_rpy_deg``): `/imu/data` is read in body axes through it.

    Returns:
        The report.

    Raises:
        BagError: The bag cannot be read, has a graph topic with another type, a sensor
            stream without two increasing stamps, or nothing to report on.
    """
    data, partial = _read(bag, allow_partial=allow_partial, remap=remap)
    recorded = {t: len(td) for t, td in data.items()}
    data, skipped = skipped_messages(data)
    check_types({t: td.msgtype for t, td in data.items()}, bag)
    clocks = stream_clocks(data)  # on every message as recorded, before any is dropped
    data, unordered = usable_stamps(data, bag)
    _mount_imu(data, imu_mounting_rpy_deg)
    lanes, left_out = _lanes_with_output(data, bag)
    has_truth = len(data['/truth/odom']) > 0 if '/truth/odom' in data else False
    t0, _ = flight_span(data)
    flight = flight_window(data)
    duration = flight[1] * 1e-9 - t0 if flight is not None else math.nan
    streams = _stream_table(data, t0, flight, unordered, clocks)
    # Each stage reads spilled columns back into memory: none stays resident through the
    # next. SINS − GS first: its whole-flight arrays are gone before the windows' are built.
    release_mapped()
    difference, full_series = sins_minus_gs(data, lanes, t0, gimbal_gyro_range_dps * DEG,
                                            MAX_GAP_S)
    difference_series = {name: plot_series(*xy) for name, xy in full_series.items()}
    del full_series
    release_mapped()
    windows = FlightWindows.of(data)
    true_sf, sf_span = true_sf_error(windows.rate_error)
    spin = mean_spin(data, duration)
    reports, series = _lane_reports(data, lanes, streams, t0, true_sf, spin, truth=has_truth)
    warned, ground = rejections(data), ground_calibration(data)
    _drop_statuses(data)
    _lane_figures(reports, data, windows, t0, true_sf=true_sf, spin=spin, duration=duration)
    counts, lost = _message_counts(recorded, published)
    cannot_judge = _judgements(data, reports, streams, difference, windows, series, t0, spin=spin,
                               duration=duration, limit=gimbal_gyro_range_dps * DEG)
    residual = residual_rate_series(data, t0)
    residual_series = plot_series(*residual) if residual is not None else None
    del residual
    return Report(
        bag=str(bag),
        duration_s=duration,
        mean_spin_rate_dps=spin / DEG,
        true_sf_error_ppm=true_sf / PPM if math.isfinite(true_sf) else math.nan,
        lanes=reports,
        message_counts=counts,
        rejections=warned,
        lost_messages=lost,
        truth=has_truth,
        t0_s=t0,
        partial=partial,
        sins_minus_gs=difference,
        gaps={t: streams[t]['gaps'] for t in ESTIMATOR_INPUTS if 'gaps' in streams.get(t, {})},
        saturation=saturation(data, t0, gimbal_gyro_range_dps * DEG),
        ground_calibration=ground,
        flight_s=[flight[0] * 1e-9 - t0, flight[1] * 1e-9 - t0] if flight else None,
        true_sf_span_s=[sf_span[0] - t0, sf_span[1] - t0] if sf_span else None,
        streams=streams,
        left_out=left_out,
        cannot_judge=cannot_judge,
        roll_error_series={name: plot_series(*xy) for name, xy in series.items()},
        sins_minus_gs_series=difference_series,
        residual_rate_series=residual_series,
        skipped=skipped,
    )


def _drop_statuses(data: dict[str, TopicData]) -> None:
    """`/diagnostics` without its statuses, once every figure from them is taken.

    An hour holds 36 000 interval verdicts: their memory goes to the stages after.
    """
    diag = data.get('/diagnostics')
    if diag is not None:
        data['/diagnostics'] = dataclasses.replace(diag, messages=[])


def _stream_table(data: dict[str, TopicData], t0: float, flight: tuple[int, int] | None,
                  unordered: dict[str, dict[str, int]], clocks: dict[str, dict[str, Any]]
                  ) -> dict[str, dict[str, Any]]:
    """Each stream's timing, the stamps dropped as out of order, and its clock."""
    streams = stream_timing(data, t0, flight)
    for topic, dropped in unordered.items():
        streams[topic]['stamps_dropped'] = dropped
    for topic, clock in clocks.items():
        if topic in streams:
            streams[topic].update(clock)
    return streams


def _message_counts(recorded: dict[str, int], published: dict[str, int] | None
                    ) -> tuple[dict[str, dict[str, int | None]], int | None]:
    """Per topic, recorded and published; and published − recorded over every topic."""
    counts = {
        topic: {'recorded': n, 'published': (published or {}).get(topic)}
        for topic, n in sorted(recorded.items())
    }
    lost = None
    if published is not None:
        lost = sum(max(0, n - recorded.get(t, 0)) for t, n in published.items())
    return counts, lost


def _judgements(data: dict[str, TopicData], reports: dict[str, LaneReport],
                streams: dict[str, dict[str, Any]], difference: dict[str, Any],
                windows: FlightWindows, series: dict[str, tuple[Any, Any]], t0: float, *,
                spin: float, duration: float, limit: float) -> list[str]:
    """What the data cannot support, left out; the aided lanes' bridges; short K streams.

    Returns:
        Why no SF figure can be judged (empty: they can).
    """
    _judge_sins_minus_gs(difference, reports, streams, duration)
    cannot_judge = sf_judgement(data, spin, duration)
    if cannot_judge:  # no SF figure the data cannot support
        for lane in reports.values():
            lane.residual_sf_error_ppm = math.nan
        if 'imu' in difference:
            difference['imu']['apparent_sf_error_ppm'] = math.nan
    for lane in reports.values():
        if lane_kind(lane, data) == 'kalman_aided':
            lane.bridges = bridged_spans(lane, windows, t0, limit=limit,
                                         roll_error=series.get(lane.name))
    release_mapped()
    for lane in reports.values():
        k_cut = short_k_stream(lane, duration)
        if k_cut is not None:
            streams[f'/{lane.name}/sf/correction'] = k_cut
    return cannot_judge


def _lanes_with_output(data: dict[str, TopicData], bag: Path
                       ) -> tuple[list[str], dict[str, str]]:
    """The lanes to report on, and those left out with why (no odometry at all).

    Raises:
        BagError: No lane and none of the estimator's inputs: nothing to report on.
    """
    lanes = lane_names(data)
    if not lanes and not any(t in data for t in ESTIMATOR_INPUTS):
        msg = (
            f'{bag}: nothing to report: no lane (/<lane>/sins/odom) and none of '
            f'{", ".join(ESTIMATOR_INPUTS)}'
            + imu_remap_hint({t: td.msgtype for t, td in data.items()})
        )
        raise BagError(msg)
    left_out = {
        n: f'produced nothing: /{n}/sins/odom has no message'
        for n in lanes
        if not len(data[f'/{n}/sins/odom'])
    }
    return [n for n in lanes if n not in left_out], left_out


def _lane_reports(data: dict[str, TopicData], lanes: list[str],
                  streams: dict[str, dict[str, Any]], t0: float, true_sf: float,
                  spin: float, *, truth: bool
                  ) -> tuple[dict[str, LaneReport], dict[str, tuple[Any, Any]]]:
    """Each lane's topics, its span, its errors against the truth and its SF left.

    Returns:
        The lanes by name, and each one's roll error series (those the truth draws).
    """
    roll_truth = unwrapped_roll(data, '/truth/odom', '/truth/roll') if truth else None
    reports: dict[str, LaneReport] = {}
    series: dict[str, tuple[Any, Any]] = {}
    for name in lanes:
        lane = lane_from_topics(data, name)
        odom = streams[f'/{name}/sins/odom']
        lane.span_s = odom.get('span_s')
        lane.incomplete = _short(f'/{name}/sins/odom', odom) or (
            _short('/truth/odom', streams['/truth/odom']) if truth else None
        )
        if roll_truth is not None:
            drawn = lane_truth(lane, data, roll_truth, t0)
            if drawn is not None:
                series[name] = drawn
        if math.isfinite(true_sf):
            lane.residual_sf_error_ppm = (lane.final_correction * (1.0 + true_sf) - 1.0) / PPM
            if lane.final_bias_dph and math.isfinite(spin) and spin != 0.0:
                # the bias the lane subtracts, as a scale error at the flight's mean spin
                lane.residual_sf_error_ppm -= lane.final_bias_dph * DEG_PER_HOUR / spin / PPM
        reports[name] = lane
        release_mapped()
    return reports, series


def _lane_figures(reports: dict[str, LaneReport], data: dict[str, TopicData],
                  windows: FlightWindows, t0: float, *, true_sf: float, spin: float,
                  duration: float) -> None:
    """Each lane's rate error, its intervals' budgets, the drift it removed and its budget."""
    residual_rate = windows.gimbal.mean(-math.inf, math.inf, absolute=True)
    swept = swept_angle(data, t0)
    release_mapped()  # read again window by window below: resident only as they are
    for lane in reports.values():
        lane.rate_error_ppm = windows.rate_error(lanes_window(reports, lane, t0))
        lane.intervals = interval_budget(lane.intervals, windows, t0)
        if lane.incomplete:
            _leave_out_final(lane)
    # From the worst after the first correction, not the last sample, which an aided lane
    # can hit near zero by chance; the uncorrected lane's worst is its drift at the end.
    reference = reference_lane((n, is_corrected(data, n)) for n in reports)
    worst_raw = (reports[reference].max_roll_error_after_first_deg if reference is not None
                 else math.nan)
    for lane in reports.values():
        lane.drift_removed_pct = drift_removed_pct(lane.max_roll_error_after_first_deg, worst_raw)
        lane.budget = budget_of(
            lane,
            data,
            sf_error=true_sf,
            spin_rate=spin,
            flight_residual_rate=residual_rate,
            duration=duration,
            swept=swept,
        )
        release_mapped()


def _mount_imu(data: dict[str, TopicData], rpy_deg: Sequence[float]) -> None:
    """`/imu/data`'s rates and specific forces in body axes (a zero mounting: as recorded)."""
    dcm = mounting_dcm(rpy_deg)
    imu = data.get('/imu/data')
    if dcm is None or imu is None:
        return
    for key in ('angular_velocity', 'linear_acceleration'):
        if key in imu.arrays:  # the specific force is not held (report_columns)
            imu.arrays[key] = _rotated(imu.arrays[key], dcm)


def _rotated(values: NDArray[np.float64], dcm: NDArray[np.float64]) -> NDArray[np.float64]:
    """``values @ dcm.T``, a block of rows at a time (each row's product is its own).

    Into a mapped array when long: without the column's length in memory twice.
    """
    return blockwise(lambda v: v @ dcm.T, values, out=long_empty(values.shape))


def sf_judgement(data: dict[str, TopicData], spin: float, duration: float) -> list[str]:
    """What the flight cannot support of the SF figures, one statement each (empty: all).

    Without a gimbal reading there is no GS reference: no K, Δ1 or SINS − GS to judge. A
    mean spin outside the method's envelope (``SPIN_ENVELOPE_DPS``), or a flight that
    sweeps fewer turns than one estimate needs (``DEFAULT_MIN_SWEPT_ANGLE``), gives no SF
    figure either.
    """
    said: list[str] = []
    if not any(len(data.get(t) or ()) for t in ('/gimbal/joint_states', '/gimbal/imu')):
        said.append('no gimbal reference (no /gimbal/joint_states or /gimbal/imu message): '
                    'no K, Δ1 or SINS − GS to judge; shown: the streams and the lanes\' '
                    'attitude')
    rate = abs(spin) / DEG
    turns = abs(spin) * duration / (2.0 * math.pi)
    low, high = SPIN_ENVELOPE_DPS
    if not math.isfinite(rate) or abs(spin) * duration < DEFAULT_MIN_SWEPT_ANGLE:
        said.append(f'too slow for any SF estimate: the flight sweeps {_turns(turns)} turns '
                    f'of roll, one estimate needs {DEFAULT_MIN_SWEPT_ANGLE / 2 / math.pi:g}: '
                    'no SF figure')
    elif not low <= rate <= high:
        said.append(f'mean spin {rate:.0f} °/s is outside the method\'s envelope '
                    f'({low:g}–{high:g} °/s, docs/results.md): no SF figure')
    return said


def _turns(turns: float) -> str:
    """A turn count, never '-0' or 'nan'."""
    return f'{turns:.1f}' if math.isfinite(turns) else 'no'


def _read(bag: Path, *, allow_partial: bool, remap: dict[str, str] | None
          ) -> tuple[dict[str, TopicData], bool]:
    """The bag's topics, and whether only the readable part of a damaged bag was read."""
    try:
        return _columns(bag, allow_partial=False, remap=remap), False
    except BagDamagedError:
        if not allow_partial:
            raise
        return _columns(bag, allow_partial=True, remap=remap), True
    except BagStampError:  # raised after the damage check: the bag is not damaged
        if not allow_partial:
            raise
        return _columns(bag, allow_partial=True, remap=remap), False


def _columns(bag: Path, *, allow_partial: bool, remap: dict[str, str] | None
             ) -> dict[str, TopicData]:
    """The bag's topics as the report holds them (:func:`.samples.report_columns`), spilled.

    The long columns in a mapped temporary file (:mod:`rollsf_ros.bag.spill`): resident
    only while a stage reads them (:func:`build_report` releases them between stages).

    An IMU stream with a repeated or backward stamp is read again whole: whether a repeat
    is merged into the sample before it compares every field (``usable_stamps``), those
    the report does not hold included. A recording has none; a driver's bag, rarely.
    """
    data = read_bag(bag, allow_partial=allow_partial, remap=remap, keep=report_columns,
                    keep_message=held_diagnostics, spill=True)
    again = []
    for topic, td in data.items():
        if topic in SENSOR_TOPICS and FINITE in td.arrays:
            if not ascending(td['stamp_ns'], strict=True):
                again.append(topic)
            release_mapped()  # the stamps just read: one stream's resident at a time
    if again:
        data.update(read_bag(bag, again, allow_partial=allow_partial, remap=remap, spill=True))
    return data


def _short(topic: str, timing: dict[str, Any]) -> dict[str, Any] | None:
    """A stream's ``incomplete`` statement, naming it (None: it covers the flight)."""
    cut = timing.get('incomplete')
    if not cut:
        return None
    return {'reason': f'{topic} {cut["reason"]}', 'span': cut['span']}


def short_k_stream(lane: LaneReport, duration: float) -> dict[str, Any] | None:
    """A lane's K stream as a stream entry when it stops short of the flight (None: it does not).

    Its corrector died or hung: the lane went on with its last K, so its own figures stand
    (it is not incomplete), but the K per interval ends early. One interval less than the
    flight is normal (a corrector started alone never flushes the last one).
    """
    ends = [iv.t_end_s for iv in lane.intervals if iv.t_end_s is not None]
    if not ends or not math.isfinite(duration):
        return None
    period = ends[0] / lane.intervals[0].index  # corrector time: interval n ends at n·Δt
    if period <= 0 or duration - ends[-1] <= EARLY_PERIODS * period:
        return None
    reason = (f'ends at interval {len(lane.intervals)} (t = {ends[-1]:.3f} s) of a '
              f'{duration:.3f} s flight (Δt {period:g} s): the lane went on with its last K')
    return {'count': len(lane.intervals), 'span_s': [ends[0], ends[-1]],
            'rate_hz': 1.0 / period, 'period_s': period,
            'incomplete': {'reason': reason, 'span': [ends[0], ends[-1]],
                           'missing_samples': round((duration - ends[-1]) / period)}}


FINAL_FIGURES = (
    'final_roll_error_deg',
    'final_lateral_error_m',
    'final_vertical_error_m',
    'residual_sf_error_ppm',
    'rate_error_ppm',
    'max_roll_error_after_first_deg',
)
"""A lane's figures judged at the flight's end (or over its last interval)."""


def _leave_out_final(lane: LaneReport) -> None:
    """Leave out the figures an incomplete lane would give at its own last sample."""
    for name in FINAL_FIGURES:
        setattr(lane, name, math.nan)


def _judge_sins_minus_gs(
    difference: dict[str, dict[str, Any]],
    lanes: dict[str, LaneReport],
    streams: dict[str, dict[str, Any]],
    duration: float,
) -> None:
    """Leave out the SINS − GS end values where the comparison stops short of the flight.

    The comparison needs `/imu/data` and both gimbal streams; it ends early where one of
    them does (or the GS reference is not valid to the end, e.g. a saturated platform gyro).
    """
    imu = difference.get('imu')
    if not imu:
        return
    period = streams.get('/imu/data', {}).get('period_s', math.nan)
    span = imu.get('span_s')
    cut = next(
        (c for t in ESTIMATOR_INPUTS if (c := _short(t, streams.get(t, {}))) is not None), None
    )
    if cut is None and (span is None or duration - span[1] > EARLY_PERIODS * period):
        until = 'at all' if span is None else f'after {span[1]:.3f} s'
        cut = {'reason': f'the GS reference is not valid {until}', 'span': span}
    if cut is not None:
        imu['final_deg'] = imu['apparent_sf_error_ppm'] = math.nan
        imu['incomplete'] = cut
    for name, entry in difference.items():
        lane = lanes.get(name)
        said = cut or (lane.incomplete if lane is not None else None)
        if name != 'imu' and said is not None:
            entry['final_deg'] = math.nan
            entry['incomplete'] = said
