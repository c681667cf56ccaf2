"""The report's numbers as a JSON document (arcseconds unless named otherwise).

One function a section, in the order of the printed report
(:func:`theodolite_comp.demo.report.report_text`); the keys are the document's
format :data:`~theodolite_comp.demo.report.REPORT_FORMAT`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from theodolite_comp.demo.campaign import SwingTableRun
from theodolite_comp.demo.clock_offset_stage import ClockOffsetResult
from theodolite_comp.demo.coastal_stage import CoastalCalibration
from theodolite_comp.demo.evaluate import ESTIMATORS
from theodolite_comp.demo.flexure_stage import FlexureResult
from theodolite_comp.demo.mission import MissionSegment
from theodolite_comp.demo.pre_mission_stage import PreMissionResult
from theodolite_comp.demo.report import (
    PAPER_SWING_TABLE_FACTOR,
    REPORT_FORMAT,
    ReportInputs,
    checks_of,
    mission_sea_state,
)
from theodolite_comp.method.angles import to_arcsec
from theodolite_comp.procedure.in_mission import in_mission_json


def _record_json(record: Any) -> dict[str, Any] | None:
    return None if record is None else dict(record.to_json_dict())


def _calibration_json(cal: Any) -> dict[str, Any] | None:
    if cal is None:
        return None
    return {
        "calibration_id": str(cal.calibration_id),
        "err_roll_arcsec": float(to_arcsec(cal.err_roll)),
        "err_pitch_arcsec": float(to_arcsec(cal.err_pitch)),
        "err_heading_arcsec": float(to_arcsec(cal.err_heading)),
    }


def _arcsec_list(values: Sequence[float]) -> list[float]:
    return [float(to_arcsec(v)) for v in values]


def swing_runs_json(swing: Sequence[SwingTableRun]) -> list[dict[str, Any]]:
    """Section 1: every swing-table run, its stored record and its residuals."""
    return [
        {
            "name": r.run.name,
            "sea_state": r.sea_state,
            "seed": r.run.scenario.config.seed,
            "ks": r.record.sea_state_ks,
            "power_on_s": r.power_on_s,
            "samples": len(r.evaluation.before),
            "record": _record_json(r.record),
            "calibrations": {k: _calibration_json(v) for k, v in r.calibrations.items()},
            "ols_condition_number": r.references.condition_number,
            "rms_before_arcsec": list(r.evaluation.before.rms_arcsec),
            "rms_after_arcsec": {k: list(v.rms_arcsec) for k, v in r.evaluation.after.items()},
        }
        for r in swing
    ]


def _extrapolation_json(call: Any) -> dict[str, Any]:
    """One Eq. 14 extrapolation the pre-mission decision asked for (value and its s.e.)."""
    value = call.value
    return {
        "ks": call.ks,
        "power_on_s": call.power_on_s,
        "error": call.error,
        "points": value.points if value else None,
        "err_arcsec": (_arcsec_list(value.errors.as_tuple()) if value else None),
        "se_arcsec": (_arcsec_list(value.stddev.as_tuple()) if value else None),
    }


def pre_mission_json(pre: PreMissionResult) -> dict[str, Any]:
    """Section 2: the pre-mission decision, its records and extrapolations."""
    truth = pre.run.scenario.truth
    return {
        "decision": pre.decision,
        "message": pre.machine.message,
        "seed": pre.run.scenario.config.seed,
        "true_ks": truth.ks,
        "true_mean_error_arcsec": _arcsec_list(truth.mean_error),
        "window_s": pre.window_s,
        "min_samples": pre.min_samples,
        "failures": list(pre.machine.failures),
        "records": [_record_json(r) for r in pre.machine.records],
        "extrapolations": [_extrapolation_json(c) for c in pre.extrapolations],
        "calibrations": {k: _calibration_json(v) for k, v in pre.calibrations.items()},
    }


def mission_json(mission: Sequence[MissionSegment]) -> list[dict[str, Any]]:
    """Section 3: the mission segments and the calibrations they were compensated with."""
    return [
        {
            "number": m.number,
            "seed": m.run.scenario.config.seed,
            "heading_deg": m.run.scenario.config.heading_deg,
            "power_on_s": m.power_on_s,
            "ks": mission_sea_state(m).ks,
            "samples": len(m.evaluation.before),
            "invalid": m.evaluation.invalid,
            "calibration_in_force": m.in_force.calibration_id if m.in_force else None,
            "calibrations": {k: _calibration_json(v) for k, v in m.calibrations.items()},
        }
        for m in mission
    ]


def coastal_json(coastal: CoastalCalibration) -> dict[str, Any]:
    """Section 5: the coastal layout and each estimator's calibration and mission residuals."""
    return {
        "heading_deg": coastal.run.scenario.config.heading_deg,
        "targets": [t.target_id for t in coastal.run.scenario.targets],
        "true_mean_error_arcsec": _arcsec_list(coastal.true_mean_error),
        "record": _record_json(coastal.record),
        "rms_before_arcsec": list(coastal.before.rms_arcsec),
        "estimators": {
            name: {
                "calibration": _calibration_json(r.calibration),
                "estimator": r.estimator,
                "sigma_arcsec": _arcsec_list(r.sigmas),
                "refusal": r.refusal,
                "rms_after_arcsec": list(r.after.rms_arcsec),
            }
            for name, r in coastal.results.items()
        },
    }


