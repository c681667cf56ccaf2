"""Which segments of Eq. 8 the configured targets fill, and which ship headings would fill the rest.

The planner behind ``theodolite-comp plan`` and behind a refused calibration's
advice ("turn to 288.0° ± 1.1° to fill ErrP_E with M2"): for the targets of
the parameter file, their true direction from the station T (ECEF, with the
configured refraction), the deck direction each has at a given heading, the
segments it fills there (:func:`theodolite_comp.method.target_sectors.segments_filled_at`),
and the headings that would bring it into a segment it does not fill
(:func:`theodolite_comp.method.target_sectors.headings_filling`). With the
joint fit's expected standard errors for an observation of given length, the
plan also says whether the geometry determines the three errors at all.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from theodolite_comp.config import Settings, Target
from theodolite_comp.method.angles import ARCSEC, wrap_two_pi
from theodolite_comp.method.frames import station_to_deck
from theodolite_comp.method.geodesy import Geodetic, target_direction
from theodolite_comp.method.joint_regression import expected_covariance
from theodolite_comp.method.segmented_regression import SegmentOptions
from theodolite_comp.method.target_sectors import (
    SEGMENTS,
    HeadingInterval,
    headings_filling,
    segments_filled_at,
)

#: Smallest |regressor| for a segment's samples to count in a plan (as the refusals use).
PLAN_MIN_LEVERAGE: float = 0.05

#: The Eq. 8 segments of each parameter.
PARAMETER_SEGMENTS: dict[str, tuple[str, str]] = {
    "pitch": ("ErrP_A", "ErrP_E"),
    "roll": ("ErrR_A", "ErrR_E"),
}


@dataclass(frozen=True)
class TargetView:
    """One configured target as the theodolite sees it at a heading.

    Attributes:
        target: The target.
        azimuth: True azimuth CA from T, rad.
        elevation: True (apparent) elevation CE, rad.
        slant_range_m: Distance from T, m.
        deck_azimuth: Deck azimuth A at the heading, rad.
        deck_elevation: Deck elevation E at the heading, rad.
        segments: The Eq. 8 segments it fills there.
    """

    target: Target
    azimuth: float
    elevation: float
    slant_range_m: float
    deck_azimuth: float
    deck_elevation: float
    segments: tuple[str, ...]


@dataclass(frozen=True)
class TargetPlan:
    """The configured targets at one heading: what they fill and what would fill the rest.

    Attributes:
        heading: Ship heading, rad.
        roll: Roll planned for, rad.
        pitch: Pitch, rad.
        views: Each target's direction and the segments it fills.
        missing: The segments no target fills.
        headings: Missing segment → (target id, headings that would fill it) pairs.
        joint_sigmas: Expected standard errors of (ErrR, ErrP, ErrH) of the joint
            fit for the observation assumed (inf where not determined), rad.
        samples_per_target: Samples per target behind ``joint_sigmas``.
    """

    heading: float
    roll: float
    pitch: float
    views: tuple[TargetView, ...]
    missing: tuple[str, ...]
    headings: dict[str, tuple[tuple[str, tuple[HeadingInterval, ...]], ...]]
    joint_sigmas: tuple[float, float, float]
    samples_per_target: int

    def describe(self, max_sigma: float) -> str:
        """The plan in words (degrees and arcseconds, for people)."""
        lines = [
            f"heading {math.degrees(self.heading):.1f}°, roll {math.degrees(self.roll):.2f}°, "
            f"pitch {math.degrees(self.pitch):.2f}°"
        ]
        for v in self.views:
            fills = ", ".join(v.segments) or "no segment"
            lines.append(
                f"  {v.target.target_id}: bearing {math.degrees(v.azimuth):.2f}°, elevation "
                f"{math.degrees(v.elevation):.2f}°, {v.slant_range_m / 1000.0:.1f} km; deck A "
                f"{math.degrees(v.deck_azimuth):.2f}°, E {math.degrees(v.deck_elevation):.2f}°: "
                f"fills {fills}"
            )
        filled = [name for name, *_ in SEGMENTS if name not in self.missing]
        lines.append(f"segments filled: {', '.join(filled) or 'none'}")
        for segment in self.missing:
            advice = self.headings[segment]
            if advice:
                turns = "; ".join(
                    f"turn to {' or '.join(i.describe() for i in intervals)} with {tid}"
                    for tid, intervals in advice
                )
                lines.append(f"{segment} not filled: {turns}")
            else:
                lines.append(f"{segment} not filled: no heading brings a configured target there")
        sig = ", ".join(
            f"Err{p} {'undetermined' if not math.isfinite(s) else f'{s / ARCSEC:.2f}″'}"
            for p, s in zip("RPH", self.joint_sigmas, strict=True)
        )
        determined = all(math.isfinite(s) and s <= max_sigma for s in self.joint_sigmas)
        lines.append(
            f"joint fit, {self.samples_per_target} samples per target: expected σ {sig} "
            f"({'determines every error' if determined else 'does NOT determine every error'} "
            f"at the {max_sigma / ARCSEC:.1f}″ limit)"
        )
        if not self.missing:
            lines.append("every Eq. 8 segment is filled: the paper's segmented regression applies")
        return "\n".join(lines)


def target_directions(
    settings: Settings, station: Geodetic, targets: Sequence[Target] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(CA, CE, slant range) of the targets from one station T (rad, rad, m)."""
    chosen = list(settings.targets if targets is None else targets)
    t = Geodetic(
        np.radians([x.latitude for x in chosen]),
        np.radians([x.longitude for x in chosen]),
        np.array([x.height for x in chosen], dtype=np.float64),
    )
    n = len(chosen)
    at = Geodetic(
        np.full(n, float(np.asarray(station.lat))),
        np.full(n, float(np.asarray(station.lon))),
        np.full(n, float(np.asarray(station.h))),
    )
    d = target_direction(at, t, refraction_k=settings.refraction_coefficient)
    return (
        np.asarray(d.azimuth, dtype=np.float64),
        np.asarray(d.elevation, dtype=np.float64),
        np.asarray(d.slant_range, dtype=np.float64),
    )


