"""The attitude-error model: a domain object in the spirit of katpoint's PointingModel.

``AttitudeErrorModel`` holds the three constant attitude errors of METHOD.md §3
with their standard errors and the id of the calibration they came from, and
offers the verbs a user thinks in:

* :meth:`~AttitudeErrorModel.fit`: estimate it from target observations by the
  production estimator (:func:`~theodolite_comp.method.estimator_choice.estimate_attitude_errors`:
  the paper's method or what the geometry determines, the clock offset, motion terms);
* :meth:`~AttitudeErrorModel.offset`: (ErrA, ErrE) at given angles (Eq. 6);
* :meth:`~AttitudeErrorModel.apply`: compensated station angles (Eq. 16, or exact),
  with the attitude rates a model with motion terms needs;
* :meth:`~AttitudeErrorModel.reverse`: the deck angles at which the theodolite
  sees a given true station direction (e.g. to point at a surveyed target);
* ``fit_segmented`` / ``fit_conventional`` / ``fit_joint``: one estimator each
  (the paper's, ordinary and robust least squares), for comparisons.

The model keeps one covariance over its parameters; the standard errors
``err_roll_stddev`` ... are read from it. docs/python_api.md shows a session.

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
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.method.attitude import AttitudeDerivatives
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.compensation import (
    CompensationResult,
    MeasurementNoise,
    RandomError,
    compensate,
)
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.estimator_choice import estimate_attitude_errors
from theodolite_comp.method.frames import AnglePair, _station_to_deck
from theodolite_comp.method.joint_regression import conventional_regression, joint_robust_fit
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.partials import _angle_errors, angle_errors
from theodolite_comp.method.residuals import Observations, chunk_bounds, rms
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
    def errors(self) -> AttitudeErrors: ...
    @property
    def stddev(self) -> AttitudeErrors: ...
    @property
    def method(self) -> str: ...


#: The axes of the three errors, in covariance order (``err_<axis>``, ``err_<axis>_stddev``).
ERROR_AXES: tuple[str, str, str] = ("roll", "pitch", "heading")

#: The standard errors' keys in dicts written before they were called ``*_stddev``.
_EARLIER_SIGMAS: frozenset[str] = frozenset(f"sigma_{a}" for a in ERROR_AXES)

#: A record's fields (:meth:`AttitudeErrorModel.to_dict`), in CONTRACT order.
RECORD_FIELDS: tuple[str, ...] = (
    *(f"err_{a}" for a in ERROR_AXES),
    *(f"err_{a}_stddev" for a in ERROR_AXES),
    "calibration_id",
    "method",
    "covariance",
    "time_offset",
    "motion",
    "rms_azimuth_after",
    "rms_elevation_after",
)

#: Relative disagreement tolerated between a standard error given and the covariance's.
SIGMA_TOLERANCE: float = 1e-6


def _one_covariance(
    sigmas: Mapping[str, float | None], covariance: ParameterCovariance | None
) -> ParameterCovariance | None:
    """The model's one covariance: the one given (each sigma given beside it must be its
    own), else the diagonal of three standard errors, else None."""
    given = {
        name: finite_scalar(name, value, 0.0, math.inf)
        for name, value in sigmas.items()
        if value is not None
    }
    if covariance is not None:
        for name, value in given.items():
            parameter = name.removesuffix("_stddev")
            own = covariance.sigma(parameter) if parameter in covariance.parameters else None
            if own is None or not math.isclose(value, own, rel_tol=SIGMA_TOLERANCE, abs_tol=1e-15):
                raise InputError(
                    f"{name}: {value!r} is not the covariance's standard error of {parameter} "
                    f"({own!r}); give the covariance alone"
                )
        return covariance
    if not given:
        return None
    if len(given) < len(sigmas):
        missing = ", ".join(n for n in sigmas if n not in given)
        raise InputError(f"{missing}: missing; give all three standard errors, or a covariance")
    diagonal = np.diag(np.square(np.array(list(given.values()), dtype=np.float64)))
    return ParameterCovariance.of(ATTITUDE_PARAMETERS, diagonal)


@dataclass(frozen=True, init=False)
class AttitudeErrorModel:
    """Constant attitude errors (ErrR, ErrP, ErrH), their covariance, and motion terms.

    Attributes:
        err_roll: ErrR, rad.
        err_pitch: ErrP, rad.
        err_heading: ErrH, rad.
        calibration_id: Id of the calibration ("" for a hand-made model).
        method: The estimator that produced it ("segmented", "one-sided", "joint",
            "conventional", "joint_robust", or "" when given by hand).
        covariance: Covariance of the parameters (the three errors, then the clock
            offset and the motion terms when estimated), for the standard errors and
            the compensated angles' uncertainty; None = unknown.
        time_offset: Clock offset, attitude stamp minus measurement epoch, s
            (METHOD.md §9): the attitude of a measurement is the one stamped
            ``t + time_offset`` (applied by the stream compensation).
        motion: Motion terms of the error (M1,
            :mod:`theodolite_comp.method.motion_terms`): δ per sample is the
            constants plus these; None = the constants only.
        rms_azimuth_after: RMS of the calibration's azimuth residuals after its fit, rad
            (NaN: unknown): what it left unexplained, the least random σ it states.
        rms_elevation_after: The same of the elevation, rad.

    The standard errors ``err_roll_stddev``, ``err_pitch_stddev``, ``err_heading_stddev`` are
    read from the covariance (None without one).
    """

    # Three fields, not one AttitudeErrors: the public, katpoint-like API mirrors the record.
    err_roll: float = 0.0
    err_pitch: float = 0.0
    err_heading: float = 0.0
    calibration_id: str = ""
    method: str = ""
    covariance: ParameterCovariance | None = None
    time_offset: float = 0.0
    motion: MotionModel | None = None
    rms_azimuth_after: float = math.nan
    rms_elevation_after: float = math.nan

    def __init__(
        self,
        err_roll: float = 0.0,
        err_pitch: float = 0.0,
        err_heading: float = 0.0,
        *,
        err_roll_stddev: float | None = None,
        err_pitch_stddev: float | None = None,
        err_heading_stddev: float | None = None,
        calibration_id: str = "",
        method: str = "",
        covariance: ParameterCovariance | None = None,
        time_offset: float = 0.0,
        motion: MotionModel | None = None,
        rms_azimuth_after: float = math.nan,
        rms_elevation_after: float = math.nan,
    ) -> None:
        """Check the values; the covariance is the one given, else that of three sigmas.

        Args:
            err_roll: ErrR, rad.
            err_pitch: ErrP, rad.
            err_heading: ErrH, rad.
            err_roll_stddev: Standard error of ErrR, rad: with the other two and no
                covariance, a diagonal covariance; beside a covariance, it must be
                the covariance's own (so that the two cannot disagree).
            err_pitch_stddev: Standard error of ErrP, rad.
            err_heading_stddev: Standard error of ErrH, rad.
            calibration_id: See the class attributes (and the rest).
            method: The estimator.
            covariance: The parameters' covariance.
            time_offset: Clock offset, s.
            motion: Motion terms (empty: None).
            rms_azimuth_after: Residual RMS after the fit, rad (not finite or < 0: NaN).
            rms_elevation_after: The same of the elevation, rad.

        Raises:
            InputError: a non-finite error or offset, a negative or non-finite sigma,
                one or two sigmas without a covariance, a sigma that is not the
                covariance's, or a field of the wrong type.
        """
        for name, value in (
            ("err_roll", err_roll),
            ("err_pitch", err_pitch),
            ("err_heading", err_heading),
            ("time_offset", time_offset),
        ):
            object.__setattr__(self, name, finite_scalar(name, value))
        for name, value in (
            ("rms_azimuth_after", rms_azimuth_after),
            ("rms_elevation_after", rms_elevation_after),
        ):
            rms_value = float(value)
            ok = math.isfinite(rms_value) and rms_value >= 0
            object.__setattr__(self, name, rms_value if ok else math.nan)
        if not isinstance(calibration_id, str):
            raise InputError(f"calibration_id: expected a string, got {calibration_id!r}")
        if covariance is not None and not isinstance(covariance, ParameterCovariance):
            raise InputError(f"covariance: expected a ParameterCovariance, got {covariance!r}")
        if motion is not None and not isinstance(motion, MotionModel):
            raise InputError(f"motion: expected a MotionModel, got {motion!r}")
        object.__setattr__(self, "calibration_id", calibration_id)
        object.__setattr__(self, "method", method)
        object.__setattr__(self, "motion", motion if motion is not None and motion.terms else None)
        sigmas = {
            "err_roll_stddev": err_roll_stddev,
            "err_pitch_stddev": err_pitch_stddev,
            "err_heading_stddev": err_heading_stddev,
        }
        object.__setattr__(self, "covariance", _one_covariance(sigmas, covariance))

    @property
    def errors(self) -> AttitudeErrors:
        """(ErrR, ErrP, ErrH) as one value, rad."""
        return AttitudeErrors(self.err_roll, self.err_pitch, self.err_heading)

    @property
    def err_roll_stddev(self) -> float | None:
        """Standard error of ErrR, rad, from the covariance (None: unknown)."""
        return self._sigma("err_roll")

    @property
    def err_pitch_stddev(self) -> float | None:
        """Standard error of ErrP, rad (None: unknown)."""
        return self._sigma("err_pitch")

    @property
    def err_heading_stddev(self) -> float | None:
        """Standard error of ErrH, rad (None: unknown)."""
        return self._sigma("err_heading")

    def _sigma(self, name: str) -> float | None:
        known = self.covariance
        return known.sigma(name) if known is not None and name in known.parameters else None

    # --- the verbs ---------------------------------------------------------------

    def offset(
        self,
        A: ArrayLike,
        E: ArrayLike,
        R: ArrayLike,
        P: ArrayLike,
        H: ArrayLike,
        *,
        derivatives: AttitudeDerivatives | None = None,
    ) -> AnglePair:
        """Station-angle errors (ErrA, ErrE) at the given angles, Eq. 6.

        Args:
            A: Deck azimuth, rad.
            E: Deck elevation, rad.
            R: Measured roll, rad.
            P: Measured pitch, rad.
            H: Measured heading, rad (checked; it does not change the offsets,
                since dAH = 1 and dEH = 0).
            derivatives: The attitude rates (Ṙ, Ṗ, Ḣ, rad/s) and accelerations (R̈, P̈, Ḧ,
                rad/s²) at each sample, for motion terms in them
                (:meth:`AttitudeDerivatives.of`: the rates with zero accelerations).

        Returns:
            ``(ErrA, ErrE)``: to be *subtracted* from (CA, CE), rad. With motion
            terms, Eq. 6 of δ at each sample: the linearized compensation's correction.

        Raises:
            InputError: bad angles; motion terms in rates and no rates.
        """
        azimuth_array("H", H)
        if self.motion is not None:
            result = self.apply(A, E, R, P, H, derivatives=derivatives)
            return AnglePair(result.correction_azimuth, result.correction_elevation)
        return angle_errors(
            A,
            E,
            R,
            P,
            self.errors,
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
        derivatives: AttitudeDerivatives | None = None,
        noise: MeasurementNoise | None = None,
    ) -> CompensationResult:
        """Compensated station angles (Eq. 16, or the exact recomputation).

        The production compensation (:func:`theodolite_comp.method.compensation.compensate`):
        δ at each sample is the constants plus the motion terms evaluated at its
        attitude, rates and accelerations. The attitude given is the one valid at
        each measurement: this does not shift epochs by ``time_offset`` (the stream
        compensation interpolates the attitude at ``t + time_offset``).

        Args:
            A: Deck azimuth, rad.
            E: Deck elevation, rad.
            R: Measured roll, rad (NaN: that sample becomes INVALID).
            P: Measured pitch, rad.
            H: Measured heading, rad.
            method: "linearized" or "exact".
            derivatives: The attitude rates (Ṙ, Ṗ, Ḣ, rad/s) and accelerations (R̈, P̈,
                Ḧ, rad/s²) at each sample: needed by motion terms in them; with them the
                clock offset's σ is propagated (:meth:`AttitudeDerivatives.of`:
                the rates with zero accelerations).
            noise: Random errors of one reading, added to the covariance's share of
                the output σ (None: the covariance's alone).

        Returns:
            The compensation result (angles, raw angles, correction, status, σ, id).

        Raises:
            InputError: see :func:`theodolite_comp.method.compensation.compensate`
                (among them: motion terms in rates and no rates).
        """
        return compensate(
            A,
            E,
            R,
            P,
            H,
            calibration=self,
            method=method,
            random=RandomError.of(noise),
            derivatives=derivatives,
        )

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
    def fit(
        cls,
        observations: Observations,
        estimator: str = "auto",
        *,
        calibration_id: str = "",
        **options: Any,
    ) -> AttitudeErrorModel:
        """Fit by the production estimator (the calibration's: ``regress``, the nodes).

        :func:`~theodolite_comp.method.estimator_choice.estimate_attitude_errors`
        with the same options gives the same errors, covariance, clock offset and
        motion terms; the residual RMS after the fit is that of the production
        record (on the observations aligned by the clock offset).

        Args:
            observations: Target observations with residuals (with epochs ``t``
                for ``blocks``, and rates for the clock offset and motion terms).
            estimator: "auto" (what the data determine), "segmented" (the
                paper's Eq. 7-9) or "joint" (the joint robust fit).
            calibration_id: Id to give the calibration.
            **options: Passed to ``estimate_attitude_errors``: ``blocks``
                (:func:`~theodolite_comp.method.residuals.time_blocks`, as production
                does), ``time_offset`` (:class:`TimeOffsetOptions`), ``motion``
                (:class:`SelectionOptions`), ``segments`` (:class:`SegmentOptions`: ε_R,
                ε_P, the stage-1 ErrH, ``min_samples``, ``min_leverage``), ``max_sigma``,
                ``weights``, ``advice``. Their defaults are that function's (no
                clock offset, no motion terms, every sample its own block).

        Returns:
            The fitted model: errors, one covariance over every fitted parameter,
            clock offset, motion terms, residual RMS after.

        Raises:
            InputError: an unknown estimator or bad options.
            SegmentShortfallError: ``estimator="segmented"`` and a segment is short.
            UndeterminedError: a parameter is not determined (``auto`` or ``joint``).
            TimeOffsetError: the clock offset is beyond its bound.
            EstimationError: too few observations.
        """
        estimate = estimate_attitude_errors(observations, estimator=estimator, **options)
        after = residual_rms_after(
            observations, estimate.errors, estimate.motion, estimate.time_offset
        )
        return replace(
            cls.from_estimate(estimate, calibration_id),
            method=estimate.estimator,  # as the production record names it
            rms_azimuth_after=after[0],
            rms_elevation_after=after[1],
        )

    @classmethod
    def from_estimate(cls, estimate: ErrorEstimate, calibration_id: str = "") -> AttitudeErrorModel:
        """The model of an estimator's result (any of the three, or the production one).

        Args:
            estimate: A segmented, conventional, joint-robust or
                :class:`~theodolite_comp.method.estimator_choice.AttitudeEstimate` result.
            calibration_id: Id to give the calibration.

        Returns:
            The model, with the estimate's covariance (else its standard errors) and method.
        """
        matrix = getattr(estimate, "covariance", None)
        names = getattr(estimate, "parameters", ATTITUDE_PARAMETERS)
        tau = float(getattr(estimate, "time_offset", 0.0))
        motion = getattr(estimate, "motion", None)
        alone = matrix is None  # the standard errors alone: a diagonal covariance
        return cls(
            estimate.errors.roll,
            estimate.errors.pitch,
            estimate.errors.heading,
            err_roll_stddev=estimate.stddev.roll if alone else None,
            err_pitch_stddev=estimate.stddev.pitch if alone else None,
            err_heading_stddev=estimate.stddev.heading if alone else None,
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
                (fusion_pitch, fusion_roll, options: a :class:`SegmentOptions`).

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
        out = {name: getattr(self, name) for name in RECORD_FIELDS}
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
            "err_roll_stddev",
            "err_pitch_stddev",
            "err_heading_stddev",
            "calibration_id",
            "method",
            "time_offset",
        )
        # Dicts written before the standard errors were called *_stddev: sigma_<axis>.
        record = {
            (f"err_{k.removeprefix('sigma_')}_stddev" if k in _EARLIER_SIGMAS else k): v
            for k, v in record.items()
        }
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
                one("ErrR", self.err_roll, self.err_roll_stddev),
                one("ErrP", self.err_pitch, self.err_pitch_stddev),
                one("ErrH", self.err_heading, self.err_heading_stddev),
            )
        )
        if self.motion is not None:
            body += f", motion terms {self.motion.describe()}"
        ident = f"id {self.calibration_id}" if self.calibration_id else ""
        tags = ", ".join(t for t in (self.method, ident) if t)
        return body + (f" [{tags}]" if tags else "")


def residual_rms_after(
    obs: Observations,
    errors: AttitudeErrors,
    motion: MotionModel | None = None,
    time_offset: float = 0.0,
) -> tuple[float, float]:
    """RMS of ErrA, ErrE left after removing Eq. 6's error for the given attitude errors
    (the constants, plus the motion terms (M1) at each sample when given), of the
    observations with the attitude taken `time_offset` late (:meth:`Observations.shifted`).

    The residuals are made a chunk of observations at a time (each its own value: the
    temporaries a chunk's, issue 25), their RMS over all at once.
    """
    left = np.empty((2, obs.n_samples))
    constants = errors.as_array()
    for (a, b), part in zip(chunk_bounds(obs.n_samples), obs.chunks(), strict=True):
        aligned = part.shifted(time_offset)
        delta = np.tile(constants, (aligned.n_samples, 1))
        if motion is not None:
            delta = delta + motion.error(aligned)
        model = _angle_errors(aligned.partials, delta[:, 0], delta[:, 1], delta[:, 2])
        left[0, a:b] = wrap_pi(aligned.err_a - model[0])
        left[1, a:b] = aligned.err_e - model[1]
    return rms(left[0]), rms(left[1])
