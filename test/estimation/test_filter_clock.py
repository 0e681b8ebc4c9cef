"""The Kalman filter's clock-drift state measured directly (the boards' clocks at the host)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_filters import CONFIG, DT, flight, normalised_error

from rollsf_ros.estimation.filter_config import X_DRIFT
from rollsf_ros.estimation.filter_estimate import SEPARABLE_CORRELATION
from rollsf_ros.estimation.filters import KalmanRollEstimator
from rollsf_ros.models.units import PPM

DRIFTING = dataclasses.replace(CONFIG, clock_drift_sigma_ppm=50.0)


def estimates(f: object, measured: tuple[float, float] | None, cut_s: float = 2.0
              ) -> list[object]:
    """The filter over the flight, the drift measured (value, 1σ) at ``cut_s`` if given."""
    est = KalmanRollEstimator(DRIFTING, dt=DT)
    t = f.t  # type: ignore[attr-defined]
    cut = int(np.searchsorted(t, cut_s))
    out: list[object] = []
    for part in (slice(0, cut), slice(cut, t.size)):
        out += est.update_arrays(t[part], f.roll_rate[part],  # type: ignore[attr-defined]
                          f.residual_rate[part], f.encoder_angle[part])  # type: ignore[attr-defined]
        if measured is not None and part.start == 0:
            est.measure_clock_drift(*measured)
    return out


def test_a_measured_drift_is_told_apart_from_the_sf_at_constant_spin() -> None:
    rng = np.random.default_rng(6)
    f = flight(rng, config=DRIFTING)
    drift = float(f.truth[0, X_DRIFT])
    sigma = 0.5 * PPM
    z = drift + sigma * float(np.random.default_rng(60).standard_normal())
    blind = estimates(f, None)[-1]
    told = estimates(f, (z, sigma * sigma))[-1]
    assert abs(blind.drift_sf_correlation) > SEPARABLE_CORRELATION  # type: ignore[attr-defined]
    assert told.clock_drift_sigma < 0.5 * PPM  # type: ignore[attr-defined]
    assert told.drift_observed  # type: ignore[attr-defined]
    # the rate error the lane applies is then the roll gyro's own, within its σ, which the
    # drift's 50 ppm prior no longer widens
    assert told.effective_sf_sigma < 0.2 * blind.effective_sf_sigma  # type: ignore[attr-defined]
    assert np.all(np.abs(normalised_error(f, told)) < 3.0)  # type: ignore[arg-type]


def test_a_bad_measurement_is_refused() -> None:
    est = KalmanRollEstimator(DRIFTING, dt=DT)
    for drift, var in ((float('nan'), 1e-12), (0.0, 0.0), (0.0, -1.0), (0.0, float('inf'))):
        with pytest.raises(ValueError, match='clock-drift measurement'):
            est.measure_clock_drift(drift, var)
