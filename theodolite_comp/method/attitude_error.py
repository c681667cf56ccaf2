"""The attitude-error model: a domain object in the spirit of katpoint's PointingModel.

``AttitudeErrorModel`` holds the three constant attitude errors of METHOD.md §3
with their standard errors and the id of the calibration they came from, and
offers the verbs a user thinks in:

* :meth:`~AttitudeErrorModel.offset`: (ErrA, ErrE) at given angles (Eq. 6);
* :meth:`~AttitudeErrorModel.apply`: compensated station angles (Eq. 16, or exact);
* :meth:`~AttitudeErrorModel.reverse`: the deck angles at which the theodolite
  sees a given true station direction (e.g. to point at a surveyed target);
* ``fit_segmented`` / ``fit_conventional`` / ``fit_joint``: estimate it from
  target observations, with standard errors.

Parameters (all rad; an error is measured minus true attitude):

=============  ======  ==========================================================
name           paper   meaning
=============  ======  ==========================================================
err_roll       ErrR    roll error (roll positive starboard down)
err_pitch      ErrP    pitch error (pitch positive bow up)
err_heading    ErrH    heading error (heading clockwise from true north)
=============  ======  ==========================================================
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.compensation import CompensationResult, compensate
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.frames import AnglePair, _station_to_deck
from theodolite_comp.method.joint_regression import conventional_regression, joint_robust_fit
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.partials import angle_errors
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.segmented_regression import segmented_regression
from theodolite_comp.method.validation import (
    azimuth_array,
    broadcast,
    elevation_array,
    finite_scalar,
    roll_array,
)

#: One-line meaning of each parameter (katpoint style).
PARAMETERS: Mapping[str, str] = {
    "err_roll": "ErrR: roll error, measured minus true, rad (roll starboard down positive)",
    "err_pitch": "ErrP: pitch error, measured minus true, rad (pitch bow up positive)",
    "err_heading": "ErrH: heading error, measured minus true, rad (clockwise from north)",
}


class ErrorEstimate(Protocol):
    """What every estimator's result offers (segmented, conventional, joint)."""

    @property
    def err_roll(self) -> float: ...
    @property
    def err_pitch(self) -> float: ...
    @property
    def err_heading(self) -> float: ...
    @property
    def sigma_roll(self) -> float: ...
    @property
    def sigma_pitch(self) -> float: ...
    @property
    def sigma_heading(self) -> float: ...
    @property
    def method(self) -> str: ...