def plan_targets(
    settings: Settings,
    station: Geodetic,
    heading: float,
    *,
    roll: float = 0.0,
    pitch: float = 0.0,
    samples_per_target: int = 200,
) -> TargetPlan:
    """Which segments the configured targets fill at a heading, and what would fill the rest.

    Args:
        settings: Targets, thresholds, noise.
        station: T (lat, lon rad; h m).
        heading: Ship heading, rad.
        roll: Roll to plan for, rad (the static list).
        pitch: Pitch, rad (the static trim).
        samples_per_target: Samples per target for the expected joint standard errors.

    Returns:
        The plan.
    """
    ca, ce, rng = target_directions(settings, station)
    n = ca.size
    deck = station_to_deck(ca, ce, np.full(n, roll), np.full(n, pitch), np.full(n, heading))
    selection = SegmentOptions(
        eps_roll=settings.epsilon_roll,
        eps_pitch=settings.epsilon_pitch,
        min_leverage=PLAN_MIN_LEVERAGE,
    )
    views = tuple(
        TargetView(
            target=settings.targets[k],
            azimuth=float(ca[k]),
            elevation=float(ce[k]),
            slant_range_m=float(rng[k]),
            deck_azimuth=float(deck.azimuth[k]),
            deck_elevation=float(deck.elevation[k]),
            segments=segments_filled_at(
                float(deck.azimuth[k]),
                float(deck.elevation[k]),
                roll=roll,
                pitch=pitch,
                selection=selection,
            ),
        )
        for k in range(n)
    )
    filled = {s for v in views for s in v.segments}
    missing = tuple(name for name, *_ in SEGMENTS if name not in filled)
    advice = {
        segment: tuple(
            (v.target.target_id, found)
            for v in views
            if (
                found := headings_filling(
                    segment,
                    v.azimuth,
                    v.elevation,
                    roll=roll,
                    pitch=pitch,
                    selection=selection,
                )
            )
        )
        for segment in missing
    }
    sigma_a = math.hypot(settings.theodolite_noise_arcsec, settings.attitude_noise_arcsec[2])
    sigma_e = math.hypot(settings.theodolite_noise_arcsec, settings.attitude_noise_arcsec[0])
    a = np.repeat(deck.azimuth, samples_per_target)
    e = np.repeat(deck.elevation, samples_per_target)
    cov = expected_covariance(
        a, e, np.full(a.size, roll), np.full(a.size, pitch), sigma_a * ARCSEC, sigma_e * ARCSEC
    )
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return TargetPlan(
        heading=float(wrap_two_pi(heading)),
        roll=roll,
        pitch=pitch,
        views=views,
        missing=missing,
        headings=advice,
        joint_sigmas=(float(sig[0]), float(sig[1]), float(sig[2])),
        samples_per_target=samples_per_target,
    )


def refusal_advice(
    settings: Settings, station: Geodetic, roll: float, pitch: float, parameters: Sequence[str]
) -> str:
    """What would determine some parameters: per segment, the headings that bring a target there."""
    ca, ce, _ = target_directions(settings, station)
    selection = SegmentOptions(
        eps_roll=settings.epsilon_roll,
        eps_pitch=settings.epsilon_pitch,
        min_leverage=PLAN_MIN_LEVERAGE,
    )
    lines = []
    for p in parameters:
        if p == "heading":
            lines.append(
                "ErrH: any target observed in azimuth determines it once ErrR and ErrP are"
            )
            continue
        for segment in PARAMETER_SEGMENTS[p]:
            turns = []
            for k, target in enumerate(settings.targets):
                found = headings_filling(
                    segment,
                    float(ca[k]),
                    float(ce[k]),
                    roll=roll,
                    pitch=pitch,
                    selection=selection,
                )
                if found:
                    where = " or ".join(i.describe() for i in found)
                    turns.append(f"turn to {where} to fill {segment} with {target.target_id}")
            lines.append(
                "; ".join(turns)
                if turns
                else f"no heading brings a configured target into {segment}: "
                + _sector_hint(segment)
            )
    return "What would determine it:\n  " + "\n  ".join(lines)


def _sector_hint(segment: str) -> str:
    return {
        "ErrP_A": "it needs a target high above the horizon near the beam (|dAR| small, dAP large)",
        "ErrR_A": "it needs a target high above the horizon near the bow or stern line",
        "ErrP_E": "it needs a target within about 1° of the bow or stern line",
        "ErrR_E": "it needs a target within about 1° of the beam",
    }[segment]
