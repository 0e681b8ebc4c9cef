"""What `replay.inspect_flight` holds of a bag: the 1 kHz streams' stamps, not their samples."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from rollsf_ros import replay
from rollsf_ros.bag import BagError, TopicData, read_bag
from rollsf_ros.flight.prelaunch import ALIGNED_STATE_KEYS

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


def _status(name: str, **values: str) -> dict[str, Any]:
    return {'name': name, 'level': b'\x00', 'message': '',
            'values': [{'key': k, 'value': v} for k, v in values.items()]}


def test_only_the_pre_launch_statuses_are_held_and_read(tmp_path: Path) -> None:
    aligned = {k: '0.5' for k in ALIGNED_STATE_KEYS} | {
        'alignment': 'leveling', 'initial_roll_sigma_deg': '0.1'}
    message = {'status': [_status('/kalman_aided/sf_corrector', interval='7', accepted='True'),
                          _status('/imu_simulator', **aligned),
                          _status('/gimbal_simulator', bias_calibration_stated_dph='3.0')]}
    held = replay._prelaunch_only('diagnostic_msgs/msg/DiagnosticArray', message)
    assert [s['name'] for s in held['status']] == ['/imu_simulator', '/gimbal_simulator']
    none = replay._prelaunch_only('diagnostic_msgs/msg/DiagnosticArray',
                                  {'status': [message['status'][0]]})
    assert none == {'status': ()}
    diag = TopicData('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [],
                     messages=[none, held])
    state = replay._prelaunch_state(diag, tmp_path)
    assert state['initial_roll'] == 0.5
    assert state['initial_roll_sigma_deg'] == 0.1
    assert state['gimbal_bias_calibration_dph'] == 3.0
    bad = replay._prelaunch_only('diagnostic_msgs/msg/DiagnosticArray', {'status': [
        _status('/imu_simulator', alignment='leveling', initial_roll='x')]})
    diag = TopicData('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', [],
                     messages=[bad])
    with pytest.raises(BagError, match='pre-launch status on /diagnostics is malformed'):
        replay._prelaunch_state(diag, tmp_path)
