"""Figures computed over a bag's arrays: rolls, spans, SF and rate errors, SINS − GS, gaps."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros import lane_metrics
from rollsf_ros.bag.spill import release_after, release_mapped
from rollsf_ros.lane_metrics import (
    after_first_correction,
    applied_rate_error,
    cross_track,
    effective_sf_error,
    track_direction,
    worst_roll_error,
)
from rollsf_ros.models.rotation import quat_rotate, quat_to_rpy
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.model import (
    LISTED,
    REPORT_TIMES_S,
    LaneReport,
)
from rollsf_ros.report.pairing import (
    GsReference,
    Intervals,
    at,
    block_maxima,
    blockwise,
    bridged_intervals,
    by_span,
    cumulative,
    gs_reference,
    imu_intervals,
    long_empty,
    running_sum,
    runs,
    true_angle,
    true_increments,
)
from rollsf_ros.report.streams import EARLY_PERIODS
from rollsf_ros.report.windows import WINDOW_SLACK_S, RateWindows, StampIndex
from rollsf_ros.topics import ESTIMATOR_INPUTS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData


__all__ = [
    'FlightWindows',
    'RateErrors',
    'Segment',
    'flight_span',
    'is_corrected',
    'lane_names',
    'lane_truth',
    'lanes_window',
    'mean_spin',
    'rate_window_s',
    'residual_rate_series',
    'saturation',
    'sins_minus_gs',
    'swept_angle',
    'true_sf_error',
    'unwrapped_roll',
]


def lane_names(topics: dict[str, TopicData] | set[str]) -> list[str]:
    """The lanes of a bag: each `/<lane>/sins/odom`'s namespace, raw first, then by name."""
    names = sorted(
        t.split('/')[1] for t in topics if t.endswith('/sins/odom') and t.count('/') == 3
    )
    return sorted(names, key=lambda n: (n != 'raw', n))


def is_corrected(data: dict[str, TopicData] | set[str], lane: str) -> bool:
    """Whether a lane has a corrector: its `/<lane>/sf/correction` is in the bag.

    The one test of an uncorrected lane (raw, or any name with no correction), whatever
    recorded the bag: the topic is there from the corrector's start, even if it never
    published.
    """
    return f'/{lane}/sf/correction' in data


def _at_times(t: NDArray[np.float64], values: NDArray[np.float64], t0: float,
              unit: float = 1.0) -> dict[str, float]:
    """The values (in ``unit``) at the report times, where a sample falls on one."""
    out: dict[str, float] = {}
    if len(t) < 2:
        return out
    step = float(np.median(np.diff(t), overwrite_input=True))
    for when in REPORT_TIMES_S:
        i = int(np.searchsorted(t, t0 + when - 1e-9))
        if i < len(t) and abs(t[i] - (t0 + when)) < 0.5 * max(step, 1e-9):
            out[f'{when:g}'] = float(values[i] / unit)
    return out


def unwrapped_roll(
    data: dict[str, TopicData], odom_topic: str, roll_topic: str
) -> NDArray[np.float64]:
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


def flight_span(data: dict[str, TopicData]) -> tuple[float, float]:
    """Flight start stamp t0 and duration, s: from the truth, else the gimbal, else the IMU."""
    for topic in ('/truth/odom', '/gimbal/joint_states', '/gimbal/imu', '/imu/data'):
        td = data.get(topic)
        if td is not None and len(td):
            t = td['stamp']
            return float(t[0]), float(t[-1] - t[0])
    return math.nan, math.nan


