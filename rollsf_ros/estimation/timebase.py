"""A stream's time base from its stamps: one robust straight-line fit, two uses.

- The IMU's sample period (:func:`fit_period`, :class:`ImuTimeBase`): stamp against sample
  count, the count taken from the stamps (a step of m periods is m − 1 lost samples), so a
  lost sample is a hole and stamp jitter is noise about the line, never a period.
- A board's clock against the host (the clock issue): the lower envelope of receive time −
  stamp against receive time, the same :func:`fit_line` with a low ``quantile``.

:func:`fit_line` is iteratively reweighted least squares: Tukey's biweight about the line
(outliers get weight 0) for a centre line, or the asymmetric absolute loss of quantile
regression (Koenker & Bassett 1978) for an envelope; both start from the least-squares line
and rescale with the median absolute residual. Theory and measured figures: docs/timing.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = [
    'BLOCK',
    'IRREGULAR_RESIDUAL',
    'MIN_FIT_SAMPLES',
    'ImuTimeBase',
    'LineFit',
    'PeriodFit',
    'ascending',
    'fit_line',
    'fit_period',
    'increasing',
    'steps_above',
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Ordinates: TypeAlias = 'Callable[[int, int], FloatArray]'
"""A line's ordinates a block at a time: ``y(a, b)`` is ``y[a:b]`` (formed, or a view)."""

TUKEY_C = 4.685
"""Tukey biweight tuning constant (95 % efficiency on Gaussian noise), in robust σ."""
MAD_TO_SIGMA = 1.4826
"""Median absolute deviation → σ of Gaussian noise."""
IRLS_ITERATIONS = 12
"""Reweightings of the centre line (Tukey's converges in a few)."""
QUANTILE_ITERATIONS = 100
"""Reweightings of an envelope (the absolute loss converges slowly: ≈50 for q = 0.01)."""
IRREGULAR_RESIDUAL = 0.3
"""A stream is regular when the 99th percentile of its steps' distance from the nearest
whole number (≥ 1) of median steps is at most this fraction of the median step: jitter
small enough that every hole can be counted from its step."""
MIN_FIT_SAMPLES = 256
"""Stamps an online time base waits for before its first fit."""
BLOCK = 1 << 18
"""Values a blockwise pass reads at once: 2 MB of int64 per temporary, however long the
record (a bag's column may be mapped from a file: only what is read is resident)."""
STAMPS_START = 4096
"""Stamps an online time base's buffer holds at first (doubled while its window grows)."""


@dataclass(frozen=True)
class LineFit:
    """``y ≈ intercept + slope·(x − x0)``.

    Attributes:
        slope: Slope.
        intercept: Value at x0.
        x0: Reference abscissa (the first x).
        sigma: Robust scale of the residuals (1.4826 × their median absolute value).
        slope_sigma: 1σ of the slope from that scale and the spread of x.
        used: Points with non-zero weight in the last iteration.
    """

    slope: float
    intercept: float
    x0: float
    sigma: float
    slope_sigma: float
    used: int


def _weighted_line(x: FloatArray, y: Ordinates, w: FloatArray, scratch: FloatArray
                   ) -> tuple[float, float]:
    """Weighted least-squares (intercept at x = 0, slope), x and y already centred.

    ``scratch`` (x's length) is overwritten: y and the products are formed in it a block
    at a time, each the same as whole, so no other temporary is the points' length.
    """
    sw = float(w.sum())
    xm = float(w @ x) / sw
    for a in range(0, x.size, BLOCK):
        scratch[a : a + BLOCK] = y(a, a + BLOCK)
    ym = float(w @ scratch) / sw
    for a in range(0, x.size, BLOCK):
        dx = x[a : a + BLOCK] - xm
        np.multiply(dx, dx, out=scratch[a : a + BLOCK])
    sxx = float(w @ scratch)
    for a in range(0, x.size, BLOCK):
        dx = x[a : a + BLOCK] - xm
        np.multiply(dx, y(a, a + BLOCK) - ym, out=scratch[a : a + BLOCK])
    slope = float(w @ scratch) / sxx if sxx > 0.0 else 0.0
    return ym - slope * xm, slope


