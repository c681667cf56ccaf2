"""Cooperative targets placed where the segments of Eq. 8 get samples, and the mission aircraft.

Placement (METHOD.md §7a): :func:`theodolite_comp.method.target_sectors.plan_target_sectors`
gives, for the ship's static list and trim, the deck-azimuth sectors where
each partial vanishes. Near a level deck the elevation segments (ErrP_E,
ErrR_E) have leverage ≈ 1 at any elevation, the azimuth segments (ErrP_A,
ErrR_A) ≈ tan E, so:

* **surveyed markers** (M1-M4) on land at low elevation fill ErrP_E
  (|dER| ≤ ε: bow and stern lines) and ErrR_E (|dEP| ≤ ε: the beams);
* **GPS targets** (G1-G4) high up (a UAV or tethered balloon holding a
  surveyed GPS position) fill ErrP_A (|dAR| ≤ ε: the beams) and ErrR_A
  (|dAP| ≤ ε: bow and stern).

Each segment gets two targets on opposite sides, so its regressor takes both
signs (the stage-1 mean of ErrA then does not leak into the fits, see
:mod:`theodolite_comp.method.segmented_regression`). A target is put at the centre
of the sector with the largest leverage, at true azimuth ``CA`` of that deck
direction for the ship's initial heading and a chosen slant range.

The mission target is an aircraft circling the ship's nominal position at a
fixed radius and altitude (``target_id`` "" on the wire), optionally swaying about
its track (a balloon in the wind, an aircraft in turbulence: a motion of its own
in the wave band that an in-mission estimate must not take for the ship's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import TWO_PI
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.target_sectors import SEGMENTS, Sector, plan_target_sectors
from theodolite_comp.method.validation import FloatArray
from theodolite_comp.simulation.start_pose import StartPose

#: Target kinds.
TARGET_KINDS: tuple[str, ...] = ("marker", "gps")


@dataclass(frozen=True)
class SimTarget:
    """A cooperative target of the scenario (WGS-84, degrees as in the parameter file).

    Attributes:
        target_id: Id on the wire and in the parameter file.
        kind: "marker" (surveyed fixed marker) or "gps" (GPS target).
        latitude_deg: Latitude, deg.
        longitude_deg: Longitude, deg.
        height_m: Ellipsoidal height, m.
        segment: The Eq. 8 segment it was placed for ("" if placed by hand).
        deck_azimuth: Deck azimuth it was planned at, rad (NaN if placed by hand).
        deck_elevation: Deck elevation it was planned at, rad (NaN if placed by hand).
    """

    target_id: str
    kind: str
    latitude_deg: float
    longitude_deg: float
    height_m: float
    segment: str = ""
    deck_azimuth: float = math.nan
    deck_elevation: float = math.nan

    def __post_init__(self) -> None:
        """Check the id, kind and position."""
        if not isinstance(self.target_id, str) or not self.target_id:
            raise InputError(
                f"SimTarget.target_id: expected a non-empty string, got {self.target_id!r}"
            )
        if self.kind not in TARGET_KINDS:
            raise InputError(f"SimTarget.kind: expected 'marker' or 'gps', got {self.kind!r}")
        if not (-90.0 <= self.latitude_deg <= 90.0 and -180.0 <= self.longitude_deg <= 360.0):
            raise InputError(
                f"SimTarget {self.target_id}: latitude/longitude out of range "
                f"({self.latitude_deg!r}, {self.longitude_deg!r})"
            )
        if not math.isfinite(self.height_m):
            raise InputError(f"SimTarget {self.target_id}: height must be finite")


@dataclass(frozen=True)
class AircraftTrack:
    """The mission target: a circle about the ship's nominal position.

    Attributes:
        radius_m: Horizontal radius, m.
        altitude_m: Height above the origin's ellipsoidal height, m.
        speed_mps: Speed along the circle, m/s (the sign sets the direction).
        start_bearing_deg: Bearing from the ship at t = 0, deg.
        sway_m: Amplitude of its own sway (east, north, up), m: ``sway·sin(2π·t/T)``.
        sway_period_s: T of the sway, s.
    """

    radius_m: float = 15000.0
    altitude_m: float = 3000.0
    speed_mps: float = 150.0
    start_bearing_deg: float = 30.0
    sway_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sway_period_s: float = 12.0

    def __post_init__(self) -> None:
        """Check the geometry."""
        for name in ("radius_m", "altitude_m", "speed_mps", "start_bearing_deg", "sway_period_s"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value)):
                raise InputError(f"AircraftTrack.{name}: expected a finite number, got {value!r}")
        if self.radius_m < 100.0:
            raise InputError(f"AircraftTrack.radius_m: expected >= 100 m, got {self.radius_m!r}")
        if self.sway_period_s <= 0.0:
            raise InputError(
                f"AircraftTrack.sway_period_s: expected a period > 0 s, got {self.sway_period_s!r}"
            )
        sway = tuple(self.sway_m)
        if len(sway) != 3 or not all(
            isinstance(v, int | float) and math.isfinite(v) and abs(v) <= 1000.0 for v in sway
        ):
            raise InputError(
                f"AircraftTrack.sway_m: expected three amplitudes (east, north, up) within "
                f"±1000 m, got {self.sway_m!r}"
            )
        object.__setattr__(self, "sway_m", tuple(float(v) for v in sway))

    def enu(self, t: FloatArray, track_enu: FloatArray) -> FloatArray:
        """Aircraft position, ENU about the origin, m, shape (n, 3).

        Args:
            t: Epochs, s.
            track_enu: The ship's nominal position at ``t`` (ENU, m), shape (n, 3).
        """
        bearing = math.radians(self.start_bearing_deg) + (self.speed_mps / self.radius_m) * t
        offset = np.stack(
            [
                self.radius_m * np.sin(bearing),
                self.radius_m * np.cos(bearing),
                np.full_like(t, self.altitude_m),
            ],
            axis=-1,
        )
        if any(self.sway_m):
            phase = np.sin(2.0 * math.pi * np.asarray(t) / self.sway_period_s)
            offset = offset + np.multiply.outer(phase, np.array(self.sway_m))
        out: FloatArray = track_enu + offset
        return out


def _centre(sector: Sector) -> float:
    return (sector.azimuth_start + 0.5 * sector.width) % TWO_PI


def _two_sides(sectors: tuple[Sector, ...]) -> list[Sector]:
    """The sector of largest leverage and the best one at least 90° away from it."""
    usable = sorted((s for s in sectors if not s.full_circle), key=lambda s: -s.leverage)
    if not usable:
        return []
    first = usable[0]
    for other in usable[1:]:
        gap = abs((_centre(other) - _centre(first) + math.pi) % TWO_PI - math.pi)
        if gap >= 0.5 * math.pi:
            return [first, other]
    return [first]


@dataclass(frozen=True)
class PlannedLayout:
    """Where :func:`plan_targets` puts its targets: deck elevation and slant range of each kind.

    Attributes:
        marker_elevation: Deck elevation of the markers, rad.
        marker_range_m: Slant range of the markers, m (>= 10).
        gps_elevation: Deck elevation of the GPS targets, rad.
        gps_range_m: Slant range of the GPS targets, m (>= 10).
        eps: Selection threshold ε of Eq. 8.

    Raises:
        InputError: a bad range.
    """

    marker_elevation: float = math.radians(0.5)
    marker_range_m: float = 15000.0
    gps_elevation: float = math.radians(35.0)
    gps_range_m: float = 5000.0
    eps: float = 0.02

    def __post_init__(self) -> None:
        """Check the slant ranges."""
        for name in ("marker_range_m", "gps_range_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 10.0):
                raise InputError(f"{name}: expected a slant range >= 10 m, got {value!r}")


def plan_targets(
    *, start: StartPose, layout: PlannedLayout = PlannedLayout()
) -> tuple[SimTarget, ...]:
    """Markers and GPS targets placed so that every segment of Eq. 8 gets samples.

    Args:
        start: Station T, and the heading, list and trim the plan is made for.
        layout: Elevations and ranges of the targets, and ε.

    Returns:
        Markers M1.. then GPS targets G1.., each with the segment it fills.
    """
    mean_roll, mean_pitch = start.mean_roll, start.mean_pitch
    plan = plan_target_sectors(
        mean_roll,
        mean_pitch,
        eps_roll=layout.eps,
        eps_pitch=layout.eps,
        elevations=(layout.marker_elevation, layout.gps_elevation),
    )
    lat0, lon0, h0 = start.origin
    targets: list[SimTarget] = []
    counts = {"marker": 0, "gps": 0}
    # Markers for the elevation segments first, then GPS targets for the azimuth ones.
    ordered = sorted(SEGMENTS, key=lambda s: 0 if s[0].endswith("_E") else 1)
    for segment, partial, _, _ in ordered:
        kind = "marker" if segment.endswith("_E") else "gps"
        elevation = layout.marker_elevation if kind == "marker" else layout.gps_elevation
        rng_m = layout.marker_range_m if kind == "marker" else layout.gps_range_m
        rows = tuple(
            s
            for s in plan.for_partial(partial)
            if math.isclose(s.elevation, elevation, abs_tol=1e-12)
        )
        for sector in _two_sides(rows):
            a = _centre(sector)
            ca, ce = deck_to_station(a, elevation, mean_roll, mean_pitch, start.heading)
            lat, lon, h = pymap3d.aer2geodetic(
                float(ca), float(ce), rng_m, lat0, lon0, h0, deg=False
            )
            counts[kind] += 1
            targets.append(
                SimTarget(
                    target_id=f"{'M' if kind == 'marker' else 'G'}{counts[kind]}",
                    kind=kind,
                    latitude_deg=math.degrees(float(lat)),
                    longitude_deg=math.degrees(float(lon)),
                    height_m=float(h),
                    segment=segment,
                    deck_azimuth=a,
                    deck_elevation=elevation,
                )
            )
    return tuple(targets)


#: Target layouts a scenario can generate when none is given.
LAYOUTS: tuple[str, ...] = ("planned", "coastal")


@dataclass(frozen=True)
class CoastalLayout:
    """What :func:`coastal_targets` draws: how many targets of each kind, and where from.

    Attributes:
        markers: Number of shore markers (M1..).
        gps_targets: Number of GPS targets (G1..).
        coast_bearing: Centre of the coast's arc, rad; None = drawn.
        coast_width: Width of the coast's arc, rad.
        marker_elevation: (low, high) elevation of the markers from T, rad.
        marker_range_m: (low, high) slant range of the markers, m.
        gps_elevation: (low, high) elevation of the GPS targets, rad.
        gps_range_m: (low, high) slant range of the GPS targets, m.

    Raises:
        InputError: no target at all, or bad ranges.
    """

    markers: int = 3
    gps_targets: int = 2
    coast_bearing: float | None = None
    coast_width: float = math.radians(160.0)
    marker_elevation: tuple[float, float] = (math.radians(1.0), math.radians(2.0))
    marker_range_m: tuple[float, float] = (5000.0, 15000.0)
    gps_elevation: tuple[float, float] = (math.radians(8.0), math.radians(12.0))
    gps_range_m: tuple[float, float] = (2000.0, 4000.0)

    def __post_init__(self) -> None:
        """Check the counts and the ranges."""
        markers, gps_targets = self.markers, self.gps_targets
        if markers < 0 or gps_targets < 0 or markers + gps_targets == 0:
            raise InputError(
                f"coastal_targets: expected at least one target, got {markers} markers and "
                f"{gps_targets} GPS targets"
            )
        for name in ("marker_range_m", "gps_range_m"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and 10.0 <= low <= high):
                raise InputError(f"{name}: expected 10 <= low <= high m, got ({low!r}, {high!r})")


def coastal_targets(
    rng: np.random.Generator,
    *,
    origin: tuple[float, float, float],
    layout: CoastalLayout = CoastalLayout(),
) -> tuple[SimTarget, ...]:
    """An unplanned, realistic layout: targets where the coast puts them, not in Eq. 8's sectors.

    Surveyed shore markers a degree or two above the horizon at bearings
    within the coast's arc (``coast_width`` about ``coast_bearing``), and GPS
    targets (a UAV or balloon) around ten degrees up at any bearing. Nothing
    is placed for a segment: which segments they fill depends on the ship's
    heading.

    Args:
        rng: The scenario's generator.
        origin: Station T (lat rad, lon rad, h m).
        layout: Counts, the coast's arc, elevations and ranges.

    Returns:
        Markers M1.. then GPS targets G1.., none with a planned segment.
    """
    given = layout.coast_bearing
    centre = float(rng.uniform(0.0, TWO_PI)) if given is None else given
    lat0, lon0, h0 = origin
    out: list[SimTarget] = []
    for kind, count, elevation, rng_m in (
        ("marker", layout.markers, layout.marker_elevation, layout.marker_range_m),
        ("gps", layout.gps_targets, layout.gps_elevation, layout.gps_range_m),
    ):
        for k in range(count):
            if kind == "marker":
                bearing = centre + float(rng.uniform(-0.5, 0.5)) * layout.coast_width
            else:
                bearing = float(rng.uniform(0.0, TWO_PI))
            el = float(rng.uniform(*elevation))
            distance = float(rng.uniform(*rng_m))
            lat, lon, h = pymap3d.aer2geodetic(
                bearing % TWO_PI, el, distance, lat0, lon0, h0, deg=False
            )
            out.append(
                SimTarget(
                    target_id=f"{'M' if kind == 'marker' else 'G'}{k + 1}",
                    kind=kind,
                    latitude_deg=math.degrees(float(lat)),
                    longitude_deg=math.degrees(float(lon)),
                    height_m=float(h),
                )
            )
    return tuple(out)
