"""The figures of one flight, per lane: roll and position errors, SF residual, consistency.

What a Monte Carlo keeps of a flight of the offline chain (:data:`METRICS`, defined in
docs/results.md), and the aided lane's normalised roll errors at its interval ends.
Nothing here imports rclpy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros import lane_metrics as metrics
from rollsf_ros.models.units import DEG, PPM

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from rollsf_ros.flight.offline import Lane, OfflineRun
    from rollsf_ros.models.profiles import Truth
    from rollsf_ros.models.strapdown import Navigation

__all__ = [
    'METRICS',
    'Metric',
    'after_first_correction',
    'effective_sf_error',
    'flight_metrics',
    'roll_consistency',
    'roll_z_by_interval',
    'sf_residual',
    'track_frame_errors',
]


@dataclass(frozen=True)
class Metric:
    """One per-lane figure of a flight.

    Attributes:
        key: Name in the JSON rows and summary.
        label: What it is, for tables and plots.
        unit: Unit of the value.
        definition: How it is computed (written into the JSON).
    """

    key: str
    label: str
    unit: str
    definition: str


METRICS: tuple[Metric, ...] = (
    Metric(
        'roll_error_deg',
        'final roll error',
        '°',
        'lane roll - true roll at the last sample, both unwrapped',
    ),
    Metric(
        'lateral_error_m',
        'lateral position error',
        'm',
        'horizontal position error at the last sample along z x u (left of the true '
        'track u, the true horizontal velocity direction)',
    ),
    Metric(
        'vertical_error_m',
        'vertical position error',
        'm',
        'up (ENU) position error at the last sample',
    ),
    Metric(
        'max_roll_error_after_first_deg',
        'max roll error after 1st corr.',
        '°',
        'max |lane roll - true roll| over the samples after the first accepted interval '
        '(raw lane: the whole flight)',
    ),
    Metric(
        'drift_left_pct',
        'drift left (max after 1st)',
        '%',
        '100*max_roll_error_after_first / the uncorrected lane\'s (its whole flight; '
        'drift removed = 100 - this)',
    ),
    Metric(
        'sf_residual_ppm',
        'SF residual',
        'ppm',
        'sum(K*dtheta_x - b*dt)/sum(true dtheta_x) - 1 over the flight\'s last correction '
        'period, the longest of any lane (the same span for every lane; K_N*(1 + D1) - 1 '
        'over it for a lane without a bias b)',
    ),
)
"""The figures summarised per lane (each one's definition beside it, written into the JSON)."""


def track_frame_errors(truth: Truth, nav: Navigation, k: int = -1) -> tuple[float, float, float]:
    """Position error at sample ``k`` in the true track frame.

    The track direction u is the true horizontal velocity; where the vehicle does not move
    horizontally, the horizontal displacement since t0, and failing that north.

    Args:
        truth: The truth.
        nav: A lane's navigation solution on the same samples.
        k: Sample index.

    Returns:
        (along-track, cross-track positive left of the track, up) errors, m.
    """
    err = np.asarray(nav.pos_n[k] - truth.pos_n[k], dtype=np.float64)
    u = metrics.track_direction(truth.vel_n[k], truth.pos_n[k] - truth.pos_n[0])[0]
    along = float(err[0] * u[0] + err[1] * u[1])
    lateral = float(metrics.cross_track(err, u)[0])
    return along, lateral, float(err[2])


def effective_sf_error(run: OfflineRun) -> float:
    """Δ1_eff = Σ measured Δθx / Σ true Δθx − 1 over the flight (fraction; NaN at no spin)."""
    return metrics.effective_sf_error(
        run.vehicle.measured.delta_theta[:, 0], run.vehicle.truth.delta_theta[:, 0]
    )


def sf_residual(run: OfflineRun, lane: Lane, window_s: float) -> float:
    """The roll-rate scale error a lane leaves at the end of the flight (fraction).

    Args:
        run: The flight.
        lane: One of its lanes.
        window_s: The window the residual is measured over, s: the flight's last, the
            same for every lane (:func:`rollsf_ros.lane_metrics.rate_window_s`).

    Returns:
        The effective error ``Σ(K·Δθx − b·dt)/Σ Δθx,true − 1`` over the last ``window_s``,
        K and the bias b (rad/s) the lane's per sample (zero where it removes none: then
        ``K·(1 + Δ1) − 1`` over the window).
    """
    k = np.asarray(lane.correction, dtype=np.float64)
    truth = run.vehicle.truth
    window = truth.t > truth.t[-1] - window_s
    b = np.broadcast_to(np.asarray(lane.bias, dtype=np.float64), truth.t.shape)
    return metrics.applied_rate_error(
        k[window],
        run.vehicle.measured.delta_theta[window, 0],
        b[window],
        truth.dt,
        truth.delta_theta[window, 0],
    )


def flight_metrics(run: OfflineRun, period_s: float | Mapping[str, float]
                   ) -> dict[str, dict[str, Any]]:
    """The per-lane figures of one flight (``METRICS``, plus the final K).

    Args:
        run: The flight.
        period_s: Correction period, s; by lane when lanes differ (``RunConfig.period``):
            the SF residual of every lane is over the longest.

    Returns:
        By lane name: the value of each metric key and ``final_correction``.
    """
    truth = run.vehicle.truth
    out: dict[str, dict[str, Any]] = {}
    worst = {name: metrics.worst_roll_error(
        (lane.navigation.roll - truth.roll) / DEG, after_first_correction(truth.t, lane))
        for name, lane in run.lanes.items()}
    reference = metrics.reference_lane((n, lane.corrected) for n, lane in run.lanes.items())
    reference_worst = worst[reference] if reference is not None else math.nan
    window = metrics.rate_window_s(
        period_s.values() if isinstance(period_s, Mapping) else [period_s])
    for name, lane in run.lanes.items():
        nav = lane.navigation
        _, lateral, vertical = track_frame_errors(truth, nav)
        out[name] = {
            'roll_error_deg': float(nav.roll[-1] - truth.roll[-1]) / DEG,
            'max_roll_error_after_first_deg': worst[name],
            'drift_left_pct': metrics.drift_left_pct(worst[name], reference_worst),
            'lateral_error_m': lateral,
            'vertical_error_m': vertical,
            'sf_residual_ppm': sf_residual(run, lane, window) / PPM,
            'final_correction': float(lane.correction[-1]),
        }
        z = roll_consistency(run, lane)
        if z is not None:
            out[name]['roll_z'] = z
            out[name]['nis_inflation'] = float(
                getattr(lane.estimates[-1], 'nis_inflation', 1.0)) if lane.estimates else 1.0
    return out


def after_first_correction(t: NDArray[np.float64], lane: Lane) -> NDArray[np.bool_]:
    """Samples after the lane's first accepted interval (every sample of an uncorrected lane).

    :func:`rollsf_ros.lane_metrics.after_first_correction` of the offline lane.
    """
    first = next((e.t_end for e in lane.estimates if e.accepted), None)
    return metrics.after_first_correction(t, first, corrected=lane.corrected)


def roll_consistency(run: OfflineRun, lane: Lane) -> list[float] | None:
    """Normalised roll errors e/σ at the ends of an aided lane's accepted intervals.

    The values of :func:`roll_z_by_interval`, in interval order; None for a lane without
    aiding.
    """
    return list(roll_z_by_interval(run, lane).values()) if lane.aids else None


def roll_z_by_interval(run: OfflineRun, lane: Lane) -> dict[int, float]:
    """Normalised roll error e/σ of each accepted interval whose reset lands in the flight.

    e: the lane's true roll error at the first sample after the reset (the aid acts there),
    less what the filter expects to be left of it (the part a step limit held back on
    purpose: ``roll_error_left``, 0 without one); σ: the filter's
    ``roll_sigma`` at that interval's end.

    Returns:
        Interval index → z.
    """
    truth = run.vehicle.truth
    err = lane.navigation.roll - truth.roll
    z: dict[int, float] = {}
    for e in lane.estimates:
        sigma = getattr(e, 'roll_sigma', math.nan)
        if not e.accepted or not math.isfinite(sigma) or sigma <= 0.0:
            continue
        i = int(np.searchsorted(truth.t, e.t_end, side='right'))
        if i < len(truth.t):
            z[e.index] = (float(err[i]) - getattr(e, 'roll_error_left', 0.0)) / sigma
    return z
