r"""A Kalman filter over every sample: roll error, SF error, biases and encoder harmonics.

The paper's estimator (:mod:`rollsf_ros.models.estimators`) reads the SINS−GS roll
difference at the two ends of each interval. Between them it throws away 4999 samples,
and it inherits the encoder's periodic error at both ends. This filter uses every sample,
models the encoder error as harmonics of the encoder angle, separates the roll-gyro bias
from its SF error where the flight allows it, and gives the roll error of the SINS itself,
so that a lane can be *aided* (its roll angle reset), not only scale-corrected.

Measurement (one per paired sample k; the raw roll gyro, so estimation is open-loop)::

    z_k = γ_B,k − γ_GS,k − α_enc,0 + q/2
        = ε_k − g_k + o + Σ_h (A_h·sin hθ_k + B_h·cos hθ_k) + v_k

with ``γ_B = Σ ω_x dt`` the raw SINS roll increment, ``γ_GS = Σ ω_n dt − α_enc`` the GS
roll (METHOD.md Fig. 2), α_enc the encoder reading (α_enc,0 the first) and
``q = 2π/(4·CPR)`` its count. The reading is ``floor(θ/q)·q`` with ``θ = α + e``: its
quantisation error is uniform on [−q, 0), so ``+q/2`` removes its mean and ``v`` has the
variance ``q²/12``; the harmonics are taken in the reading θ (argument: the middle of the
count, ``α_enc + q/2``), where the error of an eccentric disc ``a·sin(α + φ)`` is
``a·sin(θ + φ) − (a²/2)·sin 2(θ + φ) + O(a³)``: H = 2 leaves ≈ a³ (0.04″ for 20′). The
states:

=====  =====================================================================  ==========
 ε      raw SINS roll error: γ_B − Γ (Γ the true roll swept since t0)          rad
 g      GS drift: γ_GS − Γ without the encoder term                            rad
 Δ1     roll-gyro SF error (gyro model ω_x = (1 + Δ1)ω + b_x)                   —
 b_x    roll-gyro bias                                                         rad/s
 b_g    GS MEMS bias                                                           rad/s
 s_g    GS MEMS SF error (its term s_g·∫ω_n is eq. 6's middle term)             —
 o      offset of the first reading: α0 − α_enc,0 (its own error and count)    rad
 A, B   encoder error harmonics h = 1 … H in the encoder reading               rad
=====  =====================================================================  ==========

Dynamics over a sample of length dt (u_k = ω_x,k·dt/(1 + Δ̂1), the swept angle)::

    ε_k = ε_k-1 + Δ1·u_k + b_x·dt + w_ε,     w_ε ~ N(0, N_x²·dt)        (SINS ARW)
    g_k = g_k-1 + b_g·dt + s_g·ω_n,k·dt + w_g, w_g ~ N(0, N_g²·dt)      (GS MEMS ARW)
    b_x, b_g: random walks, q = 2σ_GM²/T_c (+ K_RRW² for b_x)          (the short-term
                                                                         increments of a
                                                                         Gauss–Markov bias)
    Δ1, s_g, o, A_h, B_h: constants

A linear Kalman filter (Groves 2013 ch. 3; the model is the classic angle/bias pair of
Titterton & Weston §13.6 with a known regressor for the SF, as in Savage's gyro
calibration). Γ in the SF regressor is taken from the SINS itself (``u_k``): its error
relative to the true increment is ``Δ1 − Δ̂1``, so the model error is second order
(< 1e-9 rad per sample after the first second).

The encoder quantisation is white only if the count advances irregularly: at spin rates
that are a whole number of counts per sample (3600 °/s = 100 counts per 1 ms with 2500
CPR, and 900, 5400 °/s) it becomes a periodic function of the angle and leaks ≈ 1″ into
the first harmonic, several times its reported σ (0.2″). Irrelevant for the roll (1″
against the 0.4° GS floor) and not visible in the innovations (NIS ≈ 1.02).

What is observable. Only ε − g is measured, and only b_x − b_g drives it: the common
modes (the GS's own drift, ≈ 12 °/h·t, 0.4° at 120 s) follow their prior, so the
covariance of ε and b_x *includes* the GS floor — the honest uncertainty of the roll and
bias the lane applies. At constant spin Γ ∝ t, so Δ1 and b_x are collinear and only their
sum ``Δ1 + b_x/ω`` (the effective SF error) is determined; the filter then splits it by
the priors and says so: the correlation coefficient of Δ1 and b_x in P tends to −1
(``separable`` is false above ``SEPARABLE_CORRELATION``). A varying spin rate separates
them.

Samples that cannot be trusted are not used: a flagged platform-gyro sample (saturation,
±300 °/s on the GYPRO4300) or a non-finite residual loses the GS reference (its ∫ω_n is
wrong by an unknown angle), modelled as a jump of g whose σ grows by ``range·dt`` per lost
sample (linearly: the lost angles of consecutive samples have one sign); a missing or
clipped SINS sample, or a stamp gap, loses part of γ_B (a jump of ε by the angle swept
meanwhile, predicted from the last rate, σ = ``JUMP_FRACTION`` of it): the encoder being
absolute, the GS then re-anchors the SINS and an aided lane gets the lost angle back.

Intervals follow the paper's rule (``t_i = t0 + i·period``, the sample within dt/2 of t_i
closes interval i; the same kernel logic as :class:`~rollsf_ros.models.estimators.
PaperEstimator`, checked by a test). An interval with a flagged sample (the paper's
``REASONS``) is rejected and K, bias held, no roll correction — the conservative rule of
the paper's lane, kept although the filter's own estimate at the end of such an interval
is usually fine (it skipped the bad samples and its covariance says how much that cost);
so is one whose estimate is too uncertain (``'uncertain'``: the effective SF error's 1σ
above ``max_sf_sigma_ppm``, or, when aiding, the roll error's above
``max_roll_sigma_deg``). The filter itself keeps running on the good samples, so the next
clean interval gets everything learnt meanwhile.

Roll aiding (``aid_roll=True``). The estimator knows what the lane applied (the K and
bias it published, the roll corrections), so it knows the lane's roll offset from the raw
SINS; at the end of an accepted interval it publishes the roll correction
``r_i = −(offset_i + ε̂_i)`` that the lane applies after the interval's last sample
(:meth:`~rollsf_ros.models.strapdown.Strapdown.aid_roll`). The lane's roll error is then
what the filter cannot see: ε̂'s error, whose floor is the GS drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np

from rollsf_ros.models.allan import gm_sigma_from_bias_instability
from rollsf_ros.models.estimators import (
    _BACKWARDS,
    _GAP,
    _GIMBAL_SAT,
    _IMU_SAT,
    _LOW_RATE,
    _NONFINITE,
    GAP_FACTOR,
    REASONS,
    IntervalEstimate,
    sample_arrays,
)
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    'FILTER_REASONS',
    'SEPARABLE_CORRELATION',
    'STATE_NAMES',
    'FilterEstimate',
    'KalmanRollEstimator',
    'RollFilterConfig',
    'kalman_estimates',
]

X_ROLL, X_GS, X_SF, X_BIAS, X_GS_BIAS, X_GS_SF, X_OFFSET, X_TIME, X_DRIFT = range(9)
X_ENC = 9
"""State indices; the encoder harmonics follow as A_1, B_1, …, A_H, B_H."""
OBSERVED_SHRINK = 0.5
"""A timing state is reported observed once its 1σ is below this share of its prior's."""

