"""The report of a bag: reads it, checks its contract and assembles the figures."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag import BagDamagedError, BagError, read_bag
from rollsf_ros.models.metrics import cross_track
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.budget import (
    _interval_budget,
    _lane_kind,
    lane_budget,
)
from rollsf_ros.report.contract import (
    ESTIMATOR_INPUTS,
    check_stamps,
    check_types,
)
from rollsf_ros.report.diagnostics import (
    _intervals,
    _rejections,
)
from rollsf_ros.report.metrics import (
    _at_times,
    _flight_span,
    _gaps,
    _lanes,
    _matched,
    _mean_spin,
    _rate_error,
    _residual_rate_series,
    _roll,
    _saturation,
    _sins_minus_gs,
    _swept_angle,
    _track_direction,
    _true_sf_error,
    _window_mean,
    lanes_window,
)
from rollsf_ros.report.model import (
    GIMBAL_GYRO_RANGE_DPS,
    LaneReport,
    Report,
)

if TYPE_CHECKING:
    from pathlib import Path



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
    true_sf, true_sf_span = _true_sf_error(data)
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
            lateral = cross_track(dpos, _track_direction(truth)[ib])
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
