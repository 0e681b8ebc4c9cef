"""report.json from the typed records: their fields in order, what is left out or empty."""

from __future__ import annotations

import json
import math
from pathlib import Path

from rollsf_ros.report.model import Interval, LaneReport, plain


def test_an_interval_is_written_in_the_order_report_json_has_always_had() -> None:
    kalman = Interval(index=1, t_end_s=5.0, accepted=True, bias_dph=2.0, t_start_s=0.0,
                      filter={'separable': False})
    assert list(plain(kalman)) == [
        'index', 't_end_s', 'correction', 'sf_error_ppm', 'accepted', 'reason', 'bias_dph',
        't_start_s', 'filter', 'spin_rate_dps', 'residual_rate_dps', 'eq7_printed_ppm',
        'eq7_corrected_ppm', 'simulated_dk_ppm']


def test_a_lane_without_bias_or_filter_leaves_them_out() -> None:
    doc = plain(Interval(index=3))
    assert 'bias_dph' not in doc
    assert 'filter' not in doc
    assert doc['t_start_s'] is None  # not known: said, as null
    assert doc['sf_error_ppm'] is None  # NaN as null


def test_a_lane_without_estimate_or_budget_writes_them_empty() -> None:
    doc = plain(LaneReport(name='raw'))
    assert doc['estimate'] == {}
    assert doc['budget'] == {}
    assert doc['intervals'] == []
    assert doc['final_roll_error_deg'] is None


def test_plain_is_what_json_writes() -> None:
    doc = plain({'a': [1.0, math.inf, -math.nan], 'b': (1, 2)})
    assert json.dumps(doc) == '{"a": [1.0, null, null], "b": [1, 2]}'


def test_report_json_is_written_as_encoded(tmp_path: Path) -> None:
    """The file written as it is encoded holds the same bytes as the text encoded whole."""
    from rollsf_ros.report import build_report

    report = build_report(Path(__file__).resolve().parents[2] / 'bags' / 'real_timing')
    report.write_json(tmp_path / 'report.json')
    assert (tmp_path / 'report.json').read_text(encoding='utf-8') == report.to_json() + '\n'
