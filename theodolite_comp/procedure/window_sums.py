"""The smoothed in-mission estimate's sums over a record's windows, in bounded memory.

Each trend window's evidence is one packed row (``MissionEvidence.packed``, 1.9 KB at 8
terms). A record of a day has some 3 700 of them, and the two-sided sum at each window
(METHOD.md §10, the smoothed mode),

    S_q = Σ_w e^{-|q - w|·W/T} · row_w,

is as large again. :class:`RowBlocks` keeps rows in blocks of :data:`BLOCK_ROWS`, the
full blocks in an :class:`~theodolite_comp.array_spool.ArraySpool` on disk: the windows'
rows (:class:`WindowRows`) and the sums over the windows after each query, which
:class:`TwoSidedSums` makes in one backward pass, and the sum over those up to it
forward, as the queries are asked for in turn. What stays in memory is each window's
number and two blocks: the memory of a record's smoothed estimate no longer grows with
its length (a day's rows and sums: 14 MB before).

Every S_q is the same float for float as the sum over all rows at once: each one-sided
sum is made in the same order of operations (:func:`one_sided_sums`), and S_q is
``(0 + forward) + backward``, as rows added into zeros.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from itertools import islice

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.array_spool import ArraySpool
from theodolite_comp.method.validation import FloatArray

#: Rows of a block: what is kept in memory of the rows (and of the backward sums) at once.
BLOCK_ROWS: int = 256


class RowBlocks:
    """Rows of one width appended in turn, kept in blocks of :data:`BLOCK_ROWS`, the full
    blocks on disk; read forward, backward or one at a time (the block last read kept).

    Args:
        width: The length of a row.
    """

    def __init__(self, width: int) -> None:
        self.width = width
        self._count = 0
        self._pending: list[FloatArray] = []
        self._spool: ArraySpool | None = None
        self._read: tuple[int, FloatArray] | None = None

    def append(self, row: FloatArray) -> None:
        """The next row."""
        self._pending.append(np.asarray(row, dtype=np.float64).reshape(self.width))
        self._count += 1
        if len(self._pending) == BLOCK_ROWS:
            if self._spool is None:
                self._spool = ArraySpool()
            self._spool.append({"rows": np.stack(self._pending)})
            self._pending = []

    def __len__(self) -> int:
        return self._count

    def _blocks(self) -> int:
        return 0 if self._spool is None else len(self._spool)

    def _block(self, b: int) -> FloatArray:
        if b == self._blocks():
            return np.stack(self._pending) if self._pending else np.zeros((0, self.width))
        if self._read is None or self._read[0] != b:
            assert self._spool is not None
            self._read = (b, self._spool.batch(b)["rows"])
        return self._read[1]

    def row(self, i: int) -> FloatArray:
        """Row i (0: the first appended)."""
        b, k = divmod(i, BLOCK_ROWS)
        if b == self._blocks():
            return self._pending[k]
        row: FloatArray = self._block(b)[k]
        return row

    def forward(self) -> Iterator[FloatArray]:
        """The rows in the order appended."""
        for b in range(self._blocks() + 1):
            yield from self._block(b)

    def backward(self) -> Iterator[FloatArray]:
        """The rows from the last appended to the first."""
        for b in range(self._blocks(), -1, -1):
            yield from self._block(b)[::-1]

    def close(self) -> None:
        """Let the rows go (the spool's file is removed)."""
        if self._spool is not None:
            self._spool.close()
            self._spool = None
        self._pending, self._read, self._count = [], None, 0


class WindowRows:
    """Packed rows of ascending windows, appended in turn (:class:`RowBlocks`), with each
    row's window.

    Args:
        width: The length of a row.
    """

    def __init__(self, width: int) -> None:
        self.windows: list[int] = []
        self.rows = RowBlocks(width)

    @property
    def width(self) -> int:
        """The length of a row."""
        return self.rows.width

    def append(self, window: int, row: FloatArray) -> None:
        """The next window's row (windows ascending)."""
        self.windows.append(int(window))
        self.rows.append(row)

    def __len__(self) -> int:
        return len(self.windows)

    def forward(self) -> Iterator[FloatArray]:
        """The rows in window order."""
        return self.rows.forward()

    def backward(self) -> Iterator[FloatArray]:
        """The rows from the last window to the first."""
        return self.rows.backward()

    def close(self) -> None:
        """Let the rows go (the spool's file is removed)."""
        self.rows.close()
        self.windows = []


def one_sided_sums(
    values: Iterator[FloatArray],
    at: Sequence[int],
    queries: Sequence[int],
    weight: Callable[[int], float],
    *,
    inclusive: bool,
) -> Iterator[FloatArray | None]:
    """Σ over windows w ≤ q (< q unless `inclusive`) of weight(q - w)·value_w for each
    query q in turn (None: no window before it); `at` the windows of `values`, both and
    `queries` ascending. A running sum scaled by the weight from one window to the next
    (weight(a + b) = weight(a)·weight(b), an exponential)."""
    acc: FloatArray | None = None
    pos, i = 0, 0
    for q in queries:
        while i < len(at) and (at[i] <= q if inclusive else at[i] < q):
            value = next(values)
            acc = value.copy() if acc is None else acc * weight(at[i] - pos) + value
            pos, i = at[i], i + 1
        yield None if acc is None else acc * weight(q - pos)


class TwoSidedSums:
    """S_q (module docstring) at each of `queries` (ascending) over the rows' windows.

    Asked in ascending order of queries, each row is read once more forward; a query
    before the last one asked starts the forward sums again from the first window.

    Args:
        rows: The windows' rows.
        queries: The windows whose sums are asked for (ascending, distinct).
        weight: e^{-|Δ|·W/T} of windows Δ apart (``forgetting_weight``).
    """

    def __init__(
        self, rows: WindowRows, queries: NDArray[np.int64], weight: Callable[[int], float]
    ) -> None:
        self.rows = rows
        self.queries = np.asarray(queries, dtype=np.int64)
        self._weight = weight
        self._after = self._backward_sums()
        self._forward: Iterator[FloatArray | None] | None = None
        self._next = 0  # the forward sums' next query

    def _backward_sums(self) -> RowBlocks:
        """The sums over windows after each query, from the last query to the first (the
        windows negated, so that they ascend), zeros where none is after it."""
        at = [-w for w in reversed(self.rows.windows)]
        queries = [-int(q) for q in self.queries[::-1]]
        out = RowBlocks(self.rows.width)
        for s in one_sided_sums(self.rows.backward(), at, queries, self._weight, inclusive=False):
            out.append(np.zeros(self.rows.width) if s is None else s)
        return out

    def at(self, window: int) -> FloatArray:
        """S at `window` (one of the queries), packed as the rows are."""
        r = int(np.searchsorted(self.queries, window))
        if r >= len(self.queries) or self.queries[r] != window:
            msg = f"window {window} is not among the sums' queries"
            raise KeyError(msg)
        if self._forward is None or r < self._next:
            self._forward = one_sided_sums(
                self.rows.forward(),
                self.rows.windows,
                [int(q) for q in self.queries],
                self._weight,
                inclusive=True,
            )
            self._next = 0
        before = next(islice(self._forward, r - self._next, None))
        self._next = r + 1
        out = np.zeros(self.rows.width)
        if before is not None:
            out += before
        out += self._after.row(len(self.queries) - 1 - r)
        return out

    def close(self) -> None:
        """Let the backward sums go (the spool's file is removed)."""
        self._after.close()
        self._forward = None
