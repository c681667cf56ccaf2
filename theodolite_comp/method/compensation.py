"""Compensation of station angles for attitude errors (Eq. 6 and 16).

The single code path of the compensation node and the bag tool: vectorised,
arrays in, arrays out, one status per sample (CONTRACT ``CompensatedAngles``).

* linearized (Eq. 6, 16): ``REA = CA - ErrA``, ``REE = CE - ErrE`` with the
  partials at the measured attitude;
* exact: ``(REA, REE) = deck_to_station(A, E, R - ErrR, P - ErrP, H - ErrH)``.

With motion terms (M1) the attitude error δ differs per sample: the
constants plus the terms evaluated at each sample's attitude (and its rates,
which the caller supplies when a term needs them); Eq. 6 and 16 then take
that δ sample by sample.

The two agree to well under 0.1″ for errors within the paper's bounds
(24″, 24″, 72″) below 70° of elevation (METHOD.md §7d); the exact form has
no elevation limit but the station zenith, where the azimuth is undefined.

A mission's own estimate of the motion part (:mod:`theodolite_comp.method.mission_motion`)
comes as a :class:`MotionPart`: δ's motion part per sample and its covariance, in place
of the calibration's terms (whose constants and clock offset stay).

Uncertainty (:func:`angle_uncertainty`): the standard deviation of each
compensated angle propagates, to first order, the calibration's covariance
through Eq. 6 (every parameter's: the constants, the clock offset through
the attitude rates, the motion terms through their regressors, via
``dδ/dθ`` at the sample; a :class:`MotionPart`'s covariance likewise), the attitude
system's random error of one sample through the partials (Eq. 4-5), and the
theodolite's random error of one reading through the derivatives of Eq. 1-3 in A
and E. That random part is at least the residual scatter observed (the
calibration's, or the mission's own: what no model explains) when one is given.
Without a calibration (UNCOMPENSATED) the attitude errors are taken as uniform
within the paper's bounds (24″, 24″, 72″), i.e. σ = bound/√3, in the calibration's
place.

Status per sample: ``COMPENSATED`` (0), ``UNCOMPENSATED`` (1, no calibration:
raw station angles passed through, correction 0), ``INVALID`` (2, A, E, R, P
or H not finite at that sample: every angle NaN). Finite but impossible values
(an elevation beyond ±90°, degrees passed as radians) are caller errors and
raise InputError.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, angle_difference, wrap_two_pi
from theodolite_comp.method.attitude import AttitudeDerivatives
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.error_terms import TIME_OFFSET, ErrorTerms
from theodolite_comp.method.frames import AnglePair, _deck_to_station, direction_vector, level
from theodolite_comp.method.motion_terms import MotionAt, MotionModel
from theodolite_comp.method.partials import (
    RHO2_FLOOR,
    Partials,
    _angle_errors,
    _partials,
    _station_angles_and_partials,
    eq6_rows,
)
from theodolite_comp.method.validation import (
    AZIMUTH_LIMIT,
    HALF_PI,
    BoolArray,
    FloatArray,
    as_float_array,
    broadcast,
    choice,
    finite_scalar,
    require_range,
)

COMPENSATED: int = 0
UNCOMPENSATED: int = 1
INVALID: int = 2

#: Compensation methods.
METHODS: tuple[str, ...] = ("linearized", "exact")


class Calibration(Protocol):
    """What compensation needs of a calibration (e.g. AttitudeErrorModel)."""

    @property
    def err_roll(self) -> float:
        """ErrR, rad."""
        ...

    @property
    def err_pitch(self) -> float:
        """ErrP, rad."""
        ...

    @property
    def err_heading(self) -> float:
        """ErrH, rad."""
        ...

    @property
    def calibration_id(self) -> str:
        """Id of the calibration in force."""
        ...

    @property
    def covariance(self) -> ParameterCovariance | None:
        """Covariance of the calibration's parameters (None when unknown: taken as 0)."""
        ...

    @property
    def time_offset(self) -> float:
        """Clock offset, attitude stamp minus measurement epoch, s (METHOD.md §9)."""
        ...

    @property
    def motion(self) -> MotionModel | None:
        """Motion terms of the attitude error (M1); None = the constants only."""
        ...


