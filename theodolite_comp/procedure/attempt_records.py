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

    Only the three errors and the sample count are required; the rest fills
    the stored record when known.
    """

    err_roll: float
    err_pitch: float
    err_heading: float
    samples: int
    fusion_roll: float = math.nan
    fusion_pitch: float = math.nan
    rms_azimuth_before: float = math.nan
    rms_elevation_before: float = math.nan
    rms_azimuth_after: float = math.nan
    rms_elevation_after: float = math.nan

    def __post_init__(self) -> None:
        for name in ("err_roll", "err_pitch", "err_heading"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"RegressionEstimate.{name}: must be finite")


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
        values: tuple[float, float, float],
        message: str,
        fj: RegressionEstimate | None,
        *,
        se: tuple[float | None, float | None, float | None] | None = None,
        rms_after: tuple[float, float] | None = None,
        covariance: ParameterCovariance | None = None,
        motion: MotionModel | None = None,
    ) -> CalibrationRecord:
        """The record of an attempt: its conditions, the decided errors (rad) and fj's details.

        Args:
            decision: The record's decision.
            attempt: The attempt (its Ks, sea state, power-on time, samples).
            values: (ErrR, ErrP, ErrH) decided, rad (NaN for a failure without numbers).
            message: Why.
            fj: The attempt's regression, whose details fill the record; None if none.
            se: Standard errors of ``values`` when they are not fj's (a blend).
            rms_after: Residual RMS after ``values`` when they are not fj's.
            covariance: Covariance of ``values`` when they are not fj's; with ``se``
                and no covariance, the diagonal of the ``se`` (correlations unknown).
            motion: Motion terms when they are not fj's (an extrapolation, a blend).
        """
        cfg = self._conditions
        sea = attempt.sea
        conditions = Conditions(
            ks=attempt.ks,
            swing_roll_deg=sea.swing_roll_deg if sea else None,
            swing_pitch_deg=sea.swing_pitch_deg if sea else None,
            swing_period_s=sea.period_s if sea and math.isfinite(sea.period_s) else None,
            power_on_s=attempt.power_on_s,
            source=cfg.source,
            ship_id=cfg.ship_id,
            device_id=cfg.device_id,
            sea_state=cfg.sea_state,
        )
        extras: dict[str, Any] = {}
        if fj is not None:
            extras = {
                name: getattr(fj, name)
                for name in (
                    "fusion_roll",
                    "fusion_pitch",
                    "rms_azimuth_before",
                    "rms_elevation_before",
                    "rms_azimuth_after",
                    "rms_elevation_after",
                    *(f.name for f in fields(EstimateDetails)),
                )
            }
            extras["samples"] = fj.samples
        if se is not None:
            for name, value in zip(
                ("err_roll_se", "err_pitch_se", "err_heading_se"), se, strict=True
            ):
                extras[name] = value if value is not None and math.isfinite(value) else None
            known = [extras[n] for n in ("err_roll_se", "err_pitch_se", "err_heading_se")]
            extras["covariance"] = covariance or (
                ParameterCovariance.of(ATTITUDE_PARAMETERS, np.diag(np.square(known)))
                if all(v is not None for v in known)
                else None
            )
        if rms_after is not None:
            extras["rms_azimuth_after"], extras["rms_elevation_after"] = rms_after
        if motion is not None:
            extras["motion"] = motion
        base: dict[str, Any] = {
            "fusion_roll": math.nan,
            "fusion_pitch": math.nan,
            "rms_azimuth_before": math.nan,
            "rms_elevation_before": math.nan,
            "rms_azimuth_after": math.nan,
            "rms_elevation_after": math.nan,
            "samples": attempt.samples,
        }
        base.update(extras)
        return CalibrationRecord(
            calibration_id=self._new_id(),
            decision=decision,
            err_roll=values[0],
            err_pitch=values[1],
            err_heading=values[2],
            sea_state_ks=math.nan if attempt.ks is None else attempt.ks,
            message=message,
            stamp_ns=self._wall_clock_ns(),
            conditions=conditions,
            **base,
        )
