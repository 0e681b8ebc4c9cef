"""A stream's clock against the host's receive clock, from (stamp, receive time) pairs.

A message never reaches the host before it was sent: receive time = true time + a latency
≥ 0. With the board's stamps running at a rate r against the host's clock (stamp ≈
(1 + r)·t + c), d = receive − stamp is −r·receive + (latency − c): its lower envelope
against receive time is a line of slope −r, and its value is the least latency less the
board's offset. Stalls (runs of late messages) and the random part of the latency lie
above that line; stamp jitter scatters it both ways.

The envelope is taken as the lowest point of d (about the current line) in each of up
to :data:`MAX_BINS` equal spans of the stamps (at least :data:`MIN_BIN_S` long), and a
robust centre line (:func:`~rollsf_ros.estimation.timebase.fit_line`, Tukey's biweight: a
span whose every message was late is an outlier) is fitted through those minima; twice
more with the minima taken about the fitted line, so a drifting clock does not favour one
end of each span. The spans' minima are independent draws of the same one-sided noise, so
the rate's 1σ is the sandwich (Huber) one of that robust line, read from the minima's own
scatter: it needs no model of the latency or the jitter. Why not the quantile line of
:func:`fit_line` through every pair: it costs a hundred reweightings of every pair, and
its 1σ needs the density of the pairs at the envelope, which stalls and jitter make
unknown (measured: docs/timing.md, "Clocks against the host").

The host clock set back during the recording (receive times that step back, in stamp order,
by more than :data:`STEP_BACK_S` and stay back) splits the pairs into segments, each
estimated on its own; the rate is their inverse-variance mean, the offset the first
measured segment's. Too few pairs (:data:`MIN_PAIRS`, :data:`MIN_SPAN_S`) give no estimate
and a reason; so does a bag whose log times are its stamps (:data:`SAME_CLOCK`) or are
shared by most messages (:data:`MAX_SHARED`: logged in batches).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.estimation.timebase import BLOCK, TUKEY_C, ascending, fit_line

__all__ = [
    'BATCHED',
    'MAX_BINS',
    'MIN_PAIRS',
    'MIN_SPAN_S',
    'SAME_CLOCK',
    'STEP_BACK_S',
    'VARIES_SIGMAS',
    'ClockFit',
    'ClockMeasurement',
    'measure_clock',
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

MIN_PAIRS = 40
"""Pairs a segment needs for an estimate (eight spans of five)."""
MIN_SPAN_S = 1.0
"""Receive-time span a segment needs for an estimate, s."""
MAX_BINS = 128
"""Spans of stamps whose lowest points make the envelope (fewer where there are fewer than
:data:`PER_BIN` pairs a span)."""
PER_BIN = 5
"""Pairs a span holds at least (on average)."""
MIN_BIN_S = 0.1
"""A span is at least this long (longer than a stall), s, unless that leaves fewer than
:data:`MIN_BINS`."""
MIN_BINS = 8
"""Spans at least (:data:`MIN_PAIRS` = 8 × :data:`PER_BIN`)."""
STEP_BACK_S = 0.01
"""A backward step of the receive times, in stamp order, that is the host clock being set:
larger than a message's reordering, smaller than any step NTP or chrony makes (ntpd steps
from 128 ms). The median of d over :data:`STEP_WINDOW` pairs after it must be that much
below the median before, so one stale message sent again late is no step."""
STEP_WINDOW = 25
"""Pairs either side of a backward step whose median d must confirm it."""
REFINES = 3
"""Fits through the spans' minima (the first about d itself, then about the fitted line)."""
VARIES_SIGMAS = 4.0
"""The halves' rates differ by more than this many σ (of the difference): the clock's rate
is not constant over the record, and its rate is the record's mean."""
SAME_CLOCK = 'log time equals header stamp: no independent receive clock'
"""The reason given when every message's receive time is its stamp."""
BATCHED = ('most messages share their log time with another (logged in batches, as at a '
           'simulated clock\'s ticks): no receive time per message')
"""The reason given when more than :data:`MAX_SHARED` of the messages share a log time."""
MAX_SHARED = 0.5
"""A stream more than this fraction of whose messages share their receive time with
another was logged in batches (e.g. at a simulated clock's ticks, which a simulated
recorder's log time is): its receive times are no message's arrival, and the envelope
would be the batches' staircase."""


