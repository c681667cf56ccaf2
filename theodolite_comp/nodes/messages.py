"""Conversions between the method's records and the ROS messages (no method here)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from builtin_interfaces.msg import Time

from theodolite_comp.errors import InputError
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.calibration_record import (
    IN_FORCE_DECISIONS,
    RECORD_FIELD_KINDS,
    CalibrationRecord,
)
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CalibrationState,
)

if TYPE_CHECKING:  # (the calibration node's procedure: the other nodes need not import it)
    from theodolite_comp.procedure.pre_mission_batches import BatchPreMission


def time_from_ns(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def _finite_or_zero(value: float) -> float:
    """A clock offset from a message: 0 when it is not a finite number (not known)."""
    return float(value) if math.isfinite(value) else 0.0


def _or_nan(value: float | None) -> float:
    return math.nan if value is None else float(value)


def record_to_result(record: CalibrationRecord, frame_id: str = "") -> CalibrationResult:
    """The CONTRACT CalibrationResult of a stored record (same field names)."""
    msg = CalibrationResult()
    msg.header.stamp = time_from_ns(record.stamp_ns)
    msg.header.frame_id = frame_id
    # The CONTRACT fields of the record and the message share their names.
    for name, kind in RECORD_FIELD_KINDS.items():
        if kind == "float":
            setattr(msg, name, float(getattr(record, name)))
    msg.calibration_id, msg.decision, msg.message = (
        record.calibration_id,
        record.decision,
        record.message,
    )
    msg.samples = int(record.samples)
    msg.err_roll_stddev = _or_nan(record.err_roll_stddev)
    msg.err_pitch_stddev = _or_nan(record.err_pitch_stddev)
    msg.err_heading_stddev = _or_nan(record.err_heading_stddev)
    msg.estimator = record.estimator
    msg.condition_number = _or_nan(record.condition_number)
    if record.covariance is not None:
        msg.covariance_parameters = list(record.covariance.parameters)
        msg.covariance = list(record.covariance.matrix)
    if record.motion is not None:
        msg.motion_terms = list(record.motion.terms)
        msg.motion_coefficients = list(record.motion.coefficients)
        msg.motion_centres = list(record.motion.centres)
        msg.motion_reference = list(record.motion.reference)
    return msg


def _motion_of(msg: Any) -> MotionModel | None:
    """The motion terms a CalibrationResult carries (None without; InputError if malformed)."""
    terms = list(getattr(msg, "motion_terms", []))
    if not terms:
        return None
    return MotionModel(
        terms=tuple(terms),
        coefficients=tuple(msg.motion_coefficients),
        centres=tuple(msg.motion_centres),
        reference=tuple(msg.motion_reference),
    )


def result_in_force(msg: Any) -> AttitudeErrorModel | None:
    """The calibration a CalibrationResult puts in force; None if it is not usable."""
    if msg.decision not in IN_FORCE_DECISIONS:
        return None
    values = (msg.err_roll, msg.err_pitch, msg.err_heading)
    if not all(math.isfinite(v) for v in values):
        return None
    covariance = None
    names = list(getattr(msg, "covariance_parameters", []))
    if names:
        try:
            covariance = ParameterCovariance(tuple(names), tuple(msg.covariance))
        except InputError:
            covariance = None  # a malformed covariance: the errors stay usable, σ from the stddevs
    stddevs = [getattr(msg, f"err_{a}_stddev", math.nan) for a in ("roll", "pitch", "heading")]
    # The model keeps one covariance: the stddevs stand in only for a missing one.
    sigmas = stddevs if covariance is None and all(map(math.isfinite, stddevs)) else [None] * 3
    try:
        motion = _motion_of(msg)
    except InputError:
        return None  # terms that cannot be evaluated: not a calibration to compensate with
    return AttitudeErrorModel(
        err_roll=msg.err_roll,
        err_pitch=msg.err_pitch,
        err_heading=msg.err_heading,
        err_roll_stddev=sigmas[0],
        err_pitch_stddev=sigmas[1],
        err_heading_stddev=sigmas[2],
        calibration_id=msg.calibration_id,
        method=getattr(msg, "estimator", "") or "segmented",
        covariance=covariance,
        time_offset=_finite_or_zero(getattr(msg, "time_offset", 0.0)),
        motion=motion,
        rms_azimuth_after=float(msg.rms_azimuth_after),
        rms_elevation_after=float(msg.rms_elevation_after),
    )


def model_of_record(record: CalibrationRecord) -> AttitudeErrorModel:
    """The calibration a stored record puts in force (errors, standard errors, covariance)."""
    ses = (record.err_roll_stddev, record.err_pitch_stddev, record.err_heading_stddev)
    # The model keeps one covariance: the standard errors stand in only for a missing one.
    sigmas = ses if record.covariance is None and None not in ses else (None, None, None)
    return AttitudeErrorModel(
        err_roll=record.err_roll,
        err_pitch=record.err_pitch,
        err_heading=record.err_heading,
        err_roll_stddev=sigmas[0],
        err_pitch_stddev=sigmas[1],
        err_heading_stddev=sigmas[2],
        calibration_id=record.calibration_id,
        method=record.estimator or "segmented",
        covariance=record.covariance,
        time_offset=record.time_offset,
        motion=record.motion,
        rms_azimuth_after=record.rms_azimuth_after,
        rms_elevation_after=record.rms_elevation_after,
    )


def calibration_state(machine: BatchPreMission | None, calibration_id: str) -> CalibrationState:
    """The CONTRACT CalibrationState of the procedure (unstamped), "idle" before any."""
    msg = CalibrationState()
    if machine is None:
        msg.state, msg.message = "idle", "no calibration started"
        return msg
    msg.calibration_id = calibration_id
    msg.state = machine.state.value
    msg.progress = float(machine.progress)
    msg.attempt = machine.attempt
    msg.max_attempts = machine.config.max_attempts
    msg.samples = machine.samples
    msg.message = machine.message
    if machine.outcome is not None:
        msg.message = f"{machine.message} [result {machine.outcome.calibration_id}]"
    return msg
