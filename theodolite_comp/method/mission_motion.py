"""The motion part of the attitude error, measured in the mission itself (METHOD.md §10).

A calibration's motion terms (M1, :mod:`theodolite_comp.method.motion_terms`) carry
into a mission only when the error is a function of the measured motion. An error at
the wave frequency whose phase to the roll changes with the wave encounter (hull
flexure between the INS and the theodolite, or any regressor that is only a proxy for
the cause) fits the same terms in the calibration window and is wrong in the mission;
one window cannot tell the two apart. The mission can: the true direction to a tracked
object is smooth over a few wave periods, the ship's motion is not.

Within one *trend window* of one tracked object the angles compensated with the
calibration's constants obey, to first order (Eq. 6 with M1)::

    y_A = s_A(t) + κ·g_A + Σ_k c_k·z_A,k + ε_A                             (M2)
    y_E = s_E(t) + κ·g_E + Σ_k c_k·z_E,k + ε_E

* ``s_A``, ``s_E``: the object's smooth track, a polynomial in time per axis;
* ``z_A,k = (dAR, dAP, 1)[axis_k]·x_k``, ``z_E,k = (dER, dEP, 0)[axis_k]·x_k``: term k's
  column (Eq. 6), ``x_k`` its regressor at the sample;
* ``g``: the change of direction per unit inverse range that the station's own
  displacement ``d`` (ENU; heave, and the sway of a mast) makes,
  ``g_A = -(d·ê_A)/cos CE``, ``g_E = -d·ê_E`` (``ê_A``, ``ê_E`` the unit vectors of growing
  CA and CE). Its factor κ, the unknown inverse range of the object, is free in every
  window: a heaving station moves the true direction at the wave frequency, in step
  with the pitch, and would otherwise be taken for a pitch error (14″ RMS of
  elevation at sea state 5 for an object 15 km away). One column, not two: a free
  phase too (a lag) would span the whole wave-frequency plane and remove with the
  heave every term at a nearby frequency (the roll at sea state 5); the fused station
  track lags the heave by under 10 ms, and a gain error of the track is absorbed
  in κ.

Projecting the window's stacked rows onto the complement of the span of those
nuisance columns (Frisch–Waugh–Lovell) removes them::

    ỹ = Π·y,   Z̃ = Π·Z                                                     (M3)

and the rows, scaled by the window's robust noise per axis (the MAD of its own
least-squares residuals) and weighted by Huber's weights (3σ), give the window's
information and score::

    Λ_w = Z̃ᵀ·W·Z̃,   η_w = Z̃ᵀ·W·ỹ                                          (M4)

Windows are combined with a forgetting time T: live, ``Λ(t) = Σ_w e^{-(t - t_w)/T}·Λ_w``
over the windows before t; offline also two-sided, ``e^{-|t - t_w|/T}``
(:class:`MissionEvidence`).

The calibration's terms are the prior, ``c ~ N(c₀, diag(σ₀²))`` with
``σ₀,k² = σ_cal,k² + (prior/x_ref,k)²``: a term may differ between the calibration and
the mission by about ``prior`` (10″) of error at a working motion ``x_ref``
(``motion_selection.REFERENCE_MOTION``). Windows that disagree with each other beyond
their own noise count for less::

    φ = max(1, Σ_w (c_w - ĉ)ᵀ·Λ_w·(c_w - ĉ) / (Σ_w rank Λ_w - K))          (M6)

(``c_w`` a window's own fit): an object's own sway in the wave band is in step with
the ship's motion over one window but not over the mission, and must not buy a term.
Whether the mission contradicts the calibration is decided term by term (forward
selection): a term is *freed* while freeing it (the others at ``c₀``) lowers the
mission's χ² by at least ``significance²`` (4σ). When any is, every term takes the
posterior::

    c = (Λ₀ + Λ/φ)⁻¹·(Λ₀·c₀ + η/φ),   Cov c = (Λ₀ + Λ/φ)⁻¹                  (M5)

Gates keep the prior (the calibration's terms, exactly) and say why: no trend window
of a tracked object yet; too little motion (the data know no combination of the terms
three times better than the prior, :attr:`InMissionOptions.min_information`, or no term
within its prior could move the angles by :attr:`InMissionOptions.min_effect_arcsec`);
no term freed (the mission confirms the calibration); terms beyond the attitude
system's bounds (the object is probably not tracked). Not observable this way: the constants
and the clock offset's constant part (a trend absorbs a constant); they stay the
calibration's. What breaks it: an object that itself moves in the wave band and in
step with the ship; a manoeuvre of the object inside a window (its window's noise is
then large: :attr:`InMissionOptions.max_noise_ratio` cuts it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import (
    RANK_RTOL,
    ParameterCovariance,
    negligible,
    numerical_rank,
)
from theodolite_comp.method.joint_regression import robust_sigma
from theodolite_comp.method.motion_selection import HUBER_CUT, REFERENCE_MOTION
from theodolite_comp.method.motion_terms import MotionModel, MotionTerm, parse_terms
from theodolite_comp.method.validation import FloatArray, positive_scalar

#: The terms a mission estimates besides the calibration's own: the swing and its rate of
#: roll and pitch on every axis, the linear span of an error at the wave frequency whose
#: phase to the motion is unknown.
WAVE_BAND_TERMS: tuple[str, ...] = (
    "roll:roll",
    "roll:roll_rate",
    "pitch:pitch",
    "pitch:pitch_rate",
    "heading:roll",
    "heading:roll_rate",
    "heading:pitch",
    "heading:pitch_rate",
)

#: Statuses of an in-mission estimate.
IN_MISSION = "in-mission"
PRIOR_NOT_TRACKED = "prior: not tracked"
PRIOR_LITTLE_MOTION = "prior: too little motion"
PRIOR_CONFIRMED = "prior: confirmed"
PRIOR_IMPLAUSIBLE = "prior: implausible"
STATUSES: tuple[str, ...] = (
    IN_MISSION,
    PRIOR_NOT_TRACKED,
    PRIOR_LITTLE_MOTION,
    PRIOR_CONFIRMED,
    PRIOR_IMPLAUSIBLE,
)

#: What each status means, for people.
STATUS_MEANING: dict[str, str] = {
    IN_MISSION: "the mission's own terms are applied, the calibration's as their prior",
    PRIOR_NOT_TRACKED: "no trend window of a tracked object yet: the calibration's terms",
    PRIOR_LITTLE_MOTION: (
        "too little motion for the terms to matter or to be measured: the calibration's terms"
    ),
    PRIOR_CONFIRMED: (
        "the mission confirms the calibration's terms (none moves by the significance asked)"
    ),
    PRIOR_IMPLAUSIBLE: (
        "the terms the data ask for exceed the attitude system's bounds, so the object is "
        "probably not tracked (its direction follows the deck): the calibration's terms"
    ),
}


@dataclass(frozen=True)
class InMissionOptions:
    """The in-mission estimator's settings (module docstring).

    Attributes:
        window_s: Length of a trend window, s (several wave periods).
        trend_degree: Degree of the polynomial track of a window.
        forgetting_s: Forgetting time T of the windows, s.
        prior_arcsec: How far a term may move from the calibration's, ″ of error at the
            working motion.
        significance: Least fall of χ², in σ (its square), for a term to be freed.
        max_terms: Most terms freed.
        min_window_samples: Least samples of a window (per axis) for it to be used.
        min_information: Least ratio of the data's to the prior's information in the
            best-known combination of the terms (9: three times better in σ).
        min_effect_arcsec: Least effect, ″, that some term within its prior could have on
            the angles at the mission's motion: below it the sea is too calm to matter.
        max_noise_ratio: A window whose robust noise exceeds this times the expected
            noise is cut (a manoeuvre, a lost track).
        max_term_arcsec: Largest change of a term's effect (RMS at the mission's motion),
            ″, that is believed (the paper's bounds are 24″ and 72″): beyond it the object
            is more likely not tracked at all (its direction follows the deck), and the
            prior is kept.
        max_gap_s: A gap in the track longer than this splits a window, s.
    """

    window_s: float = 20.0
    trend_degree: int = 3
    forgetting_s: float = 180.0
    prior_arcsec: float = 10.0
    significance: float = 4.0
    max_terms: int = 8
    min_window_samples: int = 40
    min_information: float = 9.0
    min_effect_arcsec: float = 0.5
    max_noise_ratio: float = 4.0
    max_term_arcsec: float = 60.0
    max_gap_s: float = 1.0

    def __post_init__(self) -> None:
        """Require positive times and thresholds and a usable degree."""
        for name in (
            "window_s",
            "forgetting_s",
            "prior_arcsec",
            "significance",
            "min_information",
            "min_effect_arcsec",
            "max_noise_ratio",
            "max_term_arcsec",
            "max_gap_s",
        ):
            positive_scalar(f"in_mission {name}", getattr(self, name))
        for name, least in (("trend_degree", 0), ("max_terms", 1), ("min_window_samples", 8)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise InputError(
                    f"in_mission {name}: expected an integer >= {least}, got {value!r}"
                )


@dataclass(frozen=True)
class WindowSamples:
    """The samples of one tracked object in one trend window, sorted by time.

    Attributes:
        t: Epochs, s (any origin).
        y: (n, 2): the azimuth and elevation compensated with the constants (y_A
            continuous across 2π: the caller unwraps it), rad.
        z: (n, 2, K): the terms' columns of (M2), rad per unit coefficient.
        position: (n, 3): the station's ENU position about any fixed origin, m (its
            displacement about its own smooth path in the window gives ``g`` of (M2)).
        x: (n, K): the terms' regressors (for their mission mean).
    """

    t: FloatArray
    y: FloatArray
    z: FloatArray
    position: FloatArray
    x: FloatArray


@dataclass(frozen=True)
class MissionEvidence:
    """What windows of a mission say about the terms: sums of (M4) and of plain residuals.

    A window gives one; windows add, and scale by a forgetting weight.

    Attributes:
        information: Σ Λ_w, (K, K), 1/(rad per unit)².
        score: Σ η_w, (K,).
        gram: Plain Z̃ᵀZ̃ per axis, (2, K, K): with `cross` and `energy`, the residual
            sum of squares of any coefficients (the scatter they leave).
        cross: Plain Z̃ᵀỹ per axis, (2, K).
        energy: Plain ỹᵀỹ per axis, (2,).
        dof: Degrees of freedom of the projected rows per axis, (2,).
        x_sum: Σ x_k over the samples, (K,).
        samples: Samples (weighted).
        windows: Windows (weighted).
        consistency: Σ η_wᵀ·Λ_w⁺·η_w over the windows: with ``information`` and ``score``,
            how far each window's own fit is from any coefficients, in its own σ (M6).
        ranks: Σ rank(Λ_w): the degrees of freedom of that sum.
    """

    information: FloatArray
    score: FloatArray
    gram: FloatArray
    cross: FloatArray
    energy: FloatArray
    dof: FloatArray
    x_sum: FloatArray
    samples: float = 0.0
    windows: float = 0.0
    consistency: float = 0.0
    ranks: float = 0.0

    @classmethod
    def none(cls, k: int) -> MissionEvidence:
        """No evidence over k terms."""
        return cls(
            np.zeros((k, k)),
            np.zeros(k),
            np.zeros((2, k, k)),
            np.zeros((2, k)),
            np.zeros(2),
            np.zeros(2),
            np.zeros(k),
        )

    def scaled(self, weight: float) -> MissionEvidence:
        """Every sum times ``weight`` (a forgetting factor)."""
        return MissionEvidence(*(getattr(self, f.name) * weight for f in fields(MissionEvidence)))

    def plus(self, other: MissionEvidence) -> MissionEvidence:
        """The evidence of both."""
        return MissionEvidence(
            *(getattr(self, f.name) + getattr(other, f.name) for f in fields(MissionEvidence))
        )

    def packed(self) -> FloatArray:
        """Every sum in one row (:meth:`unpacked` takes it back): a window kept compactly."""
        return np.concatenate([np.ravel(getattr(self, f.name)) for f in fields(MissionEvidence)])

    @classmethod
    def unpacked(cls, row: FloatArray, k: int) -> MissionEvidence:
        """The evidence of a :meth:`packed` row over k terms (sums of rows are the sums'),
        each field shaped as :meth:`none`'s."""
        template = cls.none(k)
        values: list[FloatArray | float] = []
        at = 0
        for f in fields(cls):
            shape = np.shape(getattr(template, f.name))
            part = row[at : at + math.prod(shape)]
            values.append(part.reshape(shape).copy() if shape else float(part[0]))
            at += part.size
        return cls(*values)  # type: ignore[arg-type]

    def dispersion(self, coefficients: FloatArray) -> float:
        """(M6): the windows' own fits about ``coefficients``, in their own σ, per degree of
        freedom: ``Σ_w (c_w - c)ᵀ·Λ_w·(c_w - c) / (Σ rank Λ_w - K)``, at least 1.

        About 1 when the windows agree within their noise; more when something the terms do
        not explain moves with them in each window (an object's own sway in the wave band,
        in step with the ship's motion over a window but not over the mission).
        """
        c = np.asarray(coefficients, dtype=np.float64)
        dof = self.ranks - c.size
        if dof <= 0.0:
            return 1.0
        spread = self.consistency - 2.0 * float(c @ self.score) + float(c @ self.information @ c)
        return max(1.0, spread / dof)

    def residual_sums(self, coefficients: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Σ(ỹ - Z̃·c)² of the projected rows and their degrees of freedom, per axis (2,)."""
        c = np.asarray(coefficients, dtype=np.float64)
        rss = self.energy - 2.0 * self.cross @ c + np.einsum("k,akl,l->a", c, self.gram, c)
        return np.maximum(rss, 0.0), self.dof.copy()

    def mean_regressors(self) -> FloatArray:
        """The mission mean of each regressor (0 without samples)."""
        if self.samples <= 0.0:
            return np.zeros_like(self.x_sum)
        out: FloatArray = self.x_sum / self.samples
        return out


@dataclass(frozen=True)
class WindowEvidence:
    """One window's evidence, or why it has none.

    Attributes:
        evidence: (M4) of the window (None: not used).
        noise: Its robust noise per axis (σ_A, σ_E), rad (NaN when not used).
        reason: Why it is not used ("" when used).
        downweighted: Samples Huber's weights took below 1.
    """

    evidence: MissionEvidence | None
    noise: tuple[float, float] = (math.nan, math.nan)
    reason: str = ""
    downweighted: int = 0


def _orthonormal_basis(b: FloatArray) -> FloatArray:
    """An orthonormal basis of the columns of ``b`` (rank-revealing: SVD)."""
    u, s, _ = np.linalg.svd(b, full_matrices=False)
    keep = ~negligible(s)
    out: FloatArray = u[:, keep]
    return out


def _nuisance_basis(w: WindowSamples, degree: int) -> FloatArray:
    """The stacked (2n) columns (M2) projects out: a polynomial per axis, and g.

    g is taken of the station's displacement about the same polynomial fitted to its
    own path (per ENU axis): its smooth motion, like the object's, is the trend's; a
    ship kilometres from the origin, seeing an object circle, would otherwise put in g
    a smooth ``d·ê(t)`` of kilometres whose part beyond the trend, though centimetres,
    is not in the angles and, g being nearly in the span of the pitch terms, moved them.
    """
    t = w.t
    half = max(0.5 * float(t[-1] - t[0]), 1e-9)
    tau = (t - 0.5 * float(t[-1] + t[0])) / half
    poly = np.polynomial.legendre.legvander(tau, degree)
    zeros = np.zeros_like(poly)
    path, *_ = np.linalg.lstsq(poly, w.position, rcond=None)
    g = station_direction_change(w.position - poly @ path, w.y[:, 0], w.y[:, 1])
    stacked = np.block([[poly, zeros, g[:, :1]], [zeros, poly, g[:, 1:]]])
    return _orthonormal_basis(stacked)


def window_evidence(
    w: WindowSamples, options: InMissionOptions, expected_noise: tuple[float, float] | None
) -> WindowEvidence:
    """(M3, M4) of one window: the projected rows, the robust noise, the information.

    Args:
        w: The window's samples.
        options: The estimator's settings.
        expected_noise: σ_A, σ_E one sample should have (the configured noise), rad:
            a window noisier than ``max_noise_ratio`` times it is cut (None: none is).

    Returns:
        The window's evidence, or why it has none.
    """
    n = int(w.t.size)
    k = int(w.z.shape[-1])
    if n < options.min_window_samples:
        return WindowEvidence(None, reason="too few samples in the window")
    basis = _nuisance_basis(w, options.trend_degree)

    def project(v: FloatArray) -> FloatArray:
        out: FloatArray = v - basis @ (basis.T @ v)
        return out

    y = project(np.concatenate((w.y[:, 0], w.y[:, 1])))
    z = project(np.concatenate((w.z[:, 0, :], w.z[:, 1, :])))
    # The window's own fit: its residuals give the noise per axis and the Huber weights.
    own, *_ = np.linalg.lstsq(z, y, rcond=None)
    r = y - z @ own
    noise = (robust_sigma(r[:n]), robust_sigma(r[n:]))
    floor = 1e-3 * ARCSEC
    if expected_noise is not None and any(
        s > options.max_noise_ratio * max(e, floor)
        for s, e in zip(noise, expected_noise, strict=True)
    ):
        return WindowEvidence(
            None, noise, reason="the track is not smooth (a manoeuvre, a lost track)"
        )
    scale = np.concatenate((np.full(n, max(noise[0], floor)), np.full(n, max(noise[1], floor))))
    u = r / scale
    huber = np.minimum(1.0, HUBER_CUT / np.maximum(np.abs(u), 1e-300))
    weight = huber / scale**2
    zw = z * weight[:, None]
    rank = basis.shape[1]
    dof = np.full(2, 0.5 * (2 * n - rank))
    parts = (slice(0, n), slice(n, 2 * n))
    information, score = zw.T @ z, zw.T @ y
    own_info = np.linalg.pinv(information, rcond=RANK_RTOL, hermitian=True)
    evidence = MissionEvidence(
        information=information,
        score=score,
        gram=np.stack([z[p].T @ z[p] for p in parts]),
        cross=np.stack([z[p].T @ y[p] for p in parts]),
        energy=np.array([float(y[p] @ y[p]) for p in parts]),
        dof=dof,
        x_sum=np.asarray(w.x, dtype=np.float64).sum(axis=0) if k else np.zeros(0),
        samples=float(n),
        windows=1.0,
        consistency=float(score @ own_info @ score),
        ranks=float(numerical_rank(information, hermitian=True)) if k else 0.0,
    )
    return WindowEvidence(evidence, noise, downweighted=int(np.count_nonzero(huber < 1.0)))


@dataclass(frozen=True)
class TermPrior:
    """The calibration's terms as the prior of the mission's (module docstring).

    Attributes:
        terms: The terms the mission estimates, ``"<axis>:<regressor>"``.
        mean: c₀: the calibration's coefficient, 0 for a term it does not have.
        sigma: σ₀ of each coefficient (the calibration's σ and the transfer's).
        covariance: The calibration's covariance of the terms (0 for new ones): what an
            estimate that keeps the prior states.
        centres: The calibration's centre x̄_k; NaN for a term it does not have (its
            centre is then the mission's mean: the constants keep their meaning).
        reference: The swing's zero (R₀, P₀), rad: the calibration's, or (0, 0).
    """

    terms: tuple[str, ...]
    mean: FloatArray
    sigma: FloatArray
    covariance: FloatArray
    centres: FloatArray
    reference: tuple[float, float] = (0.0, 0.0)

    @cached_property
    def parsed(self) -> tuple[MotionTerm, ...]:
        """The terms as :class:`MotionTerm`."""
        return parse_terms(self.terms)

    @cached_property
    def axes(self) -> tuple[int, ...]:
        """The δ column of each term (0 roll, 1 pitch, 2 heading)."""
        return tuple(t.axis_index for t in self.parsed)


def in_mission_terms(
    motion: MotionModel | None, candidates: Sequence[str] | None
) -> tuple[str, ...]:
    """The terms a mission estimates: the calibration's, then ``candidates``
    (None: :data:`WAVE_BAND_TERMS`), each once."""
    own = motion.terms if motion is not None else ()
    extra = WAVE_BAND_TERMS if candidates is None else tuple(candidates)
    return tuple(t.name for t in parse_terms(tuple(dict.fromkeys((*own, *extra)))))


def term_prior(
    terms: Sequence[str],
    motion: MotionModel | None,
    covariance: ParameterCovariance | None,
    options: InMissionOptions,
) -> TermPrior:
    """The prior of ``terms`` from a calibration's motion model and covariance."""
    parsed = parse_terms(terms)
    names = tuple(t.name for t in parsed)
    k = len(names)
    own = {} if motion is None else dict(zip(motion.terms, range(len(motion.terms)), strict=True))
    mean = np.zeros(k)
    centres = np.full(k, math.nan)
    for j, name in enumerate(names):
        if name in own:
            assert motion is not None
            mean[j] = motion.coefficients[own[name]]
            centres[j] = motion.centres[own[name]]
    cov = covariance.restricted(names) if covariance is not None else np.zeros((k, k))
    transfer = np.array(
        [options.prior_arcsec * ARCSEC / REFERENCE_MOTION[t.regressor] for t in parsed]
    )
    sigma = np.sqrt(np.diag(cov) + transfer**2)
    reference = motion.reference if motion is not None else (0.0, 0.0)
    return TermPrior(names, mean, sigma, cov, centres, reference)


@dataclass(frozen=True)
class InMissionEstimate:
    """The terms in force for some measurements, and how the mission got them.

    Attributes:
        terms: The terms (the prior's order).
        coefficients: c_k applied, rad per unit.
        covariance: Their covariance: the posterior of all terms (M5 with every term
            free) when the mission's estimate is in use, else the calibration's.
        centres: x̄_k applied.
        status: One of :data:`STATUSES`.
        freed: The terms the mission moved from the prior, in the order freed.
        moved: Per term, (mission's estimate with every term free - prior) / its σ.
        prior: The calibration's coefficients c₀.
        windows: Windows that entered (weighted by forgetting).
        samples: Samples that entered (weighted).
        scatter: RMS of what the estimate leaves unexplained per axis (σ_A, σ_E), rad
            (None: not measured yet).
        information_ratio: The data's information over the prior's in the best-known
            combination of the terms.
        dispersion: φ of (M6): how much more the windows disagree than their noise says
            (1: not at all); the data's information is divided by it.
    """

    terms: tuple[str, ...]
    coefficients: FloatArray
    covariance: FloatArray
    centres: FloatArray
    status: str
    freed: tuple[str, ...] = ()
    moved: FloatArray = field(default_factory=lambda: np.zeros(0))
    prior: FloatArray = field(default_factory=lambda: np.zeros(0))
    windows: float = 0.0
    samples: float = 0.0
    scatter: tuple[float, float] | None = None
    information_ratio: float = 0.0
    dispersion: float = 1.0

    @property
    def in_use(self) -> bool:
        """Whether the mission's estimate replaces the calibration's terms."""
        return self.status == IN_MISSION

    @property
    def sigmas(self) -> FloatArray:
        """σ of each coefficient."""
        out: FloatArray = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        return out

    def with_scatter(self, scatter: FloatArray | None) -> InMissionEstimate:
        """This estimate with the scatter it leaves (None: unknown)."""
        value = None if scatter is None else (float(scatter[0]), float(scatter[1]))
        return replace(self, scatter=value)

    def motion_model(self, reference: tuple[float, float]) -> MotionModel:
        """The terms as a calibration's model (M1), those of coefficient 0 left out."""
        keep = [j for j, c in enumerate(self.coefficients) if c != 0.0]
        return MotionModel(
            tuple(self.terms[j] for j in keep),
            tuple(float(self.coefficients[j]) for j in keep),
            tuple(float(self.centres[j]) for j in keep),
            reference,
        )

    def describe_terms(self) -> list[str]:
        """One line per term: the coefficient applied ± σ, the prior, how far it moved."""
        lines = []
        sig = self.sigmas
        for j, name in enumerate(self.terms):
            unit = MotionTerm.parse(name).unit
            state = "freed" if name in self.freed else "prior"
            moved = self.moved[j] if self.moved.size else math.nan
            lines.append(
                f"{name} = {self.coefficients[j]:.3g} ± {sig[j]:.2g} {unit} ({state}; "
                f"calibration {self.prior[j]:.3g}; mission moved it {moved:+.1f}σ)"
            )
        return lines


def prior_estimate(prior: TermPrior, status: str, evidence: MissionEvidence) -> InMissionEstimate:
    """The calibration's terms, exactly, under a gate's status."""
    k = len(prior.terms)
    centres: FloatArray = np.where(
        np.isfinite(prior.centres), prior.centres, evidence.mean_regressors()
    )
    return InMissionEstimate(
        prior.terms,
        prior.mean.copy(),
        prior.covariance.copy(),
        centres,
        status,
        moved=np.zeros(k),
        prior=prior.mean.copy(),
        windows=evidence.windows,
        samples=evidence.samples,
    )


def _freed_gains(
    prior: TermPrior, evidence: MissionEvidence, free: NDArray[np.intp], at_prior: float
) -> FloatArray:
    """(M5) with only the terms of each row of ``free`` (t, m) free, the others at c₀: the
    fall of χ² from c₀ (``at_prior``) of each, the significance test of freeing them; the
    t fits in one batched solve."""
    c0 = prior.mean
    lam0 = 1.0 / prior.sigma**2
    info, score = evidence.information, evidence.score
    trial = np.arange(free.shape[0])[:, None]
    held = np.tile(c0, (free.shape[0], 1))
    held[trial, free] = 0.0  # c₀ of the terms held, 0 at the freed ones
    a = info[free[:, :, None], free[:, None, :]] + lam0[free][:, :, None] * np.eye(free.shape[1])
    b = lam0[free] * c0[free] + score[free] - np.einsum("tmk,tk->tm", info[free], held)
    c = np.tile(c0, (free.shape[0], 1))
    c[trial, free] = np.linalg.solve(a, b[..., None])[..., 0]
    gains: FloatArray = at_prior - (np.einsum("tk,kl,tl->t", c, info, c) - 2.0 * c @ score)
    return gains


def _chi2(evidence: MissionEvidence, v: FloatArray) -> float:
    """M5's χ² at coefficients v, up to a constant."""
    return float(v @ evidence.information @ v - 2.0 * evidence.score @ v)


def _significant_terms(
    prior: TermPrior, data: MissionEvidence, options: InMissionOptions
) -> list[int]:
    """The terms the mission moves from the prior, one at a time while each lowers χ² by
    at least ``significance²`` (forward selection on M5's partial fits)."""
    k = len(prior.terms)
    free: list[int] = []
    gain = 0.0
    at_prior = _chi2(data, prior.mean)
    while len(free) < min(options.max_terms, k):
        others = [j for j in range(k) if j not in free]
        gains = _freed_gains(prior, data, np.array([[*free, j] for j in others]), at_prior)
        # The largest fall; of equal ones the last term's.
        best = len(others) - 1 - int(np.argmax(gains[::-1]))
        if gains[best] - gain < options.significance**2:
            break
        free.append(others[best])
        gain = float(gains[best])
    return free


def estimate_terms(
    prior: TermPrior, evidence: MissionEvidence, options: InMissionOptions
) -> InMissionEstimate:
    """The terms in force given a mission's evidence (M5 with its gates; module docstring).

    Args:
        prior: The calibration's terms.
        evidence: The mission's windows, weighted.
        options: The estimator's settings.

    Returns:
        The estimate; its scatter is left to the caller (:meth:`InMissionEstimate.with_scatter`).
    """
    if evidence.windows <= 0.0:
        return prior_estimate(prior, PRIOR_NOT_TRACKED, evidence)
    k = len(prior.terms)
    lam0 = np.diag(1.0 / prior.sigma**2)
    # (M6): windows that disagree beyond their noise count for less (φ ≥ 1).
    first = np.asarray(
        np.linalg.solve(evidence.information + lam0, lam0 @ prior.mean + evidence.score),
        dtype=np.float64,
    )
    phi = evidence.dispersion(first)
    data = replace(evidence, information=evidence.information / phi, score=evidence.score / phi)
    posterior = np.asarray(np.linalg.inv(data.information + lam0), dtype=np.float64)
    full: FloatArray = posterior @ (lam0 @ prior.mean + data.score)
    moved = (full - prior.mean) / np.sqrt(np.diag(posterior))
    # The data's information against the prior's, in prior-σ units, and the largest effect
    # any term within its prior could have at this motion.
    whitened = data.information * np.outer(prior.sigma, prior.sigma)
    ratio = float(np.linalg.eigvalsh(0.5 * (whitened + whitened.T))[-1]) if k else 0.0
    spread = np.sqrt(
        np.diagonal(evidence.gram, axis1=1, axis2=2) / np.maximum(evidence.dof, 1e-300)[:, None]
    )
    effect = float(np.max(prior.sigma * spread.max(axis=0))) if k else 0.0
    if ratio < options.min_information or effect < options.min_effect_arcsec * ARCSEC:
        out = prior_estimate(prior, PRIOR_LITTLE_MOTION, evidence)
        return replace(out, moved=moved, information_ratio=ratio, dispersion=phi)
    free = _significant_terms(prior, data, options)
    if not free:
        out = prior_estimate(prior, PRIOR_CONFIRMED, evidence)
        return replace(out, moved=moved, information_ratio=ratio, dispersion=phi)
    # What the mission's terms change at this mission's motion (its columns' RMS).
    change = np.abs(full - prior.mean) * spread.max(axis=0)
    if float(change.max()) > options.max_term_arcsec * ARCSEC:
        out = prior_estimate(prior, PRIOR_IMPLAUSIBLE, evidence)
        return replace(out, moved=moved, information_ratio=ratio, dispersion=phi)
    centres = np.where(np.isfinite(prior.centres), prior.centres, evidence.mean_regressors())
    return InMissionEstimate(
        prior.terms,
        full,
        posterior,
        centres,
        IN_MISSION,
        freed=tuple(prior.terms[j] for j in free),
        moved=moved,
        prior=prior.mean.copy(),
        windows=evidence.windows,
        samples=evidence.samples,
        information_ratio=ratio,
        dispersion=phi,
    )


def station_direction_change(
    position: FloatArray, azimuth: FloatArray, elevation: FloatArray
) -> FloatArray:
    """``g_A``, ``g_E`` of (M2): the change of the direction (CA, CE) to an object at unit
    inverse range when the station is displaced by ``position``, (n, 2), rad·m.

    With ``u = (sin CA·cos CE, cos CA·cos CE, sin CE)`` (ENU) the direction, a displacement
    ``d`` of the station moves it by ``-P⊥·d/r``: ``ΔCA = -(d·ê_A)/(r·cos CE)``,
    ``ΔCE = -(d·ê_E)/r``, ``ê_A = (cos CA, -sin CA, 0)``,
    ``ê_E = (-sin CE·sin CA, -sin CE·cos CA, cos CE)``.

    Args:
        position: The station's ENU position about any fixed origin, (n, 3), m (NaN: none).
        azimuth: CA, rad.
        elevation: CE, rad.
    """
    sa, ca = np.sin(azimuth), np.cos(azimuth)
    se, ce = np.sin(elevation), np.cos(elevation)
    d = np.asarray(position, dtype=np.float64)
    along_a = d[:, 0] * ca - d[:, 1] * sa
    along_e = -se * (d[:, 0] * sa + d[:, 1] * ca) + ce * d[:, 2]
    out: FloatArray = np.stack((-along_a / np.maximum(ce, 1e-6), -along_e), axis=-1)
    return out


def forgetting_weight(windows_apart: float, options: InMissionOptions) -> float:
    """``e^{-Δt/T}`` of two windows ``windows_apart`` windows apart."""
    return math.exp(-abs(windows_apart) * options.window_s / options.forgetting_s)


def motion_delta(
    estimate: InMissionEstimate,
    x: FloatArray,
    axes: Sequence[int],
    azimuth_partials: FloatArray,
    elevation_partials: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """δ's motion part (M1) of an estimate at samples, and the variance of ErrA, ErrE it adds.

    Args:
        estimate: The terms in force.
        x: (n, K): the terms' regressors at the samples.
        axes: The δ column of each term (0 roll, 1 pitch, 2 heading).
        azimuth_partials: (n, 3): (dAR, dAP, 1) at the samples (Eq. 6).
        elevation_partials: (n, 3): (dER, dEP, 0).

    Returns:
        δ (n, 3), rad, and the variances (n,) of its ErrA and ErrE from the
        coefficients' covariance, rad².
    """
    u = np.asarray(x, dtype=np.float64) - estimate.centres
    onehot = np.zeros((len(axes), 3))
    onehot[np.arange(len(axes)), np.asarray(axes, dtype=np.intp)] = 1.0
    delta: FloatArray = (u * estimate.coefficients) @ onehot
    cov = estimate.covariance
    variances = []
    for k in (azimuth_partials, elevation_partials):
        j = u * (k @ onehot.T)  # dErr/dc_k: the term's partial times its centred regressor
        variances.append(np.einsum("nk,kl,nl->n", j, cov, j))
    return delta, variances[0], variances[1]