@dataclass(frozen=True)
class ClockFit:
    """The clock of one segment of a stream against the receive clock.

    Attributes:
        rate_ppm: Rate of the stamps' clock against the receive clock, ppm (positive: the
            stamps run fast, d(stamp)/d(receive) = 1 + rate).
        rate_sigma_ppm: 1σ of ``rate_ppm``.
        offset_s: receive − stamp on the lower envelope at ``at_ns``, s: the least latency
            less the board's clock offset (a driver that stamps on the host: its least
            latency).
        at_ns: Receive time the offset is given at, ns.
        start_ns: First receive time of the segment, ns.
        end_ns: Last receive time of the segment, ns.
        pairs: Pairs in the segment.
        spans: Spans whose minimum made the envelope.
        rejected: Spans the robust fit gave weight 0 (all their messages late).
    """

    rate_ppm: float
    rate_sigma_ppm: float
    offset_s: float
    at_ns: int
    start_ns: int
    end_ns: int
    pairs: int
    spans: int
    rejected: int


@dataclass(frozen=True)
class ClockMeasurement:
    """A stream's clock against the receive clock, or why it cannot be measured.

    Attributes:
        fit: The estimate (None: not measurable, see ``reason``). With several segments:
            the inverse-variance mean of their rates, the first measured one's offset.
        segments: Each segment's fit (None where it had too few pairs), in stamp order.
        steps_back_s: Size of each backward step of the receive times that split the
            segments, s (positive).
        reason: Why there is no estimate, or why a segment has none ('' when all have one).
        halves: The first measured segment's two halves (in stamp order) fitted on their
            own, when each has enough pairs: a rate that is not constant (a crystal
            warming) differs between them by more than their σ say.
    """

    fit: ClockFit | None
    segments: tuple[ClockFit | None, ...] = ()
    steps_back_s: tuple[float, ...] = ()
    reason: str = ''
    halves: tuple[ClockFit, ClockFit] | None = None

    @property
    def rate_varies(self) -> bool:
        """The halves' rates differ by more than :data:`VARIES_SIGMAS` of their σ."""
        if self.halves is None:
            return False
        a, b = self.halves
        sigma = math.hypot(a.rate_sigma_ppm, b.rate_sigma_ppm)
        return abs(b.rate_ppm - a.rate_ppm) > VARIES_SIGMAS * sigma


def _too_few(pairs: int, span_ns: int) -> str:
    """Why a segment is too short for an estimate ('' when it is not)."""
    if pairs < MIN_PAIRS or span_ns < MIN_SPAN_S * 1e9:
        return (f'{pairs} pairs over {span_ns * 1e-9:.3g} s: a rate needs at least '
                f'{MIN_PAIRS} pairs over {MIN_SPAN_S:g} s')
    return ''


