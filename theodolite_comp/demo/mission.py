"""Step 3: the mission segments, compensated with the calibration in force (paper §4 d).

Three mission scenarios (underway, tracking an aircraft; each its own seed,
course and power-on duration, later than the pre-mission calibration). The
motion-model column uses the database's calibration in force
(``latest_in_force``: the pre-mission outcome, with the motion terms it
kept), exactly what ``theodolite-comp compensate`` would use; the paper's
segmented fit and the two reference estimators use their own fits of the
same pre-mission observations; the floor the segment's own true mean
attitude error.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from theodolite_comp.demo.evaluate import Evaluation, evaluate, floor_model
from theodolite_comp.demo.options import MISSION_HEADINGS_DEG, DemoOptions
from theodolite_comp.demo.runs import SimulatedRun, simulate_run
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.procedure.calibration_record import CalibrationRecord


@dataclass(frozen=True)
class MissionSegment:
    """One compensated mission segment."""

    run: SimulatedRun
    number: int
    power_on_s: float
    in_force: CalibrationRecord | None
    calibrations: dict[str, Calibration | None]
    evaluation: Evaluation


def run_mission_segment(
    options: DemoOptions,
    number: int,
    index: int,
    bag_dir: Path,
    power_on_s: float,
    in_force: CalibrationRecord | None,
    references: dict[str, Calibration | None],
) -> MissionSegment:
    """Simulate one segment and compensate it with each estimator's calibration."""
    run = simulate_run(
        f"mission-segment{number}",
        bag_dir,
        kind="mission",
        sea_state=options.mission_sea_state,
        duration_s=options.mission_duration_s,
        seed=options.scenario_seed(index),
        power_on_s=power_on_s,
        heading_deg=MISSION_HEADINGS_DEG[(number - 1) % len(MISSION_HEADINGS_DEG)],
        mission_segments=1,
    )
    calibrations: dict[str, Calibration | None] = {
        "segmented": references.get("segmented"),
        "conventional": references.get("conventional"),
        "joint_robust": references.get("joint_robust"),
        "motion_model": in_force,
        "floor": floor_model(run),
    }
    return MissionSegment(
        run=run,
        number=number,
        power_on_s=power_on_s,
        in_force=in_force,
        calibrations=calibrations,
        evaluation=evaluate(run, calibrations),
    )
