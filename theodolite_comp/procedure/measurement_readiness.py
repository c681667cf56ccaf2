"""When a live measurement can be answered: the compensation node's waiting rule.

A measurement's epoch is its stamp plus the calibration's clock offset τ.
It is ready when the buffered attitude brackets that epoch (a sample after
it, or two samples with the last one at it), or, when extrapolating, when
the epoch is at most the horizon past the latest sample (extrapolation needs
three samples: two for the slope, one more for its error). Motion terms in
rates need the attitude the rates' fit takes after the epoch (the lead,
:func:`~theodolite_comp.procedure.stream_compensation.derivative_lead_s`: 0.3 s
for the centred fit, none for the causal one), and at the record's start the
fit's whole window (the span,
:func:`~theodolite_comp.procedure.stream_compensation.derivative_span_s`). A
measurement that waited ``max_wait_s`` (wall clock) is answered with what
there is. Answers keep the arrival order: the ready prefix of the queue goes,
the rest waits.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from theodolite_comp.procedure.attitude_buffer import AttitudeBuffer

Item = TypeVar("Item")

#: Samples extrapolation needs (two for the slope, one more for its error).
EXTRAPOLATION_SAMPLES = 3


@dataclass(frozen=True)
class Readiness:
    """The rule at one moment (all ns): what the buffer holds, and what an epoch needs."""

    latest_ns: int  # the newest usable attitude sample (-1 when none)
    oldest_ns: int  # the oldest one kept
    samples: int  # how many are kept
    offset_ns: int = 0  # τ: a measurement needs the attitude stamped this later
    horizon_ns: int = 0  # extrapolation horizon (0: wait for the sample after the epoch)
    lead_ns: int = 0  # attitude the rates' fit needs after the epoch
    span_ns: int = 0  # attitude the rates' fit needs in the buffer (its whole window)

    def ready(self, stamp_ns: int) -> bool:
        """Whether the measurement stamped ``stamp_ns`` can be answered now."""
        epoch = stamp_ns + self.offset_ns + self.lead_ns
        latest = self.latest_ns
        # Interpolation needs a sample on each side (or two, at the last one);
        # extrapolation answers up to the horizon past the latest sample.
        ready = (
            epoch < latest
            or (epoch == latest and self.samples >= 2)
            or (self.horizon_ns > 0 and epoch <= latest + self.horizon_ns)
        )
        if self.span_ns and ready:
            # At the record's start, the rates' fit also needs its whole window in the buffer.
            ready = latest - self.oldest_ns >= self.span_ns
        return ready


def readiness(
    buffer: AttitudeBuffer,
    *,
    offset_s: float,
    max_extrapolation_s: float,
    lead_s: float,
    span_s: float = 0.0,
) -> Readiness:
    """The rule over ``buffer``: clock offset τ, extrapolation horizon, the rates' lead and
    span, in s.

    The lead and span count only when waiting: an extrapolated answer comes at
    once, from the fit's edge.
    """
    horizon = int(max_extrapolation_s * 1e9) if len(buffer) >= EXTRAPOLATION_SAMPLES else 0
    return Readiness(
        latest_ns=buffer.latest,
        oldest_ns=buffer.oldest,
        samples=len(buffer),
        offset_ns=round(offset_s * 1e9),
        horizon_ns=horizon,
        lead_ns=0 if horizon > 0 else round(lead_s * 1e9),
        span_ns=0 if horizon > 0 else round(span_s * 1e9),
    )


class PendingMeasurements(Generic[Item]):
    """Measurements waiting for their answer, in arrival order (with arrival time and stamp)."""

    def __init__(self) -> None:
        self._queue: deque[tuple[float, int, Item]] = deque()
        #: Measurements answered because they waited ``max_wait_s``, not because they
        #: were ready: late attitude (or none), counted for /diagnostics.
        self.waited_out = 0

    def __len__(self) -> int:
        return len(self._queue)

    def add(self, arrived_s: float, stamped: Iterable[tuple[int, Item]]) -> None:
        """Queue measurements (``(stamp_ns, item)``) that arrived at ``arrived_s`` (wall clock)."""
        self._queue.extend((arrived_s, stamp, item) for stamp, item in stamped)

    def take_ready(self, rule: Readiness, expire_before: float | None = None) -> list[Item]:
        """The arrival-ordered prefix that is ready, or arrived before ``expire_before``."""
        taken: list[Item] = []
        queue = self._queue
        while queue:
            arrived, stamp, item = queue[0]
            expired = expire_before is not None and arrived <= expire_before
            ready = rule.ready(stamp)
            if not (expired or ready):
                break
            queue.popleft()
            taken.append(item)
            self.waited_out += not ready
        return taken
