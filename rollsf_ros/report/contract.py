"""The bag contract: the graph's message types and strictly increasing sensor stamps."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from rollsf_ros.bag import BagError
from rollsf_ros.graph import (
    AIDING_TOPICS,
    BIAS_TOPICS,
    COMMON_TOPICS,
    CORRECTOR_TOPICS,
    INTEGRATOR_TOPICS,
    SENSOR_TOPICS,
)

if TYPE_CHECKING:
    from pathlib import Path

    from rollsf_ros.bag import TopicData


ESTIMATOR_INPUTS: dict[str, str] = {
    t: SENSOR_TOPICS[t] for t in ('/imu/data', '/gimbal/joint_states', '/gimbal/imu')
}
"""The streams the estimator side of the graph needs, with their types."""


def expected_type(topic: str) -> str | None:
    """The message type the graph uses on a topic (None: not a topic of the graph)."""
    if topic in SENSOR_TOPICS:
        return SENSOR_TOPICS[topic]
    if topic in COMMON_TOPICS:
        return COMMON_TOPICS[topic]
    parts = topic.split('/')
    if len(parts) >= 4 and parts[0] == '':
        rest = '/'.join(parts[2:])
        return (
            INTEGRATOR_TOPICS.get(rest)
            or CORRECTOR_TOPICS.get(rest)
            or BIAS_TOPICS.get(rest)
            or AIDING_TOPICS.get(rest)
        )
    return None


def check_types(types: dict[str, str], bag: Path | str) -> None:
    """Every topic of the graph found in a bag must have the graph's type.

    Raises:
        BagError: Naming each topic with another type, and the type expected.
    """
    wrong = [
        f'{t} is {ty}, expected {want}'
        for t, ty in sorted(types.items())
        if (want := expected_type(t)) is not None and ty != want
    ]
    if wrong:
        msg = f'{bag}: wrong message type: {"; ".join(wrong)}'
        raise BagError(msg)


def check_stamps(data: dict[str, TopicData], bag: Path | str) -> None:
    """The header stamps of every stamped sensor stream must increase strictly.

    The estimator pairs streams and applies K by stamp; a stream whose stamps go backwards
    (or repeat) was recorded wrongly or re-stamped, and results from it would mean nothing.

    Raises:
        BagError: The first topic whose stamps go backwards, where, and by how much.
    """
    for topic in SENSOR_TOPICS:
        td = data.get(topic)
        if td is None or 'stamp_ns' not in td.arrays or len(td) < 2:
            continue
        ns = td['stamp_ns']
        bad = np.flatnonzero(np.diff(ns) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            what = 'repeats' if ns[i] == ns[i - 1] else 'goes backwards'
            msg = (
                f'{bag}: header stamps of {topic} are not increasing: message {i + 1} of '
                f'{len(td)} {what} (stamp {ns[i] * 1e-9:.9f} s after {ns[i - 1] * 1e-9:.9f} s;'
                f' {bad.size} such steps)'
            )
            raise BagError(msg)
