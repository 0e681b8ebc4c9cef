"""Block-at-a-time readings of whole-flight streams: the whole-array values, to the last bit."""

from __future__ import annotations

import numpy as np
import pytest

from rollsf_ros.bag import spill
from rollsf_ros.report import pairing

RNG = np.random.default_rng(20)


@pytest.fixture
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Blocks of 7 and every long array mapped: each boundary and each mapping exercised."""
    monkeypatch.setattr(pairing, 'BLOCK', 7)
    monkeypatch.setattr(pairing, 'SPILL_BYTES', 64)


@pytest.mark.usefixtures('small_blocks')
def test_cumulative_and_running_sum_are_cumsum_to_the_last_bit() -> None:
    steps = RNG.normal(size=1000) * 10.0 ** RNG.integers(-6, 6, size=1000)
    assert np.array_equal(pairing.cumulative(steps), np.cumsum(steps))
    assert np.array_equal(pairing.running_sum(steps), np.concatenate(([0.0], np.cumsum(steps))))
    assert np.array_equal(pairing.running_sum(np.empty(0)), [0.0])


@pytest.mark.usefixtures('small_blocks')
def test_blockwise_is_the_whole_reading_and_its_result_is_mapped() -> None:
    a, b = RNG.normal(size=100), RNG.normal(size=100)
    out = pairing.blockwise(lambda x, y: x * y - np.sin(x), a, b)
    assert np.array_equal(out, a * b - np.sin(a))
    assert spill._mapping(out) is not None  # long (for these blocks): over a file
    rows = pairing.blockwise(lambda x: x[:, ::-1], np.arange(40).reshape(20, 2),
                             out=np.empty((20, 2), dtype=np.int64))
    assert np.array_equal(rows, np.arange(40).reshape(20, 2)[:, ::-1])


@pytest.mark.usefixtures('small_blocks')
def test_at_and_by_span_are_the_interpolation_of_the_whole_stream() -> None:
    knots = np.cumsum(RNG.integers(900_000, 1_100_000, size=500)) + 10**18  # wall-clock ns
    values = np.cumsum(RNG.normal(size=500))
    when = np.sort(RNG.integers(knots[0] - 10**7, knots[-1] + 10**7, size=300))
    when[:5] = knots[:5]  # on knots exactly
    origin = knots[0]

    def whole(w: np.ndarray) -> np.ndarray:
        return np.interp((w - origin).astype(np.float64), (knots - origin).astype(np.float64),
                         values)

    def read(w: np.ndarray) -> np.ndarray:
        return pairing.at(knots, values, w)

    assert np.array_equal(read(when), whole(when))
    assert np.array_equal(pairing.by_span(read, knots, when), whole(when))
    shuffled = RNG.permutation(when)  # not in order: the same values
    assert np.array_equal(pairing.by_span(read, knots, shuffled), whole(shuffled))
    assert np.array_equal(read(when[:40]), whole(when[:40]))  # the knots around them only


def test_select_of_one_run_gives_views_and_of_another_mask_copies() -> None:
    ns = np.arange(10, dtype=np.int64) * 1000
    iv = pairing.Intervals(ns - 1000, ns, np.ones(10), np.zeros(10, bool),
                           np.zeros(10, np.int64))
    run = np.zeros(10, bool)
    run[2:7] = True
    inside = iv.select(run)
    assert np.shares_memory(inside.end_ns, iv.end_ns)
    assert np.array_equal(inside.end_ns, ns[2:7])
    holes = run.copy()
    holes[4] = False
    assert np.array_equal(iv.select(holes).end_ns, ns[holes])
    assert len(iv.select(np.zeros(10, bool))) == 0


@pytest.mark.usefixtures('small_blocks')
def test_block_maxima_give_nanmax() -> None:
    values = RNG.normal(size=100)
    values[::3] = np.nan
    values[7:14] = np.nan  # one block of NaN only
    assert np.nanmax(pairing.block_maxima(values)) == np.nanmax(values)
    assert np.nanmax(pairing.block_maxima(-values, np.abs)) == np.nanmax(np.abs(values))


@pytest.mark.parametrize(('flags', 'first', 'last'), [
    ('..##.#...###', [2, 5, 9], [3, 5, 11]),
    ('#..#', [0, 3], [0, 3]),
    ('####', [0], [3]),
    ('....', [], []),
    ('', [], []),
])
def test_runs_are_first_and_last_index(flags: str, first: list[int], last: list[int]) -> None:
    starts, ends = pairing.runs(np.array([c == '#' for c in flags], dtype=np.bool_))
    assert (starts.tolist(), ends.tolist()) == (first, last)


@pytest.mark.usefixtures('small_blocks')
def test_finite_keeps_the_finite_values_and_their_companions_in_order() -> None:
    values = RNG.normal(size=100)
    values[[0, 6, 7, 50, 99]] = [np.nan, np.inf, -np.inf, np.nan, np.nan]
    stamps = np.arange(100, dtype=np.int64) * 1000
    kept, at = pairing.finite(values, stamps)
    keep = np.isfinite(values)
    assert np.array_equal(kept, values[keep])
    assert np.array_equal(at, stamps[keep])
    assert at.dtype == np.int64
    assert spill._mapping(kept) is not None  # long (for these blocks): over a file
    (none,) = pairing.finite(np.full(9, np.nan))
    assert none.size == 0