@dataclass(frozen=True)
class AttitudeErrorModel:
    """Constant attitude errors (ErrR, ErrP, ErrH) with standard errors.

    Attributes:
        err_roll: ErrR, rad.
        err_pitch: ErrP, rad.
        err_heading: ErrH, rad.
        sigma_roll: Standard error of ErrR, rad; None when unknown.
        sigma_pitch: Standard error of ErrP, rad; None when unknown.
        sigma_heading: Standard error of ErrH, rad; None when unknown.
        calibration_id: Id of the calibration ("" for a hand-made model).
        method: The estimator that produced it ("segmented", "conventional",
            "joint_robust", or "" when given by hand).
        covariance: Covariance of the parameters, for the compensated angles'
            uncertainty; None = unknown (the standard errors alone, if given).
        time_offset: Clock offset, attitude stamp minus measurement epoch, s
            (METHOD.md §9): the attitude of a measurement is the one stamped
            ``t + time_offset`` (applied by the stream compensation).
        motion: Motion terms of the error (M1,
            :mod:`theodolite_comp.method.motion_terms`): δ per sample is the
            constants plus these; None = the constants only.
        rms_azimuth_after: RMS of the calibration's azimuth residuals after its fit, rad
            (NaN: unknown): what it left unexplained, the least random σ it states.
        rms_elevation_after: The same of the elevation, rad.
    """

    err_roll: float = 0.0
    err_pitch: float = 0.0
    err_heading: float = 0.0
    sigma_roll: float | None = None
    sigma_pitch: float | None = None
    sigma_heading: float | None = None
    calibration_id: str = ""
    method: str = ""
    covariance: ParameterCovariance | None = None
    time_offset: float = 0.0
    motion: MotionModel | None = None
    rms_azimuth_after: float = math.nan
    rms_elevation_after: float = math.nan

    def __post_init__(self) -> None:
        """Require finite errors and finite non-negative sigmas; a covariance from the sigmas."""
        for name in ("err_roll", "err_pitch", "err_heading", "time_offset"):
            object.__setattr__(self, name, finite_scalar(name, getattr(self, name)))
        for name in ("sigma_roll", "sigma_pitch", "sigma_heading"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, finite_scalar(name, value, 0.0, math.inf))
        for name in ("rms_azimuth_after", "rms_elevation_after"):
            value = float(getattr(self, name))
            object.__setattr__(
                self, name, value if math.isfinite(value) and value >= 0 else math.nan
            )
        if not isinstance(self.calibration_id, str):
            raise InputError(f"calibration_id: expected a string, got {self.calibration_id!r}")
        if self.covariance is not None and not isinstance(self.covariance, ParameterCovariance):
            raise InputError(f"covariance: expected a ParameterCovariance, got {self.covariance!r}")
        if self.motion is not None and not isinstance(self.motion, MotionModel):
            raise InputError(f"motion: expected a MotionModel, got {self.motion!r}")
        if self.motion is not None and not self.motion.terms:
            object.__setattr__(self, "motion", None)
        sigmas = (self.sigma_roll, self.sigma_pitch, self.sigma_heading)
        if self.covariance is None and all(v is not None for v in sigmas):
            diagonal = np.diag(np.square(np.array(sigmas, dtype=np.float64)))
            object.__setattr__(
                self, "covariance", ParameterCovariance.of(ATTITUDE_PARAMETERS, diagonal)
            )

    # --- the verbs ---------------------------------------------------------------

    def offset(
        self, A: ArrayLike, E: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike
    ) -> AnglePair:
        """Station-angle errors (ErrA, ErrE) at the given angles, Eq. 6.

        Args:
            A: Deck azimuth, rad.
            E: Deck elevation, rad.
            R: Measured roll, rad.
            P: Measured pitch, rad.
            H: Measured heading, rad (checked; it does not change the offsets,
                since dAH = 1 and dEH = 0).

        Returns:
            ``(ErrA, ErrE)``: to be *subtracted* from (CA, CE), rad.

        Raises:
            InputError: bad angles.
        """
        azimuth_array("H", H)
        return angle_errors(
            A,
            E,
            R,
            P,
            err_roll=self.err_roll,
            err_pitch=self.err_pitch,
            err_heading=self.err_heading,
        )

    def apply(
        self,
        A: ArrayLike,
        E: ArrayLike,
        R: ArrayLike,
        P: ArrayLike,
        H: ArrayLike,
        *,
        method: str = "linearized",
    ) -> CompensationResult:
        """Compensated station angles (Eq. 16, or the exact recomputation).

        Args:
            A: Deck azimuth, rad.
            E: Deck elevation, rad.
            R: Measured roll, rad (NaN: that sample becomes INVALID).
            P: Measured pitch, rad.
            H: Measured heading, rad.
            method: "linearized" or "exact".

        Returns:
            The compensation result (angles, raw angles, correction, status, id).

        Raises:
            InputError: see :func:`theodolite_comp.method.compensation.compensate`.
        """
        return compensate(A, E, R, P, H, calibration=self, method=method)

    def reverse(
        self, CA: ArrayLike, CE: ArrayLike, R: ArrayLike, P: ArrayLike, H: ArrayLike
    ) -> AnglePair:
        """Deck angles (A, E) at which the theodolite sees a true station direction.

        The inverse of :meth:`apply` with ``method="exact"``: with the corrected
        attitude (R - ErrR, P - ErrP, H - ErrH) the inverse transform is closed
        form, so no iteration (unlike katpoint's Newton ``reverse``) is needed.

        Args:
            CA: True azimuth from north, rad.
            CE: True elevation, rad.
            R: Measured roll, rad.
            P: Measured pitch, rad.
            H: Measured heading, rad.

        Returns:
            ``(A, E)`` in the deck frame, rad.

        Raises:
            InputError: bad angles.
        """
        ca, ce, r, p, h = broadcast(
            CA=azimuth_array("CA", CA),
            CE=elevation_array("CE", CE),
            R=roll_array("R", R),
            P=elevation_array("P", P),
            H=azimuth_array("H", H),
        )
        return _station_to_deck(ca, ce, r - self.err_roll, p - self.err_pitch, h - self.err_heading)

    # --- construction ------------------------------------------------------------

    @classmethod
    def from_estimate(cls, estimate: ErrorEstimate, calibration_id: str = "") -> AttitudeErrorModel:
        """The model of an estimator's result (any of the three).

        Args:
            estimate: A segmented, conventional or joint-robust result.
            calibration_id: Id to give the calibration.

        Returns:
            The model, with the estimate's standard errors and method.
        """
        matrix = getattr(estimate, "covariance", None)
        names = getattr(estimate, "parameters", ATTITUDE_PARAMETERS)
        tau = float(getattr(estimate, "time_offset", 0.0))
        motion = getattr(estimate, "motion", None)
        return cls(
            err_roll=estimate.err_roll,
            err_pitch=estimate.err_pitch,
            err_heading=estimate.err_heading,
            sigma_roll=estimate.sigma_roll,
            sigma_pitch=estimate.sigma_pitch,
            sigma_heading=estimate.sigma_heading,
            calibration_id=calibration_id,
            method=estimate.method,
            covariance=None if matrix is None else ParameterCovariance.of(names, matrix),
            time_offset=tau if math.isfinite(tau) else 0.0,
            motion=motion,
        )

    @classmethod
    def fit_segmented(
        cls, obs: Observations, *, calibration_id: str = "", **options: Any
    ) -> AttitudeErrorModel:
        """Fit by the segmented dual regression (Eq. 7-9).

        Args:
            obs: Target observations with residuals.
            calibration_id: Id to give the calibration.
            **options: Passed to
                :func:`theodolite_comp.method.segmented_regression.segmented_regression`
                (fusion_pitch, fusion_roll, eps_roll, eps_pitch, heading_estimator, ...).

        Returns:
            The fitted model with standard errors.

        Raises:
            InputError: bad options.
            SegmentShortfallError: a segment cannot be fitted.
        """
        return cls.from_estimate(segmented_regression(obs, **options), calibration_id)

    @classmethod
    def fit_conventional(cls, obs: Observations, *, calibration_id: str = "") -> AttitudeErrorModel:
        """Fit by ordinary least squares of Eq. 6 (the conventional regression).

        Args:
            obs: Target observations with residuals.
            calibration_id: Id to give the calibration.

        Returns:
            The fitted model with standard errors.

        Raises:
            EstimationError: too few observations or a rank-deficient design.
        """
        return cls.from_estimate(conventional_regression(obs), calibration_id)

    @classmethod
    def fit_joint(
        cls, obs: Observations, *, calibration_id: str = "", **options: Any
    ) -> AttitudeErrorModel:
        """Fit by bounded, weighted, robust least squares of Eq. 6.

        Args:
            obs: Target observations with residuals.
            calibration_id: Id to give the calibration.
            **options: Passed to
                :func:`theodolite_comp.method.joint_regression.joint_robust_fit`.

        Returns:
            The fitted model with standard errors.

        Raises:
            InputError: bad options.
            EstimationError: too few observations, rank-deficient design, solver failure.
        """
        return cls.from_estimate(joint_robust_fit(obs, **options), calibration_id)

    # --- records -------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """Fields under their CONTRACT names (err_roll, ..., calibration_id), rad."""
        out = {f.name: getattr(self, f.name) for f in dataclass_fields(self)}
        if self.covariance is not None:
            out["covariance"] = self.covariance.to_json_dict()
        out["motion"] = None if self.motion is None else self.motion.to_json_dict()
        return out

    @classmethod
    def from_dict(cls, record: Mapping[str, Any]) -> AttitudeErrorModel:
        """The model of a record with CONTRACT field names (e.g. a result JSON).

        Unknown keys (decision, fusion_roll, rms_*, ...) are ignored.

        Args:
            record: Mapping with at least err_roll, err_pitch, err_heading.

        Returns:
            The model.

        Raises:
            InputError: a required field is missing or not a finite number.
        """
        missing = [k for k in ("err_roll", "err_pitch", "err_heading") if k not in record]
        if missing:
            raise InputError(
                f"record: missing field(s) {', '.join(missing)}; expected err_roll, "
                "err_pitch, err_heading in rad"
            )
        fields = (
            "err_roll",
            "err_pitch",
            "err_heading",
            "sigma_roll",
            "sigma_pitch",
            "sigma_heading",
            "calibration_id",
            "method",
            "time_offset",
        )
        values = {k: record[k] for k in fields if k in record}
        for k in ("rms_azimuth_after", "rms_elevation_after"):
            if isinstance(record.get(k), int | float):
                values[k] = float(record[k])
        motion = record.get("motion")
        if isinstance(motion, Mapping):
            values["motion"] = MotionModel.from_json_dict(motion)
        elif isinstance(motion, MotionModel):
            values["motion"] = motion
        covariance = record.get("covariance")
        if isinstance(covariance, Mapping):
            values["covariance"] = ParameterCovariance.from_json_dict(covariance)
        elif isinstance(covariance, ParameterCovariance):
            values["covariance"] = covariance
        return cls(**values)

    def __str__(self) -> str:
        """E.g. ``ErrR = 12.3″ ± 0.4″, ErrP = ..., ErrH = ... [segmented, id abc]``."""

        def one(label: str, value: float, sigma: float | None) -> str:
            text = f"{label} = {value / ARCSEC:.2f}″"
            return text + (f" ± {sigma / ARCSEC:.2f}″" if sigma is not None else "")

        body = ", ".join(
            (
                one("ErrR", self.err_roll, self.sigma_roll),
                one("ErrP", self.err_pitch, self.sigma_pitch),
                one("ErrH", self.err_heading, self.sigma_heading),
            )
        )
        if self.motion is not None:
            body += f", motion terms {self.motion.describe()}"
        ident = f"id {self.calibration_id}" if self.calibration_id else ""
        tags = ", ".join(t for t in (self.method, ident) if t)
        return body + (f" [{tags}]" if tags else "")
