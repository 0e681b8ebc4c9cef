"""A bag decoded chunk by chunk equals its topics decoded whole, bit for bit."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rollsf_ros import qos
from rollsf_ros.bag import BagWriter, jazzy_typestore, read_bag, read_raw
from rollsf_ros.bag.cdr import DECODED_TYPES, decode_columns, to_builtin
from rollsf_ros.bag.read_result import Storage
from rollsf_ros.bag.storage import read_chunks

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / 'bags' / 'gimbal_friction'  # 9 chunks, 28 647 messages
TS = jazzy_typestore()


def _deserialize(raw: bytes, msgtype: str) -> Any:
    return TS.deserialize_cdr(raw, msgtype)


def _whole(path: Path, **kwargs: Any) -> dict[str, tuple[np.ndarray, Any]]:
    """Every topic's log times and columns (or dicts), its messages decoded in one call."""
    raw = read_raw(path, **kwargs)
    out: dict[str, tuple[np.ndarray, Any]] = {}
    for topic, msgtype in raw.types.items():
        mine = [(t, d) for name, t, d in raw.messages if name == topic]
        log = np.array([t for t, _ in mine], dtype=np.int64)
        datas = [d for _, d in mine]
        if msgtype in DECODED_TYPES:
            out[topic] = (log, decode_columns(msgtype, datas, _deserialize) if datas else None)
        else:
            out[topic] = (log, [to_builtin(_deserialize(d, msgtype)) for d in datas])
    return out


def _assert_same(path: Path, **kwargs: Any) -> None:
    got = read_bag(path, **kwargs)
    want = _whole(path, **kwargs)
    assert list(got) == list(want)
    for topic, (log, columns) in want.items():
        np.testing.assert_array_equal(got[topic].log_time_ns, log)
        if isinstance(columns, list):
            assert got[topic].messages == columns
        elif columns is not None:
            assert got[topic].arrays.keys() == columns.keys()
            for name, values in columns.items():
                assert got[topic].arrays[name].dtype == values.dtype
                np.testing.assert_array_equal(got[topic].arrays[name], values, strict=True)


def test_a_shipped_bag_read_by_chunks_equals_its_topics_decoded_whole() -> None:
    storage = Storage()
    chunks = sum(1 for _ in read_chunks(SOURCE / 'gimbal_friction.mcap', storage))
    assert chunks == storage.chunks > 1  # several chunks, so the columns are joined up
    assert sum(storage.channel_counts.values()) == storage.expected == storage.count
    _assert_same(SOURCE)


def test_a_bag_without_a_summary_grows_its_columns(tmp_path: Path) -> None:
    """Cut before its footer, the file has no statistics: columns are grown, not sized."""
    bag = tmp_path / 'bag'
    shutil.copytree(SOURCE, bag)
    mcap = bag / 'gimbal_friction.mcap'
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.8)])
    storage = Storage()
    for _ in read_chunks(mcap, storage):
        pass
    assert not storage.channel_counts
    assert storage.truncated
    assert storage.count > 10_000
    _assert_same(bag, allow_partial=True)


