"""The figures of docs/results.md, "900 °/s: the count resonance".

Over the seed list 1..20 of ``rollsf montecarlo --seeds 1..20 --sf-mode fixed`` (IMU seed s,
gimbal seed s + 1), lanes raw and kalman_aided, on the offline chain: per interval 1..8 the
NEES and max |z| of the filter's roll (z = (ε − ε̂)/σ, ε the raw SINS roll error) and of the
aided lane (its roll error after the reset, less what a step limit held back, over the
filter's σ, as ``rollsf montecarlo`` pools it; and its max over all interval ends), and the
count error u = reading − (true angle + e(α)): the correlation of u one turn of 900 °/s
apart (400 samples) and the rms of its 0.1 s means over a white count's.

Usage: python tools/count_resonance.py [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from rollsf_ros.flight.offline import simulate_offline
from rollsf_ros.montecarlo.metrics import roll_z_by_interval
from rollsf_ros.montecarlo.tasks import flight_config, flight_draws, flight_tasks
from rollsf_ros.run_config import load_config

INTERVALS = 8
TURN_SAMPLES = 400  # one turn at 900 °/s and 1 kHz


def main() -> None:
    """Fly the 20 flights with the given settings; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--set', action='append', default=[], dest='sets')
    args = parser.parse_args()
    config = load_config(sets=['rollsf.lanes=[raw, kalman_aided]', *args.sets])
    q = 2.0 * math.pi / (4 * config.gimbal_simulator.encoder_cpr)  # a count
    filt = np.full((20, INTERVALS), np.nan)
    lane = np.full((20, INTERVALS), np.nan)
    turn, means, pooled = [], [], []
    tasks = flight_tasks(config, 20, 0, 'fixed', seeds=list(range(1, 21)))
    for r, task in enumerate(tasks):
        run = simulate_offline(flight_config(task.config, flight_draws(task)))
        truth = run.vehicle.truth
        eps = run.lanes['raw'].navigation.roll - truth.roll
        aided = run.lanes['kalman_aided']
        for e in aided.estimates[:INTERVALS]:
            j = int(np.searchsorted(truth.t, e.t_end - 1e-9, side='left'))
            filt[r, e.index - 1] = (eps[j] - eps[0] - e.roll_error) / e.roll_sigma
        z = roll_z_by_interval(run, aided)
        for index, value in z.items():
            if index <= INTERVALS:
                lane[r, index - 1] = value
        pooled += list(z.values())
        g = run.gimbal
        u = (g.encoder_angle - (g.relative_angle_true + g.encoder_error))[1:6001] / q
        u -= u.mean()
        turn.append(float(np.corrcoef(u[:-TURN_SAMPLES], u[TURN_SAMPLES:])[0, 1]))
        means.append(u[:800].reshape(INTERVALS, 100).mean(axis=1) / (math.sqrt(1.0 / 12.0) / 10.0))
    np.set_printoptions(precision=2, suppress=True, linewidth=120)
    print('intervals 1..8')
    print('filter NEES ', np.mean(filt**2, axis=0))
    print('filter max|z|', np.max(np.abs(filt), axis=0))
    with np.errstate(invalid='ignore'):
        print('lane NEES   ', np.array([np.nanmean(c**2) if np.isfinite(c).any() else np.nan
                                        for c in lane.T]))
        print('lane max|z| ', np.array([np.nanmax(np.abs(c)) if np.isfinite(c).any() else np.nan
                                        for c in lane.T]))
    print('0.1 s means of u, rms / white', np.sqrt(np.mean(np.array(means) ** 2, axis=0)))
    print(f'corr(u_k, u_k+{TURN_SAMPLES}) median {np.median(turn):.2f}')
    print(f'lane, all interval ends: max |z| {np.max(np.abs(pooled)):.2f}')


if __name__ == '__main__':
    main()
