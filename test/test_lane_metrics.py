"""The figures of a lane, defined once: what counts as after the first correction, the
largest roll error there, the reference lane and the drift it removes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.lane_metrics import (
    after_first_correction,
    drift_left_pct,
    drift_removed_pct,
    reference_lane,
    worst_roll_error,
)

T = np.arange(0.0, 10.0, 1.0)


def test_an_uncorrected_lane_is_judged_over_every_sample() -> None:
    assert after_first_correction(T, None, corrected=False).all()


def test_a_corrected_lane_that_accepted_nothing_has_no_sample_after() -> None:
    assert not after_first_correction(T, None, corrected=True).any()


def test_the_samples_after_the_first_correction_leave_out_its_end() -> None:
    after = after_first_correction(T, 5.0, corrected=True)
    np.testing.assert_array_equal(np.flatnonzero(after), [6, 7, 8, 9])
    # a stamp at the end to rounding is not after it
    assert not after_first_correction(np.array([5.0 + 1e-12]), 5.0, corrected=True).any()


def test_the_worst_roll_error_is_a_magnitude_and_nan_without_a_sample() -> None:
    err = np.array([0.1, -3.0, 2.0, -0.5])
    assert worst_roll_error(err, np.ones(4, dtype=bool)) == 3.0
    assert worst_roll_error(err, np.array([False, False, True, True])) == 2.0
    assert math.isnan(worst_roll_error(err, np.zeros(4, dtype=bool)))
    # a sample whose error is not known makes the figure unknown: the caller leaves out
    # what it knows was not recorded
    assert math.isnan(worst_roll_error(np.array([1.0, math.nan]), np.ones(2, dtype=bool)))


def test_the_reference_is_the_first_uncorrected_lane_whatever_its_name() -> None:
    assert reference_lane([('raw', False), ('paper', True)]) == 'raw'
    # a bag from another recorder: no lane called raw
    assert reference_lane([('aided', True), ('open_loop', False), ('raw2', False)]) == 'open_loop'
    assert reference_lane([('paper', True), ('kalman', True)]) is None
    assert reference_lane([]) is None


def test_drift_left_and_removed_are_complements() -> None:
    assert drift_left_pct(0.5, 2.0) == 25.0
    assert drift_removed_pct(0.5, 2.0) == 75.0
    assert drift_removed_pct(-0.5, -2.0) == 75.0
    assert drift_removed_pct(2.0, 2.0) == 0.0  # the reference removes nothing of its own
    for reference in (0.0, math.nan, math.inf):
        assert math.isnan(drift_left_pct(0.5, reference))
        assert math.isnan(drift_removed_pct(0.5, reference))
    assert math.isnan(drift_removed_pct(math.nan, 2.0))


@pytest.mark.parametrize('worst', [0.0, 0.3, 1.7])
def test_left_plus_removed_is_the_whole(worst: float) -> None:
    assert drift_left_pct(worst, 1.7) + drift_removed_pct(worst, 1.7) == pytest.approx(100.0)


def test_the_report_knows_an_uncorrected_lane_by_its_topics_not_its_name() -> None:
    """The shipped bag with its raw lane recorded as `/open/...` (another recorder's name):
    the same figures, the open lane the reference."""
    from rollsf_ros.report import build_report

    bag = Path(__file__).resolve().parents[1] / 'bags' / 'paper_3600'
    named = build_report(bag)
    renamed = build_report(bag, remap={'/raw/sins/odom': '/open/sins/odom',
                                       '/raw/sins/roll': '/open/sins/roll'})
    assert list(renamed.lanes) == ['open', 'paper']
    raw, open_loop = named.lanes['raw'], renamed.lanes['open']
    assert open_loop.max_roll_error_after_first_deg == raw.max_roll_error_after_first_deg
    assert open_loop.drift_removed_pct == 0.0
    assert renamed.lanes['paper'].drift_removed_pct == named.lanes['paper'].drift_removed_pct