#: The paper's attitude-error bounds (24″, 24″, 72″) as uniform priors: σ = bound/√3 (rad).
UNCALIBRATED_SIGMAS: tuple[float, float, float] = (
    24.0 * ARCSEC / math.sqrt(3.0),
    24.0 * ARCSEC / math.sqrt(3.0),
    72.0 * ARCSEC / math.sqrt(3.0),
)


@dataclass(frozen=True)
class MeasurementNoise:
    """Random errors (1σ, rad) of one reading: theodolite A and E, attitude R, P, H.

    Attributes:
        theodolite: σ of a deck azimuth and of a deck elevation reading.
        roll: σ of one roll sample of the attitude system.
        pitch: σ of one pitch sample.
        heading: σ of one heading sample.
    """

    theodolite: float = 0.0
    roll: float = 0.0
    pitch: float = 0.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        """Require finite values >= 0."""
        for name in ("theodolite", "roll", "pitch", "heading"):
            finite_scalar(f"noise.{name}", getattr(self, name), 0.0, math.inf)

    @classmethod
    def from_arcsec(
        cls, theodolite: float, attitude: tuple[float, float, float]
    ) -> MeasurementNoise:
        """From σ in arcseconds: the theodolite's, the attitude's (roll, pitch, heading)."""
        roll, pitch, heading = attitude
        return cls(theodolite * ARCSEC, roll * ARCSEC, pitch * ARCSEC, heading * ARCSEC)

    def level_deck_sigmas(self) -> tuple[float, float]:
        """σ of CA and CE on a level deck, averaged over the deck azimuth (dCA/dA = dCE/dE = 1,
        dER² + dEP² = 1), rad: what one reading should scatter by, for rough checks."""
        return (
            math.hypot(self.theodolite, self.heading),
            math.sqrt(self.theodolite**2 + 0.5 * (self.roll**2 + self.pitch**2)),
        )


