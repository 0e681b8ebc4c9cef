"""A Kalman lane's interval as the filter closes it: the record and the figures it holds.

:class:`FilterEstimate` is what :class:`~rollsf_ros.estimation.filters.KalmanRollEstimator`
publishes for each closed interval; :func:`effective_sf` and :func:`clock_states` read
the interval's state and covariance as the figures it reports (the effective SF error
the gates judge, the time offset and clock drift and whether they are observed). The
model: docs/models.md, "The Kalman filter".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

from rollsf_ros.estimation.estimators import IntervalEstimate
from rollsf_ros.estimation.filter_config import X_BIAS, X_DRIFT, X_SF, X_TIME
from rollsf_ros.models.units import PPM

if TYPE_CHECKING:
    from rollsf_ros.estimation.filter_config import RollFilterConfig

OBSERVED_SHRINK = 0.5
"""A timing state is reported observed once its 1σ is below this share of its prior's."""

SEPARABLE_CORRELATION = 0.95
"""|corr(Δ1, b_x)| at or above which SF and bias are reported as not separately observable.

Why 0.95, with the correlations measured on the profiles: docs/models.md, "The Kalman
filter"."""


@dataclass(frozen=True, kw_only=True)
class FilterEstimate(IntervalEstimate):
    """One interval of the Kalman lane: the paper's fields plus the filter's.

    ``sf_error`` is the filter's Δ̂1 (K = 1/(1 + Δ̂1)); ``bias`` the K·b̂_x the lane
    subtracts after scaling; ``roll_correction`` what an aided lane adds to its roll after
    ``t_end`` (0 for a rejected interval or a lane without aiding). 1σ values come from
    the filter's covariance.

    Attributes:
        sf_sigma: 1σ of Δ̂1.
        bias_estimate: b̂_x, rad/s.
        bias_sigma: 1σ of b̂_x, rad/s (includes the GS bias, which it cannot be told from).
        mean_rate: Mean roll rate over the interval (raw SINS / (1 + Δ̂1)), rad/s.
        effective_sf_error: Δ̂1 + b̂_x/mean_rate: what the lane's drift rate is made of.
        effective_sf_sigma: Its 1σ.
        sf_bias_correlation: corr(Δ̂1, b̂_x) from P.
        separable: Whether SF and bias are separately observable (|corr| below
            ``SEPARABLE_CORRELATION``); if not, only ``effective_sf_error`` is meaningful.
        roll_error: ε̂ at t_end: the raw SINS roll error, rad.
        roll_sigma: Its 1σ, rad (with the GS drift the filter cannot see).
        lane_roll_error: The lane's roll error at t_end before this interval's
            correction (its offset from the raw SINS plus ε̂), rad.
        encoder_amplitude: Estimated amplitude of each encoder harmonic, rad.
        skipped: Samples whose measurement was not used.
        nis: Mean normalised innovation squared over the interval as first filtered,
            before its own inflation (≈ 1 if consistent).
        time_offset: Estimated gimbal stamp offset left after the calibrated one, s.
        time_offset_sigma: Its 1σ, s (its prior's while not observed).
        time_offset_observed: Whether the flight has made it observable (1σ below
            ``OBSERVED_SHRINK`` of the prior's; never at constant spin, where it is a
            constant roll offset merged with the encoder's zero offset).
        clock_drift: Estimated gimbal clock drift (fraction).
        clock_drift_sigma: Its 1σ.
        drift_sf_correlation: corr(r̂, effective SF error) from P (→ −1 at constant spin: a
            drift is an SF error there).
        drift_observed: Whether the drift is told apart from the SF error (1σ below
            ``OBSERVED_SHRINK`` of the prior's and |corr| below ``SEPARABLE_CORRELATION``).
        state: The state vector at t_end (``state_names``).
        covariance: Its covariance.
        nis_inflation: Product of the factors the filter has inflated its measurement
            noise by up to t_end, because an interval's ``nis`` was above the configured
            ``nis_gate`` (1: consistent so far); the interval that raised it was filtered
            again with it, so its state and 1σ values above are the inflated R's.
    """

    sf_sigma: float
    bias_estimate: float
    bias_sigma: float
    mean_rate: float
    effective_sf_error: float
    effective_sf_sigma: float
    sf_bias_correlation: float
    separable: bool
    roll_error: float
    roll_sigma: float
    lane_roll_error: float
    encoder_amplitude: tuple[float, ...]
    skipped: int
    nis: float
    time_offset: float
    time_offset_sigma: float
    time_offset_observed: bool
    clock_drift: float
    clock_drift_sigma: float
    drift_sf_correlation: float
    drift_observed: bool
    state: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]
    nis_inflation: float = 1.0

    @property
    def roll_error_left(self) -> float:
        """The lane's roll error the filter expects after this interval's correction, rad.

        What a step limit (``max_roll_step_deg``) held back on purpose; 0 without one.
        """
        return self.lane_roll_error + self.roll_correction