def mean_spin(data: dict[str, TopicData], duration: float) -> float:
    """Mean roll rate, rad/s: the true one where recorded, else the roll gyro's."""
    for topic in ('/truth/imu', '/imu/data'):
        td = data.get(topic)
        if td is not None and len(td) >= 2:
            t, w = td['stamp'], td['angular_velocity'][:, 0]
            if topic == '/truth/imu':  # instantaneous rates: np.trapezoid's terms and sum
                terms = blockwise(lambda a, b, wa, wb: (b - a) * (wb + wa) / 2.0,
                                  t[:-1], t[1:], w[:-1], w[1:])
            else:  # interval averages
                terms = blockwise(lambda a, b, wb: wb * (b - a), t[:-1], t[1:], w[1:])
            total = float(np.sum(terms))
            release_mapped()
            return total / float(t[-1] - t[0])
    return math.nan


def _track_direction(odom: TopicData) -> NDArray[np.float64]:
    """Unit horizontal direction of the true track at each `/truth/odom` sample (east, north).

    The true velocity (the body-frame twist rotated to ENU), as Monte Carlo uses it
    (:func:`rollsf_ros.lane_metrics.track_direction`); a block of rows at a time.
    """
    start = odom['position'][:1]
    return blockwise(lambda q, v, p: track_direction(quat_rotate(q, v), p - start),
                     odom['orientation'], odom['linear_velocity'], odom['position'],
                     out=np.empty((len(odom), 2)))


def true_sf_error(rates: RateErrors) -> tuple[float, tuple[float, float] | None]:
    """Effective roll-gyro SF error: ∫measured ω_x / ∫true ω_x − 1, paired by stamp.

    Over the `/imu/data` sample intervals that `/truth/imu` covers (the truth interpolated
    onto their ends: the flight's pairing, :class:`RateErrors`), so that streams ending
    apart do not compare different spans.

    Returns:
        The SF error (NaN without both streams) and the span it covers (stamps s).
    """
    if not rates.usable or not len(rates.paired):
        return math.nan, None
    iv = rates.paired
    span = (float(iv.start_ns[0] * 1e-9), float(iv.end_ns[-1] * 1e-9))
    measured = blockwise(lambda r, dt: r * dt, iv.rate, rates.dt)
    error = effective_sf_error(measured, rates.swept)
    release_mapped()
    return error, span


Segment = tuple[float, float, float, float]
"""(start, end] in s of the bag's stamps, and the K and bias (rad/s) applied there."""


def rate_window_s(reports: dict[str, LaneReport]) -> float:
    """The span of every lane's rate error (:func:`rollsf_ros.lane_metrics.rate_window_s`), s."""
    return lane_metrics.rate_window_s(
        span[1] - span[0] for r in reports.values()
        if r.intervals and (span := r.intervals[-1].span_s) is not None)


def lanes_window(
    reports: dict[str, LaneReport], lane: LaneReport, t0: float
) -> list[Segment] | None:
    """The window of a lane's rate error: its last complete intervals, with their K and bias.

    The window spans the longest last interval of any lane (:func:`rate_window_s`: the same
    span for every lane of a flight, so a lane correcting every 0.1 s is judged beside a
    5 s one over the same 5 s, not over 0.1 s of ARW), made of the lane's own intervals,
    each with the K and bias applied in it (the previous interval's); for a lane without
    any (raw) another lane's, with K = 1, bias = 0. None when no interval is known.
    """
    own = bool(lane.intervals)
    ivs = lane.intervals or next((r.intervals for r in reports.values() if r.intervals), [])
    last = ivs[-1].span_s if ivs else None
    if last is None:
        return None
    span = rate_window_s(reports)
    end = last[1]
    segments: list[Segment] = []
    for i in range(len(ivs) - 1, -1, -1):
        times = ivs[i].span_s
        if times is None:
            break
        k, bias = 1.0, 0.0
        if own and i >= 1:
            before = ivs[i - 1]
            k = float(before.correction)
            bias = float(before.bias_dph if before.bias_dph is not None else 0.0) * DEG_PER_HOUR
        segments.insert(0, (t0 + times[0], t0 + times[1], k, bias))
        if end - times[0] >= span - 1e-9:
            break
    return segments