SEPARABLE_CORRELATION = 0.95
"""|corr(Δ1, b_x)| at or above which SF and bias are reported as not separately observable.

At constant spin it is −0.99 from the first interval on (the priors: 600 ppm for Δ1,
185 °/h for b_x); the spin-decay profile (3600 → 1800 °/s over 120 s) only brings it to
−0.95 by the end (the roll gyro's bias wanders by ≈ 100 °/h in 100 s, as much as the
slow rate change can tell apart), a decay 3600 → 900 °/s over 60 s to −0.79. Below 0.95 the
data pin Δ1 to better than 30 % of its marginal σ (√(1 − ρ²) = 0.31) once the sum is
known."""

JUMP_FRACTION = 0.1
"""σ of a lost angle, as a fraction of the angle predicted from the last rate."""
JUMP_FLOOR = 1e-4
"""Smallest σ of a lost angle, rad (20″: a fraction of the encoder count)."""

NIS_GATE = 1.5
"""Default ``nis_gate``: an interval's mean NIS above which the covariance is inflated."""
MAX_INFLATION = 100.0
"""Largest inflation decided at one interval's end."""

_UNCERTAIN = 64
FILTER_REASONS: tuple[tuple[int, str], ...] = (*REASONS, (_UNCERTAIN, 'uncertain'))
"""The paper's rejection reasons plus 'uncertain' (covariance above the gates)."""


def state_names(harmonics: int) -> tuple[str, ...]:
    """Names of the state vector's entries, in order."""
    enc = tuple(f'{ab}{h}' for h in range(1, harmonics + 1) for ab in ('A', 'B'))
    return (
        'roll_error',
        'gs_drift',
        'sf_error',
        'bias',
        'gs_bias',
        'gs_sf_error',
        'encoder_offset',
        'time_offset',
        'clock_drift',
        *enc,
    )


STATE_NAMES = state_names(2)
"""State names for the default two encoder harmonics."""


def _check(
    name: str, value: float, low: float, high: float = math.inf, *, open_low: bool = False
) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    ok = ok and (value > low if open_low else value >= low) and value <= high
    if not ok:
        left = '(' if open_low else '['
        msg = f'{name} must be a finite number in {left}{low}, {high}], got {value!r}'
        raise ValueError(msg)


