"""A triad's output stage: the increments clipped at the range, quantised, remainder carried.

Steps 3 and 4 of docs/models.md, "IMU error model": the average rate Δ/dt is clipped at
±range and the sample flagged; a pulse-output IMU then reports the change of its quantised
running sum, ``out[k] = q·(round(S[k]/q) − round(S[k−1]/q))``, so that Σ out never departs
from Σ input by more than q/2 and the quantisation error does not accumulate.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    'QuantisedOutput',
]

FloatArray = NDArray[np.float64]


class QuantisedOutput:
    """The output stage of one triad, its running sums carried across calls.

    Args:
        measurement_range: ± limit of the average rate per axis, rad/s | m/s² (inf: none).
        quantization: LSB of the output increment per axis, rad | m/s (0: none).
        dt: Sample interval, s.
    """

    def __init__(self, measurement_range: ArrayLike, quantization: ArrayLike, dt: float) -> None:
        self._limit = np.asarray(measurement_range) * dt
        self._lsb = np.asarray(quantization)
        self._sum_in = np.zeros(3)
        self._sum_count = np.zeros(3)

    def read(self, i: int, y: FloatArray, saturated: NDArray[np.bool_]) -> FloatArray:
        """The output of axis ``i`` for its increments ``y`` (clipped in place).

        Args:
            i: Axis, 0..2.
            y: The axis's increments after the error terms, shape (n,); clipped in place.
            saturated: Out: True where the axis hit its range, shape (n,) (left as is when
                the range is infinite).

        Returns:
            The output increments, shape (n,).
        """
        limit = self._limit[i]
        if math.isfinite(limit):
            saturated[:] = np.abs(y) > limit
            np.clip(y, -limit, limit, out=y)

        q = self._lsb[i]
        if q > 0.0:
            running = np.cumsum(np.concatenate(([self._sum_in[i]], y)))[1:]
            count = np.rint(running / q)
            y = np.diff(count, prepend=self._sum_count[i]) * q
            self._sum_in[i] = running[-1]
            self._sum_count[i] = count[-1]
        return y
