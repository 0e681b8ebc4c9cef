"""The report of a bag whose columns are spilled, or read a few stamps at a time: the same."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.bag import columns
from rollsf_ros.report import build_report, pairing, plots, windows

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize('bag', ['gimbal_friction', 'real_timing'])
def test_a_report_from_spilled_columns_is_the_same(bag: str,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Every column of the bag's long streams, and every array the report derives from them,
    mapped from a file and released block by block."""
    held = build_report(ROOT / 'bags' / bag).to_json()
    monkeypatch.setattr(columns, 'SPILL_BYTES', 4 << 10)  # the shipped bags' are short
    monkeypatch.setattr(pairing, 'SPILL_BYTES', 4 << 10)
    assert build_report(ROOT / 'bags' / bag).to_json() == held


@pytest.mark.parametrize('bag', ['gimbal_friction', 'real_timing'])
def test_sins_minus_gs_read_a_few_stamps_at_a_time_is_the_same(
        bag: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every whole-flight reading (the GS reference, the lanes' roll, the sums, the plot
    series) 7 samples at a time."""
    whole = build_report(ROOT / 'bags' / bag)
    monkeypatch.setattr(pairing, 'BLOCK', 7)
    monkeypatch.setattr(plots, 'BLOCK', 7)
    monkeypatch.setattr(windows, 'BLOCK', 7)
    blocks = build_report(ROOT / 'bags' / bag)
    assert blocks.to_json() == whole.to_json()
    assert whole.sins_minus_gs['imu']['span_s'] is not None
    for name, (t, diff) in whole.sins_minus_gs_series.items():
        assert np.array_equal(blocks.sins_minus_gs_series[name][0], t)
        assert np.array_equal(blocks.sins_minus_gs_series[name][1], diff, equal_nan=True)


def test_a_mounted_imu_spilled_and_a_few_rows_at_a_time_is_the_same(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """`/imu/data` turned into body axes block by block into a mapped file: the same report."""
    from rollsf_ros.bag import spill
    from rollsf_ros.report import build

    bag, mounting = ROOT / 'bags' / 'gimbal_friction', (0.5, -1.0, 2.0)
    whole = build_report(bag, imu_mounting_rpy_deg=mounting).to_json()
    assert whole != build_report(bag).to_json()
    monkeypatch.setattr(columns, 'SPILL_BYTES', 4 << 10)
    monkeypatch.setattr(pairing, 'SPILL_BYTES', 4 << 10)
    monkeypatch.setattr(pairing, 'BLOCK', 7)
    turned: list[np.ndarray] = []
    rotated = build._rotated

    def kept(values: np.ndarray, dcm: np.ndarray) -> np.ndarray:
        turned.append(rotated(values, dcm))
        return turned[-1]

    monkeypatch.setattr(build, '_rotated', kept)
    assert build_report(bag, imu_mounting_rpy_deg=mounting).to_json() == whole
    assert turned
    assert all(spill._mapping(v) is not None for v in turned)
