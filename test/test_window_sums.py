"""The smoothed estimate's two-sided sums in bounded memory (procedure/window_sums.py).

Against the definition, S_q = Σ_w e^{-|q - w|·W/T}·row_w summed directly for every query
(within 1e-9 relative), and float for float against the sums made over all rows in
memory at once (the loop the smoothed estimate used before, written out here), with
blocks of a few rows so that rows and sums go to disk: windows with gaps, queries
before the first window, between windows and after the last, asked in order, out of
order and twice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.procedure import window_sums
from theodolite_comp.procedure.window_sums import TwoSidedSums, WindowRows

W_OVER_T = 0.37  # window over forgetting time


def weight(apart: float) -> float:
    return math.exp(-abs(apart) * W_OVER_T)


def in_memory_reference(
    values: Sequence[np.ndarray], at: list[int], queries: list[int], width: int
) -> np.ndarray:
    """The sums as made before: every row in memory, the sum over w <= q added into zeros,
    then the one over w > q (the windows walked backward)."""

    def add_one_sided(
        out: np.ndarray,
        values: Sequence[np.ndarray],
        at: list[int],
        queries: list[int],
        inclusive: bool,
    ) -> None:
        acc = None
        pos, i = 0, 0
        for row, q in enumerate(queries):
            while i < len(at) and (at[i] <= q if inclusive else at[i] < q):
                acc = values[i].copy() if acc is None else acc * weight(at[i] - pos) + values[i]
                pos, i = at[i], i + 1
            if acc is not None:
                out[row] += acc * weight(q - pos)

    out = np.zeros((len(queries), width))
    add_one_sided(out, values, at, queries, True)
    add_one_sided(
        out[::-1], values[::-1], [-w for w in at[::-1]], [-q for q in queries[::-1]], False
    )
    return out


@pytest.fixture(autouse=True)
def small_blocks(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(window_sums, "BLOCK_ROWS", 3)


@settings(max_examples=80, deadline=None)
@given(
    st.lists(st.integers(-50, 400), min_size=0, max_size=40, unique=True),
    st.lists(st.integers(-60, 420), min_size=0, max_size=20, unique=True),
    st.integers(1, 5),
)
def test_sums_equal_the_definition_and_the_in_memory_sums(
    windows: list[int], extra: list[int], width: int
) -> None:
    at = sorted(windows)
    generator = np.random.default_rng(len(at) * 7919 + width)
    values = [generator.normal(size=width) for _ in at]
    rows = WindowRows(width)
    for w, v in zip(at, values, strict=True):
        rows.append(w, v)
    queries = sorted(set(at) | set(extra))
    if not queries:
        return
    sums = TwoSidedSums(rows, np.array(queries, dtype=np.int64), weight)
    reference = in_memory_reference(values, at, queries, width)
    order = list(range(len(queries)))
    asked = order + order[::-1] + order[: len(order) // 2]  # in order, backward, again
    try:
        for r in asked:
            got = sums.at(queries[r])
            assert got.tobytes() == reference[r].tobytes(), (r, got, reference[r])
            direct = sum(
                (weight(queries[r] - w) * v for w, v in zip(at, values, strict=True)),
                np.zeros(width),
            )
            # Products of weights against one weight per window: far windows' weights
            # (e^-130) carry the rounding of their exponent (some 1e-12 relative).
            np.testing.assert_allclose(got, direct, rtol=1e-9, atol=1e-300)
    finally:
        sums.close()
        rows.close()


def test_rows_read_forward_and_backward_across_blocks() -> None:
    rows = WindowRows(2)
    data = [np.array([i, -i], dtype=float) for i in range(10)]  # 3 blocks of 3 and one row
    for i, v in enumerate(data):
        rows.append(2 * i, v)
    assert [r.tolist() for r in rows.forward()] == [v.tolist() for v in data]
    assert [r.tolist() for r in rows.backward()] == [v.tolist() for v in data[::-1]]
    assert rows.windows == list(range(0, 20, 2))
    rows.close()


def test_a_window_not_asked_for_is_refused() -> None:
    rows = WindowRows(1)
    rows.append(5, np.ones(1))
    sums = TwoSidedSums(rows, np.array([5, 9], dtype=np.int64), weight)
    with pytest.raises(KeyError, match="window 7"):
        sums.at(7)
    assert sums.at(9).tolist() == [weight(4)]
