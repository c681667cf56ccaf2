"""Time series of samples, as every layer above the method handles them.

Integer nanosecond stamps (the messages' header stamps: measurement epochs),
one array per field. The offline tools read them from bags
(:mod:`theodolite_comp.io.bag_reading`), the nodes build them from their
buffers, the simulator writes them; the procedure consumes them.

Attitude and GPS fixes are sorted by stamp and checked against the rule of
:mod:`theodolite_comp.procedure.sample_validation` when the series is made:
what fails it is excluded and counted by reason. Attitude samples repeated
exactly (same stamp, same values) are dropped and counted; samples sharing a
stamp with different values are a conflict: all of them are excluded. The
excluded attitude samples are kept aside (`AttitudeSeries.excluded`), since
the epochs interpolated from them are excluded too. Theodolite measurements
keep their order and every sample, since each one must lead to one output;
their verdicts are `TheodoliteSeries.verdicts`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.attitude import DerivativeGrid, quaternion_to_attitude
from theodolite_comp.procedure import sample_validation as rule
from theodolite_comp.procedure.sample_validation import Tally, Verdicts, no_verdicts
from theodolite_comp.procedure.stamp_range import STAMP_FAR, StampRange, far_stamps

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TheodoliteSeries:
    """Theodolite measurements in bag order."""

    stamp_ns: IntArray
    target_id: NDArray[np.str_]
    azimuth: FloatArray
    elevation: FloatArray
    frame_id: NDArray[np.str_]
    source_topic: str = "theodolite/angles"
    #: The topic's stamp range when these are a part of the record (taken from a first
    #: pass over its stamps); None: they are the record, the range is theirs.
    kept: StampRange | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def verdicts(self) -> Verdicts:
        """Which measurements the rule excludes, and why (sample_validation.THEODOLITE, and
        stamps far from the others: :mod:`.stamp_range`)."""
        return _with_far_stamps(
            self.stamp_ns,
            rule.verdicts(rule.THEODOLITE, (self.azimuth, self.elevation)),
            self.kept,
        )

    @property
    def wrong_unit(self) -> tuple[str, ...]:
        """Messages for values out of range in most measurements (a wrong unit)."""
        columns = (self.azimuth, self.elevation)
        found = rule.verdicts(rule.THEODOLITE, columns)
        return tuple(rule.wrong_units(self.source_topic, rule.THEODOLITE, columns, found))


def _with_far_stamps(
    stamp_ns: IntArray, found: Verdicts, kept: StampRange | None = None
) -> Verdicts:
    """`found`, with the samples stamped far from the others excluded for that first
    (outside `kept`, the whole record's range, when these are a part of it)."""
    tally = Tally(stamp_ns.size)
    tally.add(STAMP_FAR, _outside(stamp_ns, kept))
    tally.add_verdicts(found)
    return tally.verdicts()


def _outside(stamp_ns: IntArray, kept: StampRange | None) -> NDArray[np.bool_]:
    """Per stamp, whether it is outside `kept` (None: the range of these stamps)."""
    return kept.outside(stamp_ns) if kept is not None else far_stamps(stamp_ns)


#: Why samples sharing a stamp with different values are excluded.
CONFLICTING_STAMP = "same stamp as another sample, different values (all excluded)"
#: The count of exact repeats dropped.
REPEATED_SAMPLE = "repeated sample (same stamp and values), dropped"


@dataclass(frozen=True)
class ExcludedSamples:
    """Samples of a topic left out of its series, sorted by stamp, with their reasons."""

    stamp_ns: IntArray
    verdicts: Verdicts

    def __len__(self) -> int:
        return int(self.stamp_ns.size)


def _no_samples() -> ExcludedSamples:
    return ExcludedSamples(np.empty(0, dtype=np.int64), no_verdicts(0))


@dataclass(frozen=True)
class RecordPlace:
    """Where a slice of an attitude record sits in the whole: what interpolating and
    differentiating the slice need of the record to give the record's values.

    Attributes:
        origin_ns: The record's first usable stamp (the origin of its float seconds).
        roll_unwrapped, heading_unwrapped: The slice's R and H as the whole record's
            unwrap gives them, rad.
        grid: The record's derivative grid, s from the origin (None: not needed).
    """

    origin_ns: int
    roll_unwrapped: FloatArray
    heading_unwrapped: FloatArray
    grid: DerivativeGrid | None = None


@dataclass(frozen=True)
class AttitudeSeries:
    """Usable attitude samples sorted by stamp, one per stamp (see the module docstring).

    Attributes:
        excluded: Samples left out (rule failed, or a conflicting stamp).
        duplicates_dropped: Exact repeats dropped.
        out_of_order: Samples stamped before their predecessor (sorted).
        conflicts: Samples excluded for sharing a stamp with different values.
        wrong_unit: Messages for values out of range in most samples.
        record: Where these samples sit in a longer record they are a slice of
            (None: they are the record).
    """

    stamp_ns: IntArray
    roll: FloatArray
    pitch: FloatArray
    heading: FloatArray
    source_topic: str
    duplicates_dropped: int = 0
    out_of_order: int = 0
    excluded: ExcludedSamples = field(default_factory=_no_samples)
    conflicts: int = 0
    wrong_unit: tuple[str, ...] = ()
    record: RecordPlace | None = None

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    @property
    def origin_ns(self) -> int:
        """The origin of the record's float seconds: its first usable stamp (0: none)."""
        if self.record is not None:
            return self.record.origin_ns
        return int(self.stamp_ns[0]) if len(self) else 0

    def exclusion_counts(self) -> dict[str, int]:
        """Samples left out (excluded, or repeats dropped), "topic: reason" → count."""
        counts = self.excluded.verdicts.counts(f"{self.source_topic}: ")
        if self.duplicates_dropped:
            counts[f"{self.source_topic}: {REPEATED_SAMPLE}"] = self.duplicates_dropped
        return counts

    @cached_property
    def _all_samples(self) -> tuple[IntArray, NDArray[np.uint16]]:
        """Usable and excluded stamps merged in order, with the excluded ones' codes."""
        stamps = np.concatenate([self.stamp_ns, self.excluded.stamp_ns])
        codes = np.concatenate([np.zeros(len(self), dtype=np.uint16), self.excluded.verdicts.code])
        order = np.argsort(stamps, kind="stable")
        return stamps[order], codes[order]

    def excluded_near(self, stamp_ns: IntArray) -> Verdicts:
        """Per epoch, the excluded sample its interpolation would use (reasons of `excluded`).

        An epoch inside the record is interpolated from the samples on either
        side of it, or is the one sample stamped at it: when one of these is an
        excluded sample, the epoch gets that sample's reason (the later one's
        if both are). Epochs outside the record get none.
        """
        reasons = self.excluded.verdicts.reasons
        if len(self.excluded) == 0 or stamp_ns.size == 0:
            return Verdicts(np.zeros(stamp_ns.size, dtype=np.uint16), reasons)
        stamps, codes = self._all_samples
        last = stamps.size - 1
        right = np.searchsorted(stamps, stamp_ns, side="left")
        at = np.clip(right, 0, last)
        right_code = codes[at]
        left_code = codes[np.clip(right - 1, 0, last)]
        on_sample = stamps[at] == stamp_ns
        code = np.where(on_sample | (right_code != 0), right_code, left_code)
        inside = (stamp_ns >= stamps[0]) & (stamp_ns <= stamps[-1])
        return Verdicts(np.where(inside, code, 0).astype(np.uint16), reasons)


@dataclass(frozen=True)
class FixSeries:
    """GPS fixes sorted by stamp (sensor_msgs/NavSatFix)."""

    stamp_ns: IntArray
    latitude: FloatArray  # deg
    longitude: FloatArray  # deg
    altitude: FloatArray  # m, ellipsoidal (NavSatFix convention)
    covariance: FloatArray  # (n, 9) m^2, ENU
    status: NDArray[np.int8]
    source_topic: str = ""
    #: Reason → fixes left out (sample_validation.FIX).
    excluded: dict[str, int] = field(default_factory=dict)
    wrong_unit: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.stamp_ns.size)

    def exclusion_counts(self) -> dict[str, int]:
        """Fixes left out, "topic: reason" → count."""
        return {f"{self.source_topic}: {k}": v for k, v in self.excluded.items()}


