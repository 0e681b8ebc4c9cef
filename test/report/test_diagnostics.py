"""`/diagnostics` as the report holds it: each status's typed key-values, in one dict."""

from __future__ import annotations

from pathlib import Path

from rollsf_ros.bag import read_bag
from rollsf_ros.report.diagnostics import held_diagnostics, lane_from_topics, rejections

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
    assert held == {'status': [{'name': '/a/sf_corrector', 'level': 1, 'message': 'said',
                                'values': {'interval': 3, 'nis': 0.75, 'separable': True,
                                           'note': 'as text'}}]}  # a repeated key: its last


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
