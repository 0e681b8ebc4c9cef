"""The report of a flight, computed from its bag alone: table, report.json and plots.

`rollsf run`, `rollsf replay` and `rollsf report` all call :func:`build_report` on a bag, so
a report says only what the recorded messages show. Lanes are found by their topics
(`/<lane>/sins/odom`, `/<lane>/sf/correction`).

- With the truth topics (a simulated flight) the lanes are compared with the truth: roll,
  cross-track and vertical error, and the residual SF error against the true roll-gyro SF
  error, which is measured from `/imu/data` against `/truth/imu` (the effective one: SF
  plus bias over the mean spin), not taken from a config.
- Without them (a real flight) the report gives what can be known from the sensors: K and
  Δ1 per correction interval (`/<lane>/sf/*`, with the verdict of each interval from
  `/diagnostics`), the SINS − GS roll difference over time (the raw roll gyro integrated
  from `/imu/data` against the GS roll reference ∫ω_n dt − encoder, METHOD.md Fig. 2; and
  each lane's roll against the same reference), stamp gaps, platform MEMS saturation and
  every warning on `/diagnostics`. A simulated flight gets these too.

Roll angles are compared as the unwrapped Float64 rolls the nodes publish
(`/truth/roll`, `/<lane>/sins/roll`, index-aligned with the odometry of the same node): a
quaternion sampled at 10 Hz cannot be unwrapped at a 10 Hz spin.

The package, along its seams: :mod:`.model` (the report's data model), :mod:`.samples`
(non-finite IMU samples left out), :mod:`.streams` (each stream's timing and clock),
:mod:`.windows` (per-interval sums in one pass), :mod:`.pairing` (samples paired across
streams), :mod:`.metrics` (figures over the bag's arrays), :mod:`.diagnostics`
(`/diagnostics` read back), :mod:`.budget` (the error budget beside the measurement),
:mod:`.fmt` and :mod:`.table` (the text), :mod:`.plots` (report.json and the PNGs) and
:mod:`.build` (:func:`build_report`, orchestration only). A lane's figures against the truth
are defined once, for the report and Monte Carlo alike, in :mod:`rollsf_ros.lane_metrics`.
"""

from rollsf_ros.report.budget import BUDGET_BASIS, INTERVAL_BUDGET_FIELDS, lane_budget
from rollsf_ros.report.build import build_report
from rollsf_ros.report.metrics import lanes_window
from rollsf_ros.report.model import (
    GIMBAL_GYRO_RANGE_DPS,
    REPORT_TIMES_S,
    Bridge,
    BudgetFigures,
    Estimate,
    Interval,
    LaneBudget,
    LaneReport,
    Report,
)
from rollsf_ros.report.plots import write_outputs
from rollsf_ros.report.table import format_table
from rollsf_ros.topics import ESTIMATOR_INPUTS, check_types, expected_type, usable_stamps

__all__ = [
    'BUDGET_BASIS',
    'ESTIMATOR_INPUTS',
    'GIMBAL_GYRO_RANGE_DPS',
    'INTERVAL_BUDGET_FIELDS',
    'REPORT_TIMES_S',
    'Bridge',
    'BudgetFigures',
    'Estimate',
    'Interval',
    'LaneBudget',
    'LaneReport',
    'Report',
    'build_report',
    'check_types',
    'expected_type',
    'format_table',
    'lane_budget',
    'lanes_window',
    'usable_stamps',
    'write_outputs',
]