def deck_angle_derivatives(
    A: FloatArray, E: FloatArray, R: FloatArray, P: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """dCA/dA, dCA/dE, dCE/dA, dCE/dE of Eq. 1-3 (the heading only adds to CA), no checks.

    The levelling of Eq. 3 is linear, so the derivative of the levelled vector
    ``w`` is the levelled derivative of the deck direction; then
    ``dCA = (w_x·dw_z - w_z·dw_x)/ρ²`` and ``dCE = dw_y/ρ`` with ``ρ = cos CE``.
    """
    ca_, sa_, ce_, se_ = np.cos(A), np.sin(A), np.cos(E), np.sin(E)
    d = direction_vector(A, E)
    _, w = level(d.x, d.y, d.z, R, P)
    _, wa = level(-ce_ * sa_, np.zeros_like(A), ce_ * ca_, R, P)
    _, we = level(-se_ * ca_, ce_, -se_ * sa_, R, P)
    rho2 = np.maximum(w.x * w.x + w.z * w.z, RHO2_FLOOR)
    rho = np.sqrt(rho2)
    return (
        (w.x * wa.z - w.z * wa.x) / rho2,
        (w.x * we.z - w.z * we.x) / rho2,
        wa.y / rho,
        we.y / rho,
    )


def random_angle_variance(
    A: FloatArray,
    E: FloatArray,
    R: FloatArray,
    P: FloatArray,
    noise: MeasurementNoise,
    partials: Partials | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Variance of CA and CE from one reading's random errors (the attitude sample's through
    Eq. 4-5, the theodolite's through Eq. 1-3), rad²."""
    p = partials if partials is not None else _partials(A, E, R, P)
    var_a = (p.dar * noise.roll) ** 2 + (p.dap * noise.pitch) ** 2 + noise.heading**2
    var_e = (p.der * noise.roll) ** 2 + (p.dep * noise.pitch) ** 2
    a_a, a_e, e_a, e_e = deck_angle_derivatives(A, E, R, P)
    var_a = var_a + noise.theodolite**2 * (a_a * a_a + a_e * a_e)
    var_e = var_e + noise.theodolite**2 * (e_a * e_a + e_e * e_e)
    return var_a, var_e


@dataclass(frozen=True)
class MotionPart:
    """δ's motion part at each sample, in place of the calibration's motion terms.

    Attributes:
        delta: (n, 3): roll, pitch, heading, rad (M1's terms at the samples).
        azimuth_variance: (n,): the variance its uncertainty adds to ErrA, rad².
        elevation_variance: (n,): the same of ErrE, rad².
    """

    delta: FloatArray
    azimuth_variance: FloatArray
    elevation_variance: FloatArray


@dataclass(frozen=True)
class ResidualScatter:
    """The RMS scatter of compensated angles no model explains, per sample (rad).

    Attributes:
        azimuth: σ of the azimuth's unexplained part (scalar or per sample).
        elevation: σ of the elevation's.
    """

    azimuth: ArrayLike
    elevation: ArrayLike


@dataclass(frozen=True)
class RandomError:
    """The random part of a compensated angle's uncertainty: one reading's errors, at least
    the scatter observed.

    Attributes:
        noise: Random errors of one theodolite reading and one attitude sample (through
            Eq. 1-3 and Eq. 4-5: :func:`random_angle_variance`).
        scatter: The unexplained scatter observed (a calibration's residuals, a mission's);
            None = none observed: the noise alone.
    """

    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    scatter: ResidualScatter | None = None

    @classmethod
    def of(
        cls, noise: MeasurementNoise | None, scatter: ResidualScatter | None = None
    ) -> RandomError:
        """From an optional noise (None: no noise) and scatter."""
        return cls(noise if noise is not None else MeasurementNoise(), scatter)

    def variance(
        self, A: FloatArray, E: FloatArray, R: FloatArray, P: FloatArray, partials: Partials
    ) -> tuple[FloatArray, FloatArray]:
        """Variance of CA and CE of the random part: the noise's, at least the scatter's², rad²."""
        var_a, var_e = random_angle_variance(A, E, R, P, self.noise, partials)
        if self.scatter is not None:
            var_a = np.fmax(var_a, np.square(np.asarray(self.scatter.azimuth, dtype=np.float64)))
            var_e = np.fmax(var_e, np.square(np.asarray(self.scatter.elevation, dtype=np.float64)))
        return var_a, var_e


def angle_uncertainty(
    A: FloatArray,
    E: FloatArray,
    R: FloatArray,
    P: FloatArray,
    error: AttitudeErrorAt | None,
    random: RandomError,
    *,
    motion: MotionPart | None = None,
) -> AnglePair:
    """Standard deviation of compensated (CA, CE) at each sample (module docstring), rad.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        R: Measured roll, rad.
        P: Measured pitch, rad.
        error: The calibration's δ at the samples (:func:`attitude_error_at`): its
            covariance propagates through its Jacobian ``dδ/dθ``; None = the uniform
            prior of the paper's bounds on (ErrR, ErrP, ErrH) (no calibration).
        random: The random part: one reading's errors, at least the observed scatter.
        motion: A :class:`MotionPart` whose variances add to the calibration's.

    Returns:
        (σ of the azimuth, σ of the elevation), rad; NaN where an input is NaN.
    """
    p = _partials(A, E, R, P)
    ja, je = eq6_rows(p)
    if error is None:
        cov = np.diag(np.square(UNCALIBRATED_SIGMAS))
    else:
        cov = error.covariance
        # Eq. 6 per parameter: ErrA = (dAR, dAP, 1)·δ, ErrE = (dER, dEP, 0)·δ.
        ja = np.einsum("...i,...ip->...p", ja, error.jacobian)
        je = np.einsum("...i,...ip->...p", je, error.jacobian)
    var_a = np.einsum("...i,ij,...j->...", ja, cov, ja)
    var_e = np.einsum("...i,ij,...j->...", je, cov, je)
    if motion is not None:
        var_a = var_a + np.reshape(motion.azimuth_variance, np.shape(var_a))
        var_e = var_e + np.reshape(motion.elevation_variance, np.shape(var_e))
    random_a, random_e = random.variance(A, E, R, P, p)
    var_a = var_a + random_a
    var_e = var_e + random_e
    return AnglePair(np.sqrt(np.maximum(var_a, 0.0)), np.sqrt(np.maximum(var_e, 0.0)))


@dataclass(frozen=True)
class CalibrationConstants:
    """A calibration's constants and clock offset, without its motion terms (a Calibration)."""

    # Three fields, not one AttitudeErrors: it is a Calibration, read as a record is.
    err_roll: float
    err_pitch: float
    err_heading: float
    calibration_id: str
    covariance: ParameterCovariance | None
    time_offset: float
    motion: MotionModel | None = None


def without_motion(calibration: Calibration) -> CalibrationConstants:
    """The calibration less its motion terms (their rows and columns of the covariance too)."""
    known = calibration.covariance
    covariance = None
    if known is not None:
        kept = tuple(n for n in known.parameters if n in (*ATTITUDE_PARAMETERS, TIME_OFFSET))
        covariance = ParameterCovariance.of(kept, known.restricted(kept)) if kept else None
    return CalibrationConstants(
        float(calibration.err_roll),
        float(calibration.err_pitch),
        float(calibration.err_heading),
        str(calibration.calibration_id),
        covariance,
        float(getattr(calibration, "time_offset", 0.0)),
    )


@dataclass(frozen=True)
class AttitudeErrorAt:
    """A calibration's attitude error at some samples.

    Attributes:
        delta: δ (roll, pitch, heading) per sample, shape (n, 3), rad: the constants
            plus the motion terms (the clock offset is applied to the epochs instead).
        jacobian: ``dδ/dθ`` per sample, shape (n, 3, p), over `parameters`.
        covariance: The p x p covariance over `parameters` (zeros when unknown).
        parameters: The parameters (the calibration's covariance's, less those the
            samples cannot evaluate: τ without attitude rates).
        calibration_id: Id of the calibration.
    """

    delta: FloatArray
    jacobian: FloatArray
    covariance: FloatArray
    parameters: tuple[str, ...]
    calibration_id: str = ""


def attitude_error_at(
    calibration: Calibration,
    R: FloatArray,
    P: FloatArray,
    derivatives: AttitudeDerivatives | None = None,
) -> AttitudeErrorAt:
    """δ of a calibration at samples of the measured attitude, with its Jacobian (M1, Eq. 6).

    ``derivatives``: the attitude rates and accelerations at the samples (None: without;
    motion terms in them then raise).

    Raises:
        InputError: motion terms in rates or accelerations and none given; a
            covariance over parameters the calibration's model does not have.
    """
    motion = getattr(calibration, "motion", None)
    if motion is not None and not motion.terms:
        motion = None
    if motion is not None and motion.needs_derivatives and derivatives is None:
        raise InputError(
            f"compensation: the calibration's motion terms {', '.join(motion.terms)} need the "
            "attitude rates at the measurements"
        )
    known = calibration.covariance
    checked = ErrorTerms.of_parameters(known.parameters if known else ATTITUDE_PARAMETERS, motion)
    # The terms are the calibration's whether or not its covariance covers them; τ's share
    # of the uncertainty needs the rates.
    terms = ErrorTerms(time_offset=checked.time_offset and derivatives is not None, motion=motion)
    shape = np.shape(R)
    flat = lambda v: np.ravel(np.broadcast_to(np.asarray(v, dtype=np.float64), shape))  # noqa: E731
    rates3 = accel3 = None
    if derivatives is not None:
        rates, accelerations = derivatives.rate, derivatives.acceleration
        rates3 = (flat(rates[0]), flat(rates[1]), flat(rates[2]))
        accel3 = (flat(accelerations[0]), flat(accelerations[1]), flat(accelerations[2]))
    samples = MotionAt(flat(R), flat(P), rates3, accel3)
    constants = [
        finite_scalar(f"calibration.{n}", float(getattr(calibration, n)))
        for n in ATTITUDE_PARAMETERS
    ]
    coefficients = list(motion.coefficients) if motion is not None else []
    theta = np.array([*constants, *([0.0] if terms.time_offset else []), *coefficients])
    delta, jacobian = terms.error(samples, theta)
    cov = (
        known.restricted(terms.parameters)
        if known is not None
        else np.zeros((len(terms.parameters),) * 2)
    )
    p = len(terms.parameters)
    return AttitudeErrorAt(
        delta.reshape(*shape, 3),
        jacobian.reshape(*shape, 3, p),
        cov,
        terms.parameters,
        str(calibration.calibration_id),
    )


@dataclass(frozen=True)
class CompensationResult:
    """Compensated angles, one entry per input sample (CONTRACT CompensatedAngles).

    Attributes:
        azimuth: REA, rad, [0, 2π) (NaN where INVALID).
        elevation: REE, rad.
        raw_azimuth: CA with the measured attitude, rad.
        raw_elevation: CE, rad.
        correction_azimuth: ErrA = raw_azimuth - azimuth, wrapped to (-π, π], rad.
        correction_elevation: ErrE = raw_elevation - elevation, rad.
        status: uint8, COMPENSATED / UNCOMPENSATED / INVALID per sample.
        calibration_id: Id of the calibration used ("" when none).
        method: "linearized" or "exact".
        azimuth_stddev: σ of ``azimuth`` (:func:`angle_uncertainty`), rad, NaN where INVALID.
        elevation_stddev: σ of ``elevation``, rad, NaN where INVALID.
    """

    azimuth: FloatArray
    elevation: FloatArray
    raw_azimuth: FloatArray
    raw_elevation: FloatArray
    correction_azimuth: FloatArray
    correction_elevation: FloatArray
    status: NDArray[np.uint8]
    calibration_id: str
    method: str
    azimuth_stddev: FloatArray
    elevation_stddev: FloatArray


def compensate(
    A: ArrayLike,
    E: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    H: ArrayLike,
    *,
    calibration: Calibration | None,
    method: str = "linearized",
    random: RandomError | None = None,
    derivatives: AttitudeDerivatives | None = None,
    motion: MotionPart | None = None,
) -> CompensationResult:
    """Compensate theodolite measurements for the attitude errors of a calibration.

    Args:
        A: Deck azimuth, rad.
        E: Deck elevation, rad.
        R: Measured roll at the measurement epochs, rad (NaN: no attitude).
        P: Measured pitch, rad.
        H: Measured heading, rad.
        calibration: The calibration in force (ErrR, ErrP, ErrH, id); None =
            pass the raw station angles through as UNCOMPENSATED.
        method: "linearized" (Eq. 6, 16; default) or "exact".
        random: The random part of the uncertainty: one theodolite reading's and one
            attitude sample's errors, and the unexplained scatter observed (the
            calibration's residuals, the mission's), which the outputs' random σ is at
            least (None = none: the calibration's alone; with no calibration the
            scatter is not used).
        derivatives: Attitude rates (Ṙ, Ṗ, Ḣ, rad/s) and accelerations (R̈, P̈, Ḧ, rad/s²)
            at each sample: for motion terms in them and the clock offset's share of the
            uncertainty (None = without; required by terms in them).
            :meth:`AttitudeDerivatives.of` gives rates with zero accelerations.
        motion: δ's motion part per sample, added to the calibration's δ (a mission's own
            estimate, over the calibration's constants: :func:`without_motion`).

    Returns:
        Per sample: REA, REE, raw CA, CE, the correction, the status and the
        standard deviations of REA, REE.

    Raises:
        InputError: unknown method, mismatched shapes, a finite value out of its
            range, or a calibration with non-finite errors.
    """
    choice("method", method, METHODS)
    a, e, r, p, h = broadcast(
        A=as_float_array("A", A),
        E=as_float_array("E", E),
        R=as_float_array("R", R),
        P=as_float_array("P", P),
        H=as_float_array("H", H),
    )
    for name, arr, lim in (
        ("A", a, AZIMUTH_LIMIT),
        ("E", e, HALF_PI),
        ("R", r, math.pi),
        ("P", p, HALF_PI),
        ("H", h, AZIMUTH_LIMIT),
    ):
        # Only finite values are range-checked; non-finite samples become INVALID.
        require_range(name, arr, -lim, lim, finite_only=True)

    valid = np.isfinite(a) & np.isfinite(e) & np.isfinite(r) & np.isfinite(p) & np.isfinite(h)
    with np.errstate(invalid="ignore"):  # non-finite samples are expected: they become INVALID
        error = None
        if calibration is not None:
            error = attitude_error_at(calibration, r, p, _at_samples(derivatives, r))
            if motion is not None:
                error = replace(error, delta=error.delta + motion.delta.reshape(error.delta.shape))
        result = _compensate(a, e, r, p, h, valid, method, error)
        known = random or RandomError()
        sigma = angle_uncertainty(
            a,
            e,
            r,
            p,
            error,
            known if error is not None else RandomError(known.noise),
            motion=motion if error is not None else None,
        )
        sig_a, sig_e = _invalidate(valid, sigma.azimuth, sigma.elevation)
    return replace(result, azimuth_stddev=sig_a, elevation_stddev=sig_e)


def _at_samples(
    derivatives: AttitudeDerivatives | None, like: FloatArray
) -> AttitudeDerivatives | None:
    """The rates and accelerations broadcast to the samples' shape."""
    if derivatives is None:
        return None

    def three(triple: tuple[ArrayLike, ArrayLike, ArrayLike]) -> tuple[FloatArray, ...]:
        return tuple(np.broadcast_to(np.asarray(v, dtype=np.float64), like.shape) for v in triple)

    r, a = three(derivatives.rate), three(derivatives.acceleration)
    return AttitudeDerivatives((r[0], r[1], r[2]), (a[0], a[1], a[2]))


def _compensate(
    a: FloatArray,
    e: FloatArray,
    r: FloatArray,
    p: FloatArray,
    h: FloatArray,
    valid: BoolArray,
    method: str,
    error: AttitudeErrorAt | None,
) -> CompensationResult:
    """The body of :func:`compensate` after the checks: ``error`` is the calibration's δ at the
    samples (None: no calibration, UNCOMPENSATED)."""
    status = np.where(valid, UNCOMPENSATED, INVALID).astype(np.uint8)
    if error is None:
        ca, ce = _invalidate(valid, *_deck_to_station(a, e, r, p, h))
        zero = np.where(valid, 0.0, np.nan)
        return CompensationResult(
            azimuth=ca,
            elevation=ce,
            raw_azimuth=ca.copy(),
            raw_elevation=ce.copy(),
            correction_azimuth=zero,
            correction_elevation=zero.copy(),
            status=status,
            calibration_id="",
            method=method,
            azimuth_stddev=np.full(valid.shape, np.nan),
            elevation_stddev=np.full(valid.shape, np.nan),
        )

    er, ep, eh = error.delta[..., 0], error.delta[..., 1], error.delta[..., 2]
    if method == "linearized":
        (ca, ce), partials = _station_angles_and_partials(a, e, r, p, h)
        err_a, err_e = _angle_errors(partials, er, ep, eh)
        rea, ree = wrap_two_pi(ca - err_a), ce - err_e
        corr_a, corr_e = err_a, err_e
    else:
        ca, ce = _deck_to_station(a, e, r, p, h)
        rea, ree = _deck_to_station(a, e, r - er, p - ep, h - eh)
        corr_a, corr_e = angle_difference(ca, rea), ce - ree
    status[valid] = COMPENSATED
    out = _invalidate(valid, rea, ree, ca, ce, corr_a, corr_e)
    return CompensationResult(
        azimuth=out[0],
        elevation=out[1],
        raw_azimuth=out[2],
        raw_elevation=out[3],
        correction_azimuth=out[4],
        correction_elevation=out[5],
        status=status,
        calibration_id=error.calibration_id,
        method=method,
        azimuth_stddev=np.full(valid.shape, np.nan),
        elevation_stddev=np.full(valid.shape, np.nan),
    )


def _invalidate(valid: BoolArray, *arrays: FloatArray) -> tuple[FloatArray, ...]:
    """NaN at every invalid sample (e.g. CE stays finite with an infinite heading)."""
    out = tuple(np.asarray(a, dtype=np.float64) for a in arrays)
    if not valid.all():
        for a in out:
            a[~valid] = np.nan
    return out
