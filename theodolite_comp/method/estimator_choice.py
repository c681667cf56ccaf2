"""Which estimator gives each attitude error (METHOD.md §4, "when the geometry does not fill
every segment").

``estimator="segmented"`` is the paper's segmented dual regression (Eq. 7-9),
all four segments of Eq. 8 or a refusal naming the short ones.
``estimator="joint"`` is the joint robust fit of (ErrR, ErrP, ErrH) on every
sample (:func:`theodolite_comp.method.joint_regression.joint_robust_fit`).
``estimator="auto"`` (the default) uses what the data determine:

1. every segment of Eq. 8 filled: the paper's segmented dual regression;
2. one of a parameter's two segments short: Eq. 9 one-sided for it (∂ = 1
   with only ErrX_A, ∂ = 0 with only ErrX_E), the other parameter as the paper;
3. both segments of a parameter short: the joint robust fit of all three;
4. then a parameter whose standard error exceeds ``max_sigma`` (of the
   :class:`DeterminationRule`, default 3″)
   moves the result to the joint fit, and if the joint fit cannot determine
   it either (rank deficiency, or its standard error above ``max_sigma``),
   the result is refused: :class:`UndeterminedError` names the parameter and
   what would determine it.

A segment counts as *filled* for ``auto`` when it has ``min_samples`` samples
and leverage (as for the paper's method) and, for the two azimuth segments,
when the stage-1 ErrH of Eq. 7 cannot leak more than the paper's tolerance
for a neglected term (24″·ε ≤ 0.5″) into it
(:func:`theodolite_comp.method.segmented_regression.stage_one_leak_bound`):
a segment whose regressor has one sign only (one target, on one side) would
carry a bias the paper's layout cancels by design.

The result says which estimator gave each parameter (``roll=segmented
pitch=one-sided:E heading=segmented``, or ``segmented`` / ``joint`` when all
agree) and carries the covariance of (ErrR, ErrP, ErrH[, τ]).

**Clock offset** (METHOD.md §9, :class:`TimeOffsetOptions`): τ is estimated
first, with the three constants, by the joint robust fit (it is observable
from the motion itself, whatever the layout); when determined (its standard
error at most ``max_sigma``) the observations are shifted by it
(:meth:`~theodolite_comp.method.residuals.Observations.shifted`) and the
constants estimated on them as above (a joint result is the four-parameter
fit itself). Within three standard errors of 0 it is not applied (the data
show no offset; its σ stays in the covariance). Not determined (little
motion): τ is not applied and not reported as a number. Beyond ``bound``
(50 ms): refused as a clock fault.

**Motion terms** (METHOD.md §3, :mod:`theodolite_comp.method.motion_selection`):
with ``motion`` options and an estimator other than ``segmented`` (the
paper's method has constants only), the terms of (M1) that earn their place
are selected first, with τ in the base model when it is estimated. None kept:
the rules above, unchanged. Some kept: the result is the joint robust fit of
the constants with them (and with τ, judged as above: determined, within its
bound, significant; else fitted without it), the covariance over every
parameter; the verdict on every candidate stays in the result.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import EstimationError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import (
    ATTITUDE_PARAMETERS,
    StackedFactor,
    correlation_matrix,
    null_direction,
    singular_values,
)
from theodolite_comp.method.error_terms import TIME_OFFSET, ErrorTerms
from theodolite_comp.method.fusion_weights import FusionWeights
from theodolite_comp.method.joint_regression import (
    ReferenceFitResult,
    design_matrix,
    joint_robust_fit,
)
from theodolite_comp.method.motion_selection import (
    MotionSelection,
    SelectionOptions,
    select_motion_terms,
)
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.segmented_regression import (
    DEFAULT_EPS,
    NEGLECTED_TERM_TOLERANCE,
    SegmentedRegressionResult,
    SegmentEstimates,
    SegmentOptions,
    SegmentSurvey,
    fuse_segments,
    survey_segments,
)
from theodolite_comp.method.target_sectors import SEGMENTS, plan_target_sectors
from theodolite_comp.method.validation import FloatArray, choice, positive_scalar
from theodolite_comp.parameters import ESTIMATORS

#: The attitude errors, in covariance order.
PARAMETERS: tuple[str, str, str] = ("roll", "pitch", "heading")

#: Largest standard error of a determined parameter by default, rad (3″).
DEFAULT_MAX_SIGMA: float = 3.0 * ARCSEC

#: The two Eq. 8 segments of each of ErrP and ErrR: (azimuth segment, elevation segment).
PARAMETER_SEGMENTS: dict[str, tuple[str, str]] = {
    "pitch": ("ErrP_A", "ErrP_E"),
    "roll": ("ErrR_A", "ErrR_E"),
}

WeightsProvider = Callable[[SegmentEstimates], tuple[FusionWeights | None, str]]
"""Fusion weights ∂P, ∂R for some segment estimates (Eq. 10-12), and a note saying how."""

Advice = Callable[[Sequence[str]], str]
"""What would determine some parameters ("roll", "pitch", "heading"), for a refusal."""


@dataclass(frozen=True)
class DeterminationRule:
    """When a parameter counts as determined, and what a refusal says would determine it.

    Attributes:
        max_sigma: Largest standard error of a determined parameter, rad (default 3″).
        advice: What would determine some parameters (for a refusal); None = the
            deck-azimuth sectors of their segments (:func:`sector_advice`).
    """

    max_sigma: float = DEFAULT_MAX_SIGMA
    advice: Advice | None = None

    def advise(self, survey: SegmentSurvey | None, parameters: Sequence[str]) -> str:
        """What would determine ``parameters`` (the advice, else their segments' sectors)."""
        if self.advice is not None:
            return self.advice(parameters)
        return sector_advice(survey, parameters)


@dataclass(frozen=True)
class TimeOffsetOptions:
    """Whether and how the clock offset τ is estimated (seconds).

    Attributes:
        estimate: Estimate τ (else the observations are taken as aligned).
        max_sigma: Largest standard error of a determined τ, s; beyond it τ is
            reported as not determined and not applied.
        bound: Largest |τ| accepted, s; beyond it the result is refused.
    """

    estimate: bool = True
    max_sigma: float = 0.2e-3
    bound: float = 0.05


#: A clock offset within this many standard errors of 0 is not applied: the data show none,
#: and applying noise would only move epochs (and the samples at a record's ends).
TIME_OFFSET_SIGNIFICANCE: float = 3.0


class TimeOffsetError(EstimationError):
    """The clock offset is beyond its bound: a clock fault, not a calibration."""


def time_offset_verdict(tau: float, sigma: float, options: TimeOffsetOptions) -> tuple[str, str]:
    """The verdict on a fitted clock offset τ ± σ (METHOD.md §9; docs/method.md's table).

    * "not determined": σ not finite or above ``options.max_sigma`` (too little
      motion): not applied;
    * beyond ``options.bound``: refused (:class:`TimeOffsetError`);
    * "not significant": ``|τ| <= TIME_OFFSET_SIGNIFICANCE·σ``: not applied, its σ kept;
    * "estimated": applied.

    Returns:
        (status, the note saying it).

    Raises:
        TimeOffsetError: |τ| beyond the bound (a clock fault, not a calibration).
    """
    if not (math.isfinite(sigma) and sigma <= options.max_sigma):
        return "not determined", (
            f"time offset not determined: σ {sigma * 1e3:.2f} ms > "
            f"{options.max_sigma * 1e3:.2f} ms "
            "(too little motion: it shows only through the attitude rates); not applied"
        )
    if abs(tau) > options.bound:
        raise TimeOffsetError(
            f"time offset {tau * 1e3:+.1f} ms ± {sigma * 1e3:.1f} ms between the attitude and the "
            f"theodolite clocks is beyond the {options.bound * 1e3:.0f} ms bound: a clock fault "
            "(check the time synchronisation of the INS and the theodolite), not a calibration"
        )
    if abs(tau) <= TIME_OFFSET_SIGNIFICANCE * sigma:
        return "not significant", (
            f"time offset {tau * 1e3:+.3f} ms ± {sigma * 1e3:.3f} ms: within "
            f"{TIME_OFFSET_SIGNIFICANCE:g}σ of none, not applied (its σ is kept in the covariance)"
        )
    return "estimated", (
        f"time offset {tau * 1e3:+.3f} ms ± {sigma * 1e3:.3f} ms estimated and applied"
    )


class UndeterminedError(EstimationError):
    """The data do not determine some attitude errors; no number is given for any.

    Attributes:
        parameters: The undetermined parameters ("roll", "pitch", "heading").
        sigmas: Their standard errors, rad (inf where the design is rank-deficient).
    """

    def __init__(self, parameters: Sequence[str], sigmas: Sequence[float], detail: str) -> None:
        """Build the message from the parameters, their standard errors and the advice."""
        self.parameters = tuple(parameters)
        self.sigmas = tuple(sigmas)
        named = ", ".join(
            f"Err{p[0].upper()} ({'rank-deficient' if math.isinf(s) else f'σ {s / ARCSEC:.1f}″'})"
            for p, s in zip(self.parameters, self.sigmas, strict=True)
        )
        super().__init__(f"the observations do not determine {named}. {detail}")


@dataclass(frozen=True)
class AttitudeEstimate:
    """(ErrR, ErrP, ErrH) with their covariance and the estimator behind each.

    Attributes:
        errors: ErrR, ErrP, ErrH, rad.
        covariance: 3x3 covariance of (ErrR, ErrP, ErrH), rad², read-only.
        sources: Per parameter (roll, pitch, heading): "segmented",
            "one-sided:A", "one-sided:E" or "joint".
        fusion_roll: ∂R of Eq. 9 used (1 or 0 one-sided; NaN for the joint fit).
        fusion_pitch: ∂P.
        condition_number: 2-norm condition number of the Eq. 6 design of the data.
        n_samples: Observations used.
        heading_estimator: Stage-1 estimator of Eq. 7 ("mean" or "rms").
        survey: The segment regressions that could be fitted (None for "joint").
        segmented: The Eq. 9 fusion (segmented or one-sided), None for the joint fit.
        joint: The joint fit, when it was made.
        weights: The GPS fusion weights (Eq. 10-12), when estimated.
        notes: Why this estimator, in words.
        time_offset: τ estimated and applied (relative to the observations' own
            alignment), s; 0 when not estimated or not determined.
        time_offset_stddev: Its standard error, s; NaN when not estimated or not
            determined.
        time_offset_status: "estimated" (and applied), "not significant" (estimated
            within `TIME_OFFSET_SIGNIFICANCE` σ of 0: not applied, its σ kept),
            "not determined" or "not estimated".
        time_offset_estimate: The fitted offset whether applied or not, s (NaN
            when not estimated).
        parameters: Names of the covariance's rows (the three errors, then
            ``time_offset`` when estimated, then the motion terms).
        motion: The motion terms kept, with their coefficients (None: constants only).
        motion_selection: The selection's verdict on every candidate (None when
            no selection was made).
    """

    errors: AttitudeErrors
    covariance: FloatArray
    sources: tuple[str, str, str]
    fusion_roll: float
    fusion_pitch: float
    condition_number: float
    n_samples: int
    heading_estimator: str
    survey: SegmentSurvey | None
    segmented: SegmentedRegressionResult | None
    joint: ReferenceFitResult | None
    weights: FusionWeights | None
    notes: tuple[str, ...]
    time_offset: float = 0.0
    time_offset_stddev: float = math.nan
    time_offset_status: str = "not estimated"
    time_offset_estimate: float = math.nan
    parameters: tuple[str, ...] = ATTITUDE_PARAMETERS
    motion: MotionModel | None = None
    motion_selection: MotionSelection | None = None

    @property
    def motion_terms(self) -> tuple[str, ...]:
        """Names of the motion terms kept (empty: the constant model)."""
        return self.motion.terms if self.motion is not None else ()

    @property
    def motion_sigmas(self) -> tuple[float, ...]:
        """Standard errors of the motion terms' coefficients, in term order."""
        diag = np.diag(self.covariance)
        return tuple(
            math.sqrt(max(float(diag[self.parameters.index(t)]), 0.0)) for t in self.motion_terms
        )

    @property
    def estimator(self) -> str:
        """``segmented`` or ``joint`` when one estimator gave all, else one entry per parameter."""
        if len(set(self.sources)) == 1 and self.sources[0] in ("segmented", "joint"):
            return self.sources[0]
        return " ".join(f"{p}={s}" for p, s in zip(PARAMETERS, self.sources, strict=True))

    @property
    def method(self) -> str:
        """ "segmented", "one-sided" or "joint"."""
        if "joint" in self.sources:
            return "joint"
        return "one-sided" if any(s.startswith("one-sided") for s in self.sources) else "segmented"

    @property
    def sigmas(self) -> tuple[float, float, float]:
        """Standard errors of (ErrR, ErrP, ErrH), rad."""
        s = np.sqrt(np.clip(np.diag(self.covariance), 0.0, None))
        return (float(s[0]), float(s[1]), float(s[2]))

    @property
    def stddev(self) -> AttitudeErrors:
        """Standard errors of (ErrR, ErrP, ErrH), rad (:attr:`sigmas`)."""
        return AttitudeErrors(*self.sigmas)

    @property
    def correlation(self) -> FloatArray:
        """Correlation matrix of the parameters."""
        return correlation_matrix(self.covariance)


def _with_time_offset(
    estimate: AttitudeEstimate, tau: ReferenceFitResult, status: str, notes: Sequence[str]
) -> AttitudeEstimate:
    """The estimate with τ of a fit that determined it, its :func:`time_offset_verdict`
    ``status`` ("estimated": applied, or "not significant"), τ not applied to the
    estimate's own.

    The estimate's covariance stays; τ's variance and its correlations with the
    estimate's parameters are the τ fit's (τ is inserted after the constants).
    """
    value, sig_tau = tau.value(TIME_OFFSET), tau.sigma(TIME_OFFSET)
    applied = status == "estimated"
    k = tau.parameters.index(TIME_OFFSET)
    corr = tau.correlation
    correlations = {p: float(corr[j, k]) for j, p in enumerate(tau.parameters) if j != k}
    return replace(
        _inserted_time_offset(estimate, sig_tau, correlations),
        time_offset=value if applied else 0.0,
        time_offset_stddev=sig_tau,
        time_offset_status=status,
        time_offset_estimate=value,
        notes=(*estimate.notes, *notes),
    )


def _inserted_time_offset(
    estimate: AttitudeEstimate, sigma: float, correlations: Mapping[str, float]
) -> AttitudeEstimate:
    """The estimate's covariance with a row for τ (after the constants): its σ, and its
    correlation with each parameter where known (0 elsewhere)."""
    names = (*estimate.parameters[:3], TIME_OFFSET, *estimate.parameters[3:])
    own = [names.index(p) for p in estimate.parameters]
    cov = np.zeros((len(names), len(names)))
    cov[np.ix_(own, own)] = estimate.covariance
    sig = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    i = names.index(TIME_OFFSET)
    for j, p in enumerate(names):
        c = correlations.get(p, 0.0) if p != TIME_OFFSET else 0.0
        cov[i, j] = cov[j, i] = (c if math.isfinite(c) else 0.0) * sig[j] * sigma
    cov[i, i] = sigma**2
    return replace(estimate, covariance=_readonly(cov), parameters=names)


def _estimate_time_offset(
    obs: Observations,
    options: TimeOffsetOptions,
    blocks: ArrayLike | None,
) -> tuple[ReferenceFitResult | None, str, list[str]]:
    """The four-parameter joint fit when it determines τ (None when it does not), τ's
    status (:func:`time_offset_verdict`), and why.

    Raises:
        TimeOffsetError: τ beyond its bound.
    """
    if obs.rates is None or obs.accelerations is None:
        return (
            None,
            "not determined",
            ["time offset not estimated: the observations carry no attitude rates"],
        )
    try:
        fit = joint_robust_fit(obs, blocks=blocks, terms=ErrorTerms(time_offset=True))
    except EstimationError as err:
        return None, "not determined", [f"time offset not determined ({err}); not applied"]
    status, note = time_offset_verdict(fit.value(TIME_OFFSET), fit.sigma(TIME_OFFSET), options)
    return (None if status == "not determined" else fit), status, [note]


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def segmented_covariance(result: SegmentedRegressionResult) -> FloatArray:
    """Covariance of Eq. 9's (ErrR, ErrP, ErrH), the four segments taken as independent.

    ErrH = mean(ErrA) - mean(dAP)·ErrP - mean(dAR)·ErrR, so it covaries with
    ErrP and ErrR through the two means; ErrR and ErrP come from disjoint fits.
    """
    var_r, var_p, var_h = (
        result.stddev.roll**2,
        result.stddev.pitch**2,
        result.stddev.heading**2,
    )
    seg = result.segments
    c_hr, c_hp = -seg.mean_dar * var_r, -seg.mean_dap * var_p
    return np.array([[var_r, 0.0, c_hr], [0.0, var_p, c_hp], [c_hr, c_hp, var_h]])


def _design_factor(obs: Observations) -> FloatArray:
    """The triangular factor of the Eq. 6 design, its rows stacked a chunk at a time: its
    singular values and null direction the design's to rounding, without the 2n × 3 design
    (nor its SVD's 2n × 3 factor) of a long record (issue 25)."""
    stack = StackedFactor(3)
    for chunk in obs.chunks():
        stack.add(design_matrix(chunk))
    return stack.r


def _condition_number(obs: Observations) -> float:
    """``np.linalg.cond`` of the Eq. 6 design (its 2-norm condition number), from its factor."""
    s = singular_values(_design_factor(obs))
    return float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf


def filled_segments(survey: SegmentSurvey) -> tuple[dict[str, str], list[str]]:
    """The segments ``auto`` may use, and why the others are left out.

    Returns:
        (segment → "" for each usable one, and a list of "segment: why" for the others).
    """
    usable: dict[str, str] = {}
    why = [f"{name}: {reason}" for name, _, reason in survey.shortfalls]
    for name, fit in survey.fits.items():
        if fit.leak_bound > NEGLECTED_TERM_TOLERANCE:
            why.append(
                f"{name}: its regressor {fit.regressor} is one-sided, the stage-1 ErrH "
                f"could leak up to {fit.leak_bound / ARCSEC:.1f}″ into it "
                f"(tolerance {NEGLECTED_TERM_TOLERANCE / ARCSEC:.1f}″)"
            )
        else:
            usable[name] = ""
    return usable, why


def sector_advice(survey: SegmentSurvey | None, parameters: Sequence[str]) -> str:
    """Where targets would determine some parameters: the (A, E) sectors of their segments."""
    roll = survey.median_roll if survey else 0.0
    pitch = survey.median_pitch if survey else 0.0
    eps = (survey.eps_roll, survey.eps_pitch) if survey else (DEFAULT_EPS, DEFAULT_EPS)
    plan = plan_target_sectors(roll, pitch, eps_roll=eps[0], eps_pitch=eps[1])
    vanishing = {name: partial for name, partial, _, _ in SEGMENTS}
    lines = []
    for p in parameters:
        if p == "heading":
            lines.append("ErrH: any target observed in azimuth determines it with ErrR and ErrP")
            continue
        for segment in PARAMETER_SEGMENTS[p]:
            text = plan.describe(vanishing[segment], min_leverage=0.05).replace("\n", "; ")
            lines.append(f"{segment}: {text}")
    return "Targets at these deck directions (A; true bearing ≈ A + heading) would:\n  " + (
        "\n  ".join(lines)
    )


def _undetermined(sigmas: Sequence[float], max_sigma: float) -> tuple[list[str], list[float]]:
    names, values = [], []
    for p, s in zip(PARAMETERS, sigmas, strict=True):
        if not (math.isfinite(s) and s <= max_sigma):
            names.append(p)
            values.append(s if math.isfinite(s) else math.inf)
    return names, values


def _rank_deficient(obs: Observations) -> tuple[list[str], list[float]] | None:
    """The parameters in the design's null space, when it is rank-deficient."""
    null = null_direction(_design_factor(obs))
    if null is None:
        return None
    involved = [p for p, v in zip(PARAMETERS, np.abs(null), strict=True) if v > 0.1]
    return involved, [math.inf] * len(involved)


def _joint(
    obs: Observations,
    *,
    blocks: ArrayLike | None,
    rule: DeterminationRule,
    heading_estimator: str,
    survey: SegmentSurvey | None,
    notes: list[str],
) -> AttitudeEstimate:
    deficient = _rank_deficient(obs)
    if deficient is not None:
        names, sigmas = deficient
        detail = rule.advise(survey, names)
        raise UndeterminedError(names, sigmas, "The design is rank-deficient. " + detail)
    fit = joint_robust_fit(obs, blocks=blocks)
    return _joint_estimate(
        obs,
        fit,
        rule=rule,
        heading_estimator=heading_estimator,
        survey=survey,
        notes=notes,
        what="joint robust fit",
    )


def _joint_estimate(
    obs: Observations,
    fit: ReferenceFitResult,
    *,
    rule: DeterminationRule,
    heading_estimator: str,
    survey: SegmentSurvey | None,
    notes: Sequence[str],
    what: str,
) -> AttitudeEstimate:
    """A joint fit as the estimate, refused when it does not determine a constant."""
    sig = fit.stddev.as_tuple()
    names, values = _undetermined(sig, rule.max_sigma)
    if names:
        detail = rule.advise(survey, names)
        raise UndeterminedError(
            names, values, f"Limit {rule.max_sigma / ARCSEC:.1f}″ ({what}). {detail}"
        )
    return AttitudeEstimate(
        errors=fit.errors,
        covariance=_readonly(np.array(fit.covariance)),
        sources=("joint", "joint", "joint"),
        fusion_roll=math.nan,
        fusion_pitch=math.nan,
        condition_number=_condition_number(obs),
        n_samples=obs.n_samples,
        heading_estimator=heading_estimator,
        survey=survey,
        segmented=None,
        joint=fit,
        weights=None,
        notes=tuple(notes),
        parameters=fit.parameters,
    )


def _fused(
    obs: Observations,
    survey: SegmentSurvey,
    usable: dict[str, str],
    weights: WeightsProvider | None,
    notes: list[str],
) -> AttitudeEstimate:
    """Eq. 9 over the usable segments, one-sided where a parameter has only one."""
    substitutes: dict[str, str] = {}
    sources: dict[str, str] = {}
    fixed: dict[str, float] = {}
    for p, (a_name, e_name) in PARAMETER_SEGMENTS.items():
        has_a, has_e = a_name in usable, e_name in usable
        if has_a and has_e:
            sources[p] = "segmented"
        elif has_a:
            substitutes[e_name], sources[p], fixed[p] = a_name, "one-sided:A", 1.0
        else:
            substitutes[a_name], sources[p], fixed[p] = e_name, "one-sided:E", 0.0
    kept = replace(survey, fits={k: v for k, v in survey.fits.items() if k in usable})
    segments = kept.estimates(substitutes)
    found, note = weights(segments) if weights is not None else (None, "")
    if note:
        notes.append(note)
    w_p = fixed.get("pitch", found.fusion_pitch if found else 0.5)
    w_r = fixed.get("roll", found.fusion_roll if found else 0.5)
    for p, w in fixed.items():
        notes.append(f"Err{p[0].upper()} one-sided (Eq. 9 with ∂{p[0].upper()} = {w:g})")
    result = fuse_segments(segments, fusion_pitch=w_p, fusion_roll=w_r)
    return AttitudeEstimate(
        errors=result.errors,
        covariance=_readonly(segmented_covariance(result)),
        sources=(sources["roll"], sources["pitch"], "segmented"),
        fusion_roll=w_r,
        fusion_pitch=w_p,
        condition_number=_condition_number(obs),
        n_samples=obs.n_samples,
        heading_estimator=survey.heading_estimator,
        survey=survey,
        segmented=result,
        joint=None,
        weights=found,
        notes=tuple(notes),
    )


def estimate_attitude_errors(
    obs: Observations,
    *,
    estimator: str = "auto",
    segments: SegmentOptions | None = None,
    determination: DeterminationRule | None = None,
    blocks: ArrayLike | None = None,
    weights: WeightsProvider | None = None,
    time_offset: TimeOffsetOptions | None = None,
    motion: SelectionOptions | None = None,
) -> AttitudeEstimate:
    """(ErrR, ErrP, ErrH) by the estimator asked for, or by what the data determine (module doc).

    Args:
        obs: Target observations with residuals.
        estimator: "auto" (default), "segmented" (the paper's, all four segments)
            or "joint" (the joint robust fit).
        segments: The selection of Eq. 8 (ε_R, ε_P, the stage-1 ErrH of Eq. 7, the
            samples and leverage a segment needs); None = the defaults.
        determination: The largest standard error of a determined parameter (rad) and
            what a refusal advises (None: 3″, the deck-azimuth sectors of the segments).
        blocks: Block id of each observation for the joint fit's covariance
            (:func:`theodolite_comp.method.residuals.time_blocks`); None = per sample.
        weights: Fusion weights for segment estimates (Eq. 10-12); None = 0.5.
        time_offset: Estimate the clock offset τ first (module docstring); None =
            not estimated.
        motion: Select motion terms of (M1) by these options (module docstring);
            None = the constant model (so is ``estimator="segmented"``).

    Returns:
        The estimate, its covariance and where each parameter came from.

    Raises:
        InputError: an unknown estimator or bad thresholds.
        SegmentShortfallError: ``estimator="segmented"`` and a segment is short.
        UndeterminedError: a parameter is not determined (``auto`` or ``joint``).
        TimeOffsetError: the clock offset is beyond its bound.
        EstimationError: too few observations for the joint fit.
    """
    choice("estimator", estimator, ESTIMATORS)
    rule = determination or DeterminationRule()
    positive_scalar("max_sigma", rule.max_sigma)
    options = segments or SegmentOptions()
    selection = None
    if motion is not None and estimator != "segmented":
        estimate_tau = time_offset is not None and time_offset.estimate
        selection = select_motion_terms(obs, motion, time_offset=estimate_tau, blocks=blocks)
        if selection.terms:
            return _with_motion_terms(
                obs,
                selection,
                time_offset=time_offset,
                blocks=blocks,
                rule=rule,
                heading_estimator=options.heading_estimator,
            )
    constants = functools.partial(
        _estimate_constants,
        estimator=estimator,
        segments=options,
        rule=rule,
        blocks=blocks,
        weights=weights,
    )
    result = _constant_model(obs, constants, time_offset=time_offset, blocks=blocks)
    if selection is None:
        return result
    return replace(
        result,
        motion_selection=selection,
        notes=(*result.notes, "no motion term kept: the constant model"),
    )


def _constant_model(
    obs: Observations,
    constants: Callable[[Observations], AttitudeEstimate],
    *,
    time_offset: TimeOffsetOptions | None,
    blocks: ArrayLike | None,
) -> AttitudeEstimate:
    """The constants (and τ) without motion terms: τ first, then ``constants`` (the
    estimator's rules) on the observations aligned by it."""
    if time_offset is None or not time_offset.estimate:
        return constants(obs)
    tau_fit, status, tau_notes = _estimate_time_offset(obs, time_offset, blocks)
    applied = tau_fit is not None and status == "estimated"
    aligned = obs.shifted(tau_fit.value(TIME_OFFSET)) if tau_fit is not None and applied else obs
    result = constants(aligned)
    if tau_fit is None:
        return replace(result, notes=(*result.notes, *tau_notes), time_offset_status=status)
    if tau_fit is not None and applied and result.joint is not None:
        # The joint result is the four-parameter fit itself (one fit, one covariance).
        result = replace(
            result,
            errors=tau_fit.errors,
            covariance=_readonly(np.array(tau_fit.covariance[:3, :3])),
            joint=tau_fit,
        )
    return _with_time_offset(result, tau_fit, status, tau_notes)


def _with_motion_terms(
    obs: Observations,
    selection: MotionSelection,
    *,
    time_offset: TimeOffsetOptions | None,
    blocks: ArrayLike | None,
    rule: DeterminationRule,
    heading_estimator: str,
) -> AttitudeEstimate:
    """The joint fit of the constants with the kept motion terms (and τ when it holds)."""
    kept = ", ".join(selection.terms)
    notes = [f"motion terms kept: {kept}; joint robust fit of the constants with them"]
    estimate_tau = time_offset is not None and time_offset.estimate and obs.rates is not None
    status = "not estimated"
    with_tau = False
    if estimate_tau:
        # Decided on the selection's first-order fit (τ in its base model), so that the
        # exact joint fit is made once: with τ only when τ is there.
        assert time_offset is not None and selection.time_offset is not None
        tau, sigma = selection.time_offset
        first: list[str] = []
        status = _motion_time_offset_status(obs, tau, sigma, time_offset, blocks, first)
        with_tau = status == "estimated"
        if not with_tau:
            notes.extend(first)  # else the exact fit's own figures are said
    fit = joint_robust_fit(
        obs, blocks=blocks, terms=ErrorTerms(time_offset=with_tau, motion=selection.model)
    )
    if with_tau:
        assert time_offset is not None
        tau, sigma = fit.value(TIME_OFFSET), fit.sigma(TIME_OFFSET)
        status = _motion_time_offset_status(obs, tau, sigma, time_offset, blocks, notes)
        if status != "estimated":  # the exact fit disagrees with the first-order one
            fit = joint_robust_fit(obs, blocks=blocks, terms=ErrorTerms(motion=selection.model))
    start = 4 if TIME_OFFSET in fit.parameters else 3
    estimate = replace(
        _joint_estimate(
            obs,
            fit,
            rule=rule,
            heading_estimator=heading_estimator,
            survey=None,
            notes=notes,
            what=f"joint fit with motion terms {kept}",
        ),
        motion=replace(selection.model, coefficients=tuple(fit.values[start:])),
        motion_selection=selection,
        time_offset_status=status,
    )
    if status == "estimated":
        value = fit.value(TIME_OFFSET)
        return replace(
            estimate,
            time_offset=value,
            time_offset_stddev=fit.sigma(TIME_OFFSET),
            time_offset_estimate=value,
        )
    if status == "not significant":  # not applied: its σ kept, as the constant model does
        assert selection.time_offset is not None
        value, sigma = selection.time_offset
        return replace(
            _inserted_time_offset(estimate, sigma, selection.time_offset_correlations),
            time_offset_stddev=sigma,
            time_offset_estimate=value,
        )
    return estimate


def _motion_time_offset_status(
    obs: Observations,
    tau: float,
    sigma: float,
    options: TimeOffsetOptions,
    blocks: ArrayLike | None,
    notes: list[str],
) -> str:
    """τ's status beside the motion terms (:func:`time_offset_verdict`, as the constant
    model's); the note said.

    Raises:
        TimeOffsetError: beyond the bound (said with the constant model's offset when that
            is beyond it too: terms in the rates could take a share of it).
    """
    try:
        status, note = time_offset_verdict(tau, sigma, options)
    except TimeOffsetError:
        _estimate_time_offset(obs, options, blocks)  # raises with the constant model's
        raise
    notes.append(note)
    return status


def _estimate_constants(
    obs: Observations,
    *,
    estimator: str,
    segments: SegmentOptions,
    rule: DeterminationRule,
    blocks: ArrayLike | None,
    weights: WeightsProvider | None,
) -> AttitudeEstimate:
    """The three constants by the estimator asked for (the body of the module's rules)."""
    limit = rule.max_sigma
    heading_estimator = segments.heading_estimator
    notes: list[str] = []
    if estimator == "joint":
        notes.append("joint robust fit (estimator: joint)")
        return _joint(
            obs,
            blocks=blocks,
            rule=rule,
            heading_estimator=heading_estimator,
            survey=None,
            notes=notes,
        )
    survey = survey_segments(obs, segments, blocks=blocks)
    if estimator == "segmented":
        if not survey.complete:
            raise survey.shortfall_error(segments.min_leverage)
        return _fused(obs, survey, dict.fromkeys(survey.fits, ""), weights, notes)

    usable, left_out = filled_segments(survey)
    notes.extend(f"not used: {w}" for w in left_out)
    if all(any(s in usable for s in pair) for pair in PARAMETER_SEGMENTS.values()):
        fused = _fused(obs, survey, usable, weights, notes)
        names, _ = _undetermined(fused.sigmas, limit)
        if not names:
            return fused
        notes = [
            *fused.notes,
            f"{', '.join(f'Err{n[0].upper()}' for n in names)} of Eq. 9 above "
            f"{limit / ARCSEC:.1f}″: joint robust fit instead",
        ]
    else:
        short = [
            f"Err{p[0].upper()}"
            for p, pair in PARAMETER_SEGMENTS.items()
            if not any(s in usable for s in pair)
        ]
        notes.append(f"both Eq. 8 segments of {', '.join(short)} short: joint robust fit")
    return _joint(
        obs,
        blocks=blocks,
        rule=rule,
        heading_estimator=heading_estimator,
        survey=survey,
        notes=notes,
    )
