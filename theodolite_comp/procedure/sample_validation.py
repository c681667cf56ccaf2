"""Which samples are usable: one rule for every topic, offline and live.

A sample is usable when every value it carries is finite and within its range:

==============  ============================  ==========================================
topic           values                        range
==============  ============================  ==========================================
theodolite      azimuth, elevation            [-2π, 2π], [-π/2, π/2] rad
attitude        roll, pitch, heading          [-π, π], [-π/2, π/2], [-2π, 2π] rad
imu             orientation                   finite, norm within 0.001 of 1
GPS fix         latitude, longitude,          [-90, 90] deg, [-180, 180] deg,
                altitude                      [-10 000, 100 000] m
==============  ============================  ==========================================

An unusable sample is excluded and counted with its reason, per topic; the
run goes on. What depends on it is excluded too, with that reason: a
theodolite sample is its own measurement; an attitude sample is used by every
epoch interpolated from it (see `AttitudeSeries.excluded_near`); a GPS fix is
dropped, and T is interpolated across it as across any missing fix.

A value out of range in most samples of a topic is not a glitch but a wrong
unit (degrees passed as radians): the offline tools refuse such a bag
(`wrong_units`), the nodes report it on /diagnostics.

The rule is written once, as the `Bound` tables below; `verdicts` applies it
to arrays, `fault` to one message's values (the nodes' callbacks).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import QUATERNION_NORM_TOLERANCE
from theodolite_comp.method.validation import AZIMUTH_LIMIT, HALF_PI, BoolArray, FloatArray

Codes = NDArray[np.uint16]

_NAMED = {math.pi: "π", HALF_PI: "π/2", AZIMUTH_LIMIT: "2π"}


def _number(value: float) -> str:
    named = _NAMED.get(abs(value))
    if named is not None:
        return f"-{named}" if value < 0 else named
    return f"{value:,.6g}".replace(",", " ")


@dataclass(frozen=True)
class Bound:
    """The range of one value of a sample."""

    name: str
    low: float
    high: float
    unit: str

    @property
    def not_finite(self) -> str:
        """The reason for a non-finite value."""
        return f"{self.name} not finite"

    @property
    def out_of_range(self) -> str:
        """The reason for a finite value out of range."""
        return f"{self.name} outside [{_number(self.low)}, {_number(self.high)}] {self.unit}"


THEODOLITE: tuple[Bound, ...] = (
    Bound("azimuth", -AZIMUTH_LIMIT, AZIMUTH_LIMIT, "rad"),
    Bound("elevation", -HALF_PI, HALF_PI, "rad"),
)
"""TheodoliteAngles: azimuths wrap, but beyond one turn either way is not an angle reading."""

ATTITUDE: tuple[Bound, ...] = (
    # A Z-Y-X roll is defined on (-π, π]; an INS mounted on its side reports rolls near ±π/2.
    Bound("roll", -math.pi, math.pi, "rad"),
    Bound("pitch", -HALF_PI, HALF_PI, "rad"),
    Bound("heading", -AZIMUTH_LIMIT, AZIMUTH_LIMIT, "rad"),
)
"""ShipAttitude (and the attitude of a ShipState)."""

FIX: tuple[Bound, ...] = (
    Bound("latitude", -90.0, 90.0, "deg"),
    Bound("longitude", -180.0, 180.0, "deg"),
    # Generous: below the deepest sea floor to well above any ship's mast.
    Bound("altitude", -1.0e4, 1.0e5, "m"),
)
"""NavSatFix position."""

ORIENTATION_NOT_FINITE = "orientation not finite"
ORIENTATION_NOT_UNIT = (
    f"orientation not a unit quaternion (norm off 1 by more than {QUATERNION_NORM_TOLERANCE:g})"
)


@dataclass(frozen=True)
class Verdicts:
    """Per sample: 0 = usable, k = unusable for ``reasons[k - 1]``."""

    code: Codes
    reasons: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.code.size)

    @property
    def usable(self) -> BoolArray:
        ok: BoolArray = self.code == 0
        return ok

    def counts(self, prefix: str = "") -> dict[str, int]:
        """Reason (after ``prefix``) → number of samples, only reasons that occur."""
        if not np.any(self.code):
            return {}
        tally = np.bincount(self.code, minlength=len(self.reasons) + 1)
        return {f"{prefix}{r}": int(tally[k]) for k, r in enumerate(self.reasons, 1) if tally[k]}

    def reason_of(self, index: int) -> str:
        """The reason of one sample ("" when usable)."""
        k = int(self.code[index])
        return self.reasons[k - 1] if k else ""


def no_verdicts(n: int) -> Verdicts:
    """Every one of ``n`` samples usable."""
    return Verdicts(np.zeros(n, dtype=np.uint16), ())


def verdicts_of_reasons(reasons: Sequence[str]) -> Verdicts:
    """Verdicts of samples judged one at a time (the nodes' callbacks): each sample's
    reason, "" when usable; the reasons numbered in the order they first occur."""
    named = tuple(dict.fromkeys(r for r in reasons if r))
    code = np.array([named.index(r) + 1 if r else 0 for r in reasons], dtype=np.uint16)
    return Verdicts(code, named)


class Tally:
    """Builds per-sample verdicts from several checks; the first reason found for a sample stays."""

    def __init__(self, n: int) -> None:
        self.code: Codes = np.zeros(n, dtype=np.uint16)
        self.reasons: list[str] = []

    def add(self, reason: str, where: BoolArray) -> None:
        """Give ``reason`` to the samples ``where`` that have none yet."""
        hit = where & (self.code == 0)
        if not np.any(hit):
            return
        if reason not in self.reasons:
            self.reasons.append(reason)
        self.code[hit] = self.reasons.index(reason) + 1

    def add_verdicts(self, verdicts: Verdicts, name: Callable[[str], str] = str) -> None:
        """Take over other verdicts, each reason written as ``name(reason)``."""
        for k, reason in enumerate(verdicts.reasons, 1):
            self.add(name(reason), verdicts.code == k)

    def verdicts(self) -> Verdicts:
        return Verdicts(self.code, tuple(self.reasons))


def verdicts(bounds: Sequence[Bound], columns: Sequence[FloatArray]) -> Verdicts:
    """The rule over arrays: the first value (in ``bounds`` order) that fails decides."""
    n = int(np.size(columns[0])) if columns else 0
    tally = Tally(n)
    with np.errstate(invalid="ignore"):
        for bound, column in zip(bounds, columns, strict=True):
            finite = np.isfinite(column)
            tally.add(bound.not_finite, ~finite)
            tally.add(bound.out_of_range, finite & ((column < bound.low) | (column > bound.high)))
    return tally.verdicts()


def fault(bounds: Sequence[Bound], values: Sequence[float]) -> str:
    """The rule for one sample (a message in a callback): its reason, "" when usable."""
    for bound, value in zip(bounds, values, strict=True):
        if not math.isfinite(value):
            return bound.not_finite
        if not bound.low <= value <= bound.high:
            return bound.out_of_range
    return ""


def quaternion_verdicts(q: FloatArray) -> Verdicts:
    """The rule for Imu orientations ``(n, 4)``: finite, and of unit norm within tolerance."""
    tally = Tally(q.shape[0])
    finite = np.all(np.isfinite(q), axis=1)
    tally.add(ORIENTATION_NOT_FINITE, ~finite)
    with np.errstate(invalid="ignore"):
        norm = np.linalg.norm(np.where(finite[:, None], q, 0.0), axis=1)
    tally.add(ORIENTATION_NOT_UNIT, finite & (np.abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE))
    return tally.verdicts()


def quaternion_fault(x: float, y: float, z: float, w: float) -> str:
    """`quaternion_verdicts` for one orientation."""
    if not all(math.isfinite(v) for v in (x, y, z, w)):
        return ORIENTATION_NOT_FINITE
    if abs(math.sqrt(x * x + y * y + z * z + w * w) - 1.0) > QUATERNION_NORM_TOLERANCE:
        return ORIENTATION_NOT_UNIT
    return ""


#: A value out of range in more than this fraction of a topic's samples is a wrong unit.
WRONG_UNIT_FRACTION = 0.5


def wrong_units(
    topic: str, bounds: Sequence[Bound], columns: Sequence[FloatArray], found: Verdicts
) -> list[str]:
    """One message per value of ``topic`` out of range in most samples (a unit, not glitches)."""
    tally = WrongUnitTally(topic, tuple(bounds))
    tally.add(columns, found)
    return tally.messages()


@dataclass
class WrongUnitTally:
    """`wrong_units` of a topic whose samples come in parts (in order): the counts summed,
    each value's first sample out of range kept."""

    topic: str
    bounds: tuple[Bound, ...]
    total: int = 0
    out_of_range: dict[str, int] = field(default_factory=dict)
    first: dict[str, tuple[int, float]] = field(default_factory=dict)

    def add(self, columns: Sequence[FloatArray], found: Verdicts) -> None:
        """The next samples' values and their verdicts (`verdicts` of ``bounds``)."""
        counts = found.counts()
        for bound, column in zip(self.bounds, columns, strict=True):
            n = counts.get(bound.out_of_range, 0)
            if not n:
                continue
            self.out_of_range[bound.name] = self.out_of_range.get(bound.name, 0) + n
            if bound.name not in self.first:
                code = found.reasons.index(bound.out_of_range) + 1
                k = int(np.flatnonzero(found.code == code)[0])
                self.first[bound.name] = (self.total + k, float(column[k]))
        self.total += len(found)

    def messages(self) -> list[str]:
        """One message per value out of range in most samples so far."""
        messages = []
        for bound in self.bounds:
            n = self.out_of_range.get(bound.name, 0)
            if self.total == 0 or n <= WRONG_UNIT_FRACTION * self.total:
                continue
            first, value = self.first[bound.name]
            hint = " - degrees passed as radians?" if bound.unit == "rad" else ""
            messages.append(
                f"{self.topic}: {n} of {self.total} samples have {bound.name} outside "
                f"[{_number(bound.low)}, {_number(bound.high)}] {bound.unit} (first "
                f"{value!r} at sample {first}): a wrong unit, not glitches{hint}"
            )
        return messages
