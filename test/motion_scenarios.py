"""Scenarios whose attitude error follows the motion, and their floors from the truth.

Shared by the motion-model tests and the benchmark. The floors come from the
simulator's truth, never from the code under test:

* the **constant-bias floor**: the mission compensated with its own true mean
  attitude error (the best any constant model can do);
* the **ideal**: the constant-bias floor of the same mission without its
  motion-correlated part (same seed: the same motion, noise and constants):
  what a perfect motion model would leave (the theodolite's and the attitude
  system's white noise, the slow settling), the least any model can reach.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.calibration import regress
from theodolite_comp.simulation.error_model import ErrorModel, MotionError
from theodolite_comp.simulation.scenario import simulate

#: Gains per form (roll, pitch, heading axis; the form's SI unit): a few arcseconds at sea
#: state 4, comparable with the 2″ theodolite noise.
GAINS: dict[str, tuple[float, float, float]] = {
    "swing": (3e-4, 3e-4, 2e-4),
    "rate": (3e-4, 3e-4, 2e-4),
    "acceleration": (6e-4, 6e-4, 4e-4),
    "rectified": (4e-4, 4e-4, 3e-4),
    "squared": (4e-3, 4e-3, 3e-3),
    "product": (1.5e-2, 1.5e-2, 1e-2),
    "delayed": (3e-4, 3e-4, 2e-4),
}
DELAY_S = 0.5

#: Terms in every rate and acceleration of roll and pitch (and the heading's roll-rate
#: coupling), at the gains above: what the rate filters' choice moves (test_rate_filter).
RATE_TERMS = MotionModel(
    (
        "roll:roll_rate",
        "pitch:pitch_rate",
        "heading:roll_rate",
        "roll:roll_accel",
        "pitch:pitch_accel",
    ),
    (*GAINS["rate"], GAINS["acceleration"][0], GAINS["acceleration"][1]),
    (0.0,) * 5,
)

#: No motion-correlated part at all (the default model's periodic swing error off too).
NO_MOTION = dataclasses.replace(ErrorModel(), periodic_scale=0.0, periodic_accel_s2=0.0)


def error_model(form: str) -> ErrorModel:
    """The reference attitude system with only this motion-correlated part ("none": none)."""
    if form == "none":
        return NO_MOTION
    motion = MotionError(form, GAINS[form], DELAY_S if form == "delayed" else 0.1)
    return dataclasses.replace(NO_MOTION, motion=motion)


@dataclass(frozen=True)
class MotionCase:
    """One calibration and mission, with the floors (″, azimuth and elevation)."""

    form: str
    sea_state: int
    layout: str
    seed: int
    after: tuple[float, float]
    floor: tuple[float, float]
    ideal: tuple[float, float]
    terms: tuple[str, ...]
    verdicts: str

    def ratio(self, axis: int) -> float:
        """Compensated RMS over the constant-bias floor."""
        return self.after[axis] / self.floor[axis]

    def motion_share(self, axis: int) -> float:
        """The motion-correlated part's share of the floor's RMS: sqrt(1 - ideal²/floor²)."""
        return float(np.sqrt(max(0.0, 1.0 - (self.ideal[axis] / self.floor[axis]) ** 2)))


def run_case(
    form: str,
    sea_state: int,
    layout: str,
    seed: int,
    *,
    pre_s: float = 600.0,
    mission_s: float = 300.0,
    errors: ErrorModel | None = None,
) -> MotionCase:
    """Calibrate a pre-mission recording (as configured: motion terms on) and compensate a
    mission at the same sea state with it; the floors from the mission's truth."""
    model = errors or error_model(form)
    heading = float(np.random.default_rng(seed).uniform(0.0, 360.0))
    pre = scenario_inputs(
        simulate(
            kind="pre_mission",
            sea_state=sea_state,
            duration_s=pre_s,
            seed=seed,
            layout=layout,
            heading_deg=heading,
            errors=model,
        )
    )

    def mission_with(errors: ErrorModel) -> ScenarioInputs:
        return scenario_inputs(
            simulate(
                kind="mission",
                sea_state=sea_state,
                duration_s=mission_s,
                seed=seed + 1,
                errors=errors,
            )
        )

    mission = mission_with(model)
    outcome = regress(pre.observations(), pre.settings, pre.gps_epochs())
    result = outcome.result
    model_in_force = AttitudeErrorModel.from_estimate(result, "case")
    after = mission.rms_after_arcsec(mission.compensate(model_in_force))
    without = dataclasses.replace(
        model, motion=MotionError(), periodic_scale=0.0, periodic_accel_s2=0.0
    )
    selection = result.motion_selection
    return MotionCase(
        form,
        sea_state,
        layout,
        seed,
        after,
        mission.floor_rms_arcsec(),
        mission_with(without).floor_rms_arcsec(),
        result.motion_terms,
        selection.describe() if selection is not None else "",
    )
