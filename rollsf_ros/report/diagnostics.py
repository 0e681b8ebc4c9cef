"""`/diagnostics` read back: each interval's verdict and filter figures, every warning.

The report holds each message as :func:`held_diagnostics` reduces it while the bag is read:
a status and its typed key-values as :class:`Held` mappings (their keys shared), not a dict
per key-value, nor a dict each: an aided lane says one status per interval, ten a second,
for the whole flight.
"""

from __future__ import annotations

import functools
import math
import sys
from array import array
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.models.units import DEG, DEG_PER_HOUR, PPM
from rollsf_ros.report.fmt import fmt
from rollsf_ros.report.model import Estimate, Interval, LaneReport
from rollsf_ros.topics import COMMON_TOPICS, KALMAN_DIAGNOSTICS, diagnostic_values

if TYPE_CHECKING:
    from collections.abc import Iterator

    from rollsf_ros.bag import TopicData


__all__ = [
    'Held',
    'ground_calibration',
    'held_diagnostics',
    'lane_from_topics',
    'rejections',
]


class Held(Mapping[str, Any]):
    """A read-only mapping held packed: its floats in an array, its other values in a tuple.

    A status of an aided lane has thirty key-values, ten a second for the whole flight: a
    dict each is ≈ 1.5 KB with its values; a tuple of Python floats, ≈ 0.9 KB; packed (8
    bytes a float, beside the one layout of its keys), ≈ 0.5 KB. A value reads back as it
    was given (a float with its bits; an int, a bool, a text or a NumPy scalar as it was).
    """

    __slots__ = ('_floats', '_layout', '_others')

    def __init__(self, items: Mapping[str, Any]) -> None:
        values = tuple(items.values())
        packed = tuple(type(v) is float for v in values)  # not bool, int or np.float64
        self._layout = _layout(tuple(items), packed)
        floats = [v for v, p in zip(values, packed, strict=True) if p]
        self._floats: array[float] | tuple[()] = array('d', floats) if floats else ()
        self._others = tuple(_shared(v) for v, p in zip(values, packed, strict=True) if not p)

    def __getitem__(self, key: str) -> Any:
        is_float, i = self._layout[key]
        return self._floats[i] if is_float else self._others[i]

    def __iter__(self) -> Iterator[str]:
        return iter(self._layout)

    def __len__(self) -> int:
        return len(self._layout)

    def __repr__(self) -> str:
        return repr(dict(self))


def _shared(value: Any) -> Any:
    """A text as the one copy of it (a node's name, a verdict: the same in every status)."""
    return sys.intern(value) if type(value) is str else value


@functools.lru_cache(maxsize=256)
def _layout(keys: tuple[str, ...], packed: tuple[bool, ...]) -> dict[str, tuple[bool, int]]:
    """Each key's place: in the floats or the others, and where (one for a bag's few kinds)."""
    places: dict[str, tuple[bool, int]] = {}
    counts = [0, 0]
    for key, is_float in zip(keys, packed, strict=True):
        places[key] = (is_float, counts[is_float])
        counts[is_float] += 1
    return places


def held_diagnostics(msgtype: str, message: dict[str, Any]) -> Any:
    """What the report holds of a message read as dicts (``read_bag``'s ``keep_message``).

    A DiagnosticArray as its statuses (a tuple) of name, level (an int), message and
    key-values typed as the topic contract says (:func:`rollsf_ros.topics.diagnostic_values`;
    a repeated key: its last value), the message, each status and its key-values a
    :class:`Held` mapping; any other type as read.
    """
    if msgtype != COMMON_TOPICS['/diagnostics']:
        return message
    return Held({'status': tuple(
        Held({'name': status.get('name'), 'level': _level(status),
              'message': status.get('message'),
              'values': Held(diagnostic_values(
                  (sys.intern(str(kv.get('key'))), str(kv.get('value', '')))
                  for kv in status.get('values', [])))})
        for status in message.get('status', []))})


def _level(status: dict[str, Any]) -> int:
    level = status.get('level', 0)
    return int(level[0]) if isinstance(level, bytes | bytearray) else int(level)


