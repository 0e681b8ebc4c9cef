"""`/diagnostics` read back: each interval's verdict and filter figures, every warning."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.fmt import (
    fmt,
)
from rollsf_ros.report.model import (
    LaneReport,
)
from rollsf_ros.topics import KALMAN_DIAGNOSTICS, diagnostic_values

if TYPE_CHECKING:
    from rollsf_ros.bag import TopicData


__all__ = [
    'ground_calibration',
    'lane_intervals',
    'rejections',
]


def _status_values(status: dict[str, Any]) -> dict[str, Any]:
    """A DiagnosticStatus's key-values, typed as the topic contract says."""
    return diagnostic_values(
        (str(kv.get('key')), str(kv.get('value', ''))) for kv in status.get('values', []))


def _level(status: dict[str, Any]) -> int:
    level = status.get('level', 0)
    return int(level[0]) if isinstance(level, bytes | bytearray) else int(level)


def lane_intervals(lane: LaneReport, data: dict[str, TopicData], t0: float) -> None:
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
        # corrector time, as t_end (its t0 is the flight's, to a sample): never a stamp
        # minus t0, which a bag stamped in wall-clock time turned into −1.4e9 s
        iv['t_start_s'] = (
            float(verdict['t_start']) if isinstance(verdict.get('t_start'), float) else None
        )
        if 'accepted' in verdict:
            iv['accepted'] = bool(verdict['accepted'])
        if 'separable' in verdict:
            iv['filter'] = {k: verdict.get(k) for k in KALMAN_DIAGNOSTICS}
    last = next((iv for iv in reversed(lane.intervals) if iv['accepted'] and 'filter' in iv), None)
    if last is not None:
        lane.estimate = _estimate(last['filter'])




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
            f'bias {fmt(out["bias_dph"])} ± {fmt(out["bias_dph_sigma"])} °/h (1σ, '
            'including the GS bias it cannot be told from)'
        )
    else:
        out['statement'] = (
            f'SF and bias not separately observable (corr {out["sf_bias_correlation"]:.3f}; '
            'constant spin: only their sum is): effective SF error '
            f'{fmt(out["effective_sf_error_ppm"])} ± {fmt(out["effective_sf_error_ppm_sigma"])}'
            f' ppm (1σ) at {fmt(out["mean_rate_dps"])} °/s'
        )
    out['timing_statement'] = _timing_statement(f)
    return out


def _timing_statement(f: dict[str, Any]) -> str:
    """What the filter could see of the gimbal's time offset and clock drift, in words."""
    said = []
    sig_t = f.get('time_offset_sigma')
    if isinstance(sig_t, float) and sig_t > 0.0:
        dt = f.get('time_offset')
        if f.get('time_offset_observed') is True and isinstance(dt, float):
            said.append(f'gimbal time offset left after the calibration {fmt(dt * 1e6)} ± '
                        f'{fmt(sig_t * 1e6)} µs (1σ; observed: the spin changed)')
        else:
            said.append(f'gimbal time offset not observable (constant spin: a constant roll '
                        f'offset, merged with the encoder\'s zero offset, harmless to the SF); '
                        f'its prior kept, σ {fmt(sig_t * 1e6)} µs')
    sig_r = f.get('clock_drift_sigma')
    if isinstance(sig_r, float) and sig_r > 0.0:
        r = f.get('clock_drift')
        if f.get('drift_observed') is True and isinstance(r, float):
            said.append(f'gimbal clock drift {fmt(r / PPM)} ± {fmt(sig_r / PPM)} ppm (1σ; '
                        'told apart from the SF error by the varying spin)')
        else:
            corr = f.get('drift_sf_correlation')
            said.append('gimbal clock drift not told apart from the SF error (corr '
                        f'{fmt(corr) if isinstance(corr, float) else "?"}: at constant spin '
                        'a drift r is an SF error of r, and the lane\'s K carries it)')
    else:
        said.append('gimbal clock drift not estimated (one clock assumed): a drift r of the '
                    'gimbal\'s stamps against the IMU\'s would read as an SF error of r at '
                    'constant spin (20 ppm: 0.072 °/s of roll at 3600 °/s)')
    return '; '.join(said)


def rejections(data: dict[str, TopicData]) -> list[dict[str, Any]]:
    """Every WARN or ERROR status on `/diagnostics`, in order: its node and message."""
    diag = data.get('/diagnostics')
    out: list[dict[str, Any]] = []
    if diag is None:
        return out
    for msg in diag.messages:
        for status in msg.get('status', []):
            if _level(status) > 0:
                out.append({'node': status.get('name'), 'message': status.get('message')})
    return out


def ground_calibration(data: dict[str, TopicData]) -> dict[str, Any]:
    """The gimbal board's pre-launch SF calibration, if it said one (ppm; {}: none)."""
    diag = data.get('/diagnostics')
    for msg in diag.messages if diag is not None else ():
        for status in msg.get('status', []):
            if not any(kv.get('key') == 'ground_sf_error' for kv in status.get('values', [])):
                continue  # the one status that says it; every other left unparsed
            values = _status_values(status)
            sf, sigma = values.get('ground_sf_error'), values.get('ground_sf_sigma')
            if isinstance(sf, float) and isinstance(sigma, float):
                return {'node': status.get('name'),
                        'duration_s': values.get('ground_calibration_s'),
                        'periods': values.get('ground_periods'),
                        'sf_error_ppm': sf / PPM, 'sf_sigma_ppm': sigma / PPM}
    return {}
