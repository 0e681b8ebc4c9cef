"""The Kalman roll filter's configuration: its sensor model, gates and state layout.

The state vector, its model and the defaults' sources: docs/models.md, "The Kalman filter".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.models.allan import gm_sigma_from_bias_instability
from rollsf_ros.models.checks import check_integer, check_range
from rollsf_ros.models.units import ARCMIN, DEG, DEG_PER_HOUR, PPM

if TYPE_CHECKING:
    from numpy.typing import NDArray

X_ROLL, X_GS, X_SF, X_BIAS, X_GS_BIAS, X_GS_SF, X_OFFSET, X_TIME, X_DRIFT = range(9)
X_ENC = 9
"""State indices; the encoder harmonics follow as A_1, B_1, …, A_H, B_H."""

NIS_GATE = 1.5
"""Default ``nis_gate``: an interval's mean NIS above which the covariance is inflated."""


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


@dataclass(frozen=True, kw_only=True)
class RollFilterConfig:
    """The filter's sensor model and gates (defaults: the paper's hardware, METHOD.md).

    The roll-gyro figures are the SIIMU02 datasheet's (600 ppm SF, 100 °/h bias
    instability read as IEEE 952 B as :func:`rollsf_ros.models.imu.siimu02` does) with the
    preset's assumed turn-on bias, ARW and RRW; the platform gyro is the GYPRO4300
    (:class:`rollsf_ros.models.platform_gyro.MemsGyroConfig`), the encoder the AEDB-9340. These are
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
        gimbal_bias_margin: Factor on both platform gyro bias figures above (turn-on and
            in-run): the one term no innovation checks (SINS − GS measures ε − g; the GS
            drift follows its prior), so the roll's 1σ rests on it; 2 keeps that 1σ
            honest for a platform gyro up to 2× its datasheet (docs/results.md).
        gimbal_bias_calibration_dph: 1σ of the platform gyro bias calibration at rest, °/h
            (0: not calibrated): the bias prior is then it and ``launch_bias_shift_dph``
            in place of ``gimbal_bias_dph`` and ``gimbal_bias_instability_dph`` (the
            calibration estimated the in-run state at launch), both × the margin.
        launch_bias_shift_dph: 1σ of the platform gyro bias's shift at launch, °/h.
        initial_roll_sigma_deg: Roll 1σ of the alignment at t0, °: an error common to the
            SINS roll and the GS roll (the platform's initial roll is set from the same
            leveling), so P0 carries it on ε and g with correlation 1; ε − g never sees it.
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
    gimbal_bias_margin: float = 2.0
    gimbal_bias_calibration_dph: float = 0.0
    launch_bias_shift_dph: float = 3.0
    initial_roll_sigma_deg: float = 0.0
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
        check_range('period_s', self.period_s, 0.0, lo_open=True)
        check_integer('encoder_cpr', self.encoder_cpr, 1)
        check_integer('encoder_harmonics', self.encoder_harmonics, 0, 16)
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
            'gimbal_bias_calibration_dph',
            'launch_bias_shift_dph',
            'initial_roll_sigma_deg',
            'time_offset_sigma_s',
            'clock_drift_sigma_ppm',
            'stamp_jitter_s',
            'nis_gate',
        ):
            check_range(name, getattr(self, name), 0.0)
        for name in (
            'bias_correlation_time_s',
            'gimbal_bias_correlation_time_s',
            'angle_random_walk_deg_rt_h',
            'gimbal_gyro_range_dps',
            'max_sf_sigma_ppm',
            'max_roll_sigma_deg',
        ):
            check_range(name, getattr(self, name), 0.0, lo_open=True)
        # below 1 it would claim more of the platform gyro than its datasheet does
        check_range('gimbal_bias_margin', self.gimbal_bias_margin, 1.0, 100.0)
        for name in ('roll_gyro_range_dps', 'max_roll_step_deg'):
            # inf: no range (only given flags count) / no limit on a roll step
            check_range(name, getattr(self, name), 0.0, lo_open=True, allow_inf=True)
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
        """P0: ε, g share the alignment's roll error (0 at a perfect start); the rest priors."""
        n = self.size
        p = np.zeros((n, n))
        roll = (self.initial_roll_sigma_deg * DEG) ** 2
        p[X_ROLL, X_ROLL] = p[X_GS, X_GS] = p[X_ROLL, X_GS] = p[X_GS, X_ROLL] = roll
        # o = α0 − α_enc,0: the first reading's own error, within the harmonics and a count
        amp = self.encoder_error_arcmin * ARCMIN
        p[X_OFFSET, X_OFFSET] = (
            amp * math.sqrt(2.0 * self.encoder_harmonics) + amp + self.count_step
        ) ** 2
        p[X_SF, X_SF] = (self.sf_error_ppm * PPM) ** 2
        p[X_BIAS, X_BIAS] = (self.bias_dph * DEG_PER_HOUR) ** 2 + self.bias_gm_sigma**2
        p[X_GS_BIAS, X_GS_BIAS] = (self.gimbal_bias_margin * DEG_PER_HOUR) ** 2 * (
            self.gimbal_bias_dph**2 + self.gimbal_bias_instability_dph**2
            if self.gimbal_bias_calibration_dph == 0.0
            else self.gimbal_bias_calibration_dph**2 + self.launch_bias_shift_dph**2
        )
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
        gm_g = self.gimbal_bias_margin * self.gimbal_bias_instability_dph * DEG_PER_HOUR
        return np.array(
            [
                arw * arw,
                arw_g * arw_g,
                2.0 * gm * gm / self.bias_correlation_time_s + rrw * rrw,
                2.0 * gm_g * gm_g / self.gimbal_bias_correlation_time_s,
            ]
        )

