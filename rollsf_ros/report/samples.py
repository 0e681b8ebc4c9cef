"""IMU samples the report cannot use: a rate or specific force that is NaN or ±Inf.

Called once, where the report takes the bag's arrays (:func:`rollsf_ros.report.build_report`):
such a sample is left out and counted per stream, as the nodes do (sins_integrator and
sf_corrector reject it and bridge it like a lost sample), so one bad sample does not turn
every figure after it into NaN; the report says what was left out.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from rollsf_ros.bag.spill import release

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import NDArray

    from rollsf_ros.bag import TopicData

__all__ = ['FINITE', 'IMU', 'NONFINITE', 'drop_nonfinite', 'report_columns', 'skipped_messages']

NONFINITE = 'nonfinite'
"""The count's key of a sample left out because a value is not finite."""
_IMU_FIELDS = ('angular_velocity', 'linear_acceleration')
"""What the lanes integrate: a sample with one of these not finite is rejected."""
IMU = 'sensor_msgs/msg/Imu'
FINITE = 'finite'
"""The column :func:`report_columns` holds instead of an IMU sample's orientation and
specific force: True where its rate and specific force are finite."""
_NOT_HELD = ('orientation', 'linear_acceleration')
"""What the report does not hold of an IMU stream: no figure is computed from them."""


def report_columns(msgtype: str, arrays: dict[str, NDArray[Any]]) -> dict[str, NDArray[Any]]:
    """What the report holds of a bag's decoded columns (:data:`rollsf_ros.bag.columns.Keep`).

    An IMU stream without its orientation and specific force, which no figure uses, but
    with :data:`FINITE` (what :func:`drop_nonfinite` needs of them): 49 bytes a sample held
    instead of 104, on the three 1 kHz IMU streams of a flight. Other topics as decoded.
    """
    if msgtype != IMU:
        return arrays
    finite = np.ones(len(arrays['angular_velocity']), dtype=bool)
    for name in _IMU_FIELDS:
        finite &= np.isfinite(arrays[name]).all(axis=1)
    held = {k: v for k, v in arrays.items() if k not in _NOT_HELD}
    held[FINITE] = finite
    return held


def skipped_messages(data: Mapping[str, TopicData]
                     ) -> tuple[dict[str, TopicData], dict[str, dict[str, int]]]:
    """The topics without their non-finite IMU samples, and every message left out.

    Args:
        data: Topics as :func:`~rollsf_ros.bag.reader.read_bag` gives them.

    Returns:
        The topics as :func:`drop_nonfinite` leaves them, and per topic the messages left
        out by fault: of their times (the read's ``skipped``) and ``nonfinite``.
    """
    kept, dropped = drop_nonfinite(data)
    skipped = {t: dict(td.skipped) for t, td in data.items() if td.skipped}
    for topic, n in dropped.items():
        skipped.setdefault(topic, {})[NONFINITE] = n
    return kept, dict(sorted(skipped.items()))


def drop_nonfinite(data: Mapping[str, TopicData]) -> tuple[dict[str, TopicData],
                                                           dict[str, int]]:
    """Leave out the IMU samples whose rate or specific force is not finite.

    Args:
        data: Topics as :func:`~rollsf_ros.bag.reader.read_bag` gives them.

    Returns:
        The same topics, each ``sensor_msgs/msg/Imu`` topic without such samples, and the
        samples left out per topic (only topics that had one).
    """
    out = dict(data)
    dropped: dict[str, int] = {}
    for topic, td in data.items():
        if td.msgtype != IMU or not len(td):
            continue
        if FINITE in td.arrays:  # read through report_columns
            keep = td.arrays[FINITE].copy()
        else:
            keep = np.ones(len(td), dtype=bool)
            for name in _IMU_FIELDS:
                keep &= np.isfinite(td.arrays[name]).all(axis=1)
        release([td.arrays[FINITE]] if FINITE in td.arrays else td.arrays.values())
        if keep.all():
            continue
        dropped[topic] = int((~keep).sum())
        out[topic] = dataclasses.replace(
            td,
            log_time_ns=td.log_time_ns[keep],
            arrays={k: v[keep] for k, v in td.arrays.items()},
        )
    return out, dropped