def _equal_to_previous(values: FloatArray) -> NDArray[np.bool_]:
    """values[k] == values[k - 1] for k >= 1, NaN equal to NaN."""
    a, b = values[1:], values[:-1]
    same: NDArray[np.bool_] = (a == b) | (np.isnan(a) & np.isnan(b))
    return same


def sorted_attitude_series(
    stamps: IntArray,
    r: FloatArray,
    p: FloatArray,
    h: FloatArray,
    topic: str,
    *,
    found: Verdicts | None = None,
    units: rule.WrongUnitTally | None = None,
    kept: StampRange | None = None,
) -> AttitudeSeries:
    """Attitude samples sorted by stamp, repeats dropped, the rule applied (all counted).

    Args:
        stamps: Header stamps, ns, any order.
        r: Roll, rad.
        p: Pitch, rad.
        h: Heading, rad.
        topic: The topic they came from (named in the counts).
        found: Verdicts made before, one per sample (an Imu orientation that is
            no rotation); such samples are excluded with that reason whatever
            their angles.
        units: Where the samples' values are also tallied for a wrong unit (a record
            taken in parts; :class:`~theodolite_comp.procedure.attitude_window.AttitudeWindow`).
        kept: The record's stamp range, when these are a part of it (from a first pass
            over its stamps, repeats dropped); None: the range of these stamps.
    """
    pre = found.code if found is not None else np.zeros(stamps.size, dtype=np.uint16)
    out_of_order = int(np.count_nonzero(np.diff(stamps) < 0)) if stamps.size > 1 else 0
    if out_of_order:
        order = np.argsort(stamps, kind="stable")
        stamps, r, p, h, pre = stamps[order], r[order], p[order], h[order], pre[order]
    dropped = 0
    conflict = np.zeros(stamps.size, dtype=bool)
    if stamps.size > 1 and np.any(stamps[1:] == stamps[:-1]):
        # Equal samples adjacent within a stamp (the stamp stays the first key).
        order = np.lexsort((pre, h, p, r, stamps))
        stamps, r, p, h, pre = stamps[order], r[order], p[order], h[order], pre[order]
        repeat = (
            (stamps[1:] == stamps[:-1])
            & _equal_to_previous(r)
            & _equal_to_previous(p)
            & _equal_to_previous(h)
            & (pre[1:] == pre[:-1])
        )
        keep = np.concatenate([[True], ~repeat])
        dropped = int(np.count_nonzero(repeat))
        stamps, r, p, h, pre = stamps[keep], r[keep], p[keep], h[keep], pre[keep]
        shared = stamps[1:] == stamps[:-1]
        conflict = np.concatenate([shared, [False]]) | np.concatenate([[False], shared])
    tally = Tally(stamps.size)
    tally.add(STAMP_FAR, _outside(stamps, kept))
    tally.add(CONFLICTING_STAMP, conflict)
    if found is not None:
        tally.add_verdicts(Verdicts(pre, found.reasons))
    values = rule.verdicts(rule.ATTITUDE, (r, p, h))
    if units is not None:
        units.add((r, p, h), values)
    tally.add_verdicts(values)
    verdict = tally.verdicts()
    good = verdict.usable
    excluded = ExcludedSamples(stamps[~good], Verdicts(verdict.code[~good], verdict.reasons))
    return AttitudeSeries(
        stamps[good],
        r[good],
        p[good],
        h[good],
        topic,
        duplicates_dropped=dropped,
        out_of_order=out_of_order,
        excluded=excluded,
        conflicts=int(np.count_nonzero(conflict)),
        wrong_unit=tuple(rule.wrong_units(topic, rule.ATTITUDE, (r, p, h), values)),
    )


