"""Step 7: an error at the wave frequency whose phase to the roll changes (METHOD.md §10).

Hull flexure between the INS and the theodolite follows the wave loading, whose
phase to the roll depends on the encounter angle: the simulator's ``flexure`` form,
its phase drawn per run. The pre-mission recording fits motion terms at one phase;
the mission has another. The mission is compensated four ways and held against its
true-bias floor:

* the constant model (the calibration with ``motion_terms: none``);
* the calibration's motion terms as they are (``in_mission: false``): worse than
  the constants, since the relation did not carry over;
* the in-mission estimate (``compensate``'s default, smoothed): the terms measured
  from the tracked aircraft's smooth track, the calibration's as the prior;
* the floor (the mission's own true mean attitude error).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from theodolite_comp.demo.evaluate import Residuals, compensate_run, floor_model, truth_residuals
from theodolite_comp.demo.options import DemoOptions
from theodolite_comp.demo.runs import SimulatedRun, simulate_run
from theodolite_comp.procedure.calibration import (
    conditions_of,
    paired_gps_epochs,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import CompensationOptions, InMissionEstimation
from theodolite_comp.procedure.in_mission import SMOOTHED, InMissionReport, settings_stream
from theodolite_comp.procedure.observations import observe_targets, station_track
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.error_model import ErrorModel, flexure_error_model

#: Sea state of the step (enough motion for the terms to matter).
FLEXURE_SEA_STATE = 4

#: The flexure's phase to the swing in the calibration and in the mission, deg: the wave
#: encounter changed by a third of a turn between them.
PHASES_DEG: tuple[float, float] = (30.0, 150.0)


@dataclass(frozen=True)
class FlexureResult:
    """Step 7's result.

    Attributes:
        run: The pre-mission recording.
        mission: The mission.
        calibration: The calibration (as configured: motion terms on).
        constant: The mission compensated by the constant model.
        terms: By the calibration's motion terms as they are.
        in_mission: By the in-mission estimate (smoothed, as ``compensate``).
        floor: By the mission's true mean attitude error.
        before: Not compensated.
        report: What the in-mission estimate found.
    """

    run: SimulatedRun
    mission: SimulatedRun
    calibration: CalibrationRecord
    constant: Residuals
    terms: Residuals
    in_mission: Residuals
    floor: Residuals
    before: Residuals
    report: InMissionReport

    @property
    def phases_deg(self) -> tuple[float, float]:
        """The flexure's phase to the swing in the calibration and in the mission, deg."""
        phases = (r.scenario.config.errors.motion.phase_deg for r in (self.run, self.mission))
        a, b = (float(p) if p is not None else float("nan") for p in phases)
        return a, b


def _calibrate(run: SimulatedRun, motion_terms: str) -> CalibrationRecord:
    data = run.data
    settings = dataclasses.replace(run.settings, motion_terms=motion_terms)
    track = station_track(data.gps1, data.gps2, data.attitude, settings)
    observations = observe_targets(data.theodolite, data.attitude, track, settings)
    outcome = regress(
        observations, settings, paired_gps_epochs(data.gps1, data.gps2, data.attitude)
    )
    conditions = conditions_of(sea_state_of(data.attitude), source="pre_mission")
    return record_from_outcome(outcome, decision="accepted", conditions=conditions)


def run_flexure(options: DemoOptions, index: int, bag_dir: Path) -> FlexureResult:
    """Simulate the recording and the mission (phases apart), calibrate, compensate four ways."""
    model = flexure_error_model(FLEXURE_SEA_STATE)

    def at_phase(phase_deg: float) -> ErrorModel:
        return dataclasses.replace(
            model, motion=dataclasses.replace(model.motion, phase_deg=phase_deg)
        )

    run = simulate_run(
        "flexure-pre-mission",
        bag_dir,
        kind="pre_mission",
        sea_state=FLEXURE_SEA_STATE,
        errors=at_phase(PHASES_DEG[0]),
        duration_s=options.coastal_duration_s,
        seed=options.scenario_seed(index),
    )
    mission = simulate_run(
        "flexure-mission",
        bag_dir,
        kind="mission",
        sea_state=FLEXURE_SEA_STATE,
        errors=at_phase(PHASES_DEG[1]),
        duration_s=options.mission_duration_s,
        seed=options.scenario_seed(index + 1),
        mission_segments=1,
    )
    constant = _calibrate(run, "none")
    calibration = _calibrate(run, run.settings.motion_terms)
    stream = settings_stream(calibration, mission.settings, keep_windows=True)
    assert stream is not None  # a calibration is in force and the settings turn it on
    data = mission.data
    estimated = compensate_measurements(
        data.theodolite,
        data.attitude,
        calibration,
        CompensationOptions.from_settings(mission.settings),
        InMissionEstimation(
            stream,
            station_track(data.gps1, data.gps2, data.attitude, mission.settings),
            SMOOTHED,
        ),
    )
    return FlexureResult(
        run=run,
        mission=mission,
        calibration=calibration,
        constant=truth_residuals(mission, compensate_run(mission, constant), raw=False),
        terms=truth_residuals(mission, compensate_run(mission, calibration), raw=False),
        in_mission=truth_residuals(mission, estimated, raw=False),
        floor=truth_residuals(mission, compensate_run(mission, floor_model(mission)), raw=False),
        before=truth_residuals(mission, compensate_run(mission, None), raw=True),
        report=stream.report(SMOOTHED),
    )
