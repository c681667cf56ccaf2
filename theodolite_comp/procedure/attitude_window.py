"""An attitude record taken a chunk at a time in stamp order, sliced as the whole would be.

`compensate` reads a bag chunk by chunk (:mod:`theodolite_comp.procedure.chunked_compensation`)
and must give each measurement the values the whole record gives it. What the whole
decides once is carried here across the chunks:

* the samples' verdicts (:func:`~theodolite_comp.procedure.series.sorted_attitude_series`):
  a stamp's samples are judged together, so the last stamp of a chunk waits for the
  next chunk;
* the origin of the float seconds: the record's first usable stamp;
* the unwrapped roll and heading (:class:`Unwrap`: numpy's sum of corrections, carried);
* the derivative grid (:class:`~theodolite_comp.method.attitude.DerivativeGrid`): its
  median step and end come from a first pass over the attitude (:class:`RecordSummary`).

A slice holds the usable and excluded samples about some epochs with a margin on
both sides (and some samples beyond it), so that each epoch's interpolation, the
excluded sample it would use and its rates come from the same samples as in the
whole. What cannot be reproduced that way raises :class:`NotStreamableError` (samples out
of stamp order; an epoch before what was let go) and the caller takes the whole
record instead.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import DEFAULT_DERIVATIVE_WINDOW_S, DerivativeGrid
from theodolite_comp.procedure import sample_validation as rule
from theodolite_comp.procedure.sample_validation import Verdicts
from theodolite_comp.procedure.series import (
    REPEATED_SAMPLE,
    AttitudeSeries,
    ExcludedSamples,
    FloatArray,
    IntArray,
    RecordPlace,
    sorted_attitude_series,
)
from theodolite_comp.procedure.stamp_range import StampCounts, StampRange

NS = 1e-9
#: Samples kept beyond each end of a slice's margin: the grid's interpolation and the
#: filter's window reach across gaps.
EXTRA_SAMPLES = 64


class NotStreamableError(Exception):
    """The record cannot be taken a window at a time with the whole record's values."""


@dataclass(frozen=True)
class AttitudePart:
    """Attitude samples as a bag has them (stamps in bag order), rad.

    Attributes:
        found: Verdicts made before (an Imu orientation that is no rotation), or None.
    """

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    found: Verdicts | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def rows(self, start: int, stop: int) -> AttitudePart:
        found = self.found
        if found is not None:
            found = Verdicts(found.code[start:stop], found.reasons)
        return AttitudePart(
            self.stamp_ns[start:stop],
            self.roll[start:stop],
            self.pitch[start:stop],
            self.heading[start:stop],
            found,
        )

    def then(self, other: AttitudePart) -> AttitudePart:
        """These samples followed by `other`'s (the verdicts' reasons joined by name)."""
        found = None
        if self.found is not None or other.found is not None:
            a = self.found or Verdicts(np.zeros(len(self), np.uint16), ())
            b = other.found or Verdicts(np.zeros(len(other), np.uint16), ())
            reasons = tuple(dict.fromkeys((*a.reasons, *b.reasons)))
            code = np.concatenate([_recoded(a, reasons), _recoded(b, reasons)])
            found = Verdicts(code, reasons)
        return AttitudePart(
            np.concatenate([self.stamp_ns, other.stamp_ns]),
            np.concatenate([self.roll, other.roll]),
            np.concatenate([self.pitch, other.pitch]),
            np.concatenate([self.heading, other.heading]),
            found,
        )


def _recoded(verdicts: Verdicts, reasons: tuple[str, ...]) -> NDArray[np.uint16]:
    """The codes of `verdicts` numbered after `reasons` (which hold all of its own)."""
    table = np.array([0, *(reasons.index(r) + 1 for r in verdicts.reasons)], dtype=np.uint16)
    out: NDArray[np.uint16] = table[verdicts.code]
    return out