def attitude_series_from_quaternions(stamps: IntArray, q: FloatArray, topic: str) -> AttitudeSeries:
    """Attitude of REP-103 orientations ``(n, 4)`` (sensor_msgs/Imu), as `sorted_attitude_series`.

    An orientation that is not finite or not of unit norm is excluded with that reason.
    """
    r, p, h, found = quaternion_angles(q)
    return sorted_attitude_series(stamps, r, p, h, topic, found=found)


def quaternion_angles(q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, Verdicts]:
    """R, P, H of REP-103 orientations ``(n, 4)`` (NaN where no rotation), and the verdicts
    saying where and why."""
    found = rule.quaternion_verdicts(q)
    good = found.usable
    n = q.shape[0]
    r, p, h = (np.full(n, np.nan) for _ in range(3))
    if np.any(good):
        att = quaternion_to_attitude(q[good])
        r[good], p[good], h[good] = att.roll, att.pitch, att.heading
    return r, p, h, found


def orientation_angles(
    x: float, y: float, z: float, w: float
) -> tuple[tuple[float, float, float], str]:
    """One REP-103 orientation as (roll, pitch, heading), rad, and "" (as
    `attitude_series_from_quaternions` for arrays); NaN angles and the reason when it is no
    rotation."""
    fault = rule.quaternion_fault(x, y, z, w)
    if fault:
        return (math.nan, math.nan, math.nan), fault
    att = quaternion_to_attitude(np.array([x, y, z, w]))
    return (float(att.roll), float(att.pitch), float(att.heading)), ""


