"""Overlapping Allan deviation and the noise terms read from it (IEEE Std 952-1997, Annex C).

One vectorised pass over the cumulative sum per τ; the estimator, the slopes of the noise
terms and the Gauss–Markov reading of a datasheet's bias instability are in docs/models.md
("Allan deviation").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rollsf_ros.models.checks import check_integer, check_range

FLICKER_FLOOR_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)
"""Allan-deviation floor of flicker rate noise per unit bias instability B (IEEE 952, 0.664)."""

GM_PEAK_TAU_RATIO = 1.8926178
"""τ at the peak of a first-order Gauss–Markov Allan deviation, in correlation times."""

GM_PEAK_FACTOR = 0.6173643
"""Peak Allan deviation of a first-order Gauss–Markov process, per unit σ_GM."""

ARW_TAU = 1.0
"""τ (s) at which the slope −½ line is read to give the (angle/velocity) random walk."""

RRW_TAU = 3.0
"""τ (s) at which the slope +½ line is read to give the rate random walk."""


def gm_sigma_from_bias_instability(bias_instability: float) -> float:
    """GM standard deviation whose Allan-deviation peak equals the flicker floor of B.

    Args:
        bias_instability: IEEE 952 bias-instability coefficient B (any rate unit).

    Returns:
        σ_GM = B·0.6643/0.6174 ≈ 1.076·B, in the unit of B.
    """
    return bias_instability * FLICKER_FLOOR_FACTOR / GM_PEAK_FACTOR


def bias_instability_from_gm_sigma(gm_sigma: float) -> float:
    """Inverse of :func:`gm_sigma_from_bias_instability`.

    Args:
        gm_sigma: Standard deviation of the first-order Gauss–Markov bias.

    Returns:
        The bias-instability coefficient B whose flicker floor equals the GM peak.
    """
    return gm_sigma * GM_PEAK_FACTOR / FLICKER_FLOOR_FACTOR


def gauss_markov_allan_deviation(
    tau: ArrayLike, sigma: float, correlation_time: float
) -> NDArray[np.float64]:
    """Allan deviation of a first-order Gauss–Markov rate process (continuous time).

    Args:
        tau: Averaging times, s (> 0).
        sigma: Stationary standard deviation of the process.
        correlation_time: Correlation time T_c, s (> 0).

    Returns:
        σ(τ) in the unit of ``sigma``, same shape as ``tau``.
    """
    u = np.asarray(tau, dtype=np.float64) / correlation_time
    avar = 2.0 * sigma**2 / u * (1.0 - (3.0 - 4.0 * np.exp(-u) + np.exp(-2.0 * u)) / (2.0 * u))
    return np.asarray(np.sqrt(np.maximum(avar, 0.0)), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class AllanDeviation:
    """An overlapping Allan-deviation curve.

    Attributes:
        tau: Averaging times τ = m·dt, s, shape (T,).
        adev: Allan deviation σ(τ) in the rate unit of the input, shape (T,) or (T, C).
        clusters: Independent (non-overlapping) clusters of length τ in the record,
            ⌊M/m⌋, shape (T,); the relative 1σ error of σ(τ) is about 1/√(2·clusters).
        dt: Sample interval of the input, s.
    """

    tau: NDArray[np.float64]
    adev: NDArray[np.float64]
    clusters: NDArray[np.int64]
    dt: float

    def column(self, index: int) -> AllanDeviation:
        """The curve of one column (axis) of a multi-column result.

        Args:
            index: Column index.

        Returns:
            A one-column :class:`AllanDeviation`.
        """
        if self.adev.ndim == 1:
            return self
        return AllanDeviation(self.tau, self.adev[:, index], self.clusters, self.dt)


def log_tau_grid(n_samples: int, *, points_per_decade: int = 10) -> NDArray[np.int64]:
    """Log-spaced cluster lengths m = 1 … ⌊(n_samples)/2⌋ (unique integers).

    Args:
        n_samples: Number of rate (or increment) samples.
        points_per_decade: Grid density.

    Returns:
        Cluster lengths m, ascending.

    Raises:
        ValueError: Too few samples or a non-positive density.
    """
    check_integer('points_per_decade', points_per_decade, 1)
    m_max = n_samples // 2
    if m_max < 1:
        msg = f'an Allan deviation needs at least 2 samples, got {n_samples}'
        raise ValueError(msg)
    decades = math.log10(m_max)
    grid = np.logspace(0.0, decades, max(int(decades * points_per_decade) + 1, 1))
    return np.unique(np.clip(np.rint(grid), 1, m_max).astype(np.int64))


def allan_deviation(
    samples: ArrayLike,
    dt: float,
    *,
    kind: Literal['rate', 'increment'] = 'rate',
    taus: ArrayLike | None = None,
    points_per_decade: int = 10,
) -> AllanDeviation:
    """Overlapping Allan deviation of a rate or increment series (IEEE 952 Annex C).

    Each sample is one interval: an average rate (``kind='rate'``) or an angle/velocity
    increment (``kind='increment'``) over ``dt``. For the project's (N+1)-row arrays pass
    ``array[1:]`` (row 0 is the empty interval).

    Args:
        samples: Series, shape (N,) or (N, C) (one curve per column).
        dt: Sample interval, s (> 0).
        kind: Whether ``samples`` are rates or increments.
        taus: Averaging times, s; rounded to whole samples. Default: a log grid.
        points_per_decade: Density of the default grid.

    Returns:
        The Allan-deviation curve, in rate units (increment unit per second).

    Raises:
        ValueError: Bad ``dt``, ``kind``, shape, non-finite samples or τ out of the record.
    """
    check_range('dt', dt, 0.0, lo_open=True, unit='s')
    if kind not in ('rate', 'increment'):
        msg = f"kind must be 'rate' or 'increment', got {kind!r}"
        raise ValueError(msg)
    x = np.asarray(samples, dtype=np.float64)
    if x.ndim not in (1, 2):
        msg = f'samples must have shape (N,) or (N, C), got {x.shape}'
        raise ValueError(msg)
    if not np.all(np.isfinite(x)):
        msg = 'samples must be finite (no NaN or inf)'
        raise ValueError(msg)
    n = x.shape[0]
    increments = x * dt if kind == 'rate' else x
    # The second difference is blind to a linear θ trend; removing the mean rate first keeps
    # the cumulative sum small, so the differences lose no precision.
    increments = increments - increments.mean(axis=0)
    if taus is None:
        m = log_tau_grid(n, points_per_decade=points_per_decade)
    else:
        m = np.unique(np.rint(np.asarray(taus, dtype=np.float64) / dt).astype(np.int64))
        if m.size == 0 or m[0] < 1 or m[-1] > n // 2:
            msg = f'taus must lie in [{dt}, {(n // 2) * dt}] s for this record, got {taus}'
            raise ValueError(msg)
    columns = increments.reshape(n, -1)
    adev = np.empty((m.size, columns.shape[1]))
    for c in range(columns.shape[1]):
        adev[:, c] = _overlapping_adev(np.ascontiguousarray(columns[:, c]), m, dt)
    if x.ndim == 1:
        adev = adev[:, 0]
    tau_grid = np.asarray(m * dt, dtype=np.float64)
    return AllanDeviation(tau_grid, adev, (n // m).astype(np.int64), dt)


def _overlapping_adev(
    increments: NDArray[np.float64], m: NDArray[np.int64], dt: float
) -> NDArray[np.float64]:
    """Overlapping Allan deviation of one contiguous increment series for each m."""
    n_theta = increments.size + 1
    theta = np.zeros(n_theta)
    np.cumsum(increments, out=theta[1:])
    adev = np.empty(m.size)
    for i, mi in enumerate(m.tolist()):
        d = theta[2 * mi :] - 2.0 * theta[mi : n_theta - mi]
        d += theta[: n_theta - 2 * mi]
        tau = mi * dt
        adev[i] = math.sqrt(float(np.dot(d, d)) / (2.0 * tau**2 * (n_theta - 2 * mi)))
    return adev


@dataclass(frozen=True)
class NoiseFit:
    """Noise terms read from an Allan-deviation curve (IEEE 952 Annex C, Table C.1).

    A term not visible in the curve (no τ where the local slope is within the tolerance
    of the term's slope) is NaN, and its τ band is (NaN, NaN).

    Attributes:
        random_walk: ARW/VRW N: the slope −½ line read at τ = 1 s (rate unit·√s).
        random_walk_taus: τ band (s) the slope −½ line was fitted over.
        rate_random_walk: RRW K: the slope +½ line read at τ = 3 s (rate unit/√s).
        rate_random_walk_taus: τ band (s) the slope +½ line was fitted over.
        floor: Level of the flat (slope 0) part of the curve (rate unit).
        floor_taus: τ band (s) of the flat part.
        bias_instability: B = floor / 0.6643 (rate unit).
    """

    random_walk: float
    random_walk_taus: tuple[float, float]
    rate_random_walk: float
    rate_random_walk_taus: tuple[float, float]
    floor: float
    floor_taus: tuple[float, float]
    bias_instability: float


def fit_noise_terms(
    curve: AllanDeviation,
    *,
    min_clusters: int = 10,
    min_cluster_samples: int = 10,
    slope_tolerance: float = 0.1,
) -> NoiseFit:
    """Read N, K and B from a one-column Allan-deviation curve.

    IEEE 952 Annex C reads each term from the straight line of its slope (−½, 0, +½) laid
    on the curve where that term dominates. Done here as: the τ where the local log-log
    slope is within ``slope_tolerance`` of the term's slope form runs of adjacent points;
    on the run with the most independent clusters, a line of the exact slope is fitted in
    log space, weighted by the number of clusters (the estimate's inverse variance, to
    first order), and read at τ = 1 s (N), 3 s (K) or taken as the level (floor). Points
    with fewer than ``min_clusters`` clusters, or shorter than ``min_cluster_samples``
    samples (where a discrete random walk is not yet its continuous self: +22 % at one
    sample), are not used.

    Args:
        curve: A one-column curve from :func:`allan_deviation`.
        min_clusters: Least number of independent clusters for a usable τ.
        min_cluster_samples: Least cluster length, in samples, for a usable τ.
        slope_tolerance: Largest |local slope − term slope| accepted.

    Returns:
        The fitted terms.

    Raises:
        ValueError: A multi-column curve or fewer than 3 usable points.
    """
    if curve.adev.ndim != 1:
        msg = 'fit_noise_terms needs a one-column curve: pass curve.column(i)'
        raise ValueError(msg)
    usable = (
        (curve.clusters >= min_clusters)
        & (curve.tau >= min_cluster_samples * curve.dt * (1.0 - 1e-9))
        & (curve.adev > 0.0)
    )
    if np.count_nonzero(usable) < 3:
        msg = (
            f'fewer than 3 usable τ points with min_clusters = {min_clusters} and '
            f'min_cluster_samples = {min_cluster_samples}'
        )
        raise ValueError(msg)
    tau = curve.tau[usable]
    log_tau = np.log(tau)
    log_adev = np.log(curve.adev[usable])
    weight = curve.clusters[usable].astype(np.float64)
    slope = np.gradient(log_adev, log_tau)

    def line(target: float, tau_read: float) -> tuple[float, tuple[float, float]]:
        ok = np.abs(slope - target) <= slope_tolerance
        if not ok.any():
            return math.nan, (math.nan, math.nan)
        # Runs of adjacent accepted points; keep the one with the largest total weight.
        edges = np.flatnonzero(np.diff(np.concatenate(([0], ok.astype(np.int8), [0]))))
        runs = list(zip(edges[0::2], edges[1::2], strict=True))
        lo, hi = max(runs, key=lambda r: float(weight[r[0] : r[1]].sum()))
        w = weight[lo:hi]
        # Level of the line σ = c·τ^target, read at tau_read.
        level = np.sum(w * (log_adev[lo:hi] - target * (log_tau[lo:hi] - math.log(tau_read))))
        return math.exp(float(level / w.sum())), (float(tau[lo]), float(tau[hi - 1]))

    n_value, n_taus = line(-0.5, ARW_TAU)
    k_value, k_taus = line(0.5, RRW_TAU)
    floor, b_taus = line(0.0, 1.0)
    return NoiseFit(
        random_walk=n_value,
        random_walk_taus=n_taus,
        rate_random_walk=k_value,
        rate_random_walk_taus=k_taus,
        floor=floor,
        floor_taus=b_taus,
        bias_instability=floor / FLICKER_FLOOR_FACTOR,
    )