class Unwrap:
    """``np.unwrap`` of a series given in parts: every part's values those of the whole's.

    numpy adds to each sample the running sum of the corrections before it (a
    sequential sum), so carrying the last sample and that sum gives the same bits.
    """

    def __init__(self) -> None:
        self._last: float | None = None
        self._sum = 0.0

    def __call__(self, values: FloatArray) -> FloatArray:
        """The next samples, unwrapped."""
        if values.size == 0:
            return values.copy()
        ext = values if self._last is None else np.concatenate([[self._last], values])
        dd = np.diff(ext)
        # numpy's unwrap, period 2π: the same operations in the same order.
        high = np.pi
        ddmod = np.mod(dd + high, 2 * np.pi) - high
        np.copyto(ddmod, high, where=(ddmod == -high) & (dd > 0))
        correct = ddmod - dd
        np.copyto(correct, 0, where=abs(dd) < high)
        sums = np.cumsum(np.concatenate([[self._sum], correct]))
        out = values.copy()
        if self._last is None:
            out[1:] = values[1:] + sums[1:]
        else:
            out[:] = values + sums[1:]
        self._last, self._sum = float(values[-1]), float(sums[-1])
        return out


@dataclass(frozen=True)
class _Held:
    """The usable samples a window holds, with R and H as the whole record unwraps them."""

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    roll_unwrapped: FloatArray
    heading_unwrapped: FloatArray

    @classmethod
    def none(cls) -> _Held:
        empty = np.empty(0)
        return cls(np.empty(0, dtype=np.int64), empty, empty, empty, empty, empty)

    def _columns(self) -> tuple[NDArray[Any], ...]:
        return (
            self.stamp_ns,
            self.roll,
            self.pitch,
            self.heading,
            self.roll_unwrapped,
            self.heading_unwrapped,
        )

    def then(self, more: _Held) -> _Held:
        return _Held(
            *(np.concatenate([a, b]) for a, b in zip(self._columns(), more._columns(), strict=True))
        )

    def after(self, start: int) -> _Held:
        """The samples from row `start` on (copies: the rows before are freed)."""
        return _Held(*(a[start:].copy() for a in self._columns()))