def _spans(stamp: IntArray) -> list[tuple[int, int]]:
    """(first, end) pair of each non-empty span (equal spans of the stamps, in stamp order).

    Span k holds the pairs whose ``min(⌊(stamp − stamp₀)/width⌋, count − 1)`` is k: found a
    block at a time (the index never decreases along sorted stamps), no temporary the
    stream's length.
    """
    n = stamp.size
    wide = int(float(stamp[-1] - stamp[0]) * 1e-9 / MIN_BIN_S)
    count = max(MIN_BINS, min(MAX_BINS, n // PER_BIN, wide))
    width = float(stamp[-1] - stamp[0]) / count
    starts = np.zeros(count, dtype=np.int64)
    for a in range(0, n, BLOCK):
        index = np.minimum(((stamp[a : a + BLOCK] - stamp[0]) / width).astype(np.int64),
                           count - 1)
        starts += np.searchsorted(index, np.arange(count))
    ends = np.append(starts[1:], n)
    return [(int(s), int(e)) for s, e in zip(starts, ends, strict=True) if e > s]


def _xy(stamp: IntArray, receive: IntArray, rows: slice | IntArray
        ) -> tuple[FloatArray, FloatArray]:
    """Receive time from the first, and receive − stamp less the first's, of some pairs, ns."""
    d0 = int(receive[0] - stamp[0])
    x = (receive[rows] - receive[0]).astype(np.float64)
    y = ((receive[rows] - stamp[rows]) - d0).astype(np.float64)  # exact in int64, small in float
    return x, y


def _lowest(stamp: IntArray, receive: IntArray, spans: list[tuple[int, int]],
            slope: float) -> IntArray:
    """Index of the lowest y − slope·x (:func:`_xy`) in each span, a span at a time."""
    low = []
    for s, e in spans:
        x, y = _xy(stamp, receive, slice(s, e))
        low.append(s + int(np.argmin(y - slope * x)))
    return np.array(low, dtype=np.int64)


def _segment(stamp: IntArray, receive: IntArray, at_ns: int) -> ClockFit:
    """The envelope fit of one segment (pairs in stamp order, enough of them)."""
    spans = _spans(stamp)
    slope = 0.0
    for _ in range(REFINES):
        low = _lowest(stamp, receive, spans, slope)
        fit = fit_line(*_xy(stamp, receive, low))
        slope = fit.slope
    xl, yl = _xy(stamp, receive, low)
    r = yl - (fit.intercept + fit.slope * (xl - fit.x0))
    rejected = np.count_nonzero(np.abs(r) >= TUKEY_C * fit.sigma) if fit.sigma > 0.0 else 0
    sigma = _slope_sigma(xl, r, TUKEY_C * fit.sigma)
    d0 = int(receive[0] - stamp[0])
    offset_ns = d0 + fit.intercept + fit.slope * (float(at_ns - receive[0]) - fit.x0)
    return ClockFit(
        rate_ppm=0.0 - fit.slope * 1e6,  # never -0
        rate_sigma_ppm=sigma * 1e6,
        offset_s=offset_ns * 1e-9,
        at_ns=int(at_ns),
        start_ns=int(receive.min()),
        end_ns=int(receive.max()),
        pairs=int(stamp.size),
        spans=int(low.size),
        rejected=int(rejected),
    )


def _slope_sigma(x: FloatArray, r: FloatArray, scale: float) -> float:
    """1σ of a Tukey-biweight line's slope from its residuals (Huber's sandwich).

    var = Σ (ψ(r)/(1 − h))²·dx² / (Σ ψ'(r)·dx²)², ψ(r) = r·(1 − u²)² for u = r/scale
    inside (−1, 1), else 0, h = 1/m + dx²/Σdx² the leverage among the m points inside
    (HC3's small-sample correction). It takes the residuals as they come (the spans' minima
    are one-sided, their spread unknown beforehand).

    Args:
        x: Abscissae of the points.
        r: Their residuals about the line.
        scale: Tukey's cut-off, TUKEY_C × the robust scale (0: the points lie on the line).

    Returns:
        The 1σ (0 on an exact line, inf with fewer than three points inside).
    """
    if scale <= 0.0:
        return 0.0
    u = r / scale
    inside = np.abs(u) < 1.0
    psi = np.where(inside, r * (1.0 - u * u) ** 2, 0.0)
    dpsi = np.where(inside, (1.0 - u * u) * (1.0 - 5.0 * u * u), 0.0)
    dx = x - float(x.mean())
    m = int(np.count_nonzero(inside))
    den = float(np.sum(dpsi * dx * dx))
    if den <= 0.0 or m < 3:
        return math.inf
    sxx = float(np.sum(np.where(inside, dx * dx, 0.0)))
    h = np.where(inside, 1.0 / m + dx * dx / sxx, 0.0)
    psi = psi / (1.0 - h)
    return math.sqrt(float(np.sum(psi * psi * dx * dx))) / den


def _halves(stamp: IntArray, receive: IntArray) -> tuple[ClockFit, ClockFit] | None:
    """A segment's two halves by stamp, each fitted (None when one is too short)."""
    middle = int(np.searchsorted(stamp, stamp[0] + (stamp[-1] - stamp[0]) // 2))
    parts = ((stamp[:middle], receive[:middle]), (stamp[middle:], receive[middle:]))
    if any(_too_few(int(s.size), int(r.max() - r.min()) if s.size else 0) or s[-1] == s[0]
           for s, r in parts):
        return None
    first, second = (_segment(s, r, int(r[0])) for s, r in parts)
    return first, second


def _steps_back(stamp: IntArray, receive: IntArray) -> list[tuple[int, float]]:
    """Where the receive times step back (index of the first pair after, size in s)."""
    step = int(STEP_BACK_S * 1e9)
    back = [a + np.flatnonzero(np.diff(receive[a : a + BLOCK + 1]) < -step)
            for a in range(0, max(receive.size - 1, 0), BLOCK)]  # a block at a time
    found: list[tuple[int, float]] = []
    for i in np.concatenate(back or [np.zeros(0, np.int64)]).tolist():
        lo, hi = max(0, i + 1 - STEP_WINDOW), i + 1 + STEP_WINDOW
        before = receive[lo:i + 1] - stamp[lo:i + 1]
        after = receive[i + 1:hi] - stamp[i + 1:hi]
        drop = float(np.median(before) - np.median(after))
        if drop > step and (not found or int(i) + 1 > found[-1][0]):
            found.append((int(i) + 1, drop * 1e-9))
    return found


def measure_clock(stamp_ns: ArrayLike, receive_ns: ArrayLike, *,
                  at_ns: int | None = None) -> ClockMeasurement:
    """A stream's clock (rate, offset, 1σ) against the receive clock.

    Args:
        stamp_ns: Each message's stamp (the board's clock), ns.
        receive_ns: Each message's receive time (the host's: a bag's log time), ns, in
            any order (pairs are taken in stamp order).
        at_ns: Receive time the offset is given at, ns (None: the first receive time);
            a segment after a backward step gives its offset at its own first one.

    Returns:
        The estimate, or None in ``fit`` with the reason.

    Raises:
        ValueError: Stamps and receive times of different lengths.
    """
    stamp = np.asarray(stamp_ns, dtype=np.int64)
    receive = np.asarray(receive_ns, dtype=np.int64)
    if stamp.shape != receive.shape or stamp.ndim != 1:
        msg = (f'stamps and receive times must be two 1-D arrays of one length, got '
               f'{stamp.shape} and {receive.shape}')
        raise ValueError(msg)
    if stamp.size and np.array_equal(stamp, receive):
        return ClockMeasurement(None, reason=SAME_CLOCK)
    # A bag's columns come in log-time order, and most streams' stamps too: sorted, they
    # are not sorted again (a stable sort of sorted values is themselves).
    by_time = receive if ascending(receive) else np.sort(receive)
    shared = int(np.count_nonzero(by_time[1:] == by_time[:-1]))
    del by_time
    if shared > MAX_SHARED * receive.size:
        return ClockMeasurement(None, reason=BATCHED)
    if not ascending(stamp):
        order = np.argsort(stamp, kind='stable')
        stamp, receive = stamp[order], receive[order]
    if stamp.size < 2:
        return ClockMeasurement(None, reason=_too_few(int(stamp.size), 0))
    steps = _steps_back(stamp, receive)
    bounds = [0, *(i for i, _ in steps), stamp.size]
    segments: list[ClockFit | None] = []
    halves: tuple[ClockFit, ClockFit] | None = None
    reasons: list[tuple[int, str]] = []
    for k, (a, b) in enumerate(itertools.pairwise(bounds)):
        s, r = stamp[a:b], receive[a:b]
        why = _too_few(int(s.size), int(r.max() - r.min()) if s.size else 0)
        if why or s[-1] == s[0]:
            segments.append(None)
            reasons.append((k, why or 'stamps without spread'))
            continue
        at = int(r[0]) if k or at_ns is None else int(at_ns)
        segments.append(_segment(s, r, at))
        if halves is None:
            halves = _halves(s, r)
    fits = [f for f in segments if f is not None]
    said = [f'segment {k + 1}: {why}' if len(segments) > 1 else why for k, why in reasons]
    reason = '; '.join(said)
    if not fits:
        return ClockMeasurement(None, tuple(segments), tuple(s for _, s in steps), reason, halves)
    if len(fits) == 1:
        fit = fits[0]
    else:
        weights = [1.0 / f.rate_sigma_ppm ** 2 if f.rate_sigma_ppm > 0.0 else math.inf
                   for f in fits]
        if any(math.isinf(w) for w in weights):
            exact = [f for f, w in zip(fits, weights, strict=True) if math.isinf(w)]
            rate, sigma = float(np.mean([f.rate_ppm for f in exact])), 0.0
        else:
            rate = sum(w * f.rate_ppm for w, f in zip(weights, fits, strict=True)) / sum(weights)
            sigma = 1.0 / math.sqrt(sum(weights))
        first = fits[0]
        fit = ClockFit(rate, sigma, first.offset_s, first.at_ns, first.start_ns,
                       max(f.end_ns for f in fits), sum(f.pairs for f in fits),
                       sum(f.spans for f in fits), sum(f.rejected for f in fits))
    return ClockMeasurement(fit, tuple(segments), tuple(s for _, s in steps), reason, halves)