def test_log_times_out_of_order_come_back_in_order(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    order = [5, 3, 9, 1, 3, 7]
    with BagWriter(bag) as writer:
        writer.add_topic('/x', 'std_msgs/msg/Float64', qos.SENSOR_STREAM)
        for k, t in enumerate(order):
            msg = TS.types['std_msgs/msg/Float64'](float(k))
            writer.write('/x', t * 1000, bytes(TS.serialize_cdr(msg, 'std_msgs/msg/Float64')))
    x = read_bag(bag)['/x']
    np.testing.assert_array_equal(x.log_time_ns, np.array(sorted(order)) * 1000)
    # stable: the two messages logged at 3 in the order written
    np.testing.assert_array_equal(x['data'], [3.0, 1.0, 4.0, 0.0, 5.0, 2.0])
    _assert_same(bag)


def test_log_times_out_of_order_spilled_come_back_in_order_mapped(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Reordered with spill, each column is in a file again: the same values as unspilled."""
    from rollsf_ros.bag import columns, spill

    monkeypatch.setattr(columns, 'SPILL_BYTES', 64)
    monkeypatch.setattr(spill, 'SPILL_BYTES', 64)
    bag = tmp_path / 'bag'
    order = [(k * 7919) % 100 for k in range(100)]
    with BagWriter(bag) as writer:
        writer.add_topic('/x', 'std_msgs/msg/Float64', qos.SENSOR_STREAM)
        for k, t in enumerate(order):
            msg = TS.types['std_msgs/msg/Float64'](float(k))
            writer.write('/x', t * 1000, bytes(TS.serialize_cdr(msg, 'std_msgs/msg/Float64')))
    plain, spilled = read_bag(bag)['/x'], read_bag(bag, spill=True)['/x']
    assert spill._mapping(spilled.log_time_ns) is not None
    assert spill._mapping(spilled['data']) is not None
    np.testing.assert_array_equal(spilled.log_time_ns, plain.log_time_ns, strict=True)
    np.testing.assert_array_equal(spilled['data'], plain['data'], strict=True)


@pytest.mark.parametrize('topics', [['/imu/data'], ['/diagnostics', '/gimbal/imu']])
def test_topics_asked_for_are_read_alone(topics: list[str]) -> None:
    got = read_bag(SOURCE, topics)
    assert list(got) == topics
    _assert_same(SOURCE, topics=topics)


def test_keep_holds_what_it_gives_for_the_whole_topic() -> None:
    """A reduction applied chunk by chunk equals it applied to the topic read whole."""
    from rollsf_ros.report.samples import FINITE, report_columns

    whole = read_bag(SOURCE)
    kept = read_bag(SOURCE, keep=report_columns)
    assert list(kept) == list(whole)
    for topic, td in whole.items():
        want = report_columns(td.msgtype, dict(td.arrays)) if td.arrays else {}
        assert kept[topic].arrays.keys() == want.keys()
        for name, values in want.items():
            np.testing.assert_array_equal(kept[topic].arrays[name], values, strict=True)
        np.testing.assert_array_equal(kept[topic].log_time_ns, td.log_time_ns)
    imu = kept['/imu/data'].arrays
    # the report does not hold the 1 kHz IMU streams' orientation and specific force
    assert 'orientation' not in imu
    assert 'linear_acceleration' not in imu
    assert imu[FINITE].dtype == np.bool_
    assert bool(imu[FINITE].all())


def test_spilled_columns_are_mapped_from_a_file_and_equal(monkeypatch: pytest.MonkeyPatch,
                                                          ) -> None:
    """With spill, the long columns are over a file mapping: held, released, the same values."""
    from rollsf_ros.bag import columns, spill

    monkeypatch.setattr(columns, 'SPILL_BYTES', 16 << 10)  # the shipped bag's are short
    whole = read_bag(SOURCE)
    spilled = read_bag(SOURCE, spill=True)
    imu = spilled['/imu/data']
    long = [imu.log_time_ns, *imu.arrays.values()]
    assert all(spill._mapping(a) is not None for a in long)  # none is held in memory
    assert spill._mapping(spilled['/diagnostics'].log_time_ns) is None  # short: in memory
    spill.release_columns(spilled)  # the values stay, in the file
    for topic, td in whole.items():
        np.testing.assert_array_equal(spilled[topic].log_time_ns, td.log_time_ns, strict=True)
        for name, values in td.arrays.items():
            np.testing.assert_array_equal(spilled[topic][name], values, strict=True)
    assert spilled['/diagnostics'].messages == whole['/diagnostics'].messages


def test_the_report_reads_its_columns_spilled(monkeypatch: pytest.MonkeyPatch) -> None:
    """The report holds the IMU streams' long columns in the file, not in memory."""
    from rollsf_ros.bag import columns, spill
    from rollsf_ros.report import build

    monkeypatch.setattr(columns, 'SPILL_BYTES', 16 << 10)
    data = build._columns(SOURCE, allow_partial=False, remap=None)
    for topic in ('/imu/data', '/truth/imu', '/gimbal/imu', '/gimbal/joint_states'):
        assert spill._mapping(data[topic]['stamp_ns']) is not None, topic
