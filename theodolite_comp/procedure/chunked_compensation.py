"""`compensate` over a record taken a chunk at a time: the whole record's outputs in bounded memory.

The record comes as a bag gives it (:mod:`theodolite_comp.io.bag_chunks`): some
measurements, attitude samples and GPS fixes at a time, in bag order. The attitude
goes into an :class:`~theodolite_comp.procedure.attitude_window.AttitudeWindow`, the
fixes into a :class:`TrackWindow` (the station track, Eq. 10-11, of the fixes whose
attitude has come); the measurements wait until the attitude (and fixes) have come
MARGIN_S past their epochs, then are taken in bag order, CHUNK_MEASUREMENTS at a
time, by the one compensation path
(:func:`~theodolite_comp.procedure.stream_compensation.compensate_measurements`)
with a slice of the record about them: each output the same bytes as the whole
record gives it. What was taken is let go LOOKBACK_S behind.

The in-mission estimate needs the measurements twice (:class:`ChunkedCompensation`
with ``feeding``): a first pass feeds the stream their terms (M2) in the pieces the
whole record's path feeds, the second applies the estimates in force (the smoothed
one sees the whole mission). The rates' grid needs the attitude's median step and
end before either: a pass over the attitude alone (:func:`attitude_summary`).

A record that a window cannot reproduce raises
:class:`~theodolite_comp.procedure.attitude_window.NotStreamableError` (samples out of
stamp order, measurements waiting beyond MAX_WAITING for attitude that does not
come, an epoch before what was let go): the caller then takes the record whole.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

import numpy as np

from theodolite_comp.config import Settings
from theodolite_comp.method.attitude import DerivativeGrid
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.procedure import sample_validation as rule
from theodolite_comp.procedure.attitude_window import (
    AttitudePart,
    AttitudeWindow,
    NotStreamableError,
)
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
)
from theodolite_comp.procedure.in_mission import SMOOTHED, MissionSamples
from theodolite_comp.procedure.observations import (
    DEFAULT_MAX_GPS_GAP,
    StationTrack,
    seconds,
    station_track,
)
from theodolite_comp.procedure.series import FixSeries, IntArray, TheodoliteSeries
from theodolite_comp.procedure.stamp_range import StampRange
from theodolite_comp.procedure.stream_compensation import (
    IN_MISSION_CHUNK,
    CompensatedBatch,
    compensate_measurements,
    in_mission_samples,
    measurement_epochs,
)

#: Measurements compensated at once.
CHUNK_MEASUREMENTS = 65536
#: Attitude needed past (and before) an epoch before it is taken, s: beyond the rates'
#: window (0.5 s) and the grid step they are interpolated across.
MARGIN_S = 1.0
#: Fixes needed past an epoch before it is taken, s: beyond the longest GPS gap
#: interpolated across, so that a later fix could not bracket it.
FIX_MARGIN_S = DEFAULT_MAX_GPS_GAP + 0.5
#: How far the fixes may lag the attitude, s: an antenna silent that long (a dropout) is
#: taken to have no fix before then, and a fix stamped so late is not streamable.
FIX_LAG_S = 30.0
#: The record kept behind the last epoch taken, s (measurements stamped a little out of
#: order find it).
LOOKBACK_S = 10.0
#: Attitude read past the last measurement taken before the record behind it is let go
#: anyway, s (the measurements stopped; any that come later may lag this much).
SILENCE_S = 60.0
#: Measurements waiting at most (for attitude or fixes that have not come).
MAX_WAITING = 8 * CHUNK_MEASUREMENTS

_NS = 1_000_000_000


@dataclass(frozen=True)
class Taken:
    """Measurements compensated, in bag order."""

    measurements: TheodoliteSeries
    batch: CompensatedBatch


class TrackWindow:
    """The station track of GPS fixes taken in parts: as `station_track` of the whole.

    Each antenna's fixes (sorted within a part; the parts must follow each other
    in stamp order) wait for the attitude at their stamps, then give T there.
    """

    def __init__(self, settings: Settings, antennas: tuple[bool, bool]) -> None:
        self.settings = settings
        self.antennas = antennas
        self.fixes = 0
        self.closed = False
        self._waiting: list[list[FixSeries]] = [[], []]
        self._seen: list[int | None] = [None, None]
        self._done: list[int | None] = [None, None]
        self._promised = [-(2**62), -(2**62)]  # no usable fix will come stamped before these
        self._t = [np.empty(0), np.empty(0)]
        self._ecef = [np.empty((0, 3)), np.empty((0, 3))]
        self._origin = 0

    def add(self, fixes: tuple[FixSeries | None, FixSeries | None]) -> None:
        """The next usable fixes of each antenna.

        Raises:
            NotStreamableError: A fix stamped before one of an earlier part.
        """
        for j, f in enumerate(fixes):
            if f is None or not len(f):
                continue
            seen = self._seen[j]
            if seen is not None and int(f.stamp_ns[0]) < seen:
                msg = f"{f.source_topic}: fixes out of stamp order"
                raise NotStreamableError(msg)
            if int(f.stamp_ns[0]) <= self._promised[j]:
                msg = (
                    f"{f.source_topic}: a fix stamped more than {FIX_LAG_S:g} s behind the attitude"
                )
                raise NotStreamableError(msg)
            self._seen[j] = int(f.stamp_ns[-1])
            self._waiting[j].append(f)
            self.fixes += len(f)

    def close(self) -> None:
        self.closed = True

    def advance(self, attitude: AttitudeWindow) -> None:
        """T at the fixes whose attitude has come."""
        newest = attitude.newest_ns()
        if newest is None:
            return
        assert attitude.origin_ns is not None
        self._origin = attitude.origin_ns
        until = newest if attitude.closed else newest - round(MARGIN_S * _NS)
        for j in (0, 1):
            if not self._waiting[j]:
                continue
            fixes = _joined(self._waiting[j])
            n = int(np.searchsorted(fixes.stamp_ns, until, side="right"))
            self._waiting[j] = [_sample_rows(fixes, n, len(fixes))] if n < len(fixes) else []
            if not n:
                continue
            ready = _sample_rows(fixes, 0, n)
            first, last = int(ready.stamp_ns[0]), int(ready.stamp_ns[-1])
            around = attitude.slice(first, last)
            if j == 0:
                part = station_track(ready, None, around, self.settings)
            else:
                part = station_track(None, ready, around, self.settings)
            self._t[j] = np.concatenate([self._t[j], part.t[j]])
            self._ecef[j] = np.concatenate([self._ecef[j], part.ecef[j]])
            self._done[j] = last

    def frontier_ns(self, attitude_newest_ns: int) -> int:
        """Epochs up to this one have every fix that decides their T: an antenna's fixes
        known, or none to come for FIX_LAG_S behind the attitude (promised: one that
        comes is not streamable)."""
        if self.closed and not any(self._waiting):
            return 2**62
        lagging = attitude_newest_ns - round(FIX_LAG_S * _NS)
        frontier = 2**62
        for j in (0, 1):
            if not self.antennas[j]:
                continue
            done = self._done[j]
            known = done if done is not None else -(2**62)
            if lagging > known:
                self._promised[j] = max(self._promised[j], lagging)
            frontier = min(frontier, max(known, lagging) - round(FIX_MARGIN_S * _NS))
        return frontier

    def slice(self, first_ns: int, last_ns: int) -> StationTrack:
        """T about epochs from `first_ns` to `last_ns` (two fixes more on each side)."""
        t, ecef = [], []
        for j in (0, 1):
            i0, i1 = self._rows(j, first_ns, last_ns)
            t.append(self._t[j][i0:i1])
            ecef.append(self._ecef[j][i0:i1])
        return StationTrack(self._origin, (t[0], t[1]), (ecef[0], ecef[1]))

    def let_go(self, before_ns: int) -> None:
        for j in (0, 1):
            i0, _ = self._rows(j, before_ns, before_ns)
            self._t[j] = self._t[j][i0:].copy()
            self._ecef[j] = self._ecef[j][i0:].copy()

    def _rows(self, j: int, first_ns: int, last_ns: int) -> tuple[int, int]:
        """Antenna j's fixes stamped from `first_ns` to `last_ns`, two more on each side."""
        t = self._t[j]
        first, last = seconds(np.array([first_ns, last_ns]), self._origin)
        i0 = int(np.searchsorted(t, first, side="left")) - 2
        i1 = int(np.searchsorted(t, last, side="right")) + 2
        return max(i0, 0), min(i1, t.size)


