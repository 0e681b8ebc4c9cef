"""One sensor triad's error terms applied to the true increments, its state carried.

Steps 1 and 2 of docs/models.md, "IMU error model" (IEEE Std 952-1997, IEEE Std 1293-1998;
Groves 2013 sect. 4.4.6): misalignment and scale factor ``Δ' = (I + diag(s) + M)·Δ``, then
the turn-on bias, the first-order Gauss–Markov bias instability (exact discretisation), the
rate random walk and the angle (velocity) random walk as rates integrated over the sample;
the output stage (range, quantisation) is :mod:`rollsf_ros.models.quantised_output`.

Random numbers: the run's errors are drawn from the run's generator, always in the same
order and number; the noise comes from child generators, one per (term, axis), each read
sequentially, so that a record measured in chunks is bit-identical to the record measured
at once, and a zero term draws nothing without shifting the other streams.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from rollsf_ros.models.quantised_output import QuantisedOutput
from rollsf_ros.models.sensor_errors import SensorErrors

__all__ = [
    'NOISE_TERMS',
    'DrawnErrors',
    'SensorTriad',
    'spawn_streams',
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class DrawnErrors:
    """The error values of one triad for this run (fixed part + random draw), SI.

    Attributes:
        turn_on_bias: Turn-on bias per axis, rad/s | m/s², shape (3,).
        scale_factor_error: Scale-factor error per axis, fraction, shape (3,).
        misalignment: Cross-coupling matrix, rad, zero diagonal, shape (3, 3).
        initial_gm_bias: Gauss–Markov bias at t[0], rad/s | m/s², shape (3,).
    """

    turn_on_bias: FloatArray
    scale_factor_error: FloatArray
    misalignment: FloatArray
    initial_gm_bias: FloatArray


NOISE_TERMS = ('random_walk', 'bias_instability', 'rate_random_walk')
"""Noise sources of a triad; each (term, axis) has its own random stream."""


class SensorTriad:
    """One sensor triad: its drawn errors and its state (GM, RRW, the output stage's sums).

    The run's errors are drawn from ``rng``; the noise comes from ``streams``, one
    generator per (term, axis) in the order of ``NOISE_TERMS`` × x, y, z, so that each
    stream is read sequentially (chunked == one-shot) and a zero term draws nothing without
    shifting the others.

    Args:
        errors: The triad's figures.
        rng: The run's generator; the errors are drawn from it here.
        streams: The triad's noise generators, one per (term, axis) as above.
        dt: Sample interval, s.
    """

    def __init__(
        self,
        errors: SensorErrors,
        rng: np.random.Generator,
        streams: Sequence[np.random.Generator],
        dt: float,
    ) -> None:
        e = errors
        # Always drawn, in this order, so the stream does not depend on which figures are 0.
        bias = np.add(e.turn_on_bias, np.multiply(e.turn_on_bias_sigma, rng.standard_normal(3)))
        sf = np.add(
            e.scale_factor_error, np.multiply(e.scale_factor_error_sigma, rng.standard_normal(3))
        )
        mis = np.add(e.misalignment, e.misalignment_sigma * rng.standard_normal((3, 3)))
        np.fill_diagonal(mis, 0.0)
        sigma_gm = np.asarray(e.bias_instability_sigma)
        gm0 = sigma_gm * rng.standard_normal(3)
        self.drawn = DrawnErrors(bias, sf, mis, gm0.copy())
        self.dt = dt
        self._bias_increment = bias * dt
        self._coupling = np.diag(sf) + mis

        tau = np.asarray(e.bias_correlation_time)
        self._gm_phi = np.exp(-dt / tau)
        # σ·√(1 − φ²), with 1 − e^(−2dt/T) formed without cancellation.
        self._gm_drive = sigma_gm * np.sqrt(-np.expm1(-2.0 * dt / tau))
        self._gm_state = gm0
        self._rrw_state = np.zeros(3)
        steps = {
            'random_walk': np.asarray(e.random_walk) * math.sqrt(dt),
            'bias_instability': self._gm_drive,
            'rate_random_walk': np.asarray(e.rate_random_walk) * math.sqrt(dt),
        }
        # Per axis: (term, step, stream) of the non-zero noise terms.
        self._noise: list[list[tuple[str, float, np.random.Generator]]] = [
            [
                (term, float(steps[term][i]), streams[3 * t + i])
                for t, term in enumerate(NOISE_TERMS)
                if steps[term][i] > 0.0
            ]
            for i in range(3)
        ]
        self._output = QuantisedOutput(e.measurement_range, e.quantization, dt)

    def process(self, x: FloatArray, out: FloatArray, saturated: NDArray[np.bool_]) -> None:
        """Measure true increments ``x`` (n, 3) into ``out`` and ``saturated`` (n, 3).

        Works one axis at a time on contiguous 1-D arrays (column slices of (n, 3) arrays
        are strided and several times slower).
        """
        n = x.shape[0]
        xt = np.ascontiguousarray(x.T)
        for i in range(3):
            y = xt[i].copy()
            for j in range(3):
                if self._coupling[i, j] != 0.0:
                    y += self._coupling[i, j] * xt[j]
            if self._bias_increment[i] != 0.0:
                y += self._bias_increment[i]
            for term, step, stream in self._noise[i]:
                drive: FloatArray = step * stream.standard_normal((n,))
                if term == 'random_walk':
                    y += drive
                elif term == 'bias_instability':
                    y += self._gauss_markov(i, drive) * self.dt
                else:
                    # Running sum with the carried state first: np.cumsum adds left to right,
                    # so chunks give the same sums, bit for bit, as the whole record.
                    walk = np.cumsum(np.concatenate(([self._rrw_state[i]], drive)))[1:]
                    self._rrw_state[i] = walk[-1]
                    y += walk * self.dt
            out[:, i] = self._output.read(i, y, saturated[:, i])

    def _gauss_markov(self, i: int, drive: FloatArray) -> FloatArray:
        """b[k] = φ·b[k-1] + drive[k] on axis i, state carried across calls."""
        phi = self._gm_phi[i]
        # lfilter's state after a sample is φ·b[k]: pass φ·b[last] to continue exactly.
        b: Any = lfilter([1.0], [1.0, -phi], drive, zi=[phi * self._gm_state[i]])[0]
        self._gm_state[i] = b[-1]
        return np.asarray(b, dtype=np.float64)


def spawn_streams(rng: np.random.Generator, n: int) -> list[np.random.Generator]:
    """Independent child generators (SeedSequence spawning; does not advance ``rng``).

    Args:
        rng: The run's generator.
        n: How many.

    Returns:
        The n child generators.
    """
    try:
        return rng.spawn(n)
    except TypeError:
        # A generator built without a SeedSequence: seed the children from its stream.
        seed = np.random.SeedSequence(rng.integers(0, 2**63, size=4).tolist())
        return [np.random.default_rng(s) for s in seed.spawn(n)]
