"""The recent attitude of a stream of ship states, as the compensation node keeps it.

Samples come one at a time, in arrival order: integer ns stamps (float64 holds
epoch nanoseconds only to ~0.2 µs), roll, pitch, heading (rad) and the
station's geodetic position (NaN without an antenna: the in-mission estimate
needs it). Each is judged as offline (``series.sorted_attitude_series``): a
sample failing the rule, or sharing its stamp with a sample of other values, is
excluded and kept aside with its reason (the epochs interpolated from it
are INVALID); an exact repeat is dropped; a sample stamped before its
predecessor is dropped (the buffer stays increasing; earlier answers stand).
Every exclusion is counted by "topic: reason".

The history is kept as parallel lists sorted by stamp: a batch of measurements
slices out only the samples around its epochs (:meth:`AttitudeBuffer.around`),
so kHz input stays cheap.
"""

from __future__ import annotations

import bisect
import math
from collections import Counter, deque
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.method.attitude import DEFAULT_DERIVATIVE_WINDOW_S
from theodolite_comp.method.geodesy import Geodetic, geodetic_to_ecef
from theodolite_comp.procedure import sample_validation as sample_rule
from theodolite_comp.procedure.attitude_extrapolation import ERROR_WINDOW_S
from theodolite_comp.procedure.observations import StationTrack
from theodolite_comp.procedure.sample_validation import verdicts_of_reasons
from theodolite_comp.procedure.series import (
    CONFLICTING_STAMP,
    REPEATED_SAMPLE,
    AttitudeSeries,
    ExcludedSamples,
)

Angles = tuple[float, float, float]

#: A ship state without an attitude epoch (the fusion node's stale or no-attitude-yet state).
STALE_STATE = "no attitude epoch (a stale state, not a sample)"
#: The count of samples dropped to keep the buffer increasing.
LATE_SAMPLE = "stamped before its predecessor (dropped)"
#: Old samples are trimmed once this many are out of the history (not per sample).
TRIM_CHUNK = 256
#: The excluded samples kept at most (those older than the history go anyway).
MAX_EXCLUDED_KEPT = 1000

_NOWHERE: Angles = (math.nan, math.nan, math.nan)


def placed_position(
    antennas_in_use: int, latitude: float, longitude: float, height: float
) -> Angles:
    """A ship state's station position (deg, deg, m), NaN when no antenna placed it."""
    position = (latitude, longitude, height)
    placed = antennas_in_use > 0 and all(math.isfinite(v) for v in position)
    return position if placed else _NOWHERE


