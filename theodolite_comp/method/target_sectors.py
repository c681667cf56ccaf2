"""Target-sector planner (METHOD.md §7a).

For a given roll and pitch, where on an (A, E) grid does each partial of
Eq. 4-5 vanish (``|d..| ≤ ε``)? Targets placed there fill the segments of the
segmented dual regression (Eq. 8). The heading does not matter (the partials do
not depend on it); the sectors are in deck azimuth ``A``. With the ship at
heading H in port, a target at deck azimuth A lies near true bearing A + H.

Near a level deck, ``dAR ≈ cos A·tan E``, ``dAP ≈ sin A·tan E``,
``dER ≈ -sin A`` and ``dEP ≈ cos A``: the elevation partials vanish near the
beam and the bow/stern lines, the azimuth partials also at low elevation.

Sectors are contiguous azimuth intervals, one list per grid elevation; each
also gives the largest magnitude of the partial that segment regresses on,
since a sector where that one is small too carries no information.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import TWO_PI
from theodolite_comp.method.frames import _station_to_deck
from theodolite_comp.method.partials import Partials, _partials
from theodolite_comp.method.validation import (
    HALF_PI,
    BoolArray,
    FloatArray,
    finite_array,
    finite_scalar,
    positive_scalar,
)

if TYPE_CHECKING:  # segmented_regression imports this module: the type for annotations only
    from theodolite_comp.method.segmented_regression import SegmentOptions

#: The segments of Eq. 8: (segment, partial that must vanish, eps kind, partial regressed on).
SEGMENTS: tuple[tuple[str, str, str, str], ...] = (
    ("ErrP_A", "dAR", "roll", "dAP"),
    ("ErrR_A", "dAP", "pitch", "dAR"),
    ("ErrP_E", "dER", "roll", "dEP"),
    ("ErrR_E", "dEP", "pitch", "dER"),
)

#: Default grid: the paper's Fig. 1 range, E ∈ [-5°, 65°] every 5°.
DEFAULT_ELEVATIONS: tuple[float, ...] = tuple(math.radians(e) for e in range(-5, 66, 5))


@dataclass(frozen=True)
class Sector:
    """One contiguous azimuth interval where a partial vanishes, at one elevation.

    Attributes:
        partial: "dAR", "dAP", "dER" or "dEP".
        elevation: Deck elevation of the grid row, rad.
        azimuth_start: First grid azimuth of the interval, rad, [0, 2π).
        azimuth_end: Last grid azimuth, rad, [0, 2π); smaller than the start
            when the interval runs through 0 (the bow line).
        full_circle: The partial vanishes at every azimuth of this elevation.
        leverage: Largest |partial regressed on| inside the interval (see SEGMENTS).
    """

    partial: str
    elevation: float
    azimuth_start: float
    azimuth_end: float
    full_circle: bool
    leverage: float

    @property
    def width(self) -> float:
        """Angular width of the interval, rad."""
        if self.full_circle:
            return TWO_PI
        return (self.azimuth_end - self.azimuth_start) % TWO_PI

    def contains(self, azimuth: float) -> bool:
        """Whether a deck azimuth (rad) lies in the interval."""
        if self.full_circle:
            return True
        return (azimuth - self.azimuth_start) % TWO_PI <= self.width + 1e-12

    def describe(self) -> str:
        """E.g. ``A 88.0°-92.0°`` (degrees, for people)."""
        if self.full_circle:
            return "all A"
        return f"A {math.degrees(self.azimuth_start):.1f}°-{math.degrees(self.azimuth_end):.1f}°"


@dataclass(frozen=True)
class TargetSectors:
    """Where each partial vanishes, for one attitude.

    Attributes:
        roll: Roll the plan was made for, rad.
        pitch: Pitch, rad.
        eps_roll: ε_R (for dAR, dER).
        eps_pitch: ε_P (for dAP, dEP).
        elevations: Grid elevations, rad.
        azimuth_step: Grid azimuth step, rad.
        sectors: Every sector, ordered by partial then elevation then azimuth.
    """

    roll: float
    pitch: float
    eps_roll: float
    eps_pitch: float
    elevations: tuple[float, ...]
    azimuth_step: float
    sectors: tuple[Sector, ...]

    def for_partial(self, partial: str) -> tuple[Sector, ...]:
        """The sectors of one partial ("dAR", "dAP", "dER", "dEP")."""
        return tuple(s for s in self.sectors if s.partial == partial)

    def for_segment(self, segment: str) -> tuple[Sector, ...]:
        """The sectors that fill one segment of Eq. 8 ("ErrP_A", ...)."""
        for name, partial, _, _ in SEGMENTS:
            if name == segment:
                return self.for_partial(partial)
        raise KeyError(segment)

    def describe(self, partial: str | None = None, min_leverage: float = 0.0) -> str:
        """Human-readable table, one line per partial and elevation.

        Args:
            partial: Only this partial; None = all four.
            min_leverage: Leave out sectors whose leverage is below this.

        Returns:
            Lines like ``|dAR| <= 0.02 (fills ErrP_A): E=10°: A 88.0°-92.0°, ...``.
        """
        lines = []
        for name, part, kind, other in SEGMENTS:
            if partial is not None and part != partial:
                continue
            eps = self.eps_roll if kind == "roll" else self.eps_pitch
            rows: dict[float, list[str]] = {}
            for s in self.for_partial(part):
                if s.leverage >= min_leverage:
                    rows.setdefault(s.elevation, []).append(
                        f"{s.describe()} (max |{other}| {s.leverage:.2f})"
                    )
            head = f"|{part}| <= {eps:g} (fills {name})"
            if not rows:
                lines.append(f"{head}: nowhere on the grid")
            for el, parts in rows.items():
                lines.append(f"{head}: E={math.degrees(el):.1f}°: {', '.join(parts)}")
        return "\n".join(lines)


def _runs(mask: BoolArray) -> list[tuple[int, int]]:
    """Index runs (first, last) of True in a circular boolean row."""
    n = mask.size
    if mask.all():
        return [(0, n - 1)]
    if not mask.any():
        return []
    # Rotate so that index 0 is False: no run then wraps past the array end.
    shift = int(np.flatnonzero(~mask)[0])
    rolled = np.roll(mask, -shift).astype(np.int8)
    edges = np.diff(np.concatenate(([0], rolled, [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    return [(int((s + shift) % n), int((e + shift) % n)) for s, e in zip(starts, ends, strict=True)]


def _select(p: Partials, name: str) -> FloatArray:
    return {"dAR": p.dar, "dAP": p.dap, "dER": p.der, "dEP": p.dep}[name]


def plan_target_sectors(
    roll: float,
    pitch: float,
    *,
    eps_roll: float = 0.02,
    eps_pitch: float = 0.02,
    elevations: tuple[float, ...] | FloatArray = DEFAULT_ELEVATIONS,
    azimuth_step: float = math.radians(0.25),
) -> TargetSectors:
    """Sectors of (A, E) where each of dAR, dAP, dER, dEP is within ±ε (METHOD.md §7a).

    Args:
        roll: Roll to plan for (e.g. the mean in port), rad.
        pitch: Pitch, rad.
        eps_roll: ε_R, the bound on |dAR| and |dER| (paper: 0.02).
        eps_pitch: ε_P, the bound on |dAP| and |dEP| (paper: 0.02).
        elevations: Deck elevations of the grid rows, rad, within (-π/2, π/2).
        azimuth_step: Azimuth grid step, rad (default 0.25°).

    Returns:
        The sectors.

    Raises:
        InputError: a bad attitude, ε, grid or step.
    """
    r = finite_scalar("roll", roll, -HALF_PI, HALF_PI)
    p = finite_scalar("pitch", pitch, -HALF_PI, HALF_PI)
    er = positive_scalar("eps_roll", eps_roll)
    ep = positive_scalar("eps_pitch", eps_pitch)
    step = positive_scalar("azimuth_step", azimuth_step)
    el = finite_array("elevations", elevations, -HALF_PI, HALF_PI).ravel()
    az = np.arange(0.0, TWO_PI - 0.5 * step, step)
    grid_e, grid_a = np.meshgrid(el, az, indexing="ij")
    part = _partials(grid_a, grid_e, np.full_like(grid_a, r), np.full_like(grid_a, p))
    sectors: list[Sector] = []
    for _, name, kind, other in SEGMENTS:
        eps = er if kind == "roll" else ep
        values, lever = np.abs(_select(part, name)), np.abs(_select(part, other))
        for i, e in enumerate(el):
            mask = values[i] <= eps
            for first, last in _runs(mask):
                idx = (
                    np.arange(first, last + 1)
                    if first <= last
                    else np.concatenate((np.arange(first, az.size), np.arange(0, last + 1)))
                )
                sectors.append(
                    Sector(
                        partial=name,
                        elevation=float(e),
                        azimuth_start=float(az[first]),
                        azimuth_end=float(az[last]),
                        full_circle=bool(mask.all()),
                        leverage=float(lever[i, idx].max()),
                    )
                )
    return TargetSectors(
        roll=r,
        pitch=p,
        eps_roll=er,
        eps_pitch=ep,
        elevations=tuple(float(e) for e in el),
        azimuth_step=step,
        sectors=tuple(sectors),
    )


@dataclass(frozen=True)
class HeadingInterval:
    """Ship headings, clockwise from ``start`` to ``end`` (rad, [0, 2π)).

    Attributes:
        start: First heading of the interval, rad.
        end: Last heading, rad (smaller than ``start`` when it runs through north).
    """

    start: float
    end: float

    @property
    def width(self) -> float:
        """Angular width, rad."""
        return (self.end - self.start) % TWO_PI

    @property
    def centre(self) -> float:
        """The middle heading, rad, [0, 2π)."""
        return (self.start + 0.5 * self.width) % TWO_PI

    def describe(self) -> str:
        """E.g. ``288.0° ± 1.1°`` (degrees, for people)."""
        return f"{math.degrees(self.centre):.1f}° ± {math.degrees(0.5 * self.width):.1f}°"


def _segment(segment: str) -> tuple[str, str, str]:
    for name, vanishing, kind, regressor in SEGMENTS:
        if name == segment:
            return vanishing, kind, regressor
    known = ", ".join(s[0] for s in SEGMENTS)
    raise InputError(f"segment: expected one of {known}, got {segment!r}")


#: The selection a plan uses unless told (ε_R, ε_P of Eq. 8; least |regressor|).
SECTOR_EPS: float = 0.02
SECTOR_MIN_LEVERAGE: float = 0.05


def _in_sector(p: Partials, segment: str, selection: SegmentOptions | None) -> BoolArray:
    """Where ``segment``'s partial vanishes (Eq. 8, ``|d..| ≤ ε``) and its regressor has the
    least leverage (one direction's samples: the RMS is the |value| there)."""
    vanishing, kind, regressor = _segment(segment)
    if selection is None:
        eps_roll = eps_pitch = SECTOR_EPS
        min_leverage = SECTOR_MIN_LEVERAGE
    else:
        eps_roll, eps_pitch = selection.eps_roll, selection.eps_pitch
        min_leverage = selection.min_leverage
    eps = eps_roll if kind == "roll" else eps_pitch
    out: BoolArray = (np.abs(_select(p, vanishing)) <= eps) & (
        np.abs(_select(p, regressor)) >= min_leverage
    )
    return out


def segments_filled_at(
    A: float,
    E: float,
    *,
    roll: float = 0.0,
    pitch: float = 0.0,
    selection: SegmentOptions | None = None,
) -> tuple[str, ...]:
    """The Eq. 8 segments a target seen at deck direction (A, E) fills.

    A segment is filled when its partial vanishes there (``|d..| ≤ ε``) and the
    partial it regresses on has at least ``min_leverage``.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        roll: Roll, rad.
        pitch: Pitch, rad.
        selection: ε_R, ε_P and the least leverage (``eps_roll``, ``eps_pitch``,
            ``min_leverage``: the smallest |regressor| that makes the samples useful);
            None = 0.02, 0.02, 0.05.

    Returns:
        The segment names ("ErrP_A", ...), in Eq. 8 order.
    """
    p = _partials(np.array([A]), np.array([E]), np.array([roll]), np.array([pitch]))
    return tuple(name for name, *_ in SEGMENTS if bool(_in_sector(p, name, selection)[0]))


def headings_filling(
    segment: str,
    ca: float,
    ce: float,
    *,
    roll: float = 0.0,
    pitch: float = 0.0,
    selection: SegmentOptions | None = None,
    step: float = math.radians(0.05),
) -> tuple[HeadingInterval, ...]:
    """Ship headings at which a target of true direction (CA, CE) from T fills a segment of Eq. 8.

    At heading H the target is seen at the deck direction of (CA, CE) for the
    attitude (R, P, H) (the inverse of Eq. 1-3); the heading only turns it
    about the vertical, so scanning H covers every deck azimuth the target can
    take at its elevation.

    Args:
        segment: "ErrP_A", "ErrR_A", "ErrP_E" or "ErrR_E".
        ca: True azimuth of the target from T, rad.
        ce: True elevation, rad.
        roll: Roll to plan for, rad.
        pitch: Pitch, rad.
        selection: ε_R, ε_P and the least leverage, as :func:`segments_filled_at`.
        step: Heading scan step, rad.

    Returns:
        The heading intervals (empty when no heading brings the target there,
        e.g. an azimuth segment for a target on the horizon).

    Raises:
        InputError: an unknown segment or bad angles.
    """
    _segment(segment)
    c = finite_scalar("ca", ca)
    e = finite_scalar("ce", ce, -HALF_PI, HALF_PI)
    r = finite_scalar("roll", roll, -math.pi, math.pi)
    pt = finite_scalar("pitch", pitch, -HALF_PI, HALF_PI)
    h = np.arange(0.0, TWO_PI - 0.5 * step, positive_scalar("step", step))
    n = h.size
    a_deck, e_deck = _station_to_deck(
        np.full(n, c), np.full(n, e), np.full(n, r), np.full(n, pt), h
    )
    mask = _in_sector(_partials(a_deck, e_deck, np.full(n, r), np.full(n, pt)), segment, selection)
    return tuple(HeadingInterval(float(h[i]), float(h[j])) for i, j in _runs(mask))
