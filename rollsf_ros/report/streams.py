"""Per-stream timing found in a bag, and what each stream covers of the flight.

The flight is what `/imu/data` covers (its first sample averages the period before its
stamp) joined with `/clock`'s span; without either, every stamped stream's. Each stamped
stream (`header.stamp`: Imu, JointState, Odometry) is reported as it is: its count, span,
mean rate (steps over span), the distribution of its stamp steps (median, p1, p99, max),
its sample period fitted to the stamps (:func:`~rollsf_ros.estimation.timebase.fit_period`,
the one the lanes integrate over), the stamp-step jitter, the offset of its stamps on
`/imu/data`'s grid, and its losses counted against the fitted period (the samples missing
in steps of two periods or more) only where the stream is regular
(:data:`~rollsf_ros.estimation.timebase.IRREGULAR_RESIDUAL`); an irregular stream gets no
loss count. A stream that starts or ends more than ``EARLY_PERIODS`` of its own periods
inside the flight is incomplete: the report says so, and leaves out the figures that would
be judged at its last sample.

Each stamped stream's clock is measured against the bag's log time, the recorder's receive
clock (:func:`stream_clocks`, :func:`~rollsf_ros.estimation.clock.measure_clock`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag.spill import release
from rollsf_ros.estimation.clock import measure_clock
from rollsf_ros.estimation.timebase import BLOCK, ascending, fit_period, increasing, steps_above
from rollsf_ros.report.model import LISTED
from rollsf_ros.topics import SENSOR_TOPICS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData

__all__ = [
    'EARLY_PERIODS',
    'GIMBAL_STREAMS',
    'flight_window',
    'grid_offset',
    'stamped_topics',
    'stream_clocks',
    'stream_timing',
]


GIMBAL_STREAMS = ('/gimbal/joint_states', '/gimbal/imu')
"""The gimbal board's stamped streams, whose clock is also given against the IMU's."""
EARLY_PERIODS = 2.0
"""A stream ending (starting) more than this many of its own periods before the flight's
end (after its start, beyond its first period) is incomplete."""


def flight_window(data: dict[str, TopicData]) -> tuple[int, int] | None:
    """The flight's span, stamps ns: `/imu/data`'s coverage joined with `/clock`'s span."""
    ends: list[tuple[int, int]] = []
    imu = data.get('/imu/data')
    if imu is not None and len(imu) >= 2:
        ns = imu['stamp_ns']
        period = fit_period(ns, read=lambda: release([ns])).period_ns
        ends.append((int(ns[0] - round(period)), int(ns[-1])))
        release([ns])
    clock = data.get('/clock')
    if clock is not None and len(clock) and 'clock_ns' in clock.arrays:
        ends.append((int(clock['clock_ns'][0]), int(clock['clock_ns'][-1])))
    if not ends:
        ends = [
            (int(td['stamp_ns'][0]), int(td['stamp_ns'][-1]))
            for td in data.values()
            if 'stamp_ns' in td.arrays and len(td)
        ]
    if not ends:
        return None
    return min(a for a, _ in ends), max(b for _, b in ends)


def stamped_topics(data: dict[str, TopicData]) -> list[str]:
    """Topics with header stamps: the sensor streams first (graph order), then the rest."""
    order = list(SENSOR_TOPICS)
    stamped = [t for t, td in data.items() if 'stamp_ns' in td.arrays]
    return sorted(stamped, key=lambda t: (0, order.index(t), '') if t in order else (1, 0, t))


def grid_offset(stamps_ns: NDArray[np.int64], grid_ns: NDArray[np.int64],
                own_period_ns: float | None = None) -> float:
    """Offset of a stream's stamps on another's regular grid, s, in (−P/2, P/2].

    P is the finer of the grid's period and the stream's own (``own_period_ns``): a 2 kHz
    encoder on a 1 kHz grid has samples on both halves of each grid interval, and only its
    offset modulo its own 500 µs can be told (310 µs late reads −190 µs: the same stamps).
    The difference of each stamp to the nearest grid stamp, modulo P. Its
    median would break where the offset is near ±P/2 (or near 0 with jitter: the
    differences then wrap to both ends), so the differences are first centred on their
    circular mean and the median is taken of the unwrapped ones: robust to lost samples
    and outliers, and to the wrap. A stream late by 310 µs on a 1 kHz grid gives 310 µs;
    on the same stamps 0. Only stamps within the grid's span count.

    Returns:
        The offset, s (NaN where no stamp falls within the grid's span).
    """
    if len(grid_ns) < 2:
        return math.nan
    grid_period = float(np.median(np.diff(grid_ns), overwrite_input=True))
    period = min(grid_period, own_period_ns or grid_period)
    release([grid_ns])  # what the median's steps read: the stamps are read next
    within = ((stamps_ns >= grid_ns[0] - grid_period / 2)
              & (stamps_ns <= grid_ns[-1] + grid_period / 2))
    if not within.any():
        return math.nan
    first, end = int(np.argmax(within)), within.size - int(np.argmax(within[::-1]))
    # Ascending stamps are within in one run: a view of it, not a copy of the stamps.
    inside = stamps_ns[first:end] if within[first:end].all() else stamps_ns[within]
    del within
    # Each value is its own stamp's: formed a block at a time into the arrays the means
    # and the median need whole (two of the stamps' length), the same as whole; the
    # mapped stamps and grid read for a block leave the resident set after it.
    d = np.empty(inside.size)
    for a in range(0, inside.size, BLOCK):
        d[a : a + BLOCK] = _nearest(inside[a : a + BLOCK], grid_ns)
        release([inside, grid_ns])
    wave = np.empty_like(d)
    means = []
    for turn in (np.sin, np.cos):
        for a in range(0, d.size, BLOCK):
            turn(2.0 * np.pi * d[a : a + BLOCK] / period, out=wave[a : a + BLOCK])
        means.append(np.mean(wave))
    del wave
    centre = period / (2.0 * np.pi) * math.atan2(means[0], means[1])
    unwrapped = np.subtract(d, centre, out=d)  # (d − centre + P/2) % P − P/2 + centre
    np.add(unwrapped, period / 2, out=unwrapped)
    np.remainder(unwrapped, period, out=unwrapped)
    np.subtract(unwrapped, period / 2, out=unwrapped)
    np.add(unwrapped, centre, out=unwrapped)
    offset = float(np.median(unwrapped, overwrite_input=True))
    offset = (offset + period / 2) % period - period / 2  # back into (−P/2, P/2]
    return offset * 1e-9