#: The per-sample arrays of the series the chunks carry (the rest is the whole series').
_SAMPLE_FIELDS: dict[type, tuple[str, ...]] = {
    FixSeries: ("stamp_ns", "latitude", "longitude", "altitude", "covariance", "status"),
    TheodoliteSeries: ("stamp_ns", "target_id", "azimuth", "elevation", "frame_id"),
}
Samples = TypeVar("Samples", FixSeries, TheodoliteSeries)


def _sample_rows(series: Samples, start: int, stop: int) -> Samples:
    """Samples `start` to `stop` of a series."""
    names = _SAMPLE_FIELDS[type(series)]
    return replace(series, **{n: getattr(series, n)[start:stop] for n in names})


def _joined(parts: list[Samples]) -> Samples:
    """The parts of a series, one after the other, as one."""
    if len(parts) == 1:
        return parts[0]
    names = _SAMPLE_FIELDS[type(parts[0])]
    joined: dict[str, Any] = {n: np.concatenate([getattr(p, n) for p in parts]) for n in names}
    return replace(parts[0], **joined)


def _measurement_rows(m: TheodoliteSeries, start: int, stop: int) -> TheodoliteSeries:
    return replace(
        m,
        stamp_ns=m.stamp_ns[start:stop],
        target_id=m.target_id[start:stop],
        azimuth=m.azimuth[start:stop],
        elevation=m.elevation[start:stop],
        frame_id=m.frame_id[start:stop],
    )


