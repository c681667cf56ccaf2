"""Target observations from raw streams: attitude at each theodolite epoch, T, true directions.

The offline `regress`, the calibration node and the demo all turn theodolite
measurements of cooperative targets into :class:`~theodolite_comp.method.residuals.Observations`
here: the attitude is interpolated to each measurement's own stamp (never the
latest message, METHOD.md §9), the station T comes from the GPS antennas
through their lever arms (Eq. 10-11) interpolated to the same epoch, and the
target's true direction from T is computed in ECEF (pymap3d), with the
optional refraction correction. Measurements that cannot be used are counted
by reason (unknown target ids named), never silently dropped: among them the
ones the sample rule excludes (:mod:`theodolite_comp.procedure.sample_validation`)
and the ones interpolated from an excluded attitude sample.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.config import Settings
from theodolite_comp.errors import InputError
from theodolite_comp.method.attitude import (
    Attitude,
    AttitudeDerivatives,
    DerivativeGrid,
    attitude_derivatives,
    interpolate_attitude,
)
from theodolite_comp.method.geodesy import (
    Geodetic,
    ecef_to_geodetic,
    station_position,
    target_direction,
)
from theodolite_comp.method.residuals import Observations, chunk_bounds
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.procedure.attitude_window import Unwrap
from theodolite_comp.procedure.sample_validation import Tally, Verdicts
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    RecordPlace,
    TheodoliteSeries,
)

NS = 1e-9

#: Attitude gaps longer than this (s) are not interpolated across by default.
DEFAULT_MAX_ATTITUDE_GAP = 0.2
#: GPS gaps longer than this (s) are not interpolated across by default.
DEFAULT_MAX_GPS_GAP = 2.0


def seconds(stamp_ns: NDArray[np.int64], origin_ns: int) -> FloatArray:
    """Stamps as float seconds from an origin (exact to the ns for any mission length)."""
    return (stamp_ns - origin_ns).astype(np.float64) * NS


def attitude_at(
    attitude: AttitudeSeries,
    stamp_ns: NDArray[np.int64],
    origin_ns: int,
    max_gap: float = DEFAULT_MAX_ATTITUDE_GAP,
) -> tuple[Attitude, NDArray[np.bool_]]:
    """Attitude interpolated to epochs, with a mask of where it exists.

    Epochs outside the attitude record, inside a gap longer than `max_gap`,
    or interpolated from an excluded sample (`AttitudeSeries.excluded_near`)
    are not valid (their angles NaN); so is everything when the record holds
    fewer than two samples.

    On a long record the epochs are taken a chunk at a time, each from the slice of the
    record about it (with the record's unwrapped roll and heading: made here unless
    :func:`with_unwrapped_record` made them once): each epoch's value its own, the same
    bits, the temporaries a chunk's (issue 25).
    """
    n = stamp_ns.size
    if len(attitude) < 2:
        nan = np.full(n, np.nan)
        return Attitude(nan, nan.copy(), nan.copy()), np.zeros(n, dtype=bool)
    if n == 0 or len(chunk_bounds(len(attitude))) == 1:  # a record of one chunk: at once
        return _attitude_at(attitude, attitude.record, stamp_ns, origin_ns, max_gap)
    whole = with_unwrapped_record(attitude)
    angles = np.empty((3, n))
    valid = np.empty(n, dtype=bool)
    for a, b in chunk_bounds(n):
        part = stamp_ns[a:b]
        near = _about(whole, int(part.min()), int(part.max()))
        att, valid[a:b] = _attitude_at(near, near.record, part, origin_ns, max_gap, whole)
        angles[:, a:b] = att.roll, att.pitch, att.heading
    return Attitude(angles[0], angles[1], angles[2]), valid


def with_unwrapped_record(attitude: AttitudeSeries) -> AttitudeSeries:
    """`attitude` with its place in the record (the unwrapped roll and heading) when it is
    the whole record (it then holds them: what each interpolation of it would make)."""
    if attitude.record is not None:
        return attitude
    roll, heading = (_unwrapped_in_parts(v) for v in (attitude.roll, attitude.heading))
    return replace(attitude, record=RecordPlace(attitude.origin_ns, roll, heading))


def _unwrapped_in_parts(values: FloatArray) -> FloatArray:
    """``np.unwrap(values)``, a chunk at a time (:class:`Unwrap`: the same bits; the
    temporaries a chunk's); `values` themselves while the unwrap changes no bit of them (a
    roll that never passes ±π, a heading that never passes north: no copy held)."""
    out: FloatArray | None = None
    unwrap = Unwrap()
    for a, b in chunk_bounds(values.size):
        part = unwrap(values[a:b])
        if out is None and np.array_equal(part.view(np.int64), values[a:b].view(np.int64)):
            continue
        if out is None:
            out = values.copy()
        out[a:b] = part
    return values if out is None else out


def _about(attitude: AttitudeSeries, first_ns: int, last_ns: int) -> AttitudeSeries:
    """The samples of `attitude` (with its record place) that epochs from `first_ns` to
    `last_ns` are interpolated from: those stamped within, and one more on each side."""
    assert attitude.record is not None
    stamps = attitude.stamp_ns
    i0 = max(int(np.searchsorted(stamps, first_ns, side="left")) - 1, 0)
    i1 = min(int(np.searchsorted(stamps, last_ns, side="right")) + 1, stamps.size)
    record = attitude.record
    place = replace(
        record,
        roll_unwrapped=record.roll_unwrapped[i0:i1],
        heading_unwrapped=record.heading_unwrapped[i0:i1],
    )
    return replace(
        attitude,
        stamp_ns=stamps[i0:i1],
        roll=attitude.roll[i0:i1],
        pitch=attitude.pitch[i0:i1],
        heading=attitude.heading[i0:i1],
        record=place,
    )


def _attitude_at(
    attitude: AttitudeSeries,
    record: RecordPlace | None,
    stamp_ns: NDArray[np.int64],
    origin_ns: int,
    max_gap: float,
    excluded_of: AttitudeSeries | None = None,
) -> tuple[Attitude, NDArray[np.bool_]]:
    """:func:`attitude_at` at once (`excluded_of`: the series whose excluded samples
    count, when `attitude` is a slice of it; None: `attitude`'s)."""
    interp = interpolate_attitude(
        seconds(stamp_ns, origin_ns),
        seconds(attitude.stamp_ns, origin_ns),
        attitude.roll,
        attitude.pitch,
        attitude.heading,
        max_gap=max_gap,
        unwrapped=None if record is None else (record.roll_unwrapped, record.heading_unwrapped),
    )
    valid = interp.valid & (excluded_of or attitude).excluded_near(stamp_ns).usable
    if valid.all():
        return Attitude(interp.roll, interp.pitch, interp.heading), valid
    nan = np.where(valid, 0.0, np.nan)
    return Attitude(interp.roll + nan, interp.pitch + nan, interp.heading + nan), valid


def excluded_attitude_reason(attitude: AttitudeSeries, reason: str) -> str:
    """How an epoch interpolated from an excluded attitude sample is counted."""
    return f"interpolated from an excluded attitude sample ({attitude.source_topic}: {reason})"


@dataclass(frozen=True)
class StationTrack:
    """T in ECEF at the fix epochs of each antenna (Eq. 10-11)."""

    origin_ns: int
    t: tuple[FloatArray, FloatArray]  # s from origin_ns, per antenna
    ecef: tuple[FloatArray, FloatArray]  # (n_j, 3) m, per antenna
    #: "topic: reason" → fixes the sample rule left out, both antennas.
    excluded: dict[str, int] = field(default_factory=dict)

    def at(
        self, stamp_ns: NDArray[np.int64], max_gap: float = DEFAULT_MAX_GPS_GAP
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        """T at epochs: each antenna's track interpolated, the two averaged where both exist
        (a chunk of epochs at a time: the temporaries are a chunk's, the values the same)."""
        out = np.empty((stamp_ns.size, 3))
        found = np.empty(stamp_ns.size, dtype=bool)
        for a, b in chunk_bounds(stamp_ns.size):
            out[a:b], found[a:b] = self._at(stamp_ns[a:b], max_gap)
        return out, found

    def _at(
        self, stamp_ns: NDArray[np.int64], max_gap: float
    ) -> tuple[FloatArray, NDArray[np.bool_]]:
        t = seconds(stamp_ns, self.origin_ns)
        total = np.zeros((t.size, 3))
        count = np.zeros(t.size)
        for tj, xj in zip(self.t, self.ecef, strict=True):
            if tj.size < 2:
                continue
            value, ok = interpolate_rows(tj, xj, t, max_gap)
            total += np.where(ok[:, None], value, 0.0)
            count += ok
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / count[:, None], count > 0


def interpolate_rows(
    t_samples: FloatArray, values: FloatArray, t: FloatArray, max_gap: float
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Rows of ``values`` (m, d) linearly interpolated to ``t``, and where that is valid:
    within the samples (at least two) and not inside a gap longer than ``max_gap``
    (``np.interp`` and ``within_gap`` at once, one search for every column)."""
    i = np.clip(np.searchsorted(t_samples, t, side="right"), 1, t_samples.size - 1)
    t0, t1 = t_samples[i - 1], t_samples[i]
    w = (t - t0) / (t1 - t0)
    out: FloatArray = values[i - 1] + w[:, None] * (values[i] - values[i - 1])
    on_sample = (t == t0) | (t == t1)
    ok = (t >= t_samples[0]) & (t <= t_samples[-1]) & (on_sample | (t1 - t0 <= max_gap))
    return out, ok


def station_track(
    gps1: FixSeries | None,
    gps2: FixSeries | None,
    attitude: AttitudeSeries,
    settings: Settings,
    max_attitude_gap: float = DEFAULT_MAX_ATTITUDE_GAP,
) -> StationTrack:
    """T from each antenna's usable fixes (status ≥ 0) and the attitude at each fix."""
    origin = attitude.origin_ns
    times: list[FloatArray] = []
    points: list[FloatArray] = []
    excluded: dict[str, int] = {}
    for fixes, arm in ((gps1, settings.lever_arm_gps1), (gps2, settings.lever_arm_gps2)):
        if fixes is not None:
            excluded.update(fixes.exclusion_counts())
        if fixes is None or len(fixes) == 0:
            times.append(np.empty(0))
            points.append(np.empty((0, 3)))
            continue
        att, ok = attitude_at(attitude, fixes.stamp_ns, origin, max_attitude_gap)
        ok &= (
            (fixes.status >= 0)
            & np.isfinite(fixes.latitude)
            & np.isfinite(fixes.longitude)
            & np.isfinite(fixes.altitude)
        )
        antenna = Geodetic(
            np.radians(fixes.latitude[ok]), np.radians(fixes.longitude[ok]), fixes.altitude[ok]
        )
        att_ok = Attitude(att.roll[ok], att.pitch[ok], att.heading[ok])
        # A chunk of fixes at a time (each fix's T its own: the same values).
        parts = [
            np.asarray(
                station_position(
                    Geodetic(*(np.asarray(v)[a:b] for v in antenna)),
                    Attitude(att_ok.roll[a:b], att_ok.pitch[a:b], att_ok.heading[a:b]),
                    arm,
                ),
                dtype=np.float64,
            ).reshape(-1, 3)
            for a, b in chunk_bounds(int(np.count_nonzero(ok)))
            if b > a
        ]
        ecef = np.concatenate(parts) if parts else np.empty((0, 3))
        times.append(seconds(fixes.stamp_ns[ok], origin))
        points.append(np.asarray(ecef, dtype=np.float64).reshape(-1, 3))
    return StationTrack(origin, (times[0], times[1]), (points[0], points[1]), excluded)


@dataclass(frozen=True)
class ObservationSet:
    """The usable target observations of some measurements, and why the rest were not used.

    Attributes:
        observations: A, E, measured attitude and residuals (None when nothing is usable).
        index: Position of each observation in the input measurements.
        stamp_ns: Epoch of each observation.
        target_id: Target of each observation.
        excluded: Reason → number of measurements not used.
        topic: The measurements' topic.
        samples_excluded: "topic: reason" → attitude and GPS samples the rule left out.
        station: T at each observation (lat, lon rad; h m), None when nothing is usable.
    """

    observations: Observations | None
    index: NDArray[np.int64]
    stamp_ns: NDArray[np.int64]
    target_id: NDArray[np.str_]
    excluded: dict[str, int] = field(default_factory=dict)
    topic: str = "theodolite/angles"
    samples_excluded: dict[str, int] = field(default_factory=dict)
    station: Geodetic | None = None

    def __len__(self) -> int:
        return int(self.index.size)

    def exclusions(self) -> dict[str, int]:
        """Samples not used, "topic: reason" → count: the measurements', the attitude's, GPS'."""
        counts = {f"{self.topic}: {k}": v for k, v in self.excluded.items()}
        counts.update(self.samples_excluded)
        return counts

    @property
    def unknown_targets(self) -> dict[str, int]:
        """Unknown target id → count."""
        prefix = "unknown target id "
        return {
            k[len(prefix) :].strip("'"): v for k, v in self.excluded.items() if k.startswith(prefix)
        }


def merged_exclusions(batches: Sequence[ObservationSet]) -> dict[str, int]:
    """Samples not used over several batches, "topic: reason" → count.

    Measurements are summed (each batch has its own). Attitude and GPS samples
    are taken at the largest count of a batch: the records of batches may
    overlap (the calibration node's grows over the attempt), and a sample
    must not count twice.
    """
    merged: dict[str, int] = {}
    for batch in batches:
        for key, count in batch.exclusions().items():
            if key in batch.samples_excluded:
                merged[key] = max(merged.get(key, 0), count)
            else:
                merged[key] = merged.get(key, 0) + count
    return merged


def observe_targets(
    theodolite: TheodoliteSeries,
    attitude: AttitudeSeries,
    station: StationTrack | Geodetic,
    settings: Settings,
    *,
    max_attitude_gap: float = DEFAULT_MAX_ATTITUDE_GAP,
    time_offset: float | None = None,
) -> ObservationSet:
    """Residuals of the cooperative-target measurements among `theodolite`.

    :func:`observation_chunks` made whole: the same observations.

    The attitude of each measurement is the one stamped ``stamp + time_offset``
    (METHOD.md §9: the attitude stamped τ late is the one valid at the
    measurement), with its rates and accelerations there (for the time-offset
    estimate).

    Args:
        theodolite: Measurements (any targets; "" = not a cooperative target).
        attitude: Measured attitude.
        station: T from the GPS antennas, or a fixed position (rad, rad, m).
        settings: Targets, refraction coefficient.
        max_attitude_gap: Longest attitude gap interpolated across, s.
        time_offset: τ, attitude stamp minus measurement epoch, s; None = the
            settings' known ``time_offset_s``.
    """
    made = observation_chunks(
        theodolite,
        attitude,
        station,
        settings,
        max_attitude_gap=max_attitude_gap,
        time_offset=time_offset,
    )
    return made.joined(made.chunks)


@dataclass(frozen=True)
class ObservationChunks:
    """The observations of some measurements, to be made a chunk at a time.

    Attributes:
        head: Everything of the :class:`ObservationSet` but its observations and
            station positions (which are None here).
        chunks: Each chunk's observations and T at them (lat, lon rad; h m), in order;
            iterated once. None when nothing is usable.
    """

    head: ObservationSet
    chunks: Iterator[tuple[Observations, Geodetic]] | None

    def joined(self, parts: Iterable[tuple[Observations, Geodetic]] | None) -> ObservationSet:
        """The set of the chunks' observations (``chunks``, or the same read back from a
        store: :meth:`Observations.joined` of them), each part let go once copied."""
        if parts is None:
            return self.head
        positions: list[Geodetic] = []

        def observations() -> Iterator[Observations]:
            for obs, at in parts:
                positions.append(at)
                yield obs

        obs = Observations.joined(len(self.head), observations())
        return replace(self.head, observations=obs, station=_joined_positions(positions))


def observation_chunks(
    theodolite: TheodoliteSeries,
    attitude: AttitudeSeries,
    station: StationTrack | Geodetic,
    settings: Settings,
    *,
    max_attitude_gap: float = DEFAULT_MAX_ATTITUDE_GAP,
    time_offset: float | None = None,
) -> ObservationChunks:
    """:func:`observe_targets`' verdicts at once, its observations a chunk of
    ``CHUNK_SAMPLES`` at a time (so that a caller may keep them out of memory, and let
    the measurements and the attitude go before it holds them all: issue 25). The
    chunks need `theodolite`, `attitude` and `station` until they are all made.

    Args: as :func:`observe_targets`.
    """
    ids = theodolite.target_id
    known, excluded = _target_exclusions(ids, settings)
    # The sample rule, then the attitude at each epoch: the first reason found counts.
    tau = settings.time_offset_s if time_offset is None else time_offset
    attitude_epochs = theodolite.stamp_ns + round(tau * 1e9)
    origin = int(attitude.stamp_ns[0]) if len(attitude) else 0
    # Where the attitude and T exist, for every measurement; their values a chunk of the
    # observations at a time, below (each its own: the same bits, issue 25).
    att_ok = attitude_at(attitude, attitude_epochs, origin, max_attitude_gap)[1]
    verdicts = _first_reasons(theodolite, attitude, attitude_epochs, att_ok)
    for k, reason in enumerate(verdicts.reasons, 1):
        excluded[reason] = int(np.count_nonzero(known & (verdicts.code == k)))
    use = known & verdicts.usable
    if isinstance(station, StationTrack):
        t_ok = station.at(theodolite.stamp_ns)[1]
        excluded["no station position at the epoch (no GPS fix near it)"] = int(
            np.count_nonzero(use & ~t_ok)
        )
        use &= t_ok
    index = np.flatnonzero(use).astype(np.int64)
    reasons = {k: v for k, v in excluded.items() if v}
    samples = attitude.exclusion_counts()
    if isinstance(station, StationTrack):
        samples.update(station.excluded)
    topic = theodolite.source_topic

    head = ObservationSet(
        None, index, theodolite.stamp_ns[index], ids[index], reasons, topic, samples, None
    )
    if index.size == 0:
        return ObservationChunks(head, None)

    derivatives = _RecordDerivatives(attitude, origin) if len(attitude) >= 3 else None
    # T, the true directions and the residuals a chunk of observations at a time (their
    # temporaries are some ten times the observations': issue 25), each chunk copied into
    # the whole as it is made (or kept elsewhere).

    def chunk(a: int, b: int) -> tuple[Observations, Geodetic]:
        chosen = index[a:b]
        motion = derivatives.at(attitude_epochs[chosen]) if derivatives else None
        att = attitude_at(attitude, attitude_epochs[chosen], origin, max_attitude_gap)[0]
        t_geo = (
            ecef_to_geodetic(station.at(theodolite.stamp_ns[chosen])[0])
            if isinstance(station, StationTrack)
            else station
        )
        truth = target_direction(
            t_geo, _targets_of(ids[chosen], settings), refraction_k=settings.refraction_coefficient
        )
        try:
            obs = Observations.from_targets(
                theodolite.azimuth[chosen],
                theodolite.elevation[chosen],
                att.roll,
                att.pitch,
                att.heading,
                ca_true=truth.azimuth,
                ce_true=truth.elevation,
                t=theodolite.stamp_ns[chosen] * NS,
                rates=motion.rate if motion else None,
                accelerations=motion.acceleration if motion else None,
            )
        except InputError as err:
            msg = f"theodolite measurements: {err}"
            raise InputError(msg) from err
        return obs, _per_observation(t_geo, chosen.size)

    return ObservationChunks(head, (chunk(a, b) for a, b in chunk_bounds(index.size)))


#: Attitude taken about a chunk of epochs for their rates, s beyond each end (with
#: ``DERIVATIVE_EXTRA_SAMPLES`` more): beyond the rates' window (0.5 s) and the grid step
#: they are interpolated across, so that they are the whole record's.
DERIVATIVE_MARGIN_S = 1.0
#: Samples beyond that margin: the grid's interpolation and the filter's window reach
#: across gaps.
DERIVATIVE_EXTRA_SAMPLES = 64


class _RecordDerivatives:
    """The attitude's rates and accelerations at some epochs as :func:`attitude_derivatives`
    gives them on the whole record, from the slice of the record about the epochs on the
    whole record's grid, with the heading unwrapped over the whole record: only a chunk's
    filter temporaries are held (and the slice's float seconds, each the whole's)."""

    def __init__(self, attitude: AttitudeSeries, origin: int) -> None:
        self.attitude = attitude
        self.origin = origin
        self.grid = _record_grid(attitude.stamp_ns, origin)
        record = attitude.record
        # The record's unwrap when it carries it (regress' whole record: the same values).
        self.heading = np.unwrap(attitude.heading) if record is None else record.heading_unwrapped

    def at(self, epochs_ns: NDArray[np.int64]) -> AttitudeDerivatives:
        """At epochs (stamps, ns; a chunk of them)."""
        stamps, attitude = self.attitude.stamp_ns, self.attitude
        lo, hi = 0, stamps.size
        if epochs_ns.size:
            margin = round(DERIVATIVE_MARGIN_S * 1e9)
            lo = int(np.searchsorted(stamps, int(epochs_ns.min()) - margin))
            hi = int(np.searchsorted(stamps, int(epochs_ns.max()) + margin, "right"))
            lo = max(0, lo - DERIVATIVE_EXTRA_SAMPLES)
            hi = min(stamps.size, hi + DERIVATIVE_EXTRA_SAMPLES)
            if hi - lo < 3:
                lo, hi = 0, stamps.size
        return attitude_derivatives(
            seconds(epochs_ns, self.origin),
            seconds(stamps[lo:hi], self.origin),
            attitude.roll[lo:hi],
            attitude.pitch[lo:hi],
            attitude.heading[lo:hi],
            grid=self.grid,
            heading_unwrapped=self.heading[lo:hi],
        )


def _record_grid(stamp_ns: NDArray[np.int64], origin: int) -> DerivativeGrid:
    """``DerivativeGrid.of(seconds(stamp_ns, origin))``, the steps made a chunk of samples
    at a time (each its own value): the record's float seconds are never held whole."""
    steps = np.empty(stamp_ns.size - 1)
    for a, b in chunk_bounds(steps.size):
        steps[a:b] = np.diff(seconds(stamp_ns[a : b + 1], origin))
    first, last = seconds(stamp_ns[[0, -1]], origin)
    return DerivativeGrid.of_steps(float(first), float(last), steps)


def _target_exclusions(
    ids: NDArray[np.str_], settings: Settings
) -> tuple[NDArray[np.bool_], Counter[str]]:
    """Which measurements are of a configured target, and the count of those that are not."""
    excluded: Counter[str] = Counter()
    known = np.isin(ids, np.array(settings.target_ids, dtype=np.str_))
    cooperative = ids != ""
    excluded["not a cooperative target (target_id '')"] = int(np.count_nonzero(~cooperative))
    for name, count in Counter(ids[cooperative & ~known].tolist()).items():
        excluded[f"unknown target id {name!r}"] = count
    return known, excluded


def _first_reasons(
    theodolite: TheodoliteSeries,
    attitude: AttitudeSeries,
    epochs: NDArray[np.int64],
    has_attitude: NDArray[np.bool_],
) -> Verdicts:
    """Why each measurement is not used: the sample rule, an excluded attitude sample at its
    epoch, no attitude there (the first that applies)."""
    tally = Tally(len(theodolite))
    tally.add_verdicts(theodolite.verdicts())
    tally.add_verdicts(
        attitude.excluded_near(epochs),
        lambda reason: excluded_attitude_reason(attitude, reason),
    )
    tally.add("no attitude at the epoch (gap or outside the record)", ~has_attitude)
    return tally.verdicts()


def _targets_of(ids: NDArray[np.str_], settings: Settings) -> Geodetic:
    """The configured position of each measurement's target (rad, rad, m)."""
    lookup = {t.target_id: t for t in settings.targets}
    chosen = [lookup[i] for i in ids.tolist()]
    return Geodetic(
        np.radians([t.latitude for t in chosen]),
        np.radians([t.longitude for t in chosen]),
        np.array([t.height for t in chosen]),
    )


def _joined_positions(parts: Sequence[Geodetic]) -> Geodetic:
    """Consecutive chunks' positions (one per observation) as one."""
    if len(parts) == 1:
        return parts[0]
    return Geodetic(
        np.concatenate([np.asarray(p.lat) for p in parts]),
        np.concatenate([np.asarray(p.lon) for p in parts]),
        np.concatenate([np.asarray(p.h) for p in parts]),
    )


def _per_observation(position: Geodetic, n: int) -> Geodetic:
    """A station position (one, or one per observation) as n positions."""
    return Geodetic(
        np.broadcast_to(np.asarray(position.lat, dtype=np.float64), (n,)),
        np.broadcast_to(np.asarray(position.lon, dtype=np.float64), (n,)),
        np.broadcast_to(np.asarray(position.h, dtype=np.float64), (n,)),
    )