def _nearest(stamps_ns: NDArray[np.int64], grid_ns: NDArray[np.int64]) -> NDArray[np.float64]:
    """Each stamp less the grid stamp nearest it (the earlier one on a tie), ns."""
    j = np.clip(np.searchsorted(grid_ns, stamps_ns), 1, len(grid_ns) - 1)
    before, after = stamps_ns - grid_ns[j - 1], stamps_ns - grid_ns[j]
    return np.where(np.abs(before) <= np.abs(after), before, after).astype(np.float64)


def stream_timing(
    data: dict[str, TopicData], t0: float, flight: tuple[int, int] | None
) -> dict[str, dict[str, Any]]:
    """Timing, losses and coverage of every stamped stream (times are flight time, s).

    Args:
        data: The bag's topics.
        t0: Stamp of the flight start (flight time 0), s.
        flight: The flight's span, ns (:func:`flight_window`).

    Returns:
        Per topic: count, span_s, rate_hz, period_s, jitter_s (std of the steps that are
        not gaps), offset_s (on `/imu/data`'s grid), gaps (count, missing_samples,
        sample_period_s, the first ``LISTED`` with their flight time) and, where it starts
        late or ends early, ``incomplete`` (reason, span, samples missing at the ends).
    """
    imu = data.get('/imu/data')
    grid = imu['stamp_ns'] if imu is not None and len(imu) >= 2 else None
    out: dict[str, dict[str, Any]] = {}
    for topic in stamped_topics(data):
        entry = _timing(data[topic]['stamp_ns'], t0, flight, grid,
                        on_grid=topic == '/imu/data')
        release([data[topic]['stamp_ns'], *([] if grid is None else [grid])])
        out[topic] = entry
    return out


def _timing(ns: NDArray[np.int64], t0: float, flight: tuple[int, int] | None,
            grid: NDArray[np.int64] | None, *, on_grid: bool) -> dict[str, Any]:
    """One stream's entry of :func:`stream_timing` (``on_grid``: it is the grid, offset 0)."""
    entry: dict[str, Any] = {'count': len(ns)}
    if not len(ns):
        if flight is not None:
            entry['incomplete'] = {'reason': 'no message recorded', 'span': None}
        return entry
    entry['span_s'] = [float(ns[0]) * 1e-9 - t0, float(ns[-1]) * 1e-9 - t0]
    if not ascending(ns, strict=True):
        ns = ns[increasing(ns)]  # another topic than the sensors' may repeat its stamps
    if len(ns) < 2:
        return entry
    fit = fit_period(ns, read=lambda: release([ns]))
    steps = np.diff(ns)
    release([ns])  # what the steps read
    where = steps_above(fit.count, 1)
    missing = (fit.count[where + 1] - fit.count[where] - 1).tolist()
    period, regular = fit.period_ns, fit.regular
    del fit  # its count: the grid offset below needs room of the stamps' length
    entry['rate_hz'] = 1e9 / period
    entry['mean_rate_hz'] = (len(ns) - 1) * 1e9 / float(ns[-1] - ns[0])
    entry['period_s'] = period * 1e-9
    kept = steps if not where.size else np.delete(steps, where)
    jitter = float(np.std(kept)) * 1e-9 if kept.size else math.nan
    del kept
    entry['steps_s'] = {name: float(v) * 1e-9 for name, v in zip(
        ('p1', 'median', 'p99', 'max'),
        np.percentile(steps, [1, 50, 99, 100], overwrite_input=True), strict=True)}
    del steps
    entry['regular'] = regular
    entry['jitter_s'] = jitter
    if grid is not None:
        entry['offset_s'] = 0.0 if on_grid else grid_offset(ns, grid, period)
    entry['gaps'] = {
        'count': int(where.size) if regular else None,
        'missing_samples': sum(missing) if regular else None,
        'sample_period_s': period * 1e-9,
        'first': [
            {'t_s': float(ns[i]) * 1e-9 - t0, 'missing': int(m)}
            for i, m in zip(where[:LISTED], missing[:LISTED], strict=True)
        ],
    }
    if flight is not None:
        said = _coverage(ns, period, flight, t0)
        if said:
            entry['incomplete'] = said
    return entry