@dataclass
class MeasurementTotals:
    """What the outputs were, over the record (`compensate`'s summary)."""

    measurements: int = 0
    status: Counter[str] = field(default_factory=Counter)
    invalid_reasons: Counter[str] = field(default_factory=Counter)
    first_stamp_ns: int | None = None
    last_stamp_ns: int | None = None

    def add(self, taken: Taken) -> None:
        stamps = taken.measurements.stamp_ns
        self.measurements += stamps.size
        self.status.update(taken.batch.status_counts)
        self.invalid_reasons.update(taken.batch.counts)
        if stamps.size:
            low, high = int(stamps.min()), int(stamps.max())
            self.first_stamp_ns = (
                low if self.first_stamp_ns is None else min(low, self.first_stamp_ns)
            )
            self.last_stamp_ns = (
                high if self.last_stamp_ns is None else max(high, self.last_stamp_ns)
            )


class ChunkedCompensation:
    """One pass over a record taken in chunks (module docstring).

    Args:
        calibration: The calibration in force (None: UNCOMPENSATED pass-through).
        options: How to compensate.
        in_mission: The in-mission estimate: fed (``feeding``), or applied (fed by a
            first pass before; its station is the track's when there were fixes).
        settings: The lever arms (the station track).
        attitude_topic: Named in the attitude's counts.
        grid: The attitude record's derivative grid (:func:`attitude_summary`),
            when the rates are needed.
        kept: The attitude's stamp range (from a first pass over the record).
        antennas: Which GPS topics the record has (their fixes decide T).
        feeding: The first pass of the in-mission estimate: its terms are fed, nothing
            is compensated.
    """

    def __init__(
        self,
        calibration: Calibration | None,
        options: CompensationOptions,
        in_mission: InMissionEstimation | None,
        settings: Settings,
        attitude_topic: str,
        grid: DerivativeGrid | None = None,
        *,
        kept: StampRange | None = None,
        antennas: tuple[bool, bool] = (False, False),
        feeding: bool = False,
    ) -> None:
        self.calibration = calibration
        self.options = options
        self.in_mission = in_mission if calibration is not None else None
        self.feeding = feeding and self.in_mission is not None
        self.attitude = AttitudeWindow(attitude_topic, grid, kept=kept)
        # Only feeding takes the station's position (applying the estimate does not).
        self.track = TrackWindow(settings, antennas) if self.feeding and any(antennas) else None
        self.totals = MeasurementTotals()
        self.theodolite_units: rule.WrongUnitTally | None = None
        self.windows: set[int] = set()
        self._waiting: list[TheodoliteSeries] = []
        self._feed: list[MissionSamples] = []
        self._fed_rows = 0
        self._last_fed_ns: int | None = None
        self._last_taken_ns: int | None = None

    def add(
        self,
        theodolite: TheodoliteSeries | None,
        attitude: AttitudePart | None,
        fixes: tuple[FixSeries | None, FixSeries | None] = (None, None),
    ) -> list[Taken]:
        """The next records; the measurements that can be taken now, compensated."""
        if attitude is not None:
            self.attitude.add(attitude)
        if self.track is not None:
            self.track.add(fixes)
            self.track.advance(self.attitude)
        if theodolite is not None and len(theodolite):
            if self.theodolite_units is None:
                self.theodolite_units = rule.WrongUnitTally(
                    theodolite.source_topic, rule.THEODOLITE
                )
            self.theodolite_units.add(
                (theodolite.azimuth, theodolite.elevation), theodolite.verdicts()
            )
            self._waiting.append(theodolite)
        return self._take()

    def close(self) -> list[Taken]:
        """The end of the record: every measurement left, compensated (or fed)."""
        self.attitude.close()
        if self.track is not None:
            self.track.close()
            self.track.advance(self.attitude)
        taken = self._take()
        assert not self._waiting
        if self.feeding:
            assert self.in_mission is not None
            self._feed_stream(final=True)
            if self.in_mission.mode == SMOOTHED:
                self.in_mission.stream.finish()
        return taken

    def wrong_units(self) -> list[str]:
        """Messages for values out of range in most samples (theodolite, then attitude)."""
        found = self.theodolite_units.messages() if self.theodolite_units is not None else []
        return [*found, *self.attitude.units.messages()]

    # --- taking measurements -------------------------------------------------------
    def _frontier_ns(self) -> int | None:
        newest = self.attitude.newest_ns()
        if newest is None:
            return None
        frontier = newest if self.attitude.closed else newest - round(MARGIN_S * _NS)
        if self.track is not None:
            frontier = min(frontier, self.track.frontier_ns(newest))
        return frontier

    def _take(self) -> list[Taken]:
        if not self._waiting:
            self._let_go(None)
            return []
        waiting = _joined(self._waiting)
        epochs = measurement_epochs(waiting, self.calibration)
        frontier = self._frontier_ns()
        late = np.flatnonzero(epochs > frontier) if frontier is not None else np.zeros(1, np.intp)
        n = int(late[0]) if late.size else len(waiting)
        self._waiting = [_measurement_rows(waiting, n, len(waiting))] if n < len(waiting) else []
        if len(waiting) - n > MAX_WAITING:
            msg = f"{len(waiting) - n} measurements waiting for attitude or fixes"
            raise NotStreamableError(msg)
        taken = []
        for start in range(0, n, CHUNK_MEASUREMENTS):
            stop = min(start + CHUNK_MEASUREMENTS, n)
            out = self._piece(_measurement_rows(waiting, start, stop), epochs[start:stop])
            if out is not None:
                taken.append(out)
        if n:
            self._last_taken_ns = int(epochs[n - 1])
        self._let_go(int(epochs[n:].min()) if n < len(waiting) else None)
        return taken

    def _let_go(self, earliest_waiting_ns: int | None) -> None:
        """Keep what the measurements waiting, and those still to come, may need:
        LOOKBACK_S behind the earliest waiting, and behind the last taken or, when none
        has come for SILENCE_S of attitude, behind that (a measurement before what is
        kept makes the window raise: not streamable)."""
        newest = self.attitude.newest_ns()
        if newest is None:
            return
        horizon = newest - round(SILENCE_S * _NS)
        if self._last_taken_ns is not None:
            horizon = max(horizon, self._last_taken_ns)
        if earliest_waiting_ns is not None:
            horizon = min(horizon, earliest_waiting_ns)
        behind = horizon - round(LOOKBACK_S * _NS)
        self.attitude.let_go(behind)
        if self.track is not None:
            self.track.let_go(behind)

    def _piece(self, m: TheodoliteSeries, epochs: IntArray) -> Taken | None:
        margin = round(MARGIN_S * _NS)
        first, last = int(epochs.min()) - margin, int(epochs.max()) + margin
        attitude = self.attitude.slice(first, last)
        estimation = self.in_mission
        if estimation is not None:
            station = None
            if self.track is not None:
                station = self.track.slice(first, last)
            estimation = replace(estimation, station=station, fed=not self.feeding)
        if self.feeding:
            assert estimation is not None and self.calibration is not None
            window_ns = round(estimation.stream.options.window_s * _NS)
            self.windows.update(np.unique(epochs // window_ns).tolist())
            samples = in_mission_samples(m, attitude, self.calibration, self.options, estimation)
            self._queue(samples)
            return None
        batch = compensate_measurements(m, attitude, self.calibration, self.options, estimation)
        taken = Taken(m, batch)
        self.totals.add(taken)
        return taken

    # --- feeding the in-mission estimate -------------------------------------------
    def _queue(self, samples: MissionSamples) -> None:
        """Queue terms to feed, in the whole record's feeding pieces (IN_MISSION_CHUNK of
        the usable measurements in epoch order: here bag order, or not streamable)."""
        stamps = samples.stamp_ns
        if len(samples):
            behind = self._last_fed_ns is not None and int(stamps[0]) < self._last_fed_ns
            if behind or np.any(np.diff(stamps) < 0):
                msg = "measurements out of epoch order (the in-mission estimate sorts them)"
                raise NotStreamableError(msg)
            self._last_fed_ns = int(stamps[-1])
            self._feed.append(samples)
            self._fed_rows += len(samples)
        self._feed_stream(final=False)

    def _feed_stream(self, *, final: bool) -> None:
        assert self.in_mission is not None
        while self._fed_rows >= IN_MISSION_CHUNK or (final and self._fed_rows):
            queued = (
                MissionSamples.concatenate(self._feed) if len(self._feed) > 1 else self._feed[0]
            )
            k = min(IN_MISSION_CHUNK, len(queued))
            self.in_mission.stream.feed(queued.take(np.arange(k)))
            rest = queued.take(np.arange(k, len(queued)))
            self._feed = [rest] if len(rest) else []
            self._fed_rows = len(rest)


def attitude_summary(window: AttitudeWindow, parts: Iterable[AttitudePart]) -> AttitudeWindow:
    """A window that took the whole attitude record (counting its steps) and closed."""
    for part in parts:
        window.add(part)
    window.close()
    return window