def lane_from_topics(data: dict[str, TopicData], name: str) -> LaneReport:
    """A lane's intervals, K and bias from its topics, each interval's verdict from `/diagnostics`.

    Args:
        data: The bag's topics.
        name: The lane.

    Returns:
        The lane with its intervals, final K and bias, rejected count and (a Kalman lane)
        its last accepted estimate; the figures against the truth are not yet in it.
    """
    k_topic = data.get(f'/{name}/sf/correction')
    if k_topic is None or not len(k_topic):
        return LaneReport(name=name)
    ks = k_topic['data']
    e_topic = data.get(f'/{name}/sf/error')
    errs = e_topic['data'] if e_topic is not None else np.full(len(ks), math.nan)
    verdicts = _verdicts(data, f'/{name}/sf_corrector')
    b_topic = data.get(f'/{name}/sf/bias')
    biases = b_topic['data'] if b_topic is not None else np.empty(0)
    intervals: list[Interval] = []
    said_rejected = 0
    for i, k in enumerate(ks):
        # The n-th K is the n-th interval's (a rejected interval is published with K held).
        said = verdicts.get(i + 1)
        verdict = {'level': said[0], **said[1]} if said is not None else {}
        t_end, t_start = verdict.get('t_end'), verdict.get('t_start')
        accepted = verdict['level'] == 0 if verdict else None
        said_rejected += accepted is False
        if 'accepted' in verdict:
            accepted = bool(verdict['accepted'])
        intervals.append(Interval(
            index=i + 1,
            # The corrector reports interval times from its t0 (the first gimbal sample):
            # never a stamp minus t0, which a bag stamped in wall-clock time turned into
            # −1.4e9 s.
            t_end_s=float(t_end) if isinstance(t_end, float) else None,
            correction=float(k),
            sf_error_ppm=float(errs[i]) / PPM if i < len(errs) else math.nan,
            accepted=accepted,
            reason=verdict.get('reason') or '',
            bias_dph=float(biases[i]) / DEG_PER_HOUR if i < len(biases) else None,
            t_start_s=float(t_start) if isinstance(t_start, float) else None,
            filter=Held({key: verdict.get(key) for key in KALMAN_DIAGNOSTICS})
            if 'separable' in verdict else None,
        ))
    last = next((iv for iv in reversed(intervals) if iv.accepted and iv.filter is not None),
                None)
    return LaneReport(
        name=name,
        final_correction=float(ks[-1]),
        intervals=intervals,
        rejected_intervals=said_rejected,
        final_bias_dph=float(biases[-1]) / DEG_PER_HOUR if len(biases) else 0.0,
        estimate=_estimate(last.filter) if last is not None and last.filter is not None
        else None,
    )


def _verdicts(data: dict[str, TopicData], corrector: str
              ) -> dict[int, tuple[int, dict[str, Any]]]:
    """A corrector's interval statuses on `/diagnostics`: interval → level and key-values.

    The held key-values themselves, not a copy each: an aided lane has 36 000 an hour.
    """
    verdicts: dict[int, tuple[int, dict[str, Any]]] = {}
    diag = data.get('/diagnostics')
    for msg in diag.messages if diag is not None else ():
        for status in msg.get('status', []):
            if status.get('name') != corrector:
                continue
            values = status['values']
            if isinstance(values.get('interval'), int):
                verdicts[values['interval']] = (status['level'], values)
    return verdicts


def _estimate(f: Mapping[str, Any]) -> Estimate:
    """The filter's figures of an interval in report units, and what may be said of them."""

    def num(key: str, scale: float) -> float:
        v = f.get(key)
        return float(v) / scale if isinstance(v, int | float) else math.nan

    bias, bias_sigma = num('bias_estimate', DEG_PER_HOUR), num('bias_sigma', DEG_PER_HOUR)
    effective, effective_sigma = num('effective_sf_error', PPM), num('effective_sf_sigma', PPM)
    rate, corr = num('mean_rate', DEG), num('sf_bias_correlation', 1.0)
    separable = bool(f.get('separable'))
    if separable:
        statement = (
            f'SF and bias separately observable (corr {corr:.2f}): '
            f'bias {fmt(bias)} ± {fmt(bias_sigma)} °/h (1σ, '
            'including the GS bias it cannot be told from)'
        )
    else:
        statement = (
            f'SF and bias not separately observable (corr {corr:.3f}; '
            'constant spin: only their sum is): effective SF error '
            f'{fmt(effective)} ± {fmt(effective_sigma)} ppm (1σ) at {fmt(rate)} °/s'
        )
    return Estimate(
        sf_error_ppm_sigma=num('sf_sigma', PPM),
        bias_dph=bias,
        bias_dph_sigma=bias_sigma,
        effective_sf_error_ppm=effective,
        effective_sf_error_ppm_sigma=effective_sigma,
        mean_rate_dps=rate,
        sf_bias_correlation=corr,
        separable=separable,
        roll_sigma_deg=num('roll_sigma', DEG),
        nis=num('nis', 1.0),
        statement=statement,
        timing_statement=_timing_statement(f),
    )


def _timing_statement(f: Mapping[str, Any]) -> str:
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
            if status['level'] > 0:
                out.append({'node': status.get('name'), 'message': status.get('message')})
    return out


def ground_calibration(data: dict[str, TopicData]) -> dict[str, Any]:
    """The gimbal board's pre-launch SF calibration, if it said one (ppm; {}: none)."""
    diag = data.get('/diagnostics')
    for msg in diag.messages if diag is not None else ():
        for status in msg.get('status', []):
            values = status['values']
            if 'ground_sf_error' not in values:
                continue  # the one status that says it
            sf, sigma = values.get('ground_sf_error'), values.get('ground_sf_sigma')
            if isinstance(sf, float) and isinstance(sigma, float):
                return {'node': status.get('name'),
                        'duration_s': values.get('ground_calibration_s'),
                        'periods': values.get('ground_periods'),
                        'sf_error_ppm': sf / PPM, 'sf_sigma_ppm': sigma / PPM}
    return {}