def fit_line(x: ArrayLike, y: ArrayLike, *, quantile: float | None = None,
             robust: bool = True) -> LineFit:
    """A robust straight line through (x, y).

    Args:
        x: Abscissae (at least two distinct).
        y: Ordinates.
        quantile: None for the centre line (Tukey biweight: outliers rejected); q in
            (0, 1) for the line below which a fraction q of the points lie (q → 0: the
            lower envelope).
        robust: False: plain least squares (no reweighting).

    Returns:
        The fit.

    Raises:
        ValueError: Fewer than two points, or x without spread.
    """
    xa = np.asarray(x, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    if xa.shape != ya.shape or xa.size < 2 or float(np.ptp(xa)) == 0.0:
        msg = f'a line needs at least two points with distinct x, got {xa.size}'
        raise ValueError(msg)
    x0 = float(xa[0])
    return _fit_centred(xa - x0, lambda a, b: ya[a:b], x0, quantile=quantile, robust=robust)


def _residuals(xc: FloatArray, y: Ordinates, a: float, b: float, out: FloatArray
               ) -> FloatArray:
    """``y − (a + b·xc)`` into ``out``, each step as that expression takes it."""
    np.multiply(xc, b, out=out)
    np.add(out, a, out=out)
    for i in range(0, xc.size, BLOCK):
        np.subtract(y(i, i + BLOCK), out[i : i + BLOCK], out=out[i : i + BLOCK])
    return out


def _fit_centred(xc: FloatArray, ya: Ordinates, x0: float, *, quantile: float | None,
                 robust: bool) -> LineFit:
    """:func:`fit_line` of x − x0 = ``xc`` (checked): two temporaries of its length.

    The weights and one buffer for the residuals, reused in place (the median of their
    absolute values taken in it, and the residuals formed again): the same values as
    each expression's own temporaries would hold. The ordinates are read a block at a
    time where they are used, so they need not be held whole.
    """
    w = np.ones_like(xc)
    r = np.empty_like(xc)
    a, b = _weighted_line(xc, ya, w, r)
    iterations = IRLS_ITERATIONS if quantile is None else QUANTILE_ITERATIONS
    top = 1.0
    if robust:
        for i in range(0, xc.size, BLOCK):
            np.abs(ya(i, i + BLOCK), out=r[i : i + BLOCK])
        top = max(top, float(np.max(r)))
    for _ in range(iterations if robust else 0):
        scale = MAD_TO_SIGMA * float(np.median(np.abs(_residuals(xc, ya, a, b, r), out=r),
                                               overwrite_input=True))
        if scale <= 1e-12 * top:
            break  # the points lie on the line (to rounding): least squares is the answer
        _residuals(xc, ya, a, b, r)
        if quantile is None:
            u = np.divide(r, TUKEY_C * scale, out=r)
            inside = np.less(np.abs(u, out=w), 1.0)
            np.multiply(u, u, out=w)
            np.subtract(1.0, w, out=w)
            np.square(w, out=w)  # (1 − u²)², as ``** 2`` takes it
            w[~inside] = 0.0
        else:
            floor = 1e-6 * scale
            w = np.where(r >= 0.0, quantile, 1.0 - quantile) / np.maximum(np.abs(r), floor)
        if np.count_nonzero(w) < 2:
            break
        a_new, b_new = _weighted_line(xc, ya, w, r)
        done = abs(b_new - b) <= 1e-12 * max(abs(b), 1e-300)
        a, b = a_new, b_new
        if done:
            break
    sigma = MAD_TO_SIGMA * float(np.median(np.abs(_residuals(xc, ya, a, b, r), out=r),
                                           overwrite_input=True))
    used = int(np.count_nonzero(w))
    del w
    spread = float(np.sqrt(np.sum(np.square(np.subtract(xc, xc.mean(), out=r), out=r))))
    return LineFit(b, a, x0, sigma, sigma / spread if spread > 0.0 else math.inf, used)


@dataclass(frozen=True)
class PeriodFit:
    """A stream's sample period from its stamps.

    Attributes:
        period_ns: The fitted period, ns (exactly the grid's step, a whole number, when
            every stamp lies on such a grid).
        regular: The steps are whole periods plus noise (:data:`IRREGULAR_RESIDUAL`):
            holes are counted; otherwise every sample counts one period.
        count: Sample number of each stamp from the first (holes included when regular).
        sigma_ns: Robust scale of the stamps about the line (their jitter), ns.
        period_sigma_ns: 1σ of the period, ns.
    """

    period_ns: float
    regular: bool
    count: IntArray
    sigma_ns: float
    period_sigma_ns: float

    @property
    def lost(self) -> int:
        """Samples missing between the first and the last stamp (0 when irregular)."""
        return int(self.count[-1]) + 1 - self.count.size if self.count.size else 0

    @property
    def holes(self) -> int:
        """Steps that miss at least one sample."""
        return int(np.count_nonzero(np.diff(self.count) > 1))


def increasing(stamp_ns: ArrayLike) -> NDArray[np.bool_]:
    """Which stamps advance past every earlier one (repeats and backward steps: False)."""
    t = np.asarray(stamp_ns, dtype=np.int64)
    keep = np.ones(t.size, dtype=np.bool_)
    if t.size > 1:
        keep[1:] = t[1:] > np.maximum.accumulate(t)[:-1]
    return keep


def ascending(values: NDArray[np.int64] | NDArray[np.float64], *, strict: bool = False
              ) -> bool:
    """Whether values never step back (``strict``: always step forward).

    ``np.all(values[1:] >= values[:-1])`` (``>``) a block at a time: no temporary the
    record's length. ``strict`` is ``increasing(values).all()``.
    """
    for a in range(1, len(values), BLOCK):
        part = values[a - 1 : a + BLOCK]
        step = part[1:] > part[:-1] if strict else part[1:] >= part[:-1]
        if not step.all():
            return False
    return True


def steps_above(values: IntArray, limit: float) -> NDArray[np.intp]:
    """Where ``np.diff(values) > limit``: index i for the step from values[i] to values[i + 1].

    The steps formed a block at a time (the few that pass are kept): no temporary the
    record's length.
    """
    hits = [np.flatnonzero(np.diff(values[a : a + BLOCK + 1]) > limit) + a
            for a in range(0, len(values) - 1, BLOCK)]
    return np.concatenate(hits) if hits else np.empty(0, np.intp)


def _multiples(steps: IntArray, period: float) -> IntArray:
    """Whole periods in each step, at least one (a block at a time: one array's length)."""
    out = np.empty(steps.size, dtype=np.int64)
    for a in range(0, steps.size, BLOCK):
        q = np.divide(steps[a : a + BLOCK], period)
        out[a : a + BLOCK] = np.maximum(np.rint(q, out=q), 1.0, out=q)
    return out


def _regular(steps: IntArray, median: float, m: IntArray) -> bool:
    """The 99th percentile of ``|steps/median − m|`` is within :data:`IRREGULAR_RESIDUAL`."""
    q = np.divide(steps, median)
    np.abs(np.subtract(q, m, out=q), out=q)
    return bool(np.percentile(q, 99, overwrite_input=True) <= IRREGULAR_RESIDUAL)


def _count(m: IntArray) -> IntArray:
    """Sample number of each stamp from the steps' whole periods: ``[0, cumsum(m)]``."""
    count = np.empty(m.size + 1, dtype=np.int64)
    count[0] = 0
    np.cumsum(m, out=count[1:])
    return count


def fit_period(stamp_ns: ArrayLike, *, read: Callable[[], object] | None = None
               ) -> PeriodFit:
    """The sample period of a stream: a line through stamp against sample count.

    The count comes from the steps in whole median steps (refined once with the fitted
    period). A stream whose steps are not whole periods plus noise is irregular: each
    sample counts one, and the line is the least-squares one (there is no outlier where
    nothing is regular: its slope is the flight's mean period, time is kept).

    What is held at once is a few arrays of the stamps' length (an hour at 1 kHz: 29 MB
    each): the steps are formed again where they are needed, the count is the line's
    abscissae (whole numbers, exact in float64) while it is fitted, and the ordinates
    (stamps from the first) are formed a block at a time where they are read.

    Args:
        stamp_ns: Strictly increasing stamps, ns (at least two).
        read: Called once the steps are formed and after each block of the stamps the
            line reads (a bag's mapped column may leave the resident set meanwhile).

    Returns:
        The fit.

    Raises:
        ValueError: Fewer than two stamps, or stamps that do not increase.
    """
    t = np.asarray(stamp_ns, dtype=np.int64)
    if t.size < 2 or not ascending(t, strict=True):
        msg = f'a period needs at least two strictly increasing stamps, got {t.size}'
        raise ValueError(msg)
    steps = np.diff(t)
    if read is not None:
        read()
    median = float(np.median(steps))
    m = _multiples(steps, median)
    regular = _regular(steps, median, m)
    count = _count(m if regular else np.ones_like(steps))
    del steps, m

    def y(a: int, b: int) -> FloatArray:
        part: FloatArray = (t[a:b] - t[0]).astype(np.float64)  # exact: an hour is 3.6e12 ns
        if read is not None:
            read()
        return part

    x = count.astype(np.float64)  # x − x0 of fit_line: count[0] is 0
    del count
    fit = _fit_centred(x, y, 0.0, quantile=None, robust=regular)
    if regular and not _same_multiples(t, x, fit.slope):
        del x  # the new count's arrays take its room
        x = _count(_multiples(np.diff(t), fit.slope)).astype(np.float64)
        fit = _fit_centred(x, y, 0.0, quantile=None, robust=True)
    count = x.astype(np.int64)
    del x
    period = fit.slope
    grid = round(period)
    if grid > 0 and _on_grid(t, grid, count):
        period = float(grid)  # stamps on an exact grid of whole ns: its step, to the bit
    return PeriodFit(period, regular, count, fit.sigma, fit.slope_sigma)


def _same_multiples(t: IntArray, x: FloatArray, period: float) -> bool:
    """Whether the steps of t hold the same whole periods of ``period`` as x counts."""
    for a in range(0, t.size - 1, BLOCK):
        steps = np.diff(t[a : a + BLOCK + 1])
        counted = np.diff(x[a : a + BLOCK + 1]).astype(np.int64)
        if not np.array_equal(_multiples(steps, period), counted):
            return False
    return True


def _on_grid(t: IntArray, grid: int, count: IntArray) -> bool:
    """``t − t[0] == grid·count`` everywhere, a block at a time."""
    return all(np.array_equal(t[a : a + BLOCK] - t[0], grid * count[a : a + BLOCK])
               for a in range(0, t.size, BLOCK))


class ImuTimeBase:
    """The IMU's sample period kept current over a sliding window of its stamps.

    Stamps are pushed in order (repeats and backward steps are the caller's to drop). The
    first fit is made once :data:`MIN_FIT_SAMPLES` stamps have come; then the period is
    refitted every ``refit`` stamps over the stamps of the last ``window_s`` (a sliding
    window: the robust fit can reject outliers anywhere in it, and its memory is a hard
    horizon matched to a crystal's stability, tens of s). A period depends only on the
    stamps before it, so a replay gives the same periods whatever the message batching.

    An irregular stream has no period to follow: each sample counts the mean period, which
    only the whole record knows. Given as ``irregular_period_ns`` (a replay's whole-bag
    fit), it is the period from the first sample on, and no hole is counted.

    Args:
        window_s: Span of stamps the period is fitted over, s.
        refit: Stamps between refits.
        irregular_period_ns: The known period of an irregular stream, ns (None: fitted).
    """

    def __init__(self, window_s: float, refit: int = 256,
                 irregular_period_ns: float | None = None) -> None:
        self.window_ns = round(window_s * 1e9)
        self.refit = int(refit)
        # The window's stamps as int64 in a buffer reused in place, not a deque of Python
        # ints (≈40 B a stamp against 8: the window of a 1 kHz IMU is 60 000 stamps).
        self._buf = np.empty(STAMPS_START, dtype=np.int64)
        self._lo = self._hi = 0  # the window: _buf[_lo:_hi]
        self._since = 0
        self.fit: PeriodFit | None = None
        self.fits = 0
        if irregular_period_ns:
            self.fit = PeriodFit(float(irregular_period_ns), False, np.zeros(0, np.int64),
                                 math.nan, math.nan)
            self.refit = 2**62  # never refitted

    @property
    def ready(self) -> bool:
        """A period is known."""
        return self.fit is not None

    @property
    def period_ns(self) -> float:
        """The current period, ns (NaN before the first fit)."""
        return math.nan if self.fit is None else self.fit.period_ns

    @property
    def regular(self) -> bool:
        """Whether the current fit counts holes."""
        return self.fit is not None and self.fit.regular

    def push(self, stamp_ns: int) -> bool:
        """Take the next stamp (greater than the last); True when the period was refitted."""
        if self._hi == self._buf.size:
            self._make_room()
        stamp = int(stamp_ns)
        buf, lo = self._buf, self._lo
        buf[self._hi] = stamp
        self._hi += 1
        while stamp - int(buf[lo]) > self.window_ns and self._hi - lo > MIN_FIT_SAMPLES:
            lo += 1
        self._lo = lo
        self._since += 1
        due = self.fit is None and self._hi - self._lo >= MIN_FIT_SAMPLES
        if not due and (self.fit is None or self._since < self.refit):
            return False
        return self.refit_now()

    def _make_room(self) -> None:
        """Move the window to the buffer's start; double the buffer if it is half full."""
        live = self._buf[self._lo:self._hi]
        size = self._buf.size * 2 if 2 * live.size > self._buf.size else self._buf.size
        buf = np.empty(size, dtype=np.int64)
        buf[:live.size] = live
        self._buf, self._lo, self._hi = buf, 0, live.size

    def refit_now(self) -> bool:
        """Fit the period over the window now (e.g. at the end of a short record)."""
        if self._hi - self._lo < 2:
            return False
        self.fit = fit_period(self._buf[self._lo:self._hi].copy())
        self._since = 0
        self.fits += 1
        return True