class RateErrors:
    """Effective roll-rate errors over windows of one flight, ppm (:meth:`__call__`).

    One function for a lane's last intervals (the K and bias it applied in each,
    :func:`lanes_window`) and for each interval's own estimate on its own interval
    (`simulated_dk_ppm`, the δK eq. 7 bounds): Σ(K·ω_x − bias)·dt / ∫ω_true dt − 1 on the
    `/imu/data` sample intervals in the window, with the truth interpolated onto their
    ends. The intervals are paired with the truth once for the flight (the pairing is
    interval by interval, so a window's pairs are the ones it would get alone) and each
    window's found by binary search: the cost is the window's samples, not the flight's.
    """

    def __init__(self, data: dict[str, TopicData]) -> None:
        """Pair the bag's `/imu/data` intervals with `/truth/imu` (NaN figures without)."""
        meas, true = data.get('/imu/data'), data.get('/truth/imu')
        self.usable = not (meas is None or true is None or len(meas) < 2 or len(true) < 2)
        if meas is None or true is None or not self.usable:
            return
        iv = imu_intervals(meas)
        self._first_start = float(iv.start_ns[0] * 1e-9)
        self._last_end = float(iv.end_ns[-1] * 1e-9)
        self._dt = iv.dt
        self._ends = StampIndex.of(iv.end)
        self.paired, self.swept = true_increments(iv, true)
        self._paired_end = self.paired.end
        self._paired_ends = StampIndex.of(self._paired_end)
        self.dt = self._paired_dt = self.paired.dt
        t_true = true['stamp']
        self._true_span = (float(t_true[0]), float(t_true[-1]))
        release_mapped()

    def __call__(self, window: Segment | list[Segment] | None) -> float:
        """The rate error over a window, ppm.

        NaN without the truth, and where the IMU and the truth together do not cover the
        window to within ``EARLY_PERIODS`` IMU periods at either end (a stream that ended
        in it).

        Args:
            window: Segments (start, end] in s, each with the K and bias (rad/s) applied
                there.

        Returns:
            The rate error, ppm (NaN where it cannot be computed).
        """
        segments = [window] if isinstance(window, tuple) else window
        if not segments or not self.usable:
            return math.nan
        start, end = segments[0][0], segments[-1][1]
        inside = self._ends.within(start + WINDOW_SLACK_S, end + WINDOW_SLACK_S)
        dt_inside = self._dt[inside]
        if len(dt_inside) < 2:
            return math.nan
        pairs = self._paired_ends.within(start + WINDOW_SLACK_S, end + WINDOW_SLACK_S)
        paired_end, dt = self._paired_end[pairs], self._paired_dt[pairs]
        # Both streams must cover the window to within the stream-completeness tolerance at
        # either end, or no figure (rather than one over a shorter span, said to be the
        # window's); samples lost inside it (a burst, even at its start) are left out of
        # both sums alike, so the ratio stands.
        slack = (EARLY_PERIODS + 0.5) * float(np.median(dt_inside))
        if (len(dt) < 2 or self._first_start > start + slack or self._last_end < end - slack
                or self._true_span[0] > start + slack or self._true_span[1] < end - slack):
            return math.nan
        ends = np.array([seg[1] for seg in segments]) + WINDOW_SLACK_S
        which = np.minimum(np.searchsorted(ends, paired_end, side='left'), len(segments) - 1)
        k = np.array([seg[2] for seg in segments])[which]
        bias = np.array([seg[3] for seg in segments])[which]
        rate = self.paired.rate[pairs]
        release_after(8 * (len(dt_inside) + 4 * len(dt)))
        return applied_rate_error(k, rate * dt, bias, dt, self.swept[pairs]) / PPM