class EffectiveSf(NamedTuple):
    """The SF error as the interval sees it: the SF error and the bias over the mean rate."""

    mean_rate: float
    """The interval's mean roll rate, rad/s (NaN without rate samples)."""
    error: float
    """SF error + bias / mean rate (NaN at no rate)."""
    variance: float
    """Its variance (inf at no rate)."""
    sigma: float
    """Its 1σ."""
    sf_bias_correlation: float
    """Correlation of the SF error and bias estimates (0 without variance)."""


def effective_sf(xs: list[float], ps: list[list[float]], sins: float, n_rate: int,
                  dt: float) -> EffectiveSf:
    """The effective SF error of an interval from its filter state.

    Args:
        xs: The state.
        ps: Its covariance.
        sins: The raw SINS roll increment over the interval, rad.
        n_rate: The interval's rate samples.
        dt: The IMU sample interval, s.
    """
    sf, bias = xs[X_SF], xs[X_BIAS]
    var_sf, var_b = ps[X_SF][X_SF], ps[X_BIAS][X_BIAS]
    cov = ps[X_SF][X_BIAS]
    corr = cov / math.sqrt(var_sf * var_b) if var_sf > 0.0 and var_b > 0.0 else 0.0
    mean_rate = sins / (n_rate * dt * (1.0 + sf)) if n_rate else math.nan
    if mean_rate != 0.0 and math.isfinite(mean_rate):
        eff = sf + bias / mean_rate
        eff_var = var_sf + 2.0 * cov / mean_rate + var_b / mean_rate**2
    else:
        eff, eff_var = math.nan, math.inf
    return EffectiveSf(mean_rate=mean_rate, error=eff, variance=eff_var,
                        sigma=math.sqrt(max(eff_var, 0.0)), sf_bias_correlation=corr)


class ClockStates(NamedTuple):
    """How well the interval's filter knows the gimbal's time offset and clock drift."""

    time_offset_sigma: float
    time_offset_observed: bool
    drift_sigma: float
    drift_sf_correlation: float
    drift_observed: bool


def clock_states(cfg: RollFilterConfig, xs: list[float], ps: list[list[float]],
                  eff: EffectiveSf) -> ClockStates:
    """The time offset's and clock drift's 1σ, and whether the measurements shrank them.

    Args:
        cfg: The filter's configuration (the priors).
        xs: The state.
        ps: Its covariance.
        eff: The interval's effective SF error (:func:`effective_sf`).
    """
    mean_rate, eff_var = eff.mean_rate, eff.variance
    sig_t = math.sqrt(max(ps[X_TIME][X_TIME], 0.0))
    sig_r = math.sqrt(max(ps[X_DRIFT][X_DRIFT], 0.0))
    var_r = ps[X_DRIFT][X_DRIFT]
    # against the effective SF error: at constant spin the drift, the SF error and the
    # bias over the rate are one regressor (ω·t), so only their sum is seen
    cov_r = (ps[X_SF][X_DRIFT] + ps[X_BIAS][X_DRIFT] / mean_rate
             if math.isfinite(mean_rate) and mean_rate != 0.0 else math.nan)
    corr_r = (cov_r / math.sqrt(eff_var * var_r)
              if var_r > 0.0 and 0.0 < eff_var < math.inf and math.isfinite(cov_r) else 0.0)
    prior_t = cfg.time_offset_sigma_s
    prior_r = cfg.clock_drift_sigma_ppm * PPM
    return ClockStates(
        time_offset_sigma=sig_t,
        time_offset_observed=prior_t > 0.0 and sig_t < OBSERVED_SHRINK * prior_t,
        drift_sigma=sig_r,
        drift_sf_correlation=corr_r,
        drift_observed=(prior_r > 0.0 and sig_r < OBSERVED_SHRINK * prior_r
                        and abs(corr_r) < SEPARABLE_CORRELATION),
    )