def _rows(values: FloatArray, order: IntArray) -> FloatArray:
    """``values[order]``; one row broadcast (a stride of 0: the same for every fix) stays
    one row broadcast, taking no memory."""
    if values.ndim and values.strides[0] == 0:
        return np.broadcast_to(values[0], (order.size, *values.shape[1:]))
    out: FloatArray = values[order]
    return out


def sorted_fix_series(
    stamps: IntArray,
    latitude: FloatArray,
    longitude: FloatArray,
    altitude: FloatArray,
    covariance: FloatArray,
    status: NDArray[np.int8],
    topic: str = "",
    kept: StampRange | None = None,
) -> FixSeries:
    """GPS fixes sorted by stamp; fixes failing sample_validation.FIX, or stamped far from the
    others (:mod:`.stamp_range`; outside `kept`, the record's range, for a part of it),
    dropped and counted."""
    position = (latitude, longitude, altitude)
    values = rule.verdicts(rule.FIX, position)
    found = _with_far_stamps(stamps, values, kept)
    good = found.usable
    order = np.flatnonzero(good)[np.argsort(stamps[good], kind="stable")]
    return FixSeries(
        stamp_ns=stamps[order],
        latitude=latitude[order],
        longitude=longitude[order],
        altitude=altitude[order],
        covariance=_rows(covariance, order),
        status=status[order],
        source_topic=topic,
        excluded=found.counts(),
        wrong_unit=tuple(rule.wrong_units(topic, rule.FIX, position, values)),
    )


def require_plausible_units(
    theodolite: TheodoliteSeries, attitude: AttitudeSeries, *fixes: FixSeries | None
) -> None:
    """Refuse data in which a value is out of range in most samples of a topic.

    Raises:
        InputError: naming each such topic and value (degrees passed as radians?).
    """
    found = [*theodolite.wrong_unit, *attitude.wrong_unit]
    found += [m for f in fixes if f is not None for m in f.wrong_unit]
    if found:
        raise InputError("; ".join(found))
