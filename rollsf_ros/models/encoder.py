"""The optical incremental encoder of the platform angle relative to the body (AEDB-9340).

``count = floor((alpha + e(alpha))/q)`` with ``q = 2π/(4·CPR)`` (×4 decoding, multi-turn)
and the angle-periodic position error ``e(alpha) = Σ_h a_h·sin(h·alpha + φ_h)`` (disc
eccentricity first). Theory and figures: docs/models.md, "The gimbal" (Encoder).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rollsf_ros.models.checks import check_integer, check_range
from rollsf_ros.models.units import ARCMIN

__all__ = [
    'EncoderConfig',
    'encoder_reading',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class EncoderConfig:
    """Optical incremental encoder of the platform angle relative to the body (AEDB-9340).

    Args:
        encoder_cpr: Cycles per revolution (1250 or 2500 for the AEDB-9340); the count
            is ×4 decoded, so there are ``4 * encoder_cpr`` counts per revolution.
        encoder_error_arcmin: Amplitude of the angle-periodic position error, arcmin
            (±20′ per revolution for the AEDB-9340); the sum of the harmonic amplitudes.
        encoder_error_harmonics: Relative weights of harmonics 1, 2, … of the error in the
            relative angle (normalised so that their absolute values sum to 1).
        encoder_error_phases_rad: Phase of each harmonic, rad; ``None`` draws them uniformly
            in [0, 2π) from the gimbal's generator.
    """

    encoder_cpr: int = 2500
    encoder_error_arcmin: float = 20.0
    encoder_error_harmonics: tuple[float, ...] = (1.0,)
    encoder_error_phases_rad: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Check every field.

        Raises:
            ValueError: Naming the field and its allowed range.
        """
        check_integer('encoder_cpr', self.encoder_cpr, 1)
        check_range('encoder_error_arcmin', self.encoder_error_arcmin, 0.0, 10800.0)
        weights = self.encoder_error_harmonics
        if (
            not isinstance(weights, tuple)
            or not weights
            or not all(isinstance(w, int | float) and math.isfinite(w) and w >= 0 for w in weights)
            or sum(weights) <= 0.0
        ):
            msg = (
                'encoder_error_harmonics must be a non-empty tuple of finite weights >= 0 '
                f'with a positive sum, got {weights!r}'
            )
            raise ValueError(msg)
        phases = self.encoder_error_phases_rad
        if phases is not None and (
            not isinstance(phases, tuple)
            or len(phases) != len(weights)
            or not all(isinstance(p, int | float) and math.isfinite(p) for p in phases)
        ):
            msg = (
                'encoder_error_phases_rad must be None or a tuple of finite phases, one per '
                f'harmonic ({len(weights)}), got {phases!r}'
            )
            raise ValueError(msg)

    @property
    def count_step(self) -> float:
        """One count of the ×4-decoded encoder, rad."""
        return 2.0 * math.pi / (4 * int(self.encoder_cpr))

    @property
    def harmonic_amplitudes(self) -> FloatArray:
        """Amplitude a_h of each harmonic h = 1, 2, …, rad."""
        w = np.asarray(self.encoder_error_harmonics, dtype=np.float64)
        return np.asarray(self.encoder_error_arcmin * ARCMIN * w / w.sum(), dtype=np.float64)

def encoder_reading(
    encoder: EncoderConfig, relative_angle: FloatArray, phases: FloatArray
) -> tuple[FloatArray, NDArray[np.int64], FloatArray]:
    """Encoder reading of the true relative angle.

    Args:
        encoder: Encoder configuration.
        relative_angle: True platform angle relative to the body, unwrapped, rad.
        phases: Phase of each harmonic of the position error, rad.

    Returns:
        ``(encoder_angle, encoder_count, encoder_error)``: reading (rad), raw ×4 count, and
        the periodic position error e(alpha) before quantisation (rad).
    """
    alpha = np.asarray(relative_angle, dtype=np.float64)
    amps = encoder.harmonic_amplitudes
    err = np.zeros_like(alpha)
    for i, (amp, phase) in enumerate(zip(amps, phases, strict=True)):
        if amp != 0.0:
            err += amp * np.sin((i + 1) * alpha + phase)
    step = encoder.count_step
    count = np.floor((alpha + err) / step).astype(np.int64)
    return (count * step).astype(np.float64), count, err
