"""Where the station T is and how the ship lies at the start of a scenario.

The motion starts from it (:func:`.motion.build_motion`) and the planned
targets are placed for it (:func:`.targets.plan_targets`): both need the same
four numbers, so they travel together.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class StartPose:
    """Position of T and attitude of the ship at t = 0 (radians, metres).

    Attributes:
        origin: Position of T (lat rad, lon rad, h m).
        heading: Heading, rad.
        mean_roll: Static list, rad.
        mean_pitch: Static trim, rad.
    """

    origin: tuple[float, float, float]
    heading: float
    mean_roll: float = 0.0
    mean_pitch: float = 0.0