@dataclass(frozen=True, kw_only=True)
class RollFilterConfig:
    """The filter's sensor model and gates (defaults: the paper's hardware, METHOD.md).

    The roll-gyro figures are the SIIMU02 datasheet's (600 ppm SF, 100 °/h bias
    instability read as IEEE 952 B as :func:`rollsf_ros.models.imu.siimu02` does) with the
    preset's assumed turn-on bias, ARW and RRW; the platform gyro is the GYPRO4300
    (:class:`rollsf_ros.models.gimbal.MemsGyroConfig`), the encoder the AEDB-9340. These are
    what the filter *assumes*; the simulated sensors draw their own errors.

    Args:
        period_s: Correction period Δt, s.
        encoder_cpr: Encoder cycles per revolution (×4 decoded): sets the count q.
        encoder_harmonics: Harmonics H of the encoder error modelled (0: none).
        encoder_error_arcmin: Prior 1σ of each harmonic coefficient, arcmin.
        sf_error_ppm: Prior 1σ of the roll-gyro SF error Δ1, ppm.
        bias_dph: Roll-gyro turn-on bias 1σ, °/h.
        bias_instability_dph: Roll-gyro bias instability B (IEEE 952), °/h.
        bias_correlation_time_s: Correlation time of that bias, s.
        rate_random_walk_dph_rt_h: Roll-gyro rate random walk, °/h/√h.
        angle_random_walk_deg_rt_h: Roll-gyro angle random walk, °/√h.
        gimbal_bias_dph: Platform gyro bias repeatability 1σ, °/h.
        gimbal_bias_instability_dph: Platform gyro in-run bias stability (GM σ), °/h.
        gimbal_bias_correlation_time_s: Its correlation time, s.
        gimbal_sf_error_ppm: Platform gyro SF error 1σ, ppm.
        gimbal_angle_random_walk_deg_rt_h: Platform gyro ARW, °/√h.
        gimbal_gyro_range_dps: Platform gyro range, °/s: at or above it a sample is
            saturated.
        roll_gyro_range_dps: Roll-gyro range, °/s (inf: only given flags count).
        max_sf_sigma_ppm: Gate: the effective SF error's 1σ above which an interval is
            'uncertain', ppm.
        max_roll_sigma_deg: Gate on the roll error's 1σ for aiding, °.
        aid_roll: Publish roll corrections (the aided lane).
        max_roll_step_deg: Largest roll correction after the first, °: a larger one is
            applied up to it and the rest left for the next intervals (inf: no limit).
        time_offset_sigma_s: Prior 1σ of the gimbal stamps' offset left after the
            calibrated one is taken off, s (0: not estimated).
        clock_drift_sigma_ppm: Prior 1σ of the gimbal clock's drift, ppm (0: not estimated).
        stamp_jitter_s: 1σ of the gimbal stamps' jitter, s: measurement noise ω·σ.
        nis_gate: Mean NIS of an interval above which the model is taken as inconsistent
            (sensors worse than assumed): that interval's covariance and the measurement
            noise from then on are inflated by that NIS (:class:`KalmanRollEstimator`;
            0: never).
    """

    period_s: float = 5.0
    encoder_cpr: int = 2500
    encoder_harmonics: int = 2
    encoder_error_arcmin: float = 20.0
    sf_error_ppm: float = 600.0
    bias_dph: float = 150.0
    bias_instability_dph: float = 100.0
    bias_correlation_time_s: float = 100.0
    rate_random_walk_dph_rt_h: float = 10.0
    angle_random_walk_deg_rt_h: float = 0.5
    gimbal_bias_dph: float = 10.0
    gimbal_bias_instability_dph: float = 7.0
    gimbal_bias_correlation_time_s: float = 100.0
    gimbal_sf_error_ppm: float = 280.0
    gimbal_angle_random_walk_deg_rt_h: float = 0.15
    gimbal_gyro_range_dps: float = 300.0
    roll_gyro_range_dps: float = math.inf
    max_sf_sigma_ppm: float = 100.0
    max_roll_sigma_deg: float = 5.0
    aid_roll: bool = False
    max_roll_step_deg: float = math.inf
    time_offset_sigma_s: float = 0.0
    clock_drift_sigma_ppm: float = 0.0
    stamp_jitter_s: float = 0.0
    nis_gate: float = NIS_GATE

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        _check('period_s', self.period_s, 0.0, open_low=True)
        cpr = self.encoder_cpr
        if not isinstance(cpr, int | np.integer) or isinstance(cpr, bool) or cpr < 1:
            msg = f'encoder_cpr must be an integer >= 1, got {cpr!r}'
            raise ValueError(msg)
        h = self.encoder_harmonics
        if not isinstance(h, int | np.integer) or isinstance(h, bool) or not 0 <= h <= 16:
            msg = f'encoder_harmonics must be an integer in [0, 16], got {h!r}'
            raise ValueError(msg)
        for name in (
            'encoder_error_arcmin',
            'sf_error_ppm',
            'bias_dph',
            'bias_instability_dph',
            'rate_random_walk_dph_rt_h',
            'gimbal_bias_dph',
            'gimbal_bias_instability_dph',
            'gimbal_sf_error_ppm',
            'gimbal_angle_random_walk_deg_rt_h',
            'time_offset_sigma_s',
            'clock_drift_sigma_ppm',
            'stamp_jitter_s',
            'nis_gate',
        ):
            _check(name, getattr(self, name), 0.0)
        for name in (
            'bias_correlation_time_s',
            'gimbal_bias_correlation_time_s',
            'angle_random_walk_deg_rt_h',
            'gimbal_gyro_range_dps',
            'max_sf_sigma_ppm',
            'max_roll_sigma_deg',
        ):
            _check(name, getattr(self, name), 0.0, open_low=True)
        r = self.roll_gyro_range_dps
        if not (
            isinstance(r, int | float)
            and not isinstance(r, bool)
            and r > 0.0
            and not math.isnan(r)
        ):
            msg = f'roll_gyro_range_dps must be a number > 0 (inf: none), got {r!r}'
            raise ValueError(msg)
        step = self.max_roll_step_deg
        if not (isinstance(step, int | float) and not isinstance(step, bool) and step > 0.0
                and not math.isnan(step)):
            msg = f'max_roll_step_deg must be a number > 0 (inf: no limit), got {step!r}'
            raise ValueError(msg)
        if not isinstance(self.aid_roll, bool):
            msg = f'aid_roll must be a bool, got {self.aid_roll!r}'
            raise ValueError(msg)

    @property
    def size(self) -> int:
        """Length of the state vector, 9 + 2H."""
        return X_ENC + 2 * int(self.encoder_harmonics)

    @property
    def count_step(self) -> float:
        """Encoder count q, rad."""
        return 2.0 * math.pi / (4 * int(self.encoder_cpr))

    @property
    def bias_gm_sigma(self) -> float:
        """GM σ of the roll-gyro bias instability, rad/s (σ = 1.076·B, IEEE 952)."""
        return gm_sigma_from_bias_instability(self.bias_instability_dph) * DEG_PER_HOUR

    def initial_covariance(self) -> NDArray[np.float64]:
        """P0: ε, g known (zero at t0 by definition), the rest from the priors."""
        n = self.size
        p = np.zeros((n, n))
        # o = α0 − α_enc,0: the first reading's own error, within the harmonics and a count
        amp = self.encoder_error_arcmin * ARCMIN
        p[X_OFFSET, X_OFFSET] = (
            amp * math.sqrt(2.0 * self.encoder_harmonics) + amp + self.count_step
        ) ** 2
        p[X_SF, X_SF] = (self.sf_error_ppm * PPM) ** 2
        p[X_BIAS, X_BIAS] = (self.bias_dph * DEG_PER_HOUR) ** 2 + self.bias_gm_sigma**2
        p[X_GS_BIAS, X_GS_BIAS] = (self.gimbal_bias_dph * DEG_PER_HOUR) ** 2 + (
            self.gimbal_bias_instability_dph * DEG_PER_HOUR
        ) ** 2
        p[X_GS_SF, X_GS_SF] = (self.gimbal_sf_error_ppm * PPM) ** 2
        p[X_TIME, X_TIME] = self.time_offset_sigma_s**2
        p[X_DRIFT, X_DRIFT] = (self.clock_drift_sigma_ppm * PPM) ** 2
        for i in range(X_ENC, n):
            p[i, i] = (self.encoder_error_arcmin * ARCMIN) ** 2
        return p

    def process_noise(self) -> NDArray[np.float64]:
        """Spectral densities [ε, g, b_x, b_g]: rad²/s, rad²/s, (rad/s)²/s, (rad/s)²/s."""
        arw = self.angle_random_walk_deg_rt_h * DEG / 60.0
        arw_g = self.gimbal_angle_random_walk_deg_rt_h * DEG / 60.0
        rrw = self.rate_random_walk_dph_rt_h * DEG_PER_HOUR / 60.0
        gm = self.bias_gm_sigma
        gm_g = self.gimbal_bias_instability_dph * DEG_PER_HOUR
        return np.array(
            [
                arw * arw,
                arw_g * arw_g,
                2.0 * gm * gm / self.bias_correlation_time_s + rrw * rrw,
                2.0 * gm_g * gm_g / self.gimbal_bias_correlation_time_s,
            ]
        )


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
        nis: Mean normalised innovation squared over the interval (≈ 1 if consistent).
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
            ``nis_gate`` (1: consistent so far); the interval that raised it also has its
            1σ values above widened by its own factor.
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


