"""Non-finite IMU samples in a bag (issue 21): the report leaves them out, counts them, says so.

The bag is a real MCAP file: a shipped flight with a NaN and an Inf written into two
`/imu/data` roll rates.
"""

from __future__ import annotations

import json
import math
import struct
import sys
from pathlib import Path

import pytest

from rollsf_ros.bag import read_bag
from rollsf_ros.bag.cdr import FieldReader
from rollsf_ros.cli import main
from rollsf_ros.report.samples import drop_nonfinite

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from hostile import SOURCE, derive_bag

RATE_X = FieldReader('sensor_msgs/msg/Imu', ('angular_velocity.x',))


def _nonfinite(topic: str, i: int, log_ns: int, data: bytes) -> tuple[int, bytes]:
    if topic == '/imu/data' and i in {3000, 4500}:
        value = math.nan if i == 3000 else math.inf
        offset = data.index(struct.pack('<d', RATE_X(data)[0]))  # angular_velocity.x
        data = data[:offset] + struct.pack('<d', value) + data[offset + 8:]
    return log_ns, data


def test_drop_nonfinite_leaves_out_only_those_samples(tmp_path: Path) -> None:
    bag = derive_bag(tmp_path / 'bag', _nonfinite)
    data = read_bag(bag)
    kept, dropped = drop_nonfinite(data)
    assert dropped == {'/imu/data': 2}
    imu, before = kept['/imu/data'], data['/imu/data']
    assert len(imu) == len(before) - 2
    assert math.isfinite(imu['angular_velocity'].sum())
    assert imu['stamp_ns'].tolist() == [s for i, s in enumerate(before['stamp_ns'].tolist())
                                        if i not in {3000, 4500}]
    assert kept['/truth/imu'] is data['/truth/imu']


def test_report_of_a_bag_with_nonfinite_samples_keeps_every_figure(
        tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    clean, dirty = tmp_path / 'clean', tmp_path / 'dirty'
    assert main(['report', str(SOURCE), '--out', str(clean)]) == 0
    bag = derive_bag(tmp_path / 'bag', _nonfinite)
    assert main(['report', str(bag), '--out', str(dirty)]) == 0
    text = capfd.readouterr().out
    assert 'nan' not in text.lower().replace('nan/inf', '')
    assert 'messages left out, not used (the figures are from the rest): /imu/data: 2 NaN/Inf ' \
           'sample' in text
    a = json.loads((clean / 'report.json').read_text())
    b = json.loads((dirty / 'report.json').read_text())
    assert b['skipped'] == {'/imu/data': {'nonfinite': 2}}
    assert b['message_counts']['/imu/data']['recorded'] == 7000  # what the bag holds
    assert b['true_sf_error_ppm'] == pytest.approx(a['true_sf_error_ppm'], abs=0.1)
    for name, lane in a['lanes'].items():
        other = b['lanes'][name]
        for figure in ('residual_sf_error_ppm', 'rate_error_ppm', 'final_roll_error_deg'):
            assert other[figure] is not None, (name, figure)
            assert other[figure] == pytest.approx(lane[figure], abs=0.1), (name, figure)
        assert other['budget'].keys() == lane['budget'].keys()


def test_the_report_columns_drop_the_same_samples(tmp_path: Path) -> None:
    """Held as report_columns holds them (no specific force), the same samples are dropped."""
    from rollsf_ros.report.samples import report_columns

    bag = derive_bag(tmp_path / 'bag', _nonfinite)
    full, held = drop_nonfinite(read_bag(bag)), drop_nonfinite(read_bag(bag, keep=report_columns))
    assert held[1] == full[1] == {'/imu/data': 2}
    for topic, td in full[0].items():
        assert held[0][topic]['stamp_ns'].tolist() == td['stamp_ns'].tolist() if (
            'stamp_ns' in td.arrays) else len(held[0][topic]) == len(td)
