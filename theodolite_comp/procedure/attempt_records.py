"""The records of the pre-mission procedure's attempts (what `PreMission` stores).

An `Attempt` holds one attempt's batches and what was computed from them (Ks,
the regression fj, the extrapolation wt); `AttemptRecords` turns an attempt
and a decision into the `CalibrationRecord` the database keeps, with the
attempt's conditions and fj's details.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sized
from dataclasses import dataclass, field, fields
from typing import Any, Generic, TypeVar

import numpy as np

from theodolite_comp.errors import InputError
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.calibration_record import (
    CalibrationRecord,
    Conditions,
    Decision,
    EstimateDetails,
)

B = TypeVar("B", bound=Sized)


@dataclass(frozen=True)
class RegressionEstimate(EstimateDetails):
    """What the segmented dual regression (Eq. 7-9) returns for one attempt (rad).

    Only the errors (ErrR, ErrP, ErrH) and the sample count are required; the rest
    fills the stored record when known (their standard errors among the details,
    the record's fields).
    """

    errors: AttitudeErrors
    samples: int
    fusion_roll: float = math.nan
    fusion_pitch: float = math.nan
    rms_azimuth_before: float = math.nan
    rms_elevation_before: float = math.nan
    rms_azimuth_after: float = math.nan
    rms_elevation_after: float = math.nan

    def __post_init__(self) -> None:
        for name, value in zip(("roll", "pitch", "heading"), self.errors, strict=True):
            if not math.isfinite(value):
                raise InputError(f"RegressionEstimate.errors.{name}: must be finite")


@dataclass
class Attempt(Generic[B]):
    """One attempt of the procedure: its batches and what was computed from them."""

    number: int
    started: float
    batches: list[B] = field(default_factory=list)
    samples: int = 0
    sea: SeaState | None = None
    ks: float | None = None
    ks_note: str = ""
    estimate: RegressionEstimate | None = None
    power_on_s: float = 0.0
    wt: ExtrapolatedErrors | None = None
    wt_reason: str = ""


@dataclass(frozen=True)
class DecidedErrors:
    """Errors decided other than an attempt's regression (an extrapolation, an Eq. 15 blend).

    Attributes:
        values: (ErrR, ErrP, ErrH) decided, rad.
        se: Their standard errors (None where unknown); None: fj's (a tuple, not an
            AttitudeErrors: each may be unknown).
        rms_after: Residual RMS (azimuth, elevation) after ``values``; None: fj's.
        covariance: Their covariance; None with ``se``: the diagonal of the ``se``
            (correlations unknown).
        motion: Their motion terms; None: fj's.
    """

    values: AttitudeErrors
    se: tuple[float | None, float | None, float | None] | None = None
    rms_after: tuple[float, float] | None = None
    covariance: ParameterCovariance | None = None
    motion: MotionModel | None = None


#: fj's details that fill a record (beyond the errors), NaN when there is no fj.
_MEASURED_DETAILS = (
    "fusion_roll",
    "fusion_pitch",
    "rms_azimuth_before",
    "rms_elevation_before",
    "rms_azimuth_after",
    "rms_elevation_after",
)
_SE_NAMES = ("err_roll_stddev", "err_pitch_stddev", "err_heading_stddev")


class AttemptRecords:
    """Makes the records of attempts under fixed conditions (source, ship, device, sea state).

    Args:
        conditions: Source, ship id, device id and sea state of every record
            (its Ks, swing and power-on fields are ignored: each attempt has its own).
        new_id: Makes calibration ids.
        wall_clock_ns: UTC time for the records' stamps (ns).
    """

    def __init__(
        self,
        conditions: Conditions,
        new_id: Callable[[], str],
        wall_clock_ns: Callable[[], int],
    ) -> None:
        self._conditions = conditions
        self._new_id = new_id
        self._wall_clock_ns = wall_clock_ns

    def record(
        self,
        decision: Decision,
        attempt: Attempt[Any],
        message: str,
        fj: RegressionEstimate | None,
        decided: DecidedErrors | None = None,
    ) -> CalibrationRecord:
        """The record of an attempt: its conditions, the decided errors (rad) and fj's details.

        Args:
            decision: The record's decision.
            attempt: The attempt (its Ks, sea state, power-on time, samples).
            message: Why.
            fj: The attempt's regression, whose details fill the record; None if none.
            decided: The errors decided when they are not fj's; None: fj's errors
                (NaN for a failure without a regression).
        """
        if decided is not None:
            values = decided.values.as_tuple()
        elif fj is not None:
            values = fj.errors.as_tuple()
        else:
            values = (math.nan, math.nan, math.nan)
        details: dict[str, Any] = dict.fromkeys(_MEASURED_DETAILS, math.nan)
        details["samples"] = attempt.samples
        details.update(_regression_details(fj))
        if decided is not None:
            details.update(_decided_details(decided))
        return CalibrationRecord(
            calibration_id=self._new_id(),
            decision=decision,
            err_roll=values[0],
            err_pitch=values[1],
            err_heading=values[2],
            sea_state_ks=math.nan if attempt.ks is None else attempt.ks,
            message=message,
            stamp_ns=self._wall_clock_ns(),
            conditions=self._conditions_of(attempt),
            **details,
        )

    def _conditions_of(self, attempt: Attempt[Any]) -> Conditions:
        """The fixed conditions with the attempt's Ks, swing and power-on time."""
        fixed = self._conditions
        sea = attempt.sea
        return Conditions(
            ks=attempt.ks,
            swing_roll_deg=sea.swing_roll_deg if sea else None,
            swing_pitch_deg=sea.swing_pitch_deg if sea else None,
            swing_period_s=sea.period_s if sea and math.isfinite(sea.period_s) else None,
            power_on_s=attempt.power_on_s,
            source=fixed.source,
            ship_id=fixed.ship_id,
            device_id=fixed.device_id,
            sea_state=fixed.sea_state,
        )


def _regression_details(fj: RegressionEstimate | None) -> dict[str, Any]:
    """fj's details for its record (none without fj)."""
    if fj is None:
        return {}
    names = (*_MEASURED_DETAILS, *(f.name for f in fields(EstimateDetails)))
    details = {name: getattr(fj, name) for name in names}
    details["samples"] = fj.samples
    return details


def _decided_details(decided: DecidedErrors) -> dict[str, Any]:
    """What the decided errors replace of fj's details."""
    details: dict[str, Any] = {}
    if decided.se is not None:
        known = [v if v is not None and math.isfinite(v) else None for v in decided.se]
        details.update(zip(_SE_NAMES, known, strict=True))
        finite = [v for v in known if v is not None]
        details["covariance"] = decided.covariance or (
            ParameterCovariance.of(ATTITUDE_PARAMETERS, np.diag(np.square(finite)))
            if len(finite) == len(known)
            else None
        )
    if decided.rms_after is not None:
        details["rms_azimuth_after"], details["rms_elevation_after"] = decided.rms_after
    if decided.motion is not None:
        details["motion"] = decided.motion
    return details
