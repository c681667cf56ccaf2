"""A mission's own motion terms as a regression-database record (METHOD.md §6, §10).

The terms an in-mission estimate measured are stored beside the calibrations, with
the conditions they were measured in (Ks of Eq. 13 from the mission's own motion,
the ship's mean heading and speed), so that Eq. 14's motion trend can use them and a
later pre-mission check can compare a new calibration's terms with them
(:func:`theodolite_comp.procedure.regression_history.stored_terms`). The record's
decision is "in_mission": never in force, and its constants (the calibration's,
carried: a mission cannot observe them) never enter Eq. 14's constants.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.compensation import Calibration
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.sea_state import estimate_sea_state
from theodolite_comp.procedure.calibration import conditions_of
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.procedure.in_mission import InMissionReport, MotionLog

#: The campaign mission records are stored under (one run each).
MISSION_CAMPAIGN = "missions"

#: Estimator name of an in-mission record.
IN_MISSION_ESTIMATOR = "in-mission"

#: The step over which the log's speed is taken, s.
SPEED_STEP_S = 10.0


def mission_conditions(log: MotionLog, *, ship_id: str = "", device_id: str = "") -> Conditions:
    """Ks and the swing (Eq. 13), the mean heading and speed of a mission's motion log."""
    t_ns, attitude, position = log.arrays()
    heading = speed = None
    if t_ns.size:
        h = attitude[:, 2]
        mean = math.degrees(math.atan2(float(np.mean(np.sin(h))), float(np.mean(np.cos(h)))))
        heading = mean % 360.0
        if heading >= 360.0:  # -1e-15 % 360 rounds to 360
            heading = 0.0
        t = (t_ns - t_ns[0]) * 1e-9
        step = max(1, round(SPEED_STEP_S / max(float(np.median(np.diff(t))), 1e-3)))
        if t.size > step and np.all(np.isfinite(position[:, :2])):
            dt = t[step:] - t[:-step]
            dist = np.hypot(*(position[step:, :2] - position[:-step, :2]).T)
            speed = float(np.median(dist / np.maximum(dt, 1e-9)))
    try:
        t = (t_ns - t_ns[0]) * 1e-9 if t_ns.size else t_ns.astype(np.float64)
        sea = estimate_sea_state(t, attitude[:, 0], attitude[:, 1])
        conditions = conditions_of(sea, source="mission", ship_id=ship_id, device_id=device_id)
    except (EstimationError, InputError):
        conditions = Conditions(source="mission", ship_id=ship_id, device_id=device_id)
    return dataclasses.replace(conditions, heading_deg=heading, speed_mps=speed)


def mission_record_id(calibration_id: str, first_ns: int, last_ns: int, samples: int) -> str:
    """A stable id: the same calibration over the same measurements gives the same id."""
    digest = hashlib.sha256(f"{calibration_id}|{first_ns}|{last_ns}|{samples}".encode()).hexdigest()
    return f"mission-{digest[:16]}"


def mission_record(
    report: InMissionReport,
    calibration: Calibration,
    conditions: Conditions,
    *,
    calibration_id: str,
    stamp_ns: int,
) -> CalibrationRecord:
    """The record of a mission's in-mission estimate (module docstring).

    Args:
        report: The estimator's report (its estimate over the mission).
        calibration: The calibration in force during the mission (its constants and clock
            offset are carried).
        conditions: The mission's (:func:`mission_conditions`).
        calibration_id: The record's id (:func:`mission_record_id`).
        stamp_ns: When the mission's data ended, ns since the epoch.
    """
    e = report.estimate
    reference = getattr(getattr(calibration, "motion", None), "reference", (0.0, 0.0))
    motion = e.motion_model((float(reference[0]), float(reference[1])))
    covariance = None
    if motion.terms:
        where = [e.terms.index(t) for t in motion.terms]
        covariance = ParameterCovariance.of(motion.terms, e.covariance[np.ix_(where, where)])
    nan = math.nan
    scatter = e.scatter or (nan, nan)
    message = (
        f"in-mission motion terms under {calibration.calibration_id}: {e.status}; "
        f"{report.windows_used} trend windows, {report.samples_used} measurements; "
        f"freed {', '.join(e.freed) or 'none'}; unexplained scatter "
        f"{scatter[0] / ARCSEC:.2f}″ A, {scatter[1] / ARCSEC:.2f}″ E; "
        "the constants are the calibration's"
    )
    return CalibrationRecord(
        calibration_id=calibration_id,
        decision="in_mission",
        err_roll=float(calibration.err_roll),
        err_pitch=float(calibration.err_pitch),
        err_heading=float(calibration.err_heading),
        fusion_roll=nan,
        fusion_pitch=nan,
        sea_state_ks=conditions.ks if conditions.ks is not None else nan,
        rms_azimuth_before=nan,
        rms_elevation_before=nan,
        rms_azimuth_after=nan,
        rms_elevation_after=nan,
        samples=report.samples_used,
        message=message,
        stamp_ns=stamp_ns,
        conditions=conditions,
        estimator=IN_MISSION_ESTIMATOR,
        covariance=covariance,
        time_offset=float(getattr(calibration, "time_offset", 0.0)),
        motion=motion if motion.terms else None,
        motion_selection="\n".join(e.describe_terms()),
    )
