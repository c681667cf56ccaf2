"""Missions whose motion-correlated error the calibration cannot carry over, and their floors.

Shared by the in-mission tests and the benchmark (bench/bench_in_mission.py). The
failing family of issue 20: an attitude error at the wave frequency whose phase to
the measured roll and pitch is drawn per run (``MotionError("flexure")``: hull flexure
between the INS and the theodolite), so that the calibration (one seed) and the
mission (the next) see the same size of error at different phases. Its amplitude is
fixed in arcseconds at every sea state (the gains scale with 1/amplitude of the swing).

Every case calibrates a 10 min pre-mission recording as configured (motion terms on),
then compensates a 5 min mission four ways, each measured against the mission's
truth (never against the code under test):

* ``constant``: the constant model (the calibration with ``motion_terms: none``);
* ``terms``: the calibration's motion terms as they are (``in_mission: false``);
* ``smoothed``: the in-mission estimate, offline (``compensate``'s default);
* ``causal``: the same estimator as the node runs it, judged after its first 2 min;

and states the ratio of each RMS to the constant-bias floor (the mission compensated
with its own true mean attitude error).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.method.angles import angle_difference, to_arcsec
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import INVALID
from theodolite_comp.procedure.calibration import (
    conditions_of,
    record_from_outcome,
    regress,
    sea_state_of,
)
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
    measurement_noise,
)
from theodolite_comp.procedure.in_mission import (
    CAUSAL,
    SMOOTHED,
    InMissionReport,
    settings_stream,
)
from theodolite_comp.procedure.observations import station_track
from theodolite_comp.procedure.stream_compensation import (
    CompensatedBatch,
    compensate_measurements,
)
from theodolite_comp.simulation.error_model import ErrorModel, flexure_error_model
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp.simulation.targets import AircraftTrack

#: How long the causal estimate is given before it is judged, s (issue 20: 2 minutes).
CAUSAL_AFTER_S = 120.0


def flexure_errors(sea_state: int) -> ErrorModel:
    """The failing family at a sea state (``simulation.error_model.flexure_error_model``)."""
    return flexure_error_model(sea_state)


@dataclass(frozen=True)
class Outcome:
    """One way of compensating a mission: its RMS (″) and how well its σ covers the errors."""

    rms: tuple[float, float]
    within_1sigma: tuple[float, float]
    within_2sigma: tuple[float, float]


@dataclass(frozen=True)
class InMissionCase:
    """A calibration and a mission compensated four ways (module docstring)."""

    label: str
    floor: tuple[float, float]
    causal_floor: tuple[float, float]
    outcomes: dict[str, Outcome]
    report: InMissionReport
    calibration: CalibrationRecord

    def ratio(self, way: str, axis: int) -> float:
        """RMS over the constant-bias floor (the causal one over its own span's floor)."""
        floor = self.causal_floor if way == CAUSAL else self.floor
        return self.outcomes[way].rms[axis] / floor[axis]

    def line(self) -> str:
        """One line of figures."""
        parts = [self.label]
        for way in ("constant", "terms", SMOOTHED, CAUSAL):
            parts.append(f"{way} {self.ratio(way, 0):.3f}/{self.ratio(way, 1):.3f}")
        return "  ".join(parts)


def _calibration(pre: ScenarioInputs, motion_terms: str) -> CalibrationRecord:
    settings = dataclasses.replace(pre.settings, motion_terms=motion_terms)
    outcome = regress(pre.observations(), settings, pre.gps_epochs())
    conditions = conditions_of(sea_state_of(pre.attitude), source="pre_mission")
    return record_from_outcome(outcome, decision="accepted", conditions=conditions)


def _outcome(mission: ScenarioInputs, batch: CompensatedBatch, after_s: float = 0.0) -> Outcome:
    th = mission.scenario.theodolite
    r = batch.result
    t = (th.true_time_ns - th.true_time_ns[0]) * 1e-9
    ok = (r.status != INVALID) & (t >= after_s)
    errors = (
        np.abs(angle_difference(r.azimuth[ok], th.ca_true[ok])),
        np.abs(r.elevation[ok] - th.ce_true[ok]),
    )
    sigmas = (r.azimuth_stddev[ok], r.elevation_stddev[ok])
    rms = tuple(float(np.sqrt(np.mean(to_arcsec(e) ** 2))) for e in errors)
    one = tuple(float(np.mean(e <= s)) for e, s in zip(errors, sigmas, strict=True))
    two = tuple(float(np.mean(e <= 2.0 * s)) for e, s in zip(errors, sigmas, strict=True))
    return Outcome(rms, one, two)  # type: ignore[arg-type]


def _floor_after(mission: ScenarioInputs, after_s: float) -> tuple[float, float]:
    """The constant-bias floor over the measurements after ``after_s`` (at the true epochs)."""
    roll, pitch, heading = (float(v) for v in mission.true_mean_error())
    tau = -mission.scenario.config.clock_offset_s
    floor = AttitudeErrorModel(roll, pitch, heading, calibration_id="floor", time_offset=tau)
    return _outcome(mission, mission.compensate(floor), after_s).rms


def run_in_mission_case(
    sea_state: int,
    seed: int,
    *,
    layout: str = "planned",
    underway: bool = False,
    errors: ErrorModel | None = None,
    mission_errors: ErrorModel | None = None,
    aircraft: AircraftTrack | None = None,
    pre_s: float = 600.0,
    mission_s: float = 300.0,
    **scenario: Any,
) -> InMissionCase:
    """Calibrate (seed), then compensate a mission (seed + 1) four ways (module docstring);
    ``scenario``: more settings of both recordings (a clock offset, a recorded motion)."""
    model = errors or flexure_errors(sea_state)
    heading = float(np.random.default_rng(seed).uniform(0.0, 360.0))
    pre = scenario_inputs(
        simulate(
            kind="pre_mission",
            sea_state=sea_state,
            duration_s=pre_s,
            seed=seed,
            layout=layout,
            heading_deg=heading,
            underway=underway,
            errors=model,
            **scenario,
        )
    )
    mission = scenario_inputs(
        simulate(
            kind="mission",
            sea_state=sea_state,
            duration_s=mission_s,
            seed=seed + 1,
            errors=mission_errors or model,
            aircraft=aircraft or AircraftTrack(),
            **scenario,
        )
    )
    constant = _calibration(pre, "none")
    calibration = _calibration(pre, pre.settings.motion_terms)
    noise = measurement_noise(mission.settings)
    track = station_track(mission.gps1, mission.gps2, mission.attitude, mission.settings)
    outcomes = {
        "constant": _outcome(mission, mission.compensate(constant)),
        "terms": _outcome(mission, mission.compensate(calibration)),
    }
    report = None
    for way in (SMOOTHED, CAUSAL):
        stream = settings_stream(calibration, mission.settings, keep_windows=True)
        assert stream is not None
        batch = compensate_measurements(
            mission.theodolite,
            mission.attitude,
            calibration,
            CompensationOptions(noise=noise),
            InMissionEstimation(stream, track, way),
        )
        outcomes[way] = _outcome(mission, batch, CAUSAL_AFTER_S if way == CAUSAL else 0.0)
        if way == SMOOTHED:
            report = stream.report(SMOOTHED)
    assert report is not None
    label = f"ss{sea_state} {layout} {'underway' if underway else 'moored'} seed {seed}"
    return InMissionCase(
        label,
        mission.floor_rms_arcsec(time_offset=-mission.scenario.config.clock_offset_s),
        _floor_after(mission, CAUSAL_AFTER_S),
        outcomes,
        report,
        calibration,
    )
