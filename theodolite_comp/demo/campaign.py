"""Step 1: the swing-table campaign that fills the regression database (paper §3).

Sea states 1-5, several runs each (each its own seed, so its own Ks, and its
own power-on duration). Every run goes through the offline ``regress`` path:
target observations (attitude interpolated per epoch, T from both antennas),
the configured estimator (the segmented dual regression, Eq. 7-9, with
weights from both antennas, Eq. 10-12, and the motion terms that earn their
place: the "motion model" column), Ks (Eq. 13), and a stored record with its
conditions. The paper's own fit (segmented, constants only), the two
reference estimators and the true-bias floor are computed on the same
observations, for Table 1 only; they are not stored.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from theodolite_comp.config import Settings
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.demo.evaluate import Evaluation, evaluate, floor_model
from theodolite_comp.demo.options import SWING_TABLE_SEA_STATES, DemoOptions
from theodolite_comp.demo.runs import SimulatedRun, simulate_run
from theodolite_comp.errors import EstimationError
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.method.joint_regression import conventional_regression
from theodolite_comp.method.residuals import Observations
from theodolite_comp.procedure.calibration import (
    GpsEpochs,
    RegressionOutcome,
    conditions_of,
    failed_record,
    paired_gps_epochs,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import ObservationSet, observe_targets, station_track

#: Database campaign of the swing-table runs.
CAMPAIGN = "demo-swing-table"


@dataclass(frozen=True)
class SwingTableRun:
    """One swing-table run: its regression, stored record and evaluation.

    Attributes:
        run: The simulated run.
        sea_state: Sea-state code 1-5.
        power_on_s: Attitude-system power-on duration at the middle of the run, s.
        observations: The usable target observations.
        outcome: The segmented dual regression (None when it failed).
        record: What was stored ("accepted", or "failed" with the reason).
        calibrations: The calibration of each estimator (None when it failed).
        references: The reference fits (condition number, failures).
        evaluation: Residuals against the truth, before and after.
    """

    run: SimulatedRun
    sea_state: int
    power_on_s: float
    observations: ObservationSet
    outcome: RegressionOutcome | None
    record: CalibrationRecord
    calibrations: dict[str, Calibration | None]
    references: ReferenceFits
    evaluation: Evaluation


@dataclass(frozen=True)
class ReferenceFits:
    """The two reference estimators on some observations (for Table 1, not stored).

    Attributes:
        calibrations: "conventional" (Eq. 6 OLS) and "joint_robust"; None where a fit failed.
        failures: Estimator → why it failed.
        condition_number: 2-norm condition number of the OLS design (NaN when not fitted).
    """

    calibrations: dict[str, Calibration | None]
    failures: dict[str, str]
    condition_number: float


def paper_fit(
    batches: Sequence[ObservationSet], settings: Settings, gps: GpsEpochs | None, label: str
) -> Calibration | None:
    """The paper's calibration of some observations: segmented (Eq. 7-9), constants only."""
    try:
        outcome = regress(
            list(batches),
            dataclasses.replace(settings, motion_terms="none"),
            gps,
            estimator="segmented",
        )
    except EstimationError:
        return None
    return AttitudeErrorModel.from_estimate(outcome.result, f"segmented-{label}")


def reference_fits(
    obs: Observations | None, label: str, paper: Calibration | None = None
) -> ReferenceFits:
    """The paper's fit (given), the conventional (Eq. 6 OLS) and joint robust fits."""
    out: dict[str, Calibration | None] = {
        "segmented": paper,
        "conventional": None,
        "joint_robust": None,
    }
    if obs is None:
        return ReferenceFits(out, {k: "no usable observation" for k in out}, math.nan)
    failures: dict[str, str] = {} if paper is not None else {"segmented": "segments not filled"}
    condition = math.nan
    try:
        ols = conventional_regression(obs)
    except EstimationError as err:
        failures["conventional"] = str(err)
    else:
        condition = ols.condition_number
        out["conventional"] = AttitudeErrorModel.from_estimate(ols, f"conventional-{label}")
    try:
        out["joint_robust"] = AttitudeErrorModel.fit_joint(obs, calibration_id=f"joint-{label}")
    except EstimationError as err:
        failures["joint_robust"] = str(err)
    return ReferenceFits(out, failures, condition)


def run_swing_table(
    options: DemoOptions,
    sea_state: int,
    number: int,
    index: int,
    bag_dir: Path,
    db: RegressionDatabase,
) -> SwingTableRun:
    """Simulate, regress, store and evaluate one swing-table run."""
    power_on_start = options.swing_power_on_s + number * options.swing_power_on_step_s
    name = f"swing-ss{sea_state}-run{number + 1}"
    run = simulate_run(
        name,
        bag_dir,
        kind="swing_table",
        sea_state=sea_state,
        duration_s=options.swing_duration_s,
        seed=options.scenario_seed(index),
        power_on_s=power_on_start,
    )
    data, settings = run.data, run.settings
    track = station_track(data.gps1, data.gps2, data.attitude, settings)
    observations = observe_targets(data.theodolite, data.attitude, track, settings)
    power_on = power_on_start + 0.5 * options.swing_duration_s
    conditions = conditions_of(
        sea_state_of(data.attitude),
        source="swing_table",
        power_on_s=power_on,
        sea_state_code=sea_state,
    )
    outcome: RegressionOutcome | None
    try:
        outcome = regress(
            observations, settings, paired_gps_epochs(data.gps1, data.gps2, data.attitude)
        )
    except EstimationError as err:
        outcome = None
        record = failed_record(str(err), conditions, samples=len(observations))
    else:
        record = record_from_outcome(outcome, decision="accepted", conditions=conditions)
    db.store(record, campaign=CAMPAIGN, run=name)
    gps = paired_gps_epochs(data.gps1, data.gps2, data.attitude)
    references = reference_fits(
        observations.observations, name, paper_fit([observations], settings, gps, name)
    )
    calibrations = dict(references.calibrations)
    calibrations["motion_model"] = record if outcome is not None else None
    calibrations["floor"] = floor_model(run)
    return SwingTableRun(
        run=run,
        sea_state=sea_state,
        power_on_s=power_on,
        observations=observations,
        outcome=outcome,
        record=record,
        calibrations=calibrations,
        references=references,
        evaluation=evaluate(run, calibrations),
    )


def swing_table_plan(options: DemoOptions) -> list[tuple[int, int]]:
    """(sea state, run number) of every swing-table run, in order."""
    return [(s, k) for s in SWING_TABLE_SEA_STATES for k in range(options.runs_per_sea_state)]