# Scalar state of the kernel (float64; integer fields are exact below 2**53).
(
    _S_STARTED,
    _S_T0,
    _S_TPREV,
    _S_ENCPREV,
    _S_ENCOFF,
    _S_ENCLAST,
    _S_ENCBAD,
    _S_CUR,
    _S_N,
    _S_NRATE,
    _S_SINS,
    _S_GSRES,
    _S_ENCSTART,
    _S_REASONS,
    _S_SKIPPED,
    _S_TSTART,
    _S_GB,
    _S_GR,
    _S_LASTRATE,
    _S_LASTRES,
    _S_BACKWARDS,
    _S_NONFINITE_T,
    _S_GAPS,
    _S_UPDATES,
    _S_NIS,
    _S_NISN,
    _S_GSLOST,
    _S_SINSLOST,
    _S_ENC0,
    _S_WSET,
    _S_W0,
    _S_ANCHOR,
) = range(32)
_S_SIZE = 32
# Parameters of the kernel.
(
    _P_HALF_Q,
    _P_R,
    _P_QR,
    _P_QG,
    _P_QB,
    _P_QBG,
    _P_NH,
    _P_JUMP,
    _P_FLOOR,
    _P_IMU_RANGE,
    _P_GS_RANGE,
    _P_JITTER,
) = range(12)
_P_SIZE = 12


@numba.njit(cache=True)
def _propagate(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    u: float,
    dtr: float,
    dtg: float,
    mdt: float,
    dt: float,
    prm: NDArray[np.float64],
) -> None:  # pragma: no cover
    """Time update x ← F x, P ← F P Fᵀ + Q of one sample (F: I + the ε and g rows, module docs).

    u: swept angle (SF regressor); dtr, dtg: time the SINS / GS integrated (0 for a lost
    sample); mdt: ∫ω_n dt of the sample (s_g regressor); dt: elapsed time (bias walks).
    """
    n = x.shape[0]
    x[X_ROLL] += u * x[X_SF] + dtr * x[X_BIAS]
    x[X_GS] += dtg * x[X_GS_BIAS] + mdt * x[X_GS_SF]
    # F P: rows ε and g; then (F P) Fᵀ: columns ε and g. Exact for this sparse F.
    for j in range(n):
        p[X_ROLL, j] += u * p[X_SF, j] + dtr * p[X_BIAS, j]
        p[X_GS, j] += dtg * p[X_GS_BIAS, j] + mdt * p[X_GS_SF, j]
    for i in range(n):
        p[i, X_ROLL] += u * p[i, X_SF] + dtr * p[i, X_BIAS]
        p[i, X_GS] += dtg * p[i, X_GS_BIAS] + mdt * p[i, X_GS_SF]
    p[X_ROLL, X_ROLL] += prm[_P_QR] * dtr
    p[X_GS, X_GS] += prm[_P_QG] * dtg
    p[X_BIAS, X_BIAS] += prm[_P_QB] * dt
    p[X_GS_BIAS, X_GS_BIAS] += prm[_P_QBG] * dt


@numba.njit(cache=True, inline='always')
def _measurement_row(  # pragma: no cover - compiled
    h: NDArray[np.float64],
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h_time: float,
    h_drift: float,
) -> None:
    """The measurement row H of one sample (module docs) into h."""
    h[:] = 0.0
    h[X_ROLL] = 1.0
    h[X_GS] = -1.0
    h[X_OFFSET] = 1.0
    h[X_TIME] = h_time
    h[X_DRIFT] = h_drift
    # sin hα, cos hα by the angle-addition recursion
    s, c = sa, ca
    for k in range(int(prm[_P_NH])):
        h[X_ENC + 2 * k] = s
        h[X_ENC + 2 * k + 1] = c
        s, c = s * ca + c * sa, c * ca - s * sa