def clock_offset_json(clock: ClockOffsetResult) -> dict[str, Any]:
    """Section 6: the true offset, and each case's estimate and mission residuals."""
    return {
        "true_s": clock.time_offset,
        "rms_before_arcsec": list(clock.before.rms_arcsec),
        "synchronised_floor_arcsec": list(clock.floor.rms_arcsec),
        "cases": {
            name: {
                "time_offset_s": case.outcome.time_offset if case.outcome else None,
                "time_offset_stddev_s": (
                    case.outcome.result.time_offset_stddev if case.outcome else None
                ),
                "refusal": case.refusal,
                "rms_after_arcsec": list(case.after.rms_arcsec),
            }
            for name, case in (
                ("estimated", clock.estimated),
                ("ignored", clock.ignored),
                ("configured", clock.configured),
            )
        },
    }


def flexure_json(flexure: FlexureResult) -> dict[str, Any]:
    """Section 7: the flexure's phases, and the mission compensated three ways."""
    return {
        "phase_deg": {"calibration": flexure.phases_deg[0], "mission": flexure.phases_deg[1]},
        "calibration_terms": list(flexure.calibration.motion.terms)
        if flexure.calibration.motion
        else [],
        "rms_before_arcsec": list(flexure.before.rms_arcsec),
        "floor_arcsec": list(flexure.floor.rms_arcsec),
        "rms_after_arcsec": {
            "constant": list(flexure.constant.rms_arcsec),
            "calibration_terms": list(flexure.terms.rms_arcsec),
            "in_mission": list(flexure.in_mission.rms_arcsec),
        },
        "in_mission": in_mission_json(flexure.report),
    }


def report_json(inputs: ReportInputs) -> dict[str, Any]:
    """The report's numbers as a JSON document (arcseconds unless named otherwise)."""
    return {
        "format": REPORT_FORMAT,
        "options": asdict(inputs.options),
        "elapsed_s": inputs.elapsed_s,
        "outputs": list(inputs.outputs),
        "estimators": list(ESTIMATORS),
        "table_1": [r.to_json() for r in inputs.rows],
        "checks": asdict(checks_of(inputs.rows)),
        "paper_swing_table_factor": PAPER_SWING_TABLE_FACTOR,
        "swing_table_runs": swing_runs_json(inputs.swing),
        "pre_mission": pre_mission_json(inputs.pre),
        "mission_segments": mission_json(inputs.mission),
        "coastal": coastal_json(inputs.coastal),
        "clock_offset": clock_offset_json(inputs.clock),
        "flexure": flexure_json(inputs.flexure),
    }
