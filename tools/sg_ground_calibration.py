"""The gimbal board's pre-launch calibration of its platform gyro's SF error, over seeds.

Body at rest, the loop swings the platform by ±295 °/s (2.5 s period) and the board fits
the MEMS reading against the encoder (`models.ground_calibration.estimate_sf_error`). Gimbal seeds
2 … N + 1 (those of the flights' seed list); prints the median, p95 and worst of
|ŝ_g − s_g|, of the board's 1σ and of |ŝ_g − s_g|/σ (docs/aiding.md)::

    .venv/bin/python tools/sg_ground_calibration.py [--duration S] [--seeds N]
"""

from __future__ import annotations

import argparse

import numpy as np

from rollsf_ros.models.gimbal import Gimbal
from rollsf_ros.models.gimbal_config import GimbalConfig
from rollsf_ros.models.ground_calibration import GROUND_PERIODS
from rollsf_ros.models.units import PPM

DT = 1e-3


def calibration(duration: float, seed: int) -> tuple[float, float]:
    """|ŝ_g − s_g| and the board's 1σ of one calibration, ppm."""
    gimbal = Gimbal(GimbalConfig(ground_calibration_s=duration), DT,
                    np.random.default_rng(seed), 0.0)
    cal = gimbal.ground_calibration
    assert cal is not None  # calibrated: duration > 0
    return abs(cal.sf_error - gimbal.mems_scale_factor_error) / PPM, cal.sigma / PPM


def _line(name: str, v: np.ndarray) -> str:
    return (f'{name:18s} median {np.median(v):6.2f}  p95 {np.percentile(v, 95):6.2f}  '
            f'worst {v.max():6.2f}')


def main() -> None:
    """Print the statistics."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=30.0)
    parser.add_argument('--seeds', type=int, default=20)
    args = parser.parse_args()
    shortest = GROUND_PERIODS * GimbalConfig().ground_swing_period_s
    if not (args.duration >= shortest and args.seeds >= 1):
        parser.error(f'--duration must be at least {GROUND_PERIODS} periods ({shortest} s) '
                     'and --seeds at least 1')
    rows = np.array([calibration(args.duration, seed + 1) for seed in range(1, args.seeds + 1)])
    print(f'{args.duration} s at rest, {args.seeds} seeds')
    print(_line('|s_g error|, ppm', rows[:, 0]))
    print(_line('board 1σ, ppm', rows[:, 1]))
    print(_line('|error| / 1σ', rows[:, 0] / rows[:, 1]))


if __name__ == '__main__':
    main()
