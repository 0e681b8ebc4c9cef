"""The report of a bag whose columns are spilled to a mapped file: the same report."""

from __future__ import annotations

from pathlib import Path

import pytest

from rollsf_ros.bag import columns
from rollsf_ros.report import build_report

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize('bag', ['gimbal_friction', 'real_timing'])
def test_a_report_from_spilled_columns_is_the_same(bag: str,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """Every column of the bag's long streams mapped from the file, released between stages."""
    held = build_report(ROOT / 'bags' / bag).to_json()
    monkeypatch.setattr(columns, 'SPILL_BYTES', 4 << 10)  # the shipped bags' are short
    assert build_report(ROOT / 'bags' / bag).to_json() == held
