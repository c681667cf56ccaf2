"""What the demo simulates: the campaign, the pre-mission calibration and the mission.

Every scenario's seed is derived from the one ``seed`` option, so a demo run
is reproducible and another seed gives other data (and other numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from theodolite_comp.errors import InputError

#: Sea states of the swing-table campaign (the paper's Table 1 groups 1-5).
SWING_TABLE_SEA_STATES: tuple[int, ...] = (1, 2, 3, 4, 5)

#: Heading of each mission segment at its start, deg (three different courses).
MISSION_HEADINGS_DEG: tuple[float, ...] = (45.0, 165.0, 285.0)


@dataclass(frozen=True)
class DemoOptions:
    """The demo's knobs (seconds, sea-state codes 1-5).

    Attributes:
        seed: Base seed; scenario k uses ``seed * 1000 + k``.
        runs_per_sea_state: Swing-table runs at each of the sea states 1-5.
        swing_duration_s: Length of one swing-table run.
        swing_power_on_s: Attitude-system power-on duration at the first run of
            a sea state; later runs add ``swing_power_on_step_s`` each.
        swing_power_on_step_s: See above.
        premission_sea_state: Sea state of the pre-mission calibration (2: the
            simulator's sea state nearest the paper's Ks = 0.76).
        warm_up_s: Settling time before the first observation (the paper: 30 min).
        cycles_per_attempt: Target cycles observed per pre-mission attempt
            (the paper: "cycled twice").
        tolerance_arcsec: Agreement tolerance of the check, per axis, ″; None =
            the parameter file's ``agreement_tolerance_arcsec``.
        retry_delay_s: Wait between a disagreeing attempt and the next.
        max_attempts: Attempts before the Eq. 15 blend.
        mission_sea_state: Sea state of the mission segments.
        mission_duration_s: Length of one mission segment's scenario.
        mission_gap_s: Time between the end of one segment and the next.
        coastal_duration_s: Length of the coastal (unplanned layout) pre-mission
            recording of step 4.
        plots: Write the PNG figures.
        keep_bags: Keep the simulated rosbag2 directories in the output.
    """

    seed: int = 1
    runs_per_sea_state: int = 3
    swing_duration_s: float = 600.0
    swing_power_on_s: float = 1800.0
    swing_power_on_step_s: float = 1800.0
    premission_sea_state: int = 2
    warm_up_s: float = 1800.0
    cycles_per_attempt: int = 2
    tolerance_arcsec: float | None = None
    retry_delay_s: float = 600.0
    max_attempts: int = 3
    mission_sea_state: int = 2
    mission_duration_s: float = 900.0
    mission_gap_s: float = 1200.0
    coastal_duration_s: float = 600.0
    plots: bool = True
    keep_bags: bool = False

    def __post_init__(self) -> None:
        """Check every value; the message names the option."""
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("int", "float") and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                raise InputError(f"{f.name}: expected a number, got {value!r}")
        if self.seed < 0 or self.seed > 2**31:
            raise InputError(f"seed: expected an integer in [0, 2^31], got {self.seed}")
        for name in ("runs_per_sea_state", "cycles_per_attempt", "max_attempts"):
            if int(getattr(self, name)) < 1:
                raise InputError(f"{name}: expected an integer >= 1, got {getattr(self, name)}")
        for name in ("premission_sea_state", "mission_sea_state"):
            if getattr(self, name) not in SWING_TABLE_SEA_STATES:
                raise InputError(f"{name}: expected a sea state 1-5, got {getattr(self, name)}")
        for name in ("swing_duration_s", "mission_duration_s", "coastal_duration_s"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and 60.0 <= value <= 7200.0):
                raise InputError(f"{name}: expected a duration in [60, 7200] s, got {value:g}")
        for name in (
            "swing_power_on_s",
            "swing_power_on_step_s",
            "warm_up_s",
            "retry_delay_s",
            "mission_gap_s",
        ):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and 0.0 <= value <= 86400.0):
                raise InputError(f"{name}: expected a time in [0, 86400] s, got {value:g}")

        if self.tolerance_arcsec is not None and not (
            isinstance(self.tolerance_arcsec, int | float)
            and not isinstance(self.tolerance_arcsec, bool)
            and math.isfinite(self.tolerance_arcsec)
            and self.tolerance_arcsec > 0.0
        ):
            raise InputError(
                f"tolerance_arcsec: expected a tolerance > 0″, got {self.tolerance_arcsec!r}"
            )

    @classmethod
    def quick(cls, **changes: Any) -> DemoOptions:
        """A smaller demo (2 shorter runs per sea state, shorter waits and segments)."""
        base = cls(
            runs_per_sea_state=2,
            swing_duration_s=300.0,
            retry_delay_s=120.0,
            mission_duration_s=300.0,
            mission_gap_s=600.0,
            coastal_duration_s=300.0,
        )
        return replace(base, **changes)

    def replace(self, **changes: Any) -> DemoOptions:
        """A copy with some options changed (checked again)."""
        return replace(self, **changes)

    def scenario_seed(self, index: int) -> int:
        """The seed of the demo's scenario number ``index`` (0-based)."""
        return self.seed * 1000 + index
