"""What `replay.inspect_flight` holds of a bag: the 1 kHz streams' stamps, not their samples."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from rollsf_ros import replay
from rollsf_ros.bag import TopicData, read_bag

BAG = Path(__file__).resolve().parents[1] / 'bags' / 'gimbal_friction'


def test_inspect_flight_holds_the_sensor_streams_stamps_only(
        monkeypatch: pytest.MonkeyPatch) -> None:
    held: dict[str, TopicData] = {}

    def spy(*args: Any, **kwargs: Any) -> dict[str, TopicData]:
        got = read_bag(*args, **kwargs)
        held.update(got)
        return got

    monkeypatch.setattr(replay, 'read_bag', spy)
    flight = replay.inspect_flight(BAG)
    for topic in ('/imu/data', '/truth/imu', '/gimbal/imu', '/gimbal/joint_states'):
        assert list(held[topic].arrays) == ['stamp_ns'], topic
    assert 'orientation' in held['/truth/odom'].arrays  # the initial state: whole
    full = read_bag(BAG, ['/imu/data', '/gimbal/joint_states', '/gimbal/imu'])
    assert flight.counts == {t: len(td) for t, td in full.items()}
    assert flight.t_end_ns == max(int(td['stamp_ns'][-1]) for td in full.values())
