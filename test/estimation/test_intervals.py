"""The interval bookkeeping both estimators' kernels share, step by step."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollsf_ros.estimation import intervals as iv
from rollsf_ros.estimation.intervals import BACKWARDS, GAP, NONFINITE

DT = 1e-3
PERIOD = 0.01


def started(t0: float = 10.0, enc0: float = 3.0) -> np.ndarray:
    s = np.zeros(iv.S_SIZE)
    assert iv.start(s, t0, enc0)
    return s


def test_t0_waits_for_a_finite_stamp_and_encoder_reading() -> None:
    s = np.zeros(iv.S_SIZE)
    assert not iv.start(s, math.nan, 0.0)
    assert not iv.start(s, 1.0, math.nan)
    assert s[iv.S_STARTED] == 0.0
    assert s[iv.S_NONFINITE_T] == 2.0
    assert iv.start(s, 2.0, 0.5)
    assert (s[iv.S_T0], s[iv.S_CUR], s[iv.S_ENCLAST]) == (2.0, 1.0, 0.5)


def test_a_bad_stamp_is_skipped_counted_and_rejects_the_open_interval() -> None:
    s = started()
    assert not iv.admit(s, math.inf)
    assert not iv.admit(s, 10.0)  # not advancing
    assert (s[iv.S_NONFINITE_T], s[iv.S_BACKWARDS]) == (1.0, 1.0)
    assert int(s[iv.S_REASONS]) == NONFINITE | BACKWARDS
    assert iv.admit(s, 10.0 + DT)


def test_the_boundary_sample_is_the_one_within_half_a_sample() -> None:
    s = started()
    assert iv.boundary(s, DT, PERIOD) == pytest.approx(10.0 + PERIOD - 0.5 * DT)
    gap, j, reasons = iv.locate(s, 10.0 + DT, DT, PERIOD)
    assert (gap, j, reasons) == (False, 1, 0)
    # a sample past the next boundary after a gap: the open interval's end never came
    gap, j, reasons = iv.locate(s, 10.0 + 1.5 * PERIOD, DT, PERIOD)
    assert gap
    assert j == 2
    assert reasons == GAP
    assert s[iv.S_GAPS] == 1.0


def test_encoder_unwraps_by_whole_turns_and_flags_the_step_over_a_lost_reading() -> None:
    s = started(enc0=3.0)
    assert iv.unwrap_encoder(s, 3.1 - 2.0 * math.pi) == 0
    assert s[iv.S_ENCLAST] == pytest.approx(3.1)
    assert iv.unwrap_encoder(s, math.nan) == NONFINITE
    assert iv.unwrap_encoder(s, 3.2 - 2.0 * math.pi) == NONFINITE  # spans the lost one
    assert iv.unwrap_encoder(s, 3.3 - 2.0 * math.pi) == 0
    assert s[iv.S_ENCLAST] == pytest.approx(3.3)


def test_closing_writes_the_increments_and_opens_the_next_interval() -> None:
    s = started(enc0=1.0)
    out_f = np.zeros((1, 4))
    out_i = np.zeros((1, 3), dtype=np.int64)
    assert iv.take(s, 10.0 + DT, 2.0, math.nan, DT) == NONFINITE
    iv.unwrap_encoder(s, 1.25)
    assert iv.close(s, out_f, out_i, 0, 10.0 + DT, NONFINITE, 2.0) == 1
    assert out_f[0].tolist() == pytest.approx([10.0, 10.0 + DT, 2.0 * DT, -0.25])
    assert out_i[0].tolist() == [1, 1, NONFINITE]
    assert (s[iv.S_CUR], s[iv.S_N], s[iv.S_SINS], s[iv.S_TSTART]) == (2.0, 0.0, 0.0, 10.0 + DT)
    assert s[iv.S_ENCSTART] == s[iv.S_ENCLAST]


def test_sample_period_is_the_median_good_step() -> None:
    assert iv.sample_period([0.0, 1e-3, 2e-3, 2e-3, math.nan, 4e-3]) == pytest.approx(1e-3)
    with pytest.raises(ValueError, match='dt cannot be inferred'):
        iv.sample_period([1.0, 1.0])
