"""The platform gyro's SF error from a pre-launch calibration: body at rest, platform swung.

The gimbal's rate modulation (±295 °/s, 2.5 s) turns the platform while the body stands
still, so the encoder reads the platform angle itself. The SF error is the slope of the
gyro's integrated reading minus the encoder angle on that angle, fitted by least squares
with a bias and the encoder's first two harmonics. Gimbal seeds 2 … N + 1 (those of the
flights' seed list); prints the median, p95 and worst of |ŝ_g − s_g| (docs/aiding.md)::

    .venv/bin/python tools/sg_ground_calibration.py [--duration S] [--seeds N]
"""

from __future__ import annotations

import argparse

import numpy as np

from rollsf_ros.models.gimbal import GimbalConfig, simulate_gimbal
from rollsf_ros.models.units import PPM

DT = 1e-3
CONFIG = GimbalConfig(rate_modulation_dps=295.0, rate_modulation_period_s=2.5)


def sf_error(duration: float, seed: int) -> float:
    """|ŝ_g − s_g| of one calibration, ppm."""
    n = round(duration / DT) + 1
    out = simulate_gimbal(np.zeros(n), np.zeros(n), DT, CONFIG, np.random.default_rng(seed))
    t = np.arange(n) * DT
    reading = np.concatenate(([0.0], np.cumsum(out.residual_rate[1:]) * DT))
    angle = out.encoder_angle - out.encoder_angle[0]  # the body at rest: the platform's
    theta = out.encoder_angle
    design = np.column_stack([angle, t, np.ones(n), np.sin(theta), np.cos(theta),
                              np.sin(2.0 * theta), np.cos(2.0 * theta)])
    fit, *_ = np.linalg.lstsq(design, reading - angle, rcond=None)
    return abs(float(fit[0]) - out.mems_scale_factor_error) / PPM


def main() -> None:
    """Print the statistics."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--seeds', type=int, default=20)
    args = parser.parse_args()
    shortest = 3.0 * CONFIG.rate_modulation_period_s
    if not (args.duration >= shortest and args.seeds >= 1):
        parser.error(f'--duration must be at least 3 periods ({shortest} s) and --seeds at '
                     'least 1')
    errors = np.array([sf_error(args.duration, seed + 1) for seed in range(1, args.seeds + 1)])
    print(f'|s_g error|, ppm, {args.duration} s at rest ({args.seeds} seeds): median '
          f'{np.median(errors):.2f}  p95 {np.percentile(errors, 95):.2f}  worst '
          f'{errors.max():.2f}')


if __name__ == '__main__':
    main()
