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
spanning some time is a session of its own: the range is widened to hold it.
One message, or a few stamped alike (a clock at 0), never is: what stays
spans the sessions' time, whatever a few messages claim.

The range is a function of the stamps only (:func:`stamp_range`), so a
reader can take it from a first pass over the stamps and apply it
(:meth:`StampRange.outside`) to the samples as they come.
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


def stamp_range(stamp_ns: NDArray[np.int64]) -> StampRange:
    """The robust time range of a topic's stamps (the rule of the module docstring)."""
    if stamp_ns.size < MIN_SAMPLES:
        return EVERY_STAMP
    # Quartiles by order statistics, in integers: float64 would blur ns stamps of 2^62.
    ordered = np.partition(stamp_ns, ((stamp_ns.size - 1) // 4, (3 * (stamp_ns.size - 1)) // 4))
    q1 = int(ordered[(stamp_ns.size - 1) // 4])
    q3 = int(ordered[(3 * (stamp_ns.size - 1)) // 4])
    margin = int(FENCE_IQRS * max(q3 - q1, MIN_SPREAD_NS))
    # Clipped to int64: numpy compares int64 stamps only with int64 bounds.
    low = max(q1 - margin, EVERY_STAMP.low_ns)
    high = min(q3 + margin, EVERY_STAMP.high_ns)
    outside = np.sort(stamp_ns[(stamp_ns < low) | (stamp_ns > high)])
    least = max(MIN_SAMPLES, math.ceil(SESSION_FRACTION * stamp_ns.size))
    if outside.size >= least:
        # In float64: steps between far stamps may exceed int64 (ns of error are nothing here).
        gaps = np.flatnonzero(np.diff(outside.astype(np.float64)) > margin) + 1
        for run in np.split(outside, gaps):
            if run.size >= least and run[-1] > run[0]:
                low, high = min(low, int(run[0])), max(high, int(run[-1]))
    return StampRange(low, high)


def far_stamps(stamp_ns: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Per stamp, whether it is far from the topic's others (outside :func:`stamp_range`)."""
    return stamp_range(stamp_ns).outside(stamp_ns)
