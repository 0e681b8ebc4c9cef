"""Figures computed over a bag's arrays: rolls, spans, SF and rate errors, SINS − GS, gaps."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models.estimators import GAP_FACTOR, gs_roll
from rollsf_ros.models.rotation import quat_to_rpy
from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.contract import (
    ESTIMATOR_INPUTS,
)
from rollsf_ros.report.model import (
    LISTED,
    REPORT_TIMES_S,
    LaneReport,
)

if TYPE_CHECKING:

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData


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