def _coverage(
    ns: NDArray[np.int64], period: float, flight: tuple[int, int], t0: float
) -> dict[str, Any] | None:
    """How a stream falls short of the flight at either end (None: it covers it)."""
    start, end = flight
    late = float(ns[0] - start) - period  # its first sample may average the period before
    early = float(end - ns[-1])
    reasons = []
    missing = 0
    if late > EARLY_PERIODS * period:
        reasons.append(f'starts at {float(ns[0]) * 1e-9 - t0:.3f} s')
        missing += round(late / period)
    if early > EARLY_PERIODS * period:
        reasons.append(
            f'ends at {float(ns[-1]) * 1e-9 - t0:.3f} s of a {(end * 1e-9 - t0):.3f} s flight'
        )
        missing += round(early / period)
    if not reasons:
        return None
    return {
        'reason': ' and '.join(reasons),
        'span': [float(ns[0]) * 1e-9 - t0, float(ns[-1]) * 1e-9 - t0],
        'missing_samples': missing,
    }


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def stream_clocks(data: dict[str, TopicData]) -> dict[str, dict[str, Any]]:
    """Each stamped stream's clock against the bag's log time (the host's receive clock).

    Measured on every message as recorded (repeated and backward stamps too: the pairs are
    taken in stamp order, so a host clock set back during the recording is seen as such).
    The offsets are given at the bag's first log time (of the stamped streams), so the
    streams' offsets compare. The gimbal's streams also get their rate against the IMU's,
    the difference of the two rates (σ of the two in quadrature).

    Args:
        data: The bag's topics.

    Returns:
        Per stamped topic: ``clock_rate_ppm`` (the stamps' clock fast against the log
        time, ppm), ``clock_rate_sigma_ppm`` (1σ), ``clock_offset_s`` (receive − stamp on
        the lower envelope: the least latency less the board's offset), each None when not
        measurable; ``clock_note`` (why not, or why a segment is not) and
        ``clock_steps_back_s`` (the log time stepped back by so much) where there is one;
        ``clock_rate_halves_ppm`` and ``clock_rate_halves_sigma_ppm`` (the first and
        second half of the record fitted on their own) and ``clock_rate_varies`` (they
        differ by more than ``VARIES_SIGMAS`` σ) where both halves are long enough;
        for :data:`GIMBAL_STREAMS`, ``clock_rate_vs_imu_ppm`` and
        ``clock_rate_vs_imu_sigma_ppm`` (None unless both are measured).
    """
    topics = stamped_topics(data)
    firsts = []
    for topic in topics:
        if len(data[topic]):
            firsts.append(int(data[topic].log_time_ns.min()))
            release([data[topic].log_time_ns])  # what min read, before the next is read
    at = min(firsts) if firsts else None
    out: dict[str, dict[str, Any]] = {}
    for topic in topics:
        td = data[topic]
        clock = measure_clock(td['stamp_ns'], td.log_time_ns, at_ns=at)
        release([td['stamp_ns'], td.log_time_ns])
        fit = clock.fit
        entry: dict[str, Any] = {
            'clock_rate_ppm': None if fit is None else fit.rate_ppm,
            'clock_rate_sigma_ppm': None if fit is None else _finite(fit.rate_sigma_ppm),
            'clock_offset_s': None if fit is None else fit.offset_s,
        }
        if clock.reason:
            entry['clock_note'] = clock.reason
        if clock.steps_back_s:
            entry['clock_steps_back_s'] = list(clock.steps_back_s)
        if clock.halves is not None:
            entry['clock_rate_halves_ppm'] = [h.rate_ppm for h in clock.halves]
            entry['clock_rate_halves_sigma_ppm'] = [_finite(h.rate_sigma_ppm)
                                                    for h in clock.halves]
            entry['clock_rate_varies'] = clock.rate_varies
        out[topic] = entry
    imu = out.get('/imu/data', {})
    for topic in GIMBAL_STREAMS:
        if topic not in out:
            continue
        entry = out[topic]
        both = [imu.get(k) is not None and entry[k] is not None
                for k in ('clock_rate_ppm', 'clock_rate_sigma_ppm')]
        entry['clock_rate_vs_imu_ppm'] = (
            entry['clock_rate_ppm'] - imu['clock_rate_ppm'] if all(both) else None)
        entry['clock_rate_vs_imu_sigma_ppm'] = (
            math.hypot(entry['clock_rate_sigma_ppm'], imu['clock_rate_sigma_ppm'])
            if all(both) else None)
    return out
