"""`/diagnostics` as the report holds it: each status's typed key-values, packed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rollsf_ros.bag import read_bag
from rollsf_ros.report.diagnostics import Held, held_diagnostics, lane_from_topics, rejections

ROOT = Path(__file__).resolve().parents[2]
ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'


def _status(name: str, level: object, values: list[tuple[str, str]]) -> dict[str, object]:
    return {'level': level, 'name': name, 'message': 'said', 'hardware_id': '',
            'values': [{'key': k, 'value': v} for k, v in values]}


def test_a_status_is_held_as_its_typed_values() -> None:
    message = {'header': {'stamp': {'sec': 1, 'nanosec': 2}, 'frame_id': ''},
               'status': [_status('/a/sf_corrector', b'\x01',
                                  [('interval', '3'), ('nis', '0.5'), ('nis', '0.75'),
                                   ('separable', 'True'), ('note', 'as text')])]}
    held = held_diagnostics(ARRAY, message)
    assert held == {'status': ({'name': '/a/sf_corrector', 'level': 1, 'message': 'said',
                                'values': {'interval': 3, 'nis': 0.75, 'separable': True,
                                           'note': 'as text'}},)}  # a repeated key: its last


def test_held_values_read_back_as_given() -> None:
    given = {'nan': math.nan, 'zero': -0.0, 'tiny': 5e-324, 'n': 7, 'yes': True,
             'np': np.float64(0.1), 'text': 'x', 'none': None, 'f': 1 / 3}
    held = Held(given)
    assert list(held) == list(given)
    for key, value in given.items():
        back = held[key]
        assert type(back) is type(value), key
        assert np.array_equal(np.float64(back), np.float64(value), equal_nan=True) if isinstance(
            value, float) else back == value, key
    assert math.copysign(1.0, held['zero']) == -1.0
    with pytest.raises(KeyError):
        held['missing']


def test_another_type_is_held_as_read() -> None:
    message = {'data': [1, 2]}
    assert held_diagnostics('std_msgs/msg/Int32MultiArray', message) is message


def test_the_report_reads_the_held_statuses_as_the_recorded_ones() -> None:
    """A shipped bag's lanes and warnings from the held statuses and from the dicts read."""
    bag = ROOT / 'bags' / 'real_timing'
    held = read_bag(bag, keep_message=held_diagnostics)
    plain = read_bag(bag)
    assert held['/diagnostics'].messages == [held_diagnostics(ARRAY, m)
                                             for m in plain['/diagnostics'].messages]
    paper = lane_from_topics(held, 'paper')
    assert paper.intervals
    assert all(iv.accepted is not None for iv in paper.intervals)  # each one's verdict read
    assert all(iv.t_end_s is not None for iv in paper.intervals)
    assert rejections(held) == [
        {'node': s['name'], 'message': s['message']}
        for m in plain['/diagnostics'].messages for s in m['status']
        if (s['level'][0] if isinstance(s['level'], bytes) else s['level']) > 0]