class StepCounts:
    """The median of consecutive epochs' differences over a series given in parts (as
    ``np.median(np.diff(t))`` of the whole): every difference counted by value."""

    def __init__(self) -> None:
        self._counts: Counter[float] = Counter()
        self._last: float | None = None

    def add(self, t: FloatArray) -> None:
        if t.size == 0:
            return
        ext = t if self._last is None else np.concatenate([[self._last], t])
        values, counts = np.unique(np.diff(ext), return_counts=True)
        self._counts.update(dict(zip(values.tolist(), counts.tolist(), strict=True)))
        self._last = float(t[-1])

    def median(self) -> float:
        values = sorted(self._counts)
        cumulative = np.cumsum([self._counts[v] for v in values])
        n = int(cumulative[-1])

        def at(k: int) -> float:
            return values[int(np.searchsorted(cumulative, k, side="right"))]

        if n % 2:
            return at(n // 2)
        return float(np.mean(np.array([at(n // 2 - 1), at(n // 2)])))


@dataclass(frozen=True)
class RecordSummary:
    """What a first pass over an attitude record found: what slices of it need of the
    whole, and what the whole series would report.

    Attributes:
        origin_ns: The first usable stamp.
        last_ns: The last usable stamp.
        usable: Usable samples.
        step_s: The median step between usable samples, s (NaN: fewer than two).
    """

    origin_ns: int
    last_ns: int
    usable: int
    step_s: float

    def grid(self, window_s: float = DEFAULT_DERIVATIVE_WINDOW_S) -> DerivativeGrid | None:
        """The record's derivative grid (None: too few samples to stream the rates)."""
        if self.usable < 3:
            return None
        end = (self.last_ns - self.origin_ns) * NS
        grid = DerivativeGrid.spanning(0.0, end, self.step_s, window_s)
        return grid if grid.size >= 5 else None


class AttitudeWindow:
    """The attitude record, taken in parts in stamp order (module docstring).

    Args:
        topic: The attitude's topic (named in the counts).
        grid: The whole record's derivative grid (from a first pass), when the rates
            are needed.
        steps: Count the steps between usable samples (a first pass).
        kept: The record's stamp range (:mod:`.stamp_range`, from a first pass over its
            stamps); None: the range of each part's own stamps.
        stamps: Keep every stamp the range is taken of (repeats dropped), for
            :meth:`stamp_range` (a first pass: 8 bytes a sample; nothing is sliced).
    """

    def __init__(
        self,
        topic: str,
        grid: DerivativeGrid | None = None,
        *,
        steps: bool = False,
        kept: StampRange | None = None,
        stamps: bool = False,
    ) -> None:
        self.topic = topic
        self.grid = grid
        self.steps = StepCounts() if steps else None
        self.kept = kept
        self._stamps = StampCounts() if stamps else None
        self.units = rule.WrongUnitTally(topic, rule.ATTITUDE)
        self.duplicates = 0
        self.conflicts = 0
        self.usable = 0
        self.excluded_counts: Counter[str] = Counter()
        self.origin_ns: int | None = None
        self.last_ns: int | None = None
        self.closed = False
        self._held: AttitudePart | None = None
        self._seen: int | None = None
        self._newest: int | None = None
        self._reasons: list[str] = []
        self._roll_unwrap, self._heading_unwrap = Unwrap(), Unwrap()
        self._kept_from = -(2**62)
        self._usable = _Held.none()
        self._excluded = (np.empty(0, dtype=np.int64), np.empty(0, dtype=np.uint16))

    # --- taking samples ------------------------------------------------------------
    def add(self, part: AttitudePart) -> None:
        """The next samples of the record (bag order).

        Raises:
            NotStreamableError: A sample stamped before one that came before it.
        """
        if not len(part):
            return
        stamps = part.stamp_ns
        if np.any(np.diff(stamps) < 0) or (self._seen is not None and stamps[0] < self._seen):
            msg = f"{self.topic}: samples out of stamp order"
            raise NotStreamableError(msg)
        self._seen = int(stamps[-1])
        whole = part if self._held is None else self._held.then(part)
        # The last stamp's samples are judged with any of the next part's at that stamp.
        cut = int(np.searchsorted(whole.stamp_ns, whole.stamp_ns[-1], side="left"))
        self._held = whole.rows(cut, len(whole))
        self._commit(whole.rows(0, cut))

    def close(self) -> None:
        """The end of the record."""
        if self._held is not None:
            self._commit(self._held)
            self._held = None
        self.closed = True

    def _commit(self, part: AttitudePart) -> None:
        if not len(part):
            return
        s = sorted_attitude_series(
            part.stamp_ns,
            part.roll,
            part.pitch,
            part.heading,
            self.topic,
            found=part.found,
            units=self.units,
            kept=self.kept,
        )
        if self._stamps is not None:
            self._stamps.add(s.stamp_ns)
            self._stamps.add(s.excluded.stamp_ns)
        self.duplicates += s.duplicates_dropped
        self.conflicts += s.conflicts
        self.excluded_counts.update(s.excluded.verdicts.counts())
        self._newest = int(part.stamp_ns[-1])
        if len(s) and self.origin_ns is None:
            self.origin_ns = int(s.stamp_ns[0])
        if len(s):
            self.last_ns = int(s.stamp_ns[-1])
            self.usable += len(s)
        if self.steps is not None and len(s):
            assert self.origin_ns is not None
            self.steps.add((s.stamp_ns - self.origin_ns).astype(np.float64) * NS)
        for reason in s.excluded.verdicts.reasons:
            if reason not in self._reasons:
                self._reasons.append(reason)
        codes = _recoded(s.excluded.verdicts, tuple(self._reasons))
        ru, hu = self._roll_unwrap(s.roll), self._heading_unwrap(s.heading)
        if self.steps is not None or self._stamps is not None:
            return  # a first pass: nothing to slice
        self._usable = self._usable.then(_Held(s.stamp_ns, s.roll, s.pitch, s.heading, ru, hu))
        self._excluded = (
            np.concatenate([self._excluded[0], s.excluded.stamp_ns]),
            np.concatenate([self._excluded[1], codes]),
        )

    def stamp_range(self) -> tuple[StampRange, bool]:
        """The range of the record's stamps, as the whole series takes it, and whether it
        leaves any sample out (a first pass made with ``stamps``, closed)."""
        assert self._stamps is not None and self.closed
        kept = self._stamps.range()
        return kept, self._stamps.any_outside(kept)

    # --- what it holds -------------------------------------------------------------
    def newest_ns(self) -> int | None:
        """The newest stamp whose samples are judged (2^62 once closed; None: none yet, or
        no usable sample yet, so no origin)."""
        if self.closed:
            return 2**62
        return self._newest if self.origin_ns is not None else None

    def summary(self) -> RecordSummary:
        """What the record held (after `close`)."""
        assert self.closed
        step = self.steps.median() if self.steps is not None and self.usable > 1 else np.nan
        return RecordSummary(self.origin_ns or 0, self.last_ns or 0, self.usable, float(step))

    def exclusion_counts(self) -> dict[str, int]:
        """As `AttitudeSeries.exclusion_counts` of the whole record."""
        counts = {f"{self.topic}: {r}": n for r, n in self.excluded_counts.items()}
        if self.duplicates:
            counts[f"{self.topic}: {REPEATED_SAMPLE}"] = self.duplicates
        return counts

    def slice(self, first_ns: int, last_ns: int) -> AttitudeSeries:
        """The samples epochs from `first_ns` to `last_ns` need: those stamped within, and
        EXTRA_SAMPLES more on each side.

        Raises:
            NotStreamableError: `first_ns` is before what the window let go.
        """
        if first_ns < self._kept_from:
            msg = f"{self.topic}: an epoch before the attitude already let go"
            raise NotStreamableError(msg)
        held = self._usable
        i0, i1 = _around(held.stamp_ns, first_ns, last_ns)
        ex = self._excluded[0]
        j0, j1 = _around(ex, first_ns, last_ns)
        return AttitudeSeries(
            held.stamp_ns[i0:i1],
            held.roll[i0:i1],
            held.pitch[i0:i1],
            held.heading[i0:i1],
            self.topic,
            excluded=ExcludedSamples(
                ex[j0:j1], Verdicts(self._excluded[1][j0:j1], tuple(self._reasons))
            ),
            record=RecordPlace(
                self.origin_ns or 0,
                held.roll_unwrapped[i0:i1],
                held.heading_unwrapped[i0:i1],
                self.grid,
            ),
        )

    def let_go(self, before_ns: int) -> None:
        """Forget the samples no epoch from `before_ns` on needs."""
        if before_ns <= self._kept_from:
            return
        self._kept_from = before_ns
        i0, _ = _around(self._usable.stamp_ns, before_ns, before_ns)
        j0, _ = _around(self._excluded[0], before_ns, before_ns)
        self._usable = self._usable.after(i0)
        self._excluded = (self._excluded[0][j0:].copy(), self._excluded[1][j0:].copy())


def _around(stamps: IntArray, first_ns: int, last_ns: int) -> tuple[int, int]:
    """Rows of the samples stamped from `first_ns` to `last_ns`, EXTRA_SAMPLES more each side."""
    i0 = int(np.searchsorted(stamps, first_ns, side="left")) - EXTRA_SAMPLES
    i1 = int(np.searchsorted(stamps, last_ns, side="right")) + EXTRA_SAMPLES
    return max(i0, 0), min(i1, stamps.size)
