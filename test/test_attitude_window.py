"""An attitude record taken in parts gives its slices the whole record's values.

Each piece is checked against numpy (or the package) on the whole series at once:
the unwrap carried across parts against ``np.unwrap``, the median step counted by
value against ``np.median(np.diff(t))``, and a slice's rates on the record's grid
against ``attitude_derivatives`` of the whole record, bit for bit.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from theodolite_comp.method.attitude import DerivativeGrid, attitude_derivatives
from theodolite_comp.procedure.attitude_window import StepCounts, Unwrap


def _splits(rng: np.random.Generator, n: int, parts: int) -> list[tuple[int, int]]:
    cuts = np.sort(rng.choice(np.arange(1, n), size=parts - 1, replace=False))
    edges = [0, *cuts.tolist(), n]
    return list(itertools.pairwise(edges))


@pytest.mark.parametrize("seed", range(5))
def test_unwrap_in_parts_is_numpys_of_the_whole(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # A heading turning through north many times, with noise and jumps of near π.
    h = np.mod(np.cumsum(rng.normal(0.3, 1.2, 5000)), 2 * np.pi)
    unwrap = Unwrap()
    parts = [unwrap(h[a:b]) for a, b in _splits(rng, h.size, 17)]
    assert np.array_equal(np.concatenate(parts), np.unwrap(h))


@pytest.mark.parametrize("seed", range(5))
def test_median_step_in_parts_is_numpys_of_the_whole(seed: int) -> None:
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.choice([9_999_000, 10_000_000, 10_001_000], size=4001 + seed))
    t = (stamps - stamps[0]).astype(np.float64) * 1e-9
    steps = StepCounts()
    for a, b in _splits(rng, t.size, 9):
        steps.add(t[a:b])
    assert steps.median() == float(np.median(np.diff(t)))


def test_a_slices_rates_on_the_records_grid_are_the_whole_records() -> None:
    rng = np.random.default_rng(3)
    ta = np.cumsum(rng.uniform(0.0095, 0.0105, 6000))
    ta -= ta[0]
    r = 0.1 * np.sin(0.9 * ta) + rng.normal(0, 1e-4, ta.size)
    p = 0.05 * np.sin(0.6 * ta + 1.0)
    h = np.mod(0.3 * ta, 2 * np.pi)
    t = np.sort(rng.uniform(ta[0] - 1.0, ta[-1] + 1.0, 3000))
    whole = attitude_derivatives(t, ta, r, p, h)
    grid = DerivativeGrid.of(ta)
    hu = np.unwrap(h)
    for lo, hi in ((0, 900), (700, 2500), (2400, 5200), (5000, 6000)):
        # The epochs more than the window and a step inside the slice, or at a record's end.
        first = ta[lo] + 0.5 + 2 * grid.step if lo else -np.inf
        last = ta[hi - 1] - (0.5 + 2 * grid.step) if hi < ta.size else np.inf
        rows = (t >= first) & (t <= last)
        part = attitude_derivatives(
            t[rows], ta[lo:hi], r[lo:hi], p[lo:hi], h[lo:hi], grid=grid, heading_unwrapped=hu[lo:hi]
        )
        for k in range(3):
            assert np.array_equal(part.rate[k], whole.rate[k][rows])
            assert np.array_equal(part.acceleration[k], whole.acceleration[k][rows])
