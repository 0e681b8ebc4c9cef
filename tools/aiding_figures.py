"""The aided lane's figures over a fixed seed list, on the offline chain (docs/aiding.md).

Seed i flies IMU seed i and gimbal seed i + 1, lane ``kalman_aided`` only; prints the
median, p95 and worst of each figure's magnitude over the seeds
(:func:`rollsf_ros.montecarlo.statistics.statistics`)::

    .venv/bin/python tools/aiding_figures.py [--config FILE] [--seeds N] [--set K=V ...]

Figures: ``first_t_s`` / ``first_deg`` the first roll correction's time and size;
``max_after_deg`` the largest |roll error| after the first accepted interval
(:func:`rollsf_ros.lane_metrics.worst_roll_error`, as the report and Monte Carlo);
``final_deg`` |roll error| at the end; ``cross_m`` / ``vertical_m`` |position error| at the
end in the track frame; ``jump_deg`` the largest one-sample change of the roll error after
the first correction (what a correction adds to the published odometry); ``rejected``
intervals rejected; ``sg_sigma_ppm`` / ``sg_error_ppm`` / ``sg_sf_corr`` the filter's
platform-gyro SF error at the last accepted interval: its 1σ, |ŝ_g − s_g| and corr(Δ1, s_g)
from its covariance (s_g of the readings as reported: what a ground calibration leaves of
the drawn one). Over the spans of rejected intervals (carried on the corrected SINS), the
largest of the flight: ``span_budget_deg`` the bridge's budget 1σ
(``models.flight_budget.bridge_roll_sigma``, as in the report's ``bridges``), ``span_truth_deg``
|Euler roll error growth|, ``span_axis_deg`` |roll-axis error growth| (the lane's K·Δθ −
b̂·dt less the true ∫ω_x: what the budget describes) and ``span_axis_z`` that over the
budget, ``span_filter_deg`` |growth as the filter saw it| and ``span_filter_z`` that over
the budget (NaN: no span).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.estimation.filter_config import X_GS_SF, X_SF
from rollsf_ros.estimation.filter_estimate import FilterEstimate
from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.lane_metrics import worst_roll_error
from rollsf_ros.models.budget import BudgetInputs
from rollsf_ros.models.flight_budget import bridge_roll_sigma
from rollsf_ros.models.units import DEG, PPM
from rollsf_ros.montecarlo.metrics import after_first_correction, track_frame_errors
from rollsf_ros.montecarlo.statistics import statistics
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from rollsf_ros.flight.offline import OfflineRun


def figures(config_path: Path | None, seed: int, sets: list[str]) -> dict[str, float]:
    """One flight's figures."""
    config = load_config(config_path, sets=[f'imu_simulator.seed={seed}',
                                            f'gimbal_simulator.seed={seed + 1}',
                                            'rollsf.lanes=[kalman_aided]', *sets])
    run = simulate_offline(config)
    truth = run.vehicle.truth
    lane = run.lanes['kalman_aided']
    err = (lane.navigation.roll - truth.roll) / DEG
    first, angle = lane.aids[0]
    _, cross, vertical = track_frame_errors(truth, lane.navigation)
    last = [e for e in lane.estimates if e.accepted][-1]
    p = np.asarray(last.covariance)
    scale = float(np.sqrt(p[X_SF, X_SF] * p[X_GS_SF, X_GS_SF]))
    return {
        'first_t_s': float(truth.t[first]),
        'first_deg': abs(angle) / DEG,
        'max_after_deg': worst_roll_error(err, after_first_correction(truth.t, lane)),
        'final_deg': float(abs(err[-1])),
        'cross_m': abs(cross),
        'vertical_m': abs(vertical),
        'jump_deg': float(np.abs(np.diff(err[first:])).max()),
        'rejected': float(sum(not e.accepted for e in lane.estimates)),
        'sg_sigma_ppm': float(np.sqrt(p[X_GS_SF, X_GS_SF])) / PPM,
        'sg_error_ppm': abs(last.state[X_GS_SF] - run.gimbal.reported_sf_error) / PPM,
        'sg_sf_corr': float(p[X_SF, X_GS_SF]) / scale if scale > 0.0 else 0.0,
        **span_figures(run),
    }


def span_figures(run: OfflineRun) -> dict[str, float]:
    """The largest figures over the spans of rejected intervals (NaN without a span)."""
    truth = run.vehicle.truth
    lane = run.lanes['kalman_aided']
    err = lane.navigation.roll - truth.roll
    # the lane's roll-axis error: its corrected roll-gyro increments less the true ones
    axis = np.cumsum(lane.correction * run.vehicle.measured.delta_theta[:, 0]
                     - lane.bias * truth.dt - truth.delta_theta[:, 0])
    walk = BudgetInputs().roll_gyro_random_walk
    spans, before, rows = [], None, []
    for e in [*lane.estimates, None]:
        if e is not None and not e.accepted:
            rows.append(e)
            continue
        if rows and isinstance(before, FilterEstimate):
            spans.append((before, rows))
        rows = []
        if e is not None:
            before = e
    out: dict[str, list[float]] = {'span_budget_deg': [], 'span_truth_deg': [],
                                   'span_axis_deg': [], 'span_axis_z': [],
                                   'span_filter_deg': [], 'span_filter_z': []}
    for b, span in spans:
        start, end = span[0].t_start, span[-1].t_end
        i0, i1 = np.searchsorted(truth.t - truth.t[0], [start + 1e-9, end + 1e-9])
        angle = abs(float(np.sum(truth.delta_theta[i0:i1, 0])))
        sigma = bridge_roll_sigma(b.sf_sigma, b.bias_sigma, b.sf_bias_correlation, angle,
                                  end - start, random_walk=walk)
        seen = span[-1].lane_roll_error - b.roll_error_left
        out['span_budget_deg'].append(sigma / DEG)
        out['span_truth_deg'].append(abs(err[i1 - 1] - err[i0]) / DEG)
        grown = abs(float(axis[i1 - 1] - axis[i0 - 1]))
        out['span_axis_deg'].append(grown / DEG)
        out['span_axis_z'].append(grown / sigma)
        out['span_filter_deg'].append(abs(seen) / DEG)
        out['span_filter_z'].append(abs(seen) / sigma)
    return {k: max(v) if v else math.nan for k, v in out.items()}


def main() -> None:
    """Print the statistics."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--config', type=Path, default=None)
    parser.add_argument('--seeds', type=int, default=20)
    parser.add_argument('--set', dest='sets', action='append', default=[])
    args = parser.parse_args()
    rows = [figures(args.config, seed, args.sets) for seed in range(1, args.seeds + 1)]
    print(f'{"figure":15s} {"median":>10s} {"p95":>10s} {"worst":>10s}   ({args.seeds} seeds)')
    for key in rows[0]:
        s = statistics([r[key] for r in rows])
        if s['n']:
            print(f'{key:15s} {s["median_abs"]:10.4f} {s["p95_abs"]:10.4f} {s["max_abs"]:10.4f}')


if __name__ == '__main__':
    main()
