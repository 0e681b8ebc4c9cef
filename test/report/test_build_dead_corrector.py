"""The report's view of a dead corrector: a K stream that stops short of the flight."""

from __future__ import annotations

import math

from rollsf_ros.report.build import short_k_stream
from rollsf_ros.report.model import Interval, LaneReport


def _lane(ends: list[float]) -> LaneReport:
    return LaneReport(name='paper',
                      intervals=[Interval(index=i + 1, t_end_s=t) for i, t in enumerate(ends)])


def test_a_k_stream_that_stops_early_is_said_with_where_it_ends() -> None:
    cut = short_k_stream(_lane([1.0, 2.0]), 6.0)
    assert cut is not None
    assert cut['count'] == 2
    assert cut['incomplete']['reason'] == (
        'ends at interval 2 (t = 2.000 s) of a 6.000 s flight (Δt 1 s): the lane went on '
        'with its last K')
    assert cut['incomplete']['missing_samples'] == 4


def test_the_last_interval_missing_is_not_news() -> None:
    # a corrector started alone never flushes the interval that ends with the flight
    assert short_k_stream(_lane([1.0, 2.0, 3.0, 4.0, 5.0]), 6.0) is None
    assert short_k_stream(_lane([1.0, 2.0, 3.0, 4.0]), 6.0) is None
    assert short_k_stream(_lane([]), 6.0) is None
    assert short_k_stream(_lane([1.0]), math.nan) is None
