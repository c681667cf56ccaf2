"""Step 5: a calibration where the coast puts the targets, and a mission it compensates.

The planned layout of steps 1-2 has a target in every sector of Eq. 8; a ship
in an unfamiliar port has what the coast offers: a few surveyed shore
markers a degree or two above the horizon and a couple of GPS targets about
ten degrees up, at whatever bearings (``layout="coastal"``). The paper's
segmented regression cannot use them (its segments stay empty: it refuses,
with the sectors that would fill them); the configured estimator (``auto``)
uses what the data determine (:mod:`theodolite_comp.method.estimator_choice`).
Beside it, on the same observations: the joint robust fit asked for
explicitly and the conventional OLS; then a mission segment compensated with
each, against the segment's own true-bias floor.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.demo.evaluate import Residuals, compensate_run, floor_model, truth_residuals
from theodolite_comp.demo.options import DemoOptions
from theodolite_comp.demo.runs import SimulatedRun, simulate_run
from theodolite_comp.errors import EstimationError, SegmentShortfallError
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.method.joint_regression import conventional_regression
from theodolite_comp.procedure.calibration import (
    conditions_of,
    failed_record,
    paired_gps_epochs,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.observations import observe_targets, station_track

CAMPAIGN = "demo-coastal"

#: The estimators of the step, in report order: name → title.
COASTAL_ESTIMATORS: dict[str, str] = {
    "segmented": "segmented (paper)",
    "auto": "auto (configured)",
    "joint": "joint robust",
    "conventional": "conventional OLS",
    "floor": "true-bias floor",
}

#: A mooring heading that fills none of Eq. 8's sectors with this seed's layout is
#: typical; the heading is drawn per seed like the coast's bearing.
HEADING_SEED_OFFSET = 7


@dataclass(frozen=True)
class EstimatorResult:
    """One estimator on the coastal observations, and the mission compensated with it.

    Attributes:
        calibration: Its calibration, None when it refused.
        estimator: How each parameter was obtained ("" for the references and the floor).
        sigmas: Standard errors of (ErrR, ErrP, ErrH), rad (NaN when not given).
        refusal: Why it gave no calibration ("" when it did).
        after: The mission's residuals after compensation (empty when refused).
    """

    calibration: Calibration | None
    estimator: str
    sigmas: tuple[float, float, float]
    refusal: str
    after: Residuals


@dataclass(frozen=True)
class CoastalCalibration:
    """Step 4's result.

    Attributes:
        run: The coastal pre-mission recording.
        mission: The mission segment compensated with each estimator.
        record: The configured estimator's stored record.
        true_mean_error: The recording's true mean attitude error, rad.
        results: Estimator name (`COASTAL_ESTIMATORS`) → its result.
        before: The mission's residuals without compensation.
    """

    run: SimulatedRun
    mission: SimulatedRun
    record: CalibrationRecord
    true_mean_error: tuple[float, float, float]
    results: dict[str, EstimatorResult]
    before: Residuals


_NAN3 = (float("nan"), float("nan"), float("nan"))


def _result(
    mission: SimulatedRun,
    calibration: Calibration | None,
    estimator: str,
    sigmas: tuple[float, float, float],
    refusal: str = "",
) -> EstimatorResult:
    after = (
        truth_residuals(mission, compensate_run(mission, calibration), raw=False)
        if calibration is not None
        else Residuals(np.empty(0), np.empty(0), np.empty(0))
    )
    return EstimatorResult(calibration, estimator, sigmas, refusal, after)


def run_coastal(
    options: DemoOptions, index: int, bag_dir: Path, db: RegressionDatabase
) -> CoastalCalibration:
    """Simulate the coastal recording and a mission segment, calibrate, compensate, compare."""
    seed = options.scenario_seed(index)
    heading = float(np.random.default_rng(seed + HEADING_SEED_OFFSET).uniform(0.0, 360.0))
    run = simulate_run(
        "coastal-pre-mission",
        bag_dir,
        kind="pre_mission",
        layout="coastal",
        sea_state=options.premission_sea_state,
        duration_s=options.coastal_duration_s,
        seed=seed,
        heading_deg=heading,
        power_on_s=options.warm_up_s,
    )
    mission = simulate_run(
        "coastal-mission",
        bag_dir,
        kind="mission",
        sea_state=options.mission_sea_state,
        duration_s=options.mission_duration_s,
        seed=options.scenario_seed(index + 1),
        power_on_s=options.warm_up_s + options.coastal_duration_s + options.mission_gap_s,
        mission_segments=1,
    )
    data, settings = run.data, run.settings
    observations = observe_targets(
        data.theodolite,
        data.attitude,
        station_track(data.gps1, data.gps2, data.attitude, settings),
        settings,
    )
    gps = paired_gps_epochs(data.gps1, data.gps2, data.attitude)
    conditions = conditions_of(
        sea_state_of(data.attitude),
        source="pre_mission",
        power_on_s=options.warm_up_s + 0.5 * options.coastal_duration_s,
        sea_state_code=options.premission_sea_state,
    )
    results: dict[str, EstimatorResult] = {}
    try:
        paper = regress(observations, settings, gps, estimator="segmented").result
    except SegmentShortfallError as err:
        short = ", ".join(name for name, *_ in err.shortfalls)
        why = f"Eq. 8 segments {short} empty (no target in their sectors)"
        results["segmented"] = _result(mission, None, "segmented", _NAN3, why)
    else:  # the layout filled every segment after all (another seed): the paper's result
        model = AttitudeErrorModel.from_estimate(paper, "segmented")
        results["segmented"] = _result(mission, model, "segmented", paper.sigmas)
    try:
        outcome = regress(observations, settings, gps)
    except EstimationError as err:
        record = failed_record(str(err), conditions, samples=len(observations))
        results["auto"] = _result(mission, None, "", _NAN3, str(err))
    else:
        record = record_from_outcome(outcome, decision="accepted", conditions=conditions)
        results["auto"] = _result(mission, record, outcome.result.estimator, outcome.result.sigmas)
    db.store(record, campaign=CAMPAIGN, run=run.name)
    try:
        joint = regress(observations, settings, gps, estimator="joint").result
    except EstimationError as err:
        results["joint"] = _result(mission, None, "joint", _NAN3, str(err))
    else:
        results["joint"] = _result(
            mission, AttitudeErrorModel.from_estimate(joint, "joint"), "joint", joint.sigmas
        )
    obs = observations.observations
    try:
        if obs is None:
            raise EstimationError("no usable observation")
        ols = conventional_regression(obs)
    except EstimationError as err:
        results["conventional"] = _result(mission, None, "", _NAN3, str(err))
    else:
        results["conventional"] = _result(
            mission,
            AttitudeErrorModel.from_estimate(ols, "conventional"),
            "",
            ols.stddev.as_tuple(),
        )
    results["floor"] = _result(mission, floor_model(mission), "", _NAN3)
    truth = floor_model(run)
    return CoastalCalibration(
        run=run,
        mission=mission,
        record=record,
        true_mean_error=(truth.err_roll, truth.err_pitch, truth.err_heading),
        results=results,
        before=truth_residuals(mission, compensate_run(mission, None), raw=True),
    )