@numba.njit(cache=True, inline='always')
def _predicted(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    r: float,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """The predicted measurement h·x̂ and its variance h·P·h + r; P·h into ph."""
    n = x.shape[0]
    pred = 0.0
    for i in range(n):
        pred += h[i] * x[i]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            if h[j] != 0.0:
                acc += p[i, j] * h[j]
        ph[i] = acc
    sv = r
    for i in range(n):
        sv += h[i] * ph[i]
    return pred, sv


@numba.njit(cache=True)
def _update(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    z: float,
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    h_time: float,
    h_drift: float,
    r_extra: float,
) -> float:  # pragma: no cover
    """Scalar measurement update; returns the normalised innovation squared.

    h_time, h_drift: the regressors of the time offset (ω − ω0) and of the clock drift
    (ω·(t − t0)); r_extra: variance added to the encoder's (the stamp jitter's ω²σ²).
    """
    n = x.shape[0]
    _measurement_row(h, sa, ca, prm, h_time, h_drift)
    pred, sv = _predicted(x, p, h, ph, prm[_P_R] + r_extra)
    nu = z - pred
    inv = 1.0 / sv
    for i in range(n):
        x[i] += ph[i] * inv * nu
    for i in range(n):
        ki = ph[i] * inv
        for j in range(n):
            p[i, j] -= ki * ph[j]
    return float(nu * nu * inv)


@numba.njit(cache=True)
def _reanchor(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    z: float,
    sa: float,
    ca: float,
    prm: NDArray[np.float64],
    h: NDArray[np.float64],
    ph: NDArray[np.float64],
    h_time: float,
    h_drift: float,
    r_extra: float,
) -> None:  # pragma: no cover
    """Re-anchor the GS reference on this sample after it lost its inertial angle.

    A saturated platform gyro misses an unknown angle L of the platform's motion, so the
    GS drift g jumps by L. With L diffuse (no prior), the first good measurement tells
    only L: ĝ ← Σ_{i≠g} h_i x̂_i − z, so that the innovation is zero and no other state
    moves; the error of the new ĝ is Σ_{i≠g} h_i e_i + v, which gives its row of P. The
    roll error ε, SF error and bias are then what the SINS carried across the span.
    """
    n = x.shape[0]
    _measurement_row(h, sa, ca, prm, h_time, h_drift)
    h[X_GS] = 0.0
    pred, var = _predicted(x, p, h, ph, prm[_P_R] + r_extra)
    x[X_GS] = pred - z
    for j in range(n):
        p[X_GS, j] = ph[j]
        p[j, X_GS] = ph[j]
    p[X_GS, X_GS] = var


@numba.njit(cache=True, inline='always')
def _close_interval(  # pragma: no cover - compiled
    s: NDArray[np.float64],
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    out_x: NDArray[np.float64],
    out_p: NDArray[np.float64],
    m: int,
    t_end: float,
    reasons: int,
    next_index: float,
) -> int:
    """Write the open interval (ending at t_end) to row m, open interval next_index there.

    Returns:
        The next free row.
    """
    out_f[m, 0] = s[_S_TSTART]
    out_f[m, 1] = t_end
    out_f[m, 2] = s[_S_SINS]
    out_f[m, 3] = s[_S_GSRES] - (s[_S_ENCLAST] - s[_S_ENCSTART])
    out_f[m, 4] = s[_S_NIS]
    out_i[m, 0] = int(s[_S_CUR])
    out_i[m, 1] = int(s[_S_N])
    out_i[m, 2] = reasons
    out_i[m, 3] = int(s[_S_SKIPPED])
    out_i[m, 4] = int(s[_S_NRATE])
    out_i[m, 5] = int(s[_S_NISN])
    out_x[m, :] = x
    out_p[m, :, :] = p
    s[_S_CUR] = next_index
    s[_S_TSTART] = t_end
    s[_S_N] = 0.0
    s[_S_NRATE] = 0.0
    s[_S_SINS] = 0.0
    s[_S_GSRES] = 0.0
    s[_S_SKIPPED] = 0.0
    s[_S_NIS] = 0.0
    s[_S_NISN] = 0.0
    s[_S_ENCSTART] = s[_S_ENCLAST]
    return m + 1


@numba.njit(cache=True, inline='always')
def _angle_lost(  # pragma: no cover - compiled
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    s: NDArray[np.float64],
    state: int,
    lost_slot: int,
    last_rate: float,
    missing: float,
    dt: float,
    reading_ok: bool,
    used: bool,
    sensor_range: float,
) -> None:
    """One channel's (SINS or GS) angle lost at this sample: a jump of its state with a σ.

    The angle predicted from the last rate is taken off the state; its σ (a fraction of it
    plus a floor, and up to a range per sample for a clipped reading) adds to that of the
    jumps since the channel was last used, linearly, since consecutive losses have one sign.
    """
    lost = last_rate * missing
    if not reading_ok:
        lost += last_rate * dt
    if missing > 0.0 or not used:
        x[state] -= lost
        sig = JUMP_FRACTION * abs(lost) + JUMP_FLOOR
        if not used and reading_ok:
            sig += sensor_range * dt
        old = s[lost_slot]
        s[lost_slot] = old + sig
        p[state, state] += s[lost_slot] ** 2 - old * old
    else:
        s[lost_slot] = 0.0


@numba.njit(cache=True)
def _filter_kernel(
    t: NDArray[np.float64],
    rate: NDArray[np.float64],
    residual: NDArray[np.float64],
    enc: NDArray[np.float64],
    bits: NDArray[np.int64],
    dt: float,
    period: float,
    prm: NDArray[np.float64],
    s: NDArray[np.float64],
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    out_f: NDArray[np.float64],
    out_i: NDArray[np.int64],
    out_x: NDArray[np.float64],
    out_p: NDArray[np.float64],
) -> int:  # pragma: no cover
    """Filter the samples; write each closed interval (with x and P at its end) to out.

    The interval bookkeeping is the paper kernel's (``estimators._interval_kernel``), so
    the intervals and their reasons are the same. out_f rows: t_start, t_end, sins, gs,
    nis sum; out_i rows: index, samples, reason bits, skipped, finite-rate samples, nis
    count.
    """
    two_pi = 2.0 * math.pi
    n = x.shape[0]
    h = np.zeros(n)
    ph = np.zeros(n)
    m = 0
    for k in range(t.shape[0]):
        tk = t[k]
        if s[_S_STARTED] == 0.0:
            if math.isfinite(tk) and math.isfinite(enc[k]):
                s[_S_STARTED] = 1.0
                s[_S_ENC0] = enc[k]
                s[_S_T0] = tk
                s[_S_TPREV] = tk
                s[_S_TSTART] = tk
                s[_S_ENCPREV] = enc[k]
                s[_S_ENCSTART] = enc[k]
                s[_S_ENCLAST] = enc[k]
                s[_S_CUR] = 1.0
                # t0: z = 0 − (0 − α_enc,0) − α_enc,0 (+ q/2) = o + e(α0) + v0
                mid = enc[k] + prm[_P_HALF_Q]
                s[_S_NIS] += _update(
                    x, p, prm[_P_HALF_Q], math.sin(mid), math.cos(mid), prm, h, ph, 0.0, 0.0,
                    0.0)
                s[_S_NISN] += 1.0
            else:
                s[_S_NONFINITE_T] += 1.0
            continue
        if not math.isfinite(tk):
            s[_S_NONFINITE_T] += 1.0
            s[_S_REASONS] = float(int(s[_S_REASONS]) | _NONFINITE)
            continue
        if tk <= s[_S_TPREV]:
            s[_S_BACKWARDS] += 1.0
            s[_S_REASONS] = float(int(s[_S_REASONS]) | _BACKWARDS)
            continue
        step = tk - s[_S_TPREV]
        gap = step > GAP_FACTOR * dt
        if gap:
            s[_S_GAPS] += 1.0
        cur = s[_S_CUR]
        j = max(math.ceil((tk - s[_S_T0] - 0.5 * dt) / period), cur)
        reasons = int(s[_S_REASONS])
        if gap:
            reasons |= _GAP
        if j > cur:
            # The open interval's boundary sample never came: close it at the last sample.
            m = _close_interval(s, x, p, out_f, out_i, out_x, out_p, m, s[_S_TPREV], reasons,
                                float(j))
            reasons = _GAP if gap else 0
        s[_S_N] += 1.0
        s[_S_TPREV] = tk
        flags = bits[k]
        # --- what this sample lost: missing time (gap), SINS and GS readings
        missing = step - dt if gap else 0.0
        rate_ok = math.isfinite(rate[k])
        res_ok = math.isfinite(residual[k])
        gs_ok = res_ok and (flags & _GIMBAL_SAT) == 0
        sins_ok = rate_ok and (flags & _IMU_SAT) == 0
        if not rate_ok or not res_ok:
            reasons |= _NONFINITE
        one_plus = 1.0 + x[X_SF]
        u = 0.0
        dtr = 0.0
        if rate_ok:
            s[_S_SINS] += rate[k] * dt
            s[_S_GB] += rate[k] * dt
            s[_S_NRATE] += 1.0
            u = rate[k] * dt / one_plus
            dtr = dt
        mdt = 0.0
        dtg = 0.0
        if res_ok:
            s[_S_GSRES] += residual[k] * dt
            s[_S_GR] += residual[k] * dt
            mdt = residual[k] * dt
            dtg = dt
        _propagate(x, p, u, dtr, dtg, mdt, step, prm)
        # angles lost over a gap, at a non-finite reading, or clipped (saturation): SINS, GS
        _angle_lost(x, p, s, X_ROLL, _S_SINSLOST, s[_S_LASTRATE], missing, dt, rate_ok,
                    sins_ok, prm[_P_IMU_RANGE])
        # a clipped platform gyro: the GS is re-anchored on its next good sample (no σ
        # guessed for the missed angle, which can exceed the range per sample)
        gs_sat = res_ok and not gs_ok
        if gs_sat:
            s[_S_ANCHOR] = 1.0
        _angle_lost(x, p, s, X_GS, _S_GSLOST, s[_S_LASTRES], missing, dt, res_ok,
                    gs_ok or gs_sat, prm[_P_GS_RANGE])
        if rate_ok:
            s[_S_LASTRATE] = rate[k] / one_plus
            # the rate regresses the timing states (its ARW times 100 µs: below 1e-6 rad)
            if s[_S_WSET] == 0.0:
                s[_S_WSET] = 1.0
                s[_S_W0] = s[_S_LASTRATE]
        if res_ok:
            s[_S_LASTRES] = residual[k]
        # --- encoder: unwrap by whole turns (the paper kernel's rule)
        enc_ok = math.isfinite(enc[k])
        if enc_ok:
            d = enc[k] - s[_S_ENCPREV]
            s[_S_ENCOFF] -= two_pi * math.floor(d / two_pi + 0.5)
            s[_S_ENCPREV] = enc[k]
            s[_S_ENCLAST] = enc[k] + s[_S_ENCOFF]
            if s[_S_ENCBAD] != 0.0:
                reasons |= _NONFINITE
                s[_S_ENCBAD] = 0.0
        else:
            reasons |= _NONFINITE
            s[_S_ENCBAD] = 1.0
        reasons |= flags
        if sins_ok and gs_ok and enc_ok:
            z = s[_S_GB] - (s[_S_GR] - s[_S_ENCLAST]) - s[_S_ENC0] + prm[_P_HALF_Q]
            # the harmonics' argument: the middle of the count (the reading's mean)
            mid = enc[k] + prm[_P_HALF_Q]
            w = s[_S_LASTRATE]
            jit = w * prm[_P_JITTER]
            if s[_S_ANCHOR] != 0.0:
                s[_S_ANCHOR] = 0.0
                _reanchor(x, p, z, math.sin(mid), math.cos(mid), prm, h, ph, w - s[_S_W0],
                          w * (tk - s[_S_T0]), jit * jit)
            else:
                s[_S_NIS] += _update(x, p, z, math.sin(mid), math.cos(mid), prm, h, ph,
                                     w - s[_S_W0], w * (tk - s[_S_T0]), jit * jit)
                s[_S_NISN] += 1.0
            s[_S_UPDATES] += 1.0
        else:
            s[_S_SKIPPED] += 1.0
        s[_S_REASONS] = float(reasons)
        if tk >= s[_S_T0] + s[_S_CUR] * period - 0.5 * dt:
            m = _close_interval(s, x, p, out_f, out_i, out_x, out_p, m, tk, reasons,
                                s[_S_CUR] + 1.0)
            s[_S_REASONS] = 0.0
    return m


class KalmanRollEstimator:
    """The per-sample Kalman filter of the module docs, fed samples as they come.

    Satisfies :class:`~rollsf_ros.models.estimators.RollScaleEstimator`: ``update``
    returns the intervals the samples close (as :class:`FilterEstimate`), ``correction``
    and ``bias`` are what the lane applies from then on. Feeding the samples in chunks of
    any size gives exactly the same estimates as one call.

    Args:
        config: Sensor model, gates, aiding.
        dt: Sample period, s.

    Raises:
        ValueError: A bad dt, or a period shorter than two samples.
    """

    def __init__(self, config: RollFilterConfig, *, dt: float) -> None:
        config.validate()
        if not (math.isfinite(dt) and dt > 0.0):
            msg = f'dt must be a finite number > 0, got {dt}'
            raise ValueError(msg)
        if config.period_s < 2.0 * dt:
            msg = f'period_s must be at least 2 samples (2·dt = {2.0 * dt}), got {config.period_s}'
            raise ValueError(msg)
        self.config = config
        self.dt = float(dt)
        q = config.count_step
        qd = config.process_noise()
        self._prm = np.array(
            [
                0.5 * q,
                q * q / 12.0,
                qd[0],
                qd[1],
                qd[2],
                qd[3],
                float(config.encoder_harmonics),
                JUMP_FRACTION,
                JUMP_FLOOR,
                config.roll_gyro_range_dps * DEG
                if math.isfinite(config.roll_gyro_range_dps)
                else 0.0,
                config.gimbal_gyro_range_dps * DEG,
                config.stamp_jitter_s,
            ]
        )
        self._s = np.zeros(_S_SIZE)
        self._x = np.zeros(config.size)
        self._p = config.initial_covariance()
        self._k = 1.0
        self._bias = 0.0
        self._offset = 0.0  # the lane's roll minus the raw SINS roll, rad
        self._aided = False  # a roll correction has been made (the next ones are limited)
        self._received = 0
        self._intervals = 0
        self._rejected = 0
        self._nis_inflation = 1.0  # product of the R inflations so far (`_inflation`)
        self.names = state_names(config.encoder_harmonics)

    @property
    def correction(self) -> float:
        """K in force for the next sample (1 before the first accepted interval)."""
        return self._k

    @property
    def bias(self) -> float:
        """Bias the lane subtracts after scaling, rad/s (0 before the first interval)."""
        return self._bias

    @property
    def state(self) -> NDArray[np.float64]:
        """The current state vector (a copy; ``names`` gives the entries)."""
        return self._x.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """The current covariance (a copy)."""
        return self._p.copy()

    @property
    def counters(self) -> dict[str, int]:
        """Samples received, skipped (backwards, non-finite stamp), gaps, updates, intervals."""
        s = self._s
        return {
            'samples': self._received,
            'stamp_backwards': int(s[_S_BACKWARDS]),
            'skipped_nonfinite': int(s[_S_NONFINITE_T]),
            'gaps': int(s[_S_GAPS]),
            'updates': int(s[_S_UPDATES]),
            'intervals': self._intervals,
            'rejected': self._rejected,
        }

    def update(
        self,
        t: ArrayLike,
        roll_rate: ArrayLike,
        residual_rate: ArrayLike,
        encoder_angle: ArrayLike,
        flags: ArrayLike | None = None,
        imu_flags: ArrayLike | None = None,
        *,
        gaps: ArrayLike | None = None,
    ) -> list[IntervalEstimate]:
        """Feed samples in stamp order; return the intervals they complete.

        Args:
            t: Stamps, s, (n,).
            roll_rate: Raw SINS roll-gyro rate, rad/s, (n,) (average over the sample).
            residual_rate: Platform MEMS gyro rate, rad/s, (n,).
            encoder_angle: Platform angle relative to the body, rad, (n,).
            flags: Platform gyro saturation flags, bool (n,), or None.
            imu_flags: Roll-gyro saturation flags, bool (n,), or None.
            gaps: Samples in a gap too long to bridge (no GS reference), bool (n,), or None.

        Returns:
            The intervals closed by these samples, in order (:class:`FilterEstimate`).

        Raises:
            ValueError: The arrays are not 1-D of one length.
        """
        imu_range = self._prm[_P_IMU_RANGE]
        ts, rate, residual, enc, bits = sample_arrays(
            t, roll_rate, residual_rate, encoder_angle, flags, imu_flags,
            residual_rate_limit=self.config.gimbal_gyro_range_dps * DEG,
            roll_rate_limit=imu_range if imu_range > 0.0 else None, gaps=gaps)
        n = ts.shape[0]
        closed: list[IntervalEstimate] = []
        start = 0
        while start < n:
            # Run the kernel up to the sample that can close the open interval, so that an
            # inflation decided at its end (in `_close`) acts from the next sample on: the
            # split follows from the stream alone, so any chunking gives the same result.
            stop = self._next_stop(ts, start)
            closed += self._run(ts[start:stop], rate[start:stop], residual[start:stop],
                                enc[start:stop], bits[start:stop])
            start = stop
        self._received += n
        return closed

    def _next_stop(self, ts: NDArray[np.float64], start: int) -> int:
        """End (exclusive) of the next kernel run.

        Through the first sample at or past the open interval's boundary (the kernel's
        closing rule), else every sample left.
        """
        s = self._s
        if s[_S_STARTED] == 0.0:
            return start + 1  # t0 is the first good sample: the boundaries follow from it
        boundary = s[_S_T0] + s[_S_CUR] * self.config.period_s - 0.5 * self.dt
        past = np.flatnonzero(ts[start:] >= boundary)
        return start + int(past[0]) + 1 if past.size else ts.shape[0]

    def _run(
        self,
        ts: NDArray[np.float64],
        rate: NDArray[np.float64],
        residual: NDArray[np.float64],
        enc: NDArray[np.float64],
        bits: NDArray[np.int64],
    ) -> list[IntervalEstimate]:
        """One kernel call over these samples; the intervals it closes."""
        n = ts.shape[0]
        size = self._x.shape[0]
        rows = 2 * n
        out_f = np.empty((rows, 5))
        out_i = np.empty((rows, 6), dtype=np.int64)
        out_x = np.empty((rows, size))
        out_p = np.empty((rows, size, size))
        m = _filter_kernel(
            ts,
            rate,
            residual,
            enc,
            bits,
            self.dt,
            self.config.period_s,
            self._prm,
            self._s,
            self._x,
            self._p,
            out_f,
            out_i,
            out_x,
            out_p,
        )
        return [self._close(out_f[r], out_i[r], out_x[r], out_p[r]) for r in range(m)]

    def _inflation(self, nis: float) -> float:
        """The step factor for an interval of mean NIS ``nis`` (1: consistent).

        A mean NIS above ``nis_gate`` says the innovations are larger than the filter's
        innovation variance HPHᵀ + R predicts: the sensors are worse than it assumes. The
        factor is that NIS (the one that would have made it 1: covariance matching, Mehra
        1972), at most ``MAX_INFLATION`` per interval. It widens the interval's reported
        covariance (its 1σ, and so its gates), and the measurement noise R from then on, so
        that the next interval's NIS comes back to ≈ 1. The live P is left alone: most of
        the roll's 1σ is the GS drift's prior, which no innovation informs (ε − g is what
        is measured), and scaling all of P made that 1σ ≈ 11× too wide in a measured run
        (docs/results.md).
        """
        gate = self.config.nis_gate
        # never below 1: a gate under 1 must not shrink R (that would claim confidence)
        if gate <= 0.0 or not math.isfinite(nis) or nis <= max(gate, 1.0):
            return 1.0
        return min(nis, MAX_INFLATION)

    def _close(
        self,
        f: NDArray[np.float64],
        i: NDArray[np.int64],
        x: NDArray[np.float64],
        p: NDArray[np.float64],
    ) -> FilterEstimate:
        """Turn a closed interval's filter state into K, bias and a roll correction."""
        cfg = self.config
        t_start, t_end, sins, gs, nis_sum = (float(v) for v in f)
        index, samples, reasons, skipped, n_rate, nis_n = (int(v) for v in i)
        nis = nis_sum / nis_n if nis_n else math.nan
        inflation = self._inflation(nis)
        if inflation != 1.0:
            # this interval's figures, and R from its closing sample on (`update` stops the
            # kernel there, so any chunking of the samples gives the same result)
            p = p * inflation
            self._prm[_P_R] *= inflation
            self._nis_inflation *= inflation
        # The lane's offset from the raw SINS at t_end: the K and bias of this interval
        # were the ones in force (published at its start).
        offset = self._offset + (self._k - 1.0) * sins - self._bias * n_rate * self.dt
        sf, bias = float(x[X_SF]), float(x[X_BIAS])
        var_sf, var_b = float(p[X_SF, X_SF]), float(p[X_BIAS, X_BIAS])
        cov = float(p[X_SF, X_BIAS])
        corr = cov / math.sqrt(var_sf * var_b) if var_sf > 0.0 and var_b > 0.0 else 0.0
        mean_rate = sins / (n_rate * self.dt * (1.0 + sf)) if n_rate else math.nan
        if mean_rate != 0.0 and math.isfinite(mean_rate):
            eff = sf + bias / mean_rate
            eff_var = var_sf + 2.0 * cov / mean_rate + var_b / mean_rate**2
        else:
            eff, eff_var = math.nan, math.inf
        eff_sigma = math.sqrt(max(eff_var, 0.0))
        roll_sigma = math.sqrt(max(float(p[X_ROLL, X_ROLL]), 0.0))
        finite = bool(np.all(np.isfinite(x)) and np.all(np.isfinite(p)))
        if not finite:
            reasons |= _NONFINITE
        elif not math.isfinite(mean_rate) or mean_rate == 0.0:
            reasons |= _LOW_RATE
        elif eff_sigma > cfg.max_sf_sigma_ppm * PPM or (
            cfg.aid_roll and roll_sigma > cfg.max_roll_sigma_deg * DEG
        ):
            reasons |= _UNCERTAIN
        accepted = reasons == 0
        lane_roll_error = offset + float(x[X_ROLL])
        roll_correction = 0.0
        if accepted:
            self._k = 1.0 / (1.0 + sf)
            self._bias = self._k * bias  # K·ω_x − K·b̂ = K·(ω_x − b̂)
            if cfg.aid_roll:
                roll_correction = -lane_roll_error
                if self._aided:
                    # a bounded jump in the published roll; the rest comes next interval
                    step = cfg.max_roll_step_deg * DEG
                    roll_correction = min(max(roll_correction, -step), step)
                self._aided = True
        else:
            self._rejected += 1
        self._offset = offset + roll_correction
        self._intervals += 1
        reason = next((name for bit, name in FILTER_REASONS if reasons & bit), '')
        nh = cfg.encoder_harmonics
        amps = tuple(float(math.hypot(x[X_ENC + 2 * h], x[X_ENC + 2 * h + 1])) for h in range(nh))
        sig_t = math.sqrt(max(float(p[X_TIME, X_TIME]), 0.0))
        sig_r = math.sqrt(max(float(p[X_DRIFT, X_DRIFT]), 0.0))
        var_r = float(p[X_DRIFT, X_DRIFT])
        # against the effective SF error: at constant spin the drift, the SF error and the
        # bias over the rate are one regressor (ω·t), so only their sum is seen
        cov_r = (float(p[X_SF, X_DRIFT]) + float(p[X_BIAS, X_DRIFT]) / mean_rate
                 if math.isfinite(mean_rate) and mean_rate != 0.0 else math.nan)
        corr_r = (cov_r / math.sqrt(eff_var * var_r)
                  if var_r > 0.0 and 0.0 < eff_var < math.inf and math.isfinite(cov_r) else 0.0)
        prior_t = cfg.time_offset_sigma_s
        prior_r = cfg.clock_drift_sigma_ppm * PPM
        return FilterEstimate(
            index=index,
            t_start=t_start,
            t_end=t_end,
            samples=samples,
            sins_increment=sins,
            gs_increment=gs,
            roll_difference=sins - gs,
            sf_error=sf,
            correction=self._k,
            accepted=accepted,
            reason=reason,
            bias=self._bias,
            roll_correction=roll_correction,
            sf_sigma=math.sqrt(max(var_sf, 0.0)),
            bias_estimate=bias,
            bias_sigma=math.sqrt(max(var_b, 0.0)),
            mean_rate=mean_rate,
            effective_sf_error=eff,
            effective_sf_sigma=eff_sigma,
            sf_bias_correlation=corr,
            separable=abs(corr) < SEPARABLE_CORRELATION,
            roll_error=float(x[X_ROLL]),
            roll_sigma=roll_sigma,
            lane_roll_error=lane_roll_error,
            encoder_amplitude=amps,
            skipped=skipped,
            nis=nis,
            nis_inflation=self._nis_inflation,
            time_offset=float(x[X_TIME]),
            time_offset_sigma=sig_t,
            time_offset_observed=prior_t > 0.0 and sig_t < OBSERVED_SHRINK * prior_t,
            clock_drift=float(x[X_DRIFT]),
            clock_drift_sigma=sig_r,
            drift_sf_correlation=corr_r,
            drift_observed=(prior_r > 0.0 and sig_r < OBSERVED_SHRINK * prior_r
                            and abs(corr_r) < SEPARABLE_CORRELATION),
            state=tuple(float(v) for v in x),
            covariance=tuple(tuple(float(v) for v in row) for row in p),
        )


def kalman_estimates(
    t: ArrayLike,
    roll_rate: ArrayLike,
    residual_rate: ArrayLike,
    encoder_angle: ArrayLike,
    config: RollFilterConfig,
    flags: ArrayLike | None = None,
    *,
    imu_flags: ArrayLike | None = None,
    dt: float | None = None,
) -> list[IntervalEstimate]:
    """The filter over a whole record: ``KalmanRollEstimator`` + one ``update``.

    Args:
        t: Stamps, s, (N+1,).
        roll_rate: Raw SINS roll-gyro rate, rad/s, (N+1,).
        residual_rate: Platform MEMS gyro rate, rad/s, (N+1,).
        encoder_angle: Platform angle relative to the body, rad, (N+1,).
        config: The filter configuration.
        flags: Platform gyro saturation flags, bool (N+1,), or None.
        imu_flags: Roll-gyro saturation flags, bool (N+1,), or None.
        dt: Sample period, s; None: the median stamp step.

    Returns:
        Every completed interval, in order.

    Raises:
        ValueError: Bad shapes or parameters.
    """
    if dt is None:
        steps = np.diff(np.asarray(t, dtype=np.float64))
        steps = steps[np.isfinite(steps) & (steps > 0.0)]
        if steps.size == 0:
            msg = 'dt cannot be inferred: t needs at least 2 increasing finite stamps'
            raise ValueError(msg)
        dt = float(np.median(steps))
    est = KalmanRollEstimator(config, dt=dt)
    return est.update(t, roll_rate, residual_rate, encoder_angle, flags, imu_flags)
