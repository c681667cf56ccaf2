"""Which stamps belong to a topic's record: a robust time range, from the stamps alone.

One message stamped far from the others (ten days late, at 0, negative,
2^31-1 s) must not set the cost of a run: the attitude's derivative grid and
the sea-state periodogram span the stamps, so one such stamp asked for
hundreds of GiB. The rule, per topic:

    q1, q3 = the quartiles of the topic's stamps
    margin = FENCE_IQRS * max(q3 - q1, MIN_SPREAD_NS)
    a stamp is in the record when q1 - margin <= stamp <= q3 + margin

Tukey's "far out" fences. A continuous recording of duration T has
``q3 - q1 = T/2``, so its range is [-1.25 T, 2.25 T] from its start: nothing
of it is ever excluded, while a stamp beyond is. A topic of fewer than
MIN_SAMPLES stamps has no bulk to speak of: all its stamps are in range.

A recording paused and resumed is not a glitch: the stamps outside the fences
are split where consecutive ones (in time order) are more than the margin
apart, and a run of at least SESSION_FRACTION of the stamps (and MIN_SAMPLES)
spanning some time is a session of its own: the range is widened to hold it. A
run's stamps include those of the unbroken 10 s quanta it continues inside the
fences: a session resumed near a fence, mostly inside it, keeps its last
seconds beyond it.
One message, or a few stamped alike (a clock at 0), never is: what stays
spans the sessions' time, whatever a few messages claim.

The range is a function of the stamps only (:func:`stamp_range`), so a
reader can take it from a first pass over the stamps and apply it
(:meth:`StampRange.outside`) to the samples as they come. The rule reads the
stamps counted per 10 s (:class:`StampCounts`: quartiles and fences in whole
quanta of 10 s, a session from its first stamp to its last): such a pass holds
a count, and the first and last stamp, per 10 s of the record (3 B/s), not 8
bytes a message, and the whole series' path takes the same counts of the same
stamps. The fences are 30 s from the quartiles at least: 10 s of resolution
moves them by less than their least distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: The fences' distance from the quartiles, in interquartile ranges (Tukey's "far out").
FENCE_IQRS = 3.0
#: The least spread assumed (ns): a topic's stamps bunched within seconds do not exclude a
#: sample a minute away.
MIN_SPREAD_NS = 10_000_000_000
#: Below this many stamps the quartiles say nothing: every stamp is in range.
MIN_SAMPLES = 8

#: A run of stamps outside the fences holding this fraction of the topic's is a session.
SESSION_FRACTION = 0.01

#: Why a sample stamped outside its topic's range is excluded (counted like the sample rule's).
STAMP_FAR = "stamp far from the topic's others (beyond 3 interquartile ranges of its stamps)"


@dataclass(frozen=True)
class StampRange:
    """The stamps (ns, inclusive) a topic's samples may carry."""

    low_ns: int
    high_ns: int

    def outside(self, stamp_ns: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Per stamp, whether it is outside the range."""
        out: NDArray[np.bool_] = (stamp_ns < self.low_ns) | (stamp_ns > self.high_ns)
        return out


#: A range holding every int64 stamp.
EVERY_STAMP = StampRange(int(np.iinfo(np.int64).min), int(np.iinfo(np.int64).max))


#: The resolution of the rule, ns: stamps are counted per 10 s.
QUANTUM_NS = 10_000_000_000


#: Stamps :meth:`StampCounts.of` counts at once (a long record's sort of them all held
#: some 40 bytes a stamp).
COUNTED_AT_ONCE = 1 << 20


class StampCounts:
    """A topic's stamps counted per quantum (:data:`QUANTUM_NS`), with each quantum's first
    and last, added a part at a time: what the rule takes (:meth:`range`)."""

    def __init__(self) -> None:
        self.quanta = np.zeros(0, dtype=np.int64)  # sorted, distinct
        self.counts = np.zeros(0, dtype=np.int64)
        self.first_ns = np.zeros(0, dtype=np.int64)
        self.last_ns = np.zeros(0, dtype=np.int64)

    @classmethod
    def of(cls, stamp_ns: NDArray[np.int64]) -> StampCounts:
        """The counts of these stamps (added :data:`COUNTED_AT_ONCE` at a time: the same
        counts, the temporaries of a part, issue 25)."""
        counts = cls()
        for start in range(0, stamp_ns.size, COUNTED_AT_ONCE):
            counts.add(stamp_ns[start : start + COUNTED_AT_ONCE])
        return counts

    @property
    def total(self) -> int:
        """Stamps counted."""
        return int(self.counts.sum())

    def add(self, stamp_ns: NDArray[np.int64]) -> None:
        """Count more stamps."""
        if stamp_ns.size == 0:
            return
        quanta = np.floor_divide(stamp_ns, QUANTUM_NS)
        merged, where = np.unique(np.concatenate([self.quanta, quanta]), return_inverse=True)
        old = self.quanta.size
        counts = np.zeros(merged.size, dtype=np.int64)
        counts[where[:old]] = self.counts
        np.add.at(counts, where[old:], 1)
        first = np.full(merged.size, np.iinfo(np.int64).max)
        last = np.full(merged.size, np.iinfo(np.int64).min)
        first[where[:old]], last[where[:old]] = self.first_ns, self.last_ns
        np.minimum.at(first, where[old:], stamp_ns)
        np.maximum.at(last, where[old:], stamp_ns)
        self.quanta, self.counts, self.first_ns, self.last_ns = merged, counts, first, last

    def range(self) -> StampRange:
        """The robust time range of the stamps counted (the rule of the module docstring)."""
        n = self.total
        if n < MIN_SAMPLES:
            return EVERY_STAMP
        cumulative = np.cumsum(self.counts)

        def quantum(k: int) -> int:  # the quantum holding the k-th stamp in time order
            return int(self.quanta[int(np.searchsorted(cumulative, k, side="right"))])

        q1, q3 = quantum((n - 1) // 4), quantum((3 * (n - 1)) // 4)
        margin = int(FENCE_IQRS * max(q3 - q1, MIN_SPREAD_NS // QUANTUM_NS))
        # In whole quanta; then ns as Python integers (no int64 overflow).
        low, high = (q1 - margin) * QUANTUM_NS, (q3 + margin + 1) * QUANTUM_NS - 1
        outside = (self.quanta < q1 - margin) | (self.quanta > q3 + margin)
        least = max(MIN_SAMPLES, math.ceil(SESSION_FRACTION * n))
        if outside.any():
            # A session counts the stamps of the unbroken quanta it continues inside the
            # fences (one resumed near a fence lies partly on each side of it).
            chain = np.concatenate(([0], np.cumsum(np.diff(self.quanta) != 1)))
            in_chain = np.bincount(chain, weights=self.counts).astype(np.int64)
            far, chains = self.quanta[outside], chain[outside]
            first, last = self.first_ns[outside], self.last_ns[outside]
            # In float64: steps between far quanta may exceed int64 (no matter here).
            gaps = np.flatnonzero(np.diff(far.astype(np.float64)) > margin) + 1
            runs = zip(*(np.split(v, gaps) for v in (chains, first, last)), strict=True)
            for touched, starts, ends in runs:
                size = int(in_chain[np.unique(touched)].sum())
                if size >= least and ends[-1] > starts[0]:
                    low, high = min(low, int(starts[0])), max(high, int(ends[-1]))
        # Clipped to int64: numpy compares int64 stamps only with int64 bounds.
        return StampRange(max(low, EVERY_STAMP.low_ns), min(high, EVERY_STAMP.high_ns))

    def any_outside(self, kept: StampRange) -> bool:
        """Whether a stamp counted is outside ``kept``."""
        return bool(np.any((self.first_ns < kept.low_ns) | (self.last_ns > kept.high_ns)))


def stamp_range(stamp_ns: NDArray[np.int64]) -> StampRange:
    """The robust time range of a topic's stamps (the rule of the module docstring)."""
    return StampCounts.of(stamp_ns).range()


def far_stamps(stamp_ns: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Per stamp, whether it is far from the topic's others (outside :func:`stamp_range`)."""
    if stamp_ns.size < MIN_SAMPLES or _within_least_fences(stamp_ns):
        return np.zeros(stamp_ns.size, dtype=bool)  # a node's batch: no counting needed
    return stamp_range(stamp_ns).outside(stamp_ns)


def _within_least_fences(stamp_ns: NDArray[np.int64]) -> bool:
    """Whether every stamp is within the narrowest fences of any quartiles among them:
    their quanta span at most the least margin (``FENCE_IQRS`` times ``MIN_SPREAD_NS``),
    so :func:`stamp_range` leaves none out."""
    least = int(FENCE_IQRS * max(0, MIN_SPREAD_NS // QUANTUM_NS))
    span = int(stamp_ns.max()) // QUANTUM_NS - int(stamp_ns.min()) // QUANTUM_NS
    return span <= least