@dataclass(frozen=True)
class FlightWindows:
    """The flight's streams indexed once, for the figures over each interval and span.

    Attributes:
        imu: `/imu/data`'s roll rate.
        gimbal: `/gimbal/imu`'s (the platform MEMS) rate.
        rate_error: The rate errors against the truth.
    """

    imu: RateWindows
    gimbal: RateWindows
    rate_error: RateErrors

    @classmethod
    def of(cls, data: dict[str, TopicData]) -> FlightWindows:
        """Index a bag's topics."""
        return cls(RateWindows(data.get('/imu/data')), RateWindows(data.get('/gimbal/imu')),
                   RateErrors(data))


def swept_angle(
    data: dict[str, TopicData], t0: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """|True roll angle| swept from the start, (flight time s, rad), from `/truth/imu`."""
    true = data.get('/truth/imu')
    if true is None or len(true) < 2:
        return None
    ns, swept = true_angle(true)
    return (blockwise(lambda t: np.asarray(t * 1e-9 - t0, dtype=np.float64), ns),
            blockwise(np.abs, swept))


def sins_minus_gs(
    data: dict[str, TopicData], lanes: list[str], t0: float, limit: float, max_gap_s: float
) -> tuple[dict[str, dict[str, Any]], dict[str, tuple[Any, Any]]]:
    """SINS − GS roll over the flight: the raw roll gyro's, and each lane's.

    On the `/imu/data` sample intervals with its lost samples bridged as the lanes bridge
    them (:func:`.pairing.bridged_intervals`): the raw SINS increment is ω_x·dt of each
    sample; the GS roll reference γ_GS = ∫ω_n dt − encoder (METHOD.md Fig. 2) is built on
    each gimbal stream's own stamps, its holes bridged as the estimator bridges them, and
    read at the ends of each IMU interval (:func:`.pairing.gs_reference`), so no stream
    needs another's stamps, rate or count. The difference is accumulated interval by
    interval; an interval is left out (counted in ``excluded_samples``) only where the
    reference or the SINS cannot be known there: overlapping a platform gyro sample at or
    above its range ``limit`` (the clipped rate misses the platform's motion), a hole of
    any stream longer than ``max_gap_s``, outside either gimbal stream's span. Bridged IMU
    samples are counted in ``bridged_samples``. Holes are bridged rather than left out
    because the reference's errors are angle errors (the encoder's ±20′ periodic error,
    its stamp jitter): they cancel between the increments only if the increments join up.
    Its end value over the SINS angle of the same intervals is the SF error the flight
    shows (eq. 2 over the flight).

    A lane's roll (its unwrapped Euler roll, equal to the integrated roll rate while
    pitch and yaw stay small) is known at its output stamps only; between two of them it
    is spread over the IMU intervals in proportion to the raw SINS increments (the lane
    integrates K·ω_x of the same bridged samples), so that it is compared over exactly the
    intervals the raw roll gyro is, from the raw difference at its first output: the raw
    lane's difference is the raw gyro's, whatever is left out. ``span_s`` is the flight
    time covered (first to last interval compared).
    """
    raw = _raw_difference(data, t0, limit, max_gap_s)
    release_mapped()  # the sensor streams' pages: what follows reads the lanes' only
    if raw is None:
        return {}, {}
    summary: dict[str, dict[str, Any]] = {'imu': raw.summary}
    series: dict[str, tuple[Any, Any]] = {'imu': raw.series}
    iv, used = raw.iv, raw.used
    if used is None:
        return summary, series
    # A lane's outputs within the compared span, or a stamp jitter's worth past either end
    # of it (the stream-completeness tolerance): a last output one jittered gimbal stamp
    # past the last compared interval is still compared (the intervals it adds are left
    # out, as for the raw gyro), not dropped for the one before it, a whole output step
    # short of the flight's end.
    slack = int(EARLY_PERIODS * np.median(blockwise(np.subtract, iv.end_ns, iv.start_ns),
                                          overwrite_input=True))
    release_mapped()
    first, last = iv.start_ns[used[0]] - slack, iv.end_ns[used[1]] + slack
    for name in lanes:
        lane = _lane_difference(data, name, raw, first, last, t0)
        if lane is not None:
            summary[name], series[name] = lane
    return summary, series


@dataclass(frozen=True)
class _RawDifference:
    """The raw roll gyro's SINS − GS over the flight, and what a lane's is compared on.

    Attributes:
        iv: The `/imu/data` intervals, lost samples bridged.
        gs: The GS roll reference.
        valid: The intervals compared.
        d_gs: The GS increment over each (0 where not compared), rad.
        diff: The raw SINS − GS at each interval's end, rad.
        used: The first and the last interval compared (None: none is).
        summary: Its figures (report.json `sins_minus_gs.imu`).
        series: (flight time s, difference °) for the plot.
    """

    iv: Intervals
    gs: GsReference
    valid: NDArray[np.bool_]
    d_gs: NDArray[np.float64]
    diff: NDArray[np.float64]
    used: tuple[int, int] | None
    summary: dict[str, Any]
    series: tuple[Any, Any]


def _raw_difference(data: dict[str, TopicData], t0: float, limit: float,
                    max_gap_s: float) -> _RawDifference | None:
    """The raw roll gyro's SINS − GS (:func:`sins_minus_gs`); None without the streams."""
    imu, joint, gimu = (data.get(t) for t in ESTIMATOR_INPUTS)
    if imu is None or joint is None or gimu is None or min(map(len, (imu, joint, gimu))) < 2:
        return None
    try:
        iv, bridged = bridged_intervals(imu, max_gap_s)
    except ValueError:
        return None
    gs = gs_reference(gimu, joint, iv, limit, max_gap_s)
    if gs is None:
        return None
    valid = blockwise(lambda known, gap: known & ~gap, gs.valid(iv), iv.after_gap,
                      dtype=np.bool_)
    d_sins = blockwise(lambda v, r, a, b: np.where(v, r, 0.0) * (b * 1e-9 - a * 1e-9),
                       valid, iv.rate, iv.start_ns, iv.end_ns)
    d_gs = blockwise(lambda v, a, b: np.where(v, gs(b) - gs(a), 0.0),
                     valid, iv.start_ns, iv.end_ns)
    diff = cumulative(blockwise(np.subtract, d_sins, d_gs))
    swept = float(np.sum(d_sins))
    del d_sins
    release_mapped()
    used = None
    if valid.any():
        used = int(np.argmax(valid)), len(valid) - 1 - int(np.argmax(valid[::-1]))
    t = iv.end
    summary = {
        'final_deg': float(diff[-1]) / DEG,
        'at_deg': _at_times(t, diff, t0, DEG),
        'apparent_sf_error_ppm': float(diff[-1]) / swept / PPM if swept else math.nan,
        'excluded_samples': int(np.count_nonzero(~valid)),
        'bridged_samples': int(np.count_nonzero(bridged)),
        'span_s': None if used is None else [float(iv.start_ns[used[0]] * 1e-9) - t0,
                                             float(t[used[1]]) - t0],
    }
    series = blockwise(lambda e: e - t0, t), blockwise(lambda d: d / DEG, diff)
    return _RawDifference(iv=iv, gs=gs, valid=valid, d_gs=d_gs, diff=diff, used=used,
                          summary=summary, series=series)


def _lane_difference(data: dict[str, TopicData], name: str, raw: _RawDifference,
                     first: int, last: int, t0: float
                     ) -> tuple[dict[str, Any], tuple[Any, Any]] | None:
    """A lane's SINS − GS, over the intervals the raw gyro's is (:func:`sins_minus_gs`).

    Args:
        data: The bag's topics.
        name: The lane.
        raw: The raw gyro's difference.
        first: The first output stamp compared, ns.
        last: The last, ns.
        t0: The flight's start, s.

    Returns:
        Its figures and (flight time s, difference °); None when no output is compared.
    """
    iv, gs, valid, d_gs, diff = raw.iv, raw.gs, raw.valid, raw.d_gs, raw.diff
    odom = data[f'/{name}/sins/odom']
    roll = unwrapped_roll(data, f'/{name}/sins/odom', f'/{name}/sins/roll')
    keep = (odom['stamp_ns'] >= first) & (odom['stamp_ns'] <= last) & np.isfinite(roll)
    if not keep.any():
        return None
    o_ns, o_roll = odom['stamp_ns'][keep], roll[keep]
    anchor = float(at(iv.end_ns, diff, o_ns[:1])[0])
    lane_diff = np.full(len(o_ns), anchor)
    # The intervals within the outputs' span: a run of them (both ends increase).
    inside = slice(int(np.searchsorted(iv.start_ns, o_ns[0], side='left')),
                   int(np.searchsorted(iv.end_ns, o_ns[-1], side='right')))
    if len(o_ns) >= 2 and inside.stop > inside.start:
        g_o = by_span(gs.sins_roll, gs.sins_ns, o_ns)
        step = blockwise(
            lambda start, end, v, d: np.where(
                v, (_lane_roll(gs, o_ns, o_roll, g_o, end)
                    - _lane_roll(gs, o_ns, o_roll, g_o, start)), 0.0) - d,
            iv.start_ns[inside], iv.end_ns[inside], valid[inside], d_gs[inside])
        knots = long_empty(len(step) + 1, np.int64)
        knots[0], knots[1:] = o_ns[0], iv.end_ns[inside]
        values = blockwise(lambda v: anchor + v, running_sum(step))
        lane_diff = by_span(lambda when: at(knots, values, when), knots, o_ns)
    tl = o_ns * 1e-9
    summary = {
        'final_deg': float(lane_diff[-1]) / DEG,
        'at_deg': _at_times(tl, lane_diff, t0, DEG),
        'span_s': [float(tl[0]) - t0, float(tl[-1]) - t0],
    }
    return summary, (tl - t0, lane_diff / DEG)


def _lane_roll(
    gs: GsReference,
    o_ns: NDArray[np.int64],
    o_roll: NDArray[np.float64],
    g_o: NDArray[np.float64],
    when_ns: NDArray[np.int64],
) -> NDArray[np.float64]:
    """A lane's roll between its output stamps, shaped by the raw SINS roll γ_B there.

    ``g_o`` is γ_B at the output stamps (``gs.sins_roll(o_ns)``, read once per lane).

    Within an output step the lane's increment is split as γ_B's is (the lane integrates
    K·ω_x of the same samples, K constant but for a correction inside the step); where γ_B
    does not change (no spin), in proportion to time.
    """
    m = np.clip(np.searchsorted(o_ns, when_ns, side='left'), 1, len(o_ns) - 1)
    g_span = g_o[m] - g_o[m - 1]
    t_span = (o_ns[m] - o_ns[m - 1]).astype(np.float64)
    moving = np.abs(g_span) > 1e-12
    by_sins = (gs.sins_roll(when_ns) - g_o[m - 1]) / np.where(moving, g_span, 1.0)
    by_time = (when_ns - o_ns[m - 1]) / np.where(t_span > 0, t_span, 1.0)
    frac = np.where(moving, by_sins, by_time)
    return np.asarray(o_roll[m - 1] + (o_roll[m] - o_roll[m - 1]) * frac, dtype=np.float64)


def residual_rate_series(data: dict[str, TopicData], t0: float) -> tuple[Any, Any] | None:
    """Platform MEMS rate ω_n (°/s) against flight time, from `/gimbal/imu` (for the plot).

    The measured (clipped) rate: the bag has no true platform rate (`/gimbal/residual_rate`
    mirrors the same reading at the output rate).
    """
    gimu = data.get('/gimbal/imu')
    if gimu is None or len(gimu) < 2:
        return None
    return (blockwise(lambda t: t - t0, gimu['stamp']),
            blockwise(lambda w: w / DEG, gimu['angular_velocity'][:, 0]))


def saturation(data: dict[str, TopicData], t0: float, limit: float) -> dict[str, Any]:
    """Platform MEMS samples at or above its range, and the spans they form."""
    gimu = data.get('/gimbal/imu')
    if gimu is None or not len(gimu):
        return {}
    size = blockwise(np.abs, gimu['angular_velocity'][:, 0])
    t = gimu['stamp']
    hit = blockwise(lambda r: r >= limit, size, dtype=np.bool_)
    starts, ends = runs(hit)
    return {
        'range_dps': limit / DEG,
        'samples': int(hit.sum()),
        'share_pct': 100.0 * float(hit.mean()),
        'max_abs_rate_dps': float(np.nanmax(block_maxima(size))) / DEG,
        'span_count': int(starts.size),
        'spans': [
            {'t_start_s': float(t[a]) - t0, 't_end_s': float(t[b]) - t0}
            for a, b in zip(starts[:LISTED], ends[:LISTED], strict=True)
        ],
    }


def lane_truth(
    lane: LaneReport, data: dict[str, TopicData], roll_truth: NDArray[np.float64], t0: float
) -> tuple[Any, Any] | None:
    """A lane against the truth at the lane's output stamps, into ``lane``.

    The truth is interpolated onto the lane's stamps within its span (exact where the two
    share stamps, as in a simulated run), so a lane on another rate or clock is compared
    too. Its errors at the report times, the final one, and the largest after the first
    accepted correction.

    Returns:
        (flight time s, roll error °) for the plot; None where no lane output falls within
        the truth's span.
    """
    truth, odom = data['/truth/odom'], data[f'/{lane.name}/sins/odom']
    roll_lane = unwrapped_roll(data, f'/{lane.name}/sins/odom', f'/{lane.name}/sins/roll')
    tns = truth['stamp_ns']
    inside = (odom['stamp_ns'] >= tns[0]) & (odom['stamp_ns'] <= tns[-1])
    if not inside.any():
        return None
    ns = odom['stamp_ns'][inside]
    t = odom['stamp'][inside]
    heading = _track_direction(truth)

    def errors(when: NDArray[np.int64], position: NDArray[np.float64],
               roll: NDArray[np.float64]) -> NDArray[np.float64]:
        """Roll error °, cross-track and vertical error m, at a block of lane outputs."""
        roll_err = (roll - at(tns, roll_truth, when)) / DEG
        true_pos = np.column_stack([at(tns, truth['position'][:, k], when) for k in range(3)])
        dpos = position - true_pos
        u = np.column_stack([at(tns, heading[:, k], when) for k in range(2)])
        u /= np.linalg.norm(u, axis=1, keepdims=True)  # between samples: a unit vector again
        return np.column_stack((roll_err, cross_track(dpos, u), dpos[:, 2]))

    rows = blockwise(errors, ns, odom['position'][inside], roll_lane[inside],
                     out=np.empty((len(ns), 3)))
    roll_err, lateral, vertical = rows[:, 0].copy(), rows[:, 1].copy(), rows[:, 2].copy()
    del rows
    lane.roll_error_deg = _at_times(t, roll_err, t0)
    lane.lateral_error_m = _at_times(t, lateral, t0)
    lane.vertical_error_m = _at_times(t, vertical, t0)
    lane.final_roll_error_deg = float(roll_err[-1])
    lane.final_lateral_error_m = float(lateral[-1])
    lane.final_vertical_error_m = float(vertical[-1])
    first = next(
        (iv.t_end_s for iv in lane.intervals if iv.accepted and iv.t_end_s is not None),
        None,
    )
    # not recorded (an interrupted run's lone odometry message): NaN, left out
    after = after_first_correction(t - t0, first, corrected=is_corrected(data, lane.name))
    lane.max_roll_error_after_first_deg = worst_roll_error(roll_err, after & np.isfinite(roll_err))
    return t - t0, roll_err