class AttitudeBuffer:
    """Attitude samples of one topic, judged as they come (see the module docstring).

    Attributes:
        stamps: Usable samples' stamps, ns, increasing.
        angles: Their (roll, pitch, heading), rad.
        positions: Their station positions (latitude deg, longitude deg, height m).
        excluded: "topic: reason" → samples not used.
        samples: Samples taken into the buffer since start-up.
        gaps: Gaps longer than the allowed one before a sample taken.
    """

    def __init__(self, topic: str = "ship_state") -> None:
        self.topic = topic
        self.stamps: list[int] = []
        self.angles: list[Angles] = []
        self.positions: list[Angles] = []
        self.excluded = Counter[str]()
        self.samples = 0
        self.gaps = 0
        # Excluded samples (stamp, reason): the epochs around them are INVALID.
        self._bad: deque[tuple[int, str]] = deque()

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def latest(self) -> int:
        """Stamp of the newest usable sample (ns; -1 when none)."""
        return self.stamps[-1] if self.stamps else -1

    @property
    def oldest(self) -> int:
        """Stamp of the oldest usable sample kept (ns; far in the past when none)."""
        return self.stamps[0] if self.stamps else -(2**62)

    def take(
        self,
        t: int,
        angles: Angles,
        position: Angles = _NOWHERE,
        *,
        valid: bool = True,
        max_gap_s: float = math.inf,
    ) -> float | None:
        """Judge one sample stamped ``t`` (ns) and keep it if usable.

        ``valid`` False with a zero stamp is the fusion node's stale state: not a
        sample (the gap it reports is in the attitude record itself).

        Returns:
            The gap before the sample (s) when it is longer than ``max_gap_s``, else None.
        """
        if t == 0 and not valid:
            self.excluded[f"{self.topic}: {STALE_STATE}"] += 1
            return None
        reason = sample_rule.fault(sample_rule.ATTITUDE, angles)
        if not reason and self.stamps and t == self.stamps[-1]:
            if angles == self.angles[-1]:
                self.excluded[f"{self.topic}: {REPEATED_SAMPLE}"] += 1
                return None
            # A conflict, as offline: both excluded (from now on: earlier answers stand).
            self.stamps.pop()
            self.angles.pop()
            self.positions.pop()
            self._exclude(t, CONFLICTING_STAMP)
            reason = CONFLICTING_STAMP
        elif not reason and self._bad and self._bad[-1] == (t, CONFLICTING_STAMP):
            reason = CONFLICTING_STAMP  # a third sample of a conflicting stamp
        if reason:
            self._exclude(t, reason)
            return None
        if self.stamps and t < self.stamps[-1]:
            self.excluded[f"{self.topic}: {LATE_SAMPLE}"] += 1
            return None
        gap = None
        if self.stamps and t - self.stamps[-1] > max_gap_s * 1e9:
            self.gaps += 1
            gap = (t - self.stamps[-1]) * 1e-9
        self.stamps.append(t)
        self.angles.append(angles)
        self.positions.append(position)
        self.samples += 1
        return gap

    def _exclude(self, t: int, reason: str) -> None:
        """Keep an excluded sample (bounded), counted by reason."""
        self.excluded[f"{self.topic}: {reason}"] += 1
        self._bad.append((t, reason))
        while len(self._bad) > MAX_EXCLUDED_KEPT or (self._bad and self._bad[0][0] < self.oldest):
            self._bad.popleft()

    def trim(self, history_s: float) -> None:
        """Forget the samples older than ``history_s`` before the latest (in chunks)."""
        if not self.stamps:
            return
        old = bisect.bisect_left(self.stamps, self.stamps[-1] - int(history_s * 1e9))
        if old > TRIM_CHUNK:
            del self.stamps[:old]
            del self.angles[:old]
            del self.positions[:old]

    def around(
        self, first_ns: int, last_ns: int, *, extrapolating: bool = False
    ) -> tuple[AttitudeSeries, slice]:
        """The buffered attitude for epochs in [first_ns, last_ns], as a series.

        With the margin the rates' local fit needs beyond each end (a whole window
        each side: the fit then has the length it has on a recording). When
        ``extrapolating``, also the recent samples whose motion sets the error
        estimate, and the excluded samples newer than the latest usable one.

        Returns:
            The series, and the rows of the buffer it holds (for `station_track`).
        """
        margin = round(DEFAULT_DERIVATIVE_WINDOW_S * 1e9)
        first_ns, last_ns = first_ns - margin, last_ns + margin
        if extrapolating and self.stamps:
            first_ns = min(first_ns, self.stamps[-1] - int(ERROR_WINDOW_S * 1e9))
        lo = max(bisect.bisect_left(self.stamps, first_ns) - 1, 0)
        hi = min(bisect.bisect_right(self.stamps, last_ns) + 1, len(self.stamps))
        stamps = np.array(self.stamps[lo:hi], dtype=np.int64)
        angles = np.array(self.angles[lo:hi], dtype=np.float64).reshape(-1, 3)
        series = AttitudeSeries(stamps, angles[:, 0], angles[:, 1], angles[:, 2], self.topic)
        rows = slice(lo, hi)
        if not self._bad or not stamps.size:
            return series, rows
        # Beyond the newest usable sample only when extrapolating past it (stream_compensation).
        end = last_ns if extrapolating and hi == len(self.stamps) else int(stamps[-1])
        bad = sorted((t, r) for t, r in self._bad if stamps[0] <= t <= end)
        if not bad:
            return series, rows
        excluded = ExcludedSamples(
            np.array([t for t, _ in bad], dtype=np.int64), verdicts_of_reasons([r for _, r in bad])
        )
        return replace(series, excluded=excluded), rows

    def station_track(self, rows: slice) -> StationTrack:
        """The station positions of some rows of the buffer, as a track."""
        stamps = np.array(self.stamps[rows], dtype=np.int64)
        return station_track(
            stamps, np.array(self.positions[rows], dtype=np.float64).reshape(-1, 3)
        )


def station_track(stamps: NDArray[np.int64], geodetic: NDArray[np.float64]) -> StationTrack:
    """Station positions (deg, deg, m) at ship-state stamps as a track the compensation
    reads (one antenna's; the rows with a NaN left out)."""
    ok = np.all(np.isfinite(geodetic), axis=1)
    ecef = np.full((stamps.size, 3), np.nan)
    if ok.any():
        g = geodetic[ok]
        ecef[ok] = geodetic_to_ecef(Geodetic(np.radians(g[:, 0]), np.radians(g[:, 1]), g[:, 2]))
    origin = int(stamps[0])
    t = ((stamps[ok] - origin) * 1e-9).astype(np.float64)
    empty = np.zeros(0)
    return StationTrack(origin, (t, empty), (ecef[ok], empty.reshape(0, 3)))
