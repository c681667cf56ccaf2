"""Segmented dual regression (Eq. 7-9), as METHOD.md §4 reads it.

1. ErrH from the azimuth residuals (Eq. 7): by default their **mean** (the
   least-squares offset); ``heading_estimator="rms"`` keeps the paper's literal
   ``std`` = RMS operator, which loses the sign. The result says which.
2. Four one-parameter regressions through the origin (Eq. 8), each on the
   samples where the other partial vanishes::

       ErrP_A: (ErrA - ErrH) = dAP·ErrP_A   where |dAR| ≤ ε_R
       ErrR_A: (ErrA - ErrH) = dAR·ErrR_A   where |dAP| ≤ ε_P
       ErrP_E:  ErrE         = dEP·ErrP_E   where |dER| ≤ ε_R
       ErrR_E:  ErrE         = dER·ErrR_E   where |dEP| ≤ ε_P

   ε = 0.02 so that 24″·ε ≤ 0.5″ of the neglected term.
3. Fusion (Eq. 9) with weights ∂P, ∂R ∈ [0, 1]::

       ErrP = ∂P·ErrP_A + (1-∂P)·ErrP_E
       ErrR = ∂R·ErrR_A + (1-∂R)·ErrR_E
       ErrH = mean(ErrA - dAP·ErrP - dAR·ErrR)

Standard errors: each through-origin fit gives ``s/sqrt(Σx²)`` with
``s² = Σ(y - b·x)²/(n-1)``; the stage-1 ErrH is taken as exact inside the
A-segment fits (as the paper does); the fusion propagates the four errors
assuming independence; ErrH's error adds the scatter of its Eq. 9 terms.

Note: the stage-1 mean of ErrA also contains ``mean(dAR)·ErrR + mean(dAP)·ErrP``;
it cancels from the A-segment fits only when their regressors are balanced in
sign (targets on both sides). Eq. 9's ErrH does not have that bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError, SegmentShortfallError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import cr1_correction
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.target_sectors import SEGMENTS, plan_target_sectors
from theodolite_comp.method.validation import (
    FloatArray,
    choice,
    finite_scalar,
    positive_scalar,
)
from theodolite_comp.parameters import HEADING_ESTIMATORS

#: Paper's selection threshold ε_R = ε_P.
DEFAULT_EPS: float = 0.02

#: Fewest samples a segment needs by default (2 would leave one degree of freedom).
DEFAULT_MIN_SAMPLES: int = 5

#: Smallest RMS of a segment's regressor by default: below ε, the neglected
#: term is as large as the fitted one and the slope is not determined.
DEFAULT_MIN_LEVERAGE: float = DEFAULT_EPS

#: The paper's attitude-error bounds on |ErrR| and |ErrP| (rad): what a neglected term can hold.
ROLL_PITCH_BOUND: float = 24.0 * ARCSEC

#: The paper's tolerance for a neglected term: 24″·ε ≤ 0.5″ (Eq. 8's selection).
NEGLECTED_TERM_TOLERANCE: float = 0.5 * ARCSEC


@dataclass(frozen=True)
class SegmentOptions:
    """The selection of Eq. 8 and what a segment needs to count as fitted.

    Checked where they are used (:func:`survey_segments`: InputError names the field).

    Attributes:
        eps_roll: ε_R, bound on |dAR| and |dER| for selection.
        eps_pitch: ε_P, bound on |dAP| and |dEP|.
        heading_estimator: Stage-1 ErrH of Eq. 7: "mean" (default) or "rms".
        min_samples: Fewest samples a segment needs (>= 2).
        min_leverage: Smallest RMS of the regressor within a segment.
    """

    eps_roll: float = DEFAULT_EPS
    eps_pitch: float = DEFAULT_EPS
    heading_estimator: str = "mean"
    min_samples: int = DEFAULT_MIN_SAMPLES
    min_leverage: float = DEFAULT_MIN_LEVERAGE


@dataclass(frozen=True)
class SegmentFit:
    """One single-parameter regression through the origin (Eq. 8).

    Attributes:
        name: "ErrP_A", "ErrR_A", "ErrP_E" or "ErrR_E".
        selection: The sample selection, e.g. ``|dAR| <= 0.02``.
        regressor: The partial regressed on ("dAP", ...).
        value: The estimate, rad.
        stddev: Its standard error, rad.
        n_samples: Samples selected.
        leverage: RMS of the regressor over the selected samples.
        rms_residual: RMS of the fit's residuals, rad.
        leak_bound: Largest error the stage-1 ErrH can leak into this fit
            (:func:`stage_one_leak_bound`; 0 for the elevation segments), rad.
    """

    name: str
    selection: str
    regressor: str
    value: float
    stddev: float
    n_samples: int
    leverage: float
    rms_residual: float
    leak_bound: float = 0.0


@dataclass(frozen=True)
class SegmentEstimates:
    """The four segment fits and what Eq. 9 needs for any fusion weights.

    Attributes:
        pitch_a: ErrP_A.
        roll_a: ErrR_A.
        pitch_e: ErrP_E.
        roll_e: ErrR_E.
        err_heading_initial: Stage-1 ErrH (Eq. 7), rad.
        heading_estimator: "mean" or "rms" (stage 1).
        eps_roll: ε_R used.
        eps_pitch: ε_P used.
        n_samples: Samples in the data.
        mean_err_a: mean(ErrA), rad.
        mean_dap: mean(dAP).
        mean_dar: mean(dAR).
        cov_terms: Covariance matrix (population, 3x3, row-major) of
            (ErrA, dAP, dAR) over the data, for the scatter of Eq. 9's ErrH.
    """

    pitch_a: SegmentFit
    roll_a: SegmentFit
    pitch_e: SegmentFit
    roll_e: SegmentFit
    err_heading_initial: float
    heading_estimator: str
    eps_roll: float
    eps_pitch: float
    n_samples: int
    mean_err_a: float
    mean_dap: float
    mean_dar: float
    cov_terms: tuple[float, ...]

    def fused(self, fusion_pitch: float, fusion_roll: float) -> tuple[float, float, float]:
        """(ErrR, ErrP, ErrH) of Eq. 9 for given weights, rad (no checks)."""
        err_pitch = fusion_pitch * self.pitch_a.value + (1.0 - fusion_pitch) * self.pitch_e.value
        err_roll = fusion_roll * self.roll_a.value + (1.0 - fusion_roll) * self.roll_e.value
        return err_roll, err_pitch, self.heading_eq9(err_pitch, err_roll)

    def heading_eq9(self, err_pitch: float, err_roll: float) -> float:
        """Eq. 9's ErrH over the data (:func:`eq9_heading`), rad."""
        return eq9_heading(self.mean_err_a, self.mean_dap, self.mean_dar, err_pitch, err_roll)


@dataclass(frozen=True)
class SegmentedRegressionResult:
    """Outcome of the segmented dual regression.

    Attributes:
        errors: ErrR (measured minus true roll), ErrP, ErrH of Eq. 9, rad.
        stddev: Their standard errors, rad.
        fusion_pitch: ∂P used.
        fusion_roll: ∂R used.
        heading_estimator: Stage-1 estimator used ("mean" or "rms").
        segments: The four segment fits.
        n_samples: Samples in the data.
        method: "segmented".
    """

    errors: AttitudeErrors
    stddev: AttitudeErrors
    fusion_pitch: float
    fusion_roll: float
    heading_estimator: str
    segments: SegmentEstimates
    n_samples: int
    method: str = "segmented"


def _through_origin(
    x: FloatArray, y: FloatArray, blocks: NDArray[np.int64] | None = None
) -> tuple[float, float, float]:
    """Slope of y = b·x by least squares, its standard error, and the residual RMS.

    Without blocks the standard error is ``s/sqrt(Σx²)``; with blocks (ids of
    samples whose residuals may be correlated) it is the cluster-robust
    ``sqrt(C/(C-1)·Σ_c (Σ_{i∈c} x_i·r_i)²)/Σx²`` over the C blocks.
    """
    sxx = float(np.dot(x, x))
    b = float(np.dot(x, y)) / sxx
    r = y - b * x
    rss = float(np.dot(r, r))
    if blocks is None:
        se = math.sqrt(rss / (x.size - 1) / sxx)
    else:
        _, index = np.unique(blocks, return_inverse=True)
        scores = np.bincount(index, weights=x * r)
        c = scores.size
        se = math.sqrt(float(np.dot(scores, scores)) * cr1_correction(x.size, 1, c)) / sxx
    return b, se, math.sqrt(rss / x.size)


def stage_one_heading(err_a: FloatArray, estimator: str = "mean") -> float:
    """ErrH of Eq. 7 from all azimuth residuals.

    Args:
        err_a: ErrA, rad.
        estimator: "mean" (METHOD.md's reading, signed) or "rms" (the paper's
            literal std = RMS operator, always >= 0).

    Returns:
        ErrH, rad.

    Raises:
        InputError: unknown estimator.
    """
    choice("heading_estimator", estimator, HEADING_ESTIMATORS)
    if estimator == "mean":
        return float(np.mean(err_a))
    return float(np.sqrt(np.mean(err_a * err_a)))


@dataclass(frozen=True)
class SegmentSurvey:
    """Stage 1 and every segment of Eq. 8 that the data can fit, with why the others cannot.

    Attributes:
        fits: Segment name → its fit, for the segments with enough samples and leverage.
        shortfalls: (segment, samples selected, why) for the others.
        min_samples: The fewest samples a segment needed.
        err_heading_initial: Stage-1 ErrH (Eq. 7), rad.
        heading_estimator: "mean" or "rms".
        eps_roll: ε_R used.
        eps_pitch: ε_P used.
        n_samples: Samples in the data.
        mean_err_a: mean(ErrA), rad.
        mean_dap: mean(dAP).
        mean_dar: mean(dAR).
        cov_terms: Population covariance (3x3, row-major) of (ErrA, dAP, dAR).
        median_roll: Median measured roll of the data, rad (for sector plans).
        median_pitch: Median measured pitch, rad.
    """

    fits: dict[str, SegmentFit]
    shortfalls: tuple[tuple[str, int, str], ...]
    min_samples: int
    err_heading_initial: float
    heading_estimator: str
    eps_roll: float
    eps_pitch: float
    n_samples: int
    mean_err_a: float
    mean_dap: float
    mean_dar: float
    cov_terms: tuple[float, ...]
    median_roll: float
    median_pitch: float

    @property
    def complete(self) -> bool:
        """Every segment of Eq. 8 was fitted."""
        return not self.shortfalls

    def estimates(self, substitutes: dict[str, str] | None = None) -> SegmentEstimates:
        """The four fits as `SegmentEstimates`.

        Args:
            substitutes: Missing segment → the fitted segment standing in for it
                (a one-sided fusion: ErrP_A for ErrP_E, say), so that Eq. 9
                gives the present segment's value whatever the weight.

        Raises:
            KeyError: a segment is neither fitted nor substituted.
        """
        subs = substitutes or {}

        def get(name: str) -> SegmentFit:
            return self.fits[name] if name in self.fits else self.fits[subs[name]]

        return SegmentEstimates(
            pitch_a=get("ErrP_A"),
            roll_a=get("ErrR_A"),
            pitch_e=get("ErrP_E"),
            roll_e=get("ErrR_E"),
            err_heading_initial=self.err_heading_initial,
            heading_estimator=self.heading_estimator,
            eps_roll=self.eps_roll,
            eps_pitch=self.eps_pitch,
            n_samples=self.n_samples,
            mean_err_a=self.mean_err_a,
            mean_dap=self.mean_dap,
            mean_dar=self.mean_dar,
            cov_terms=self.cov_terms,
        )

    def shortfall_error(self, min_leverage: float) -> SegmentShortfallError:
        """The error naming every short segment and the (A, E) sectors that would fill it."""
        plan = plan_target_sectors(
            self.median_roll, self.median_pitch, eps_roll=self.eps_roll, eps_pitch=self.eps_pitch
        )
        vanishing_of = {s[0]: s[1] for s in SEGMENTS}
        shortfalls = tuple(
            (
                name,
                n,
                self.min_samples,
                why
                + "; "
                + plan.describe(vanishing_of[name], min_leverage=max(min_leverage, 0.05)).replace(
                    "\n", "\n    "
                ),
            )
            for name, n, why in self.shortfalls
        )
        return SegmentShortfallError(
            shortfalls,
            f"{self.n_samples} samples, eps_roll={self.eps_roll:g}, eps_pitch={self.eps_pitch:g}, "
            f"min_samples={self.min_samples}; sectors planned for "
            f"roll={math.degrees(self.median_roll):.2f}°, "
            f"pitch={math.degrees(self.median_pitch):.2f}° "
            "(deck azimuth A; true bearing ≈ A + heading).",
        )


def stage_one_leak_bound(
    x: FloatArray, mean_dap: float, mean_dar: float, bound: float = ROLL_PITCH_BOUND
) -> float:
    """Largest error the stage-1 ErrH of Eq. 7 can put into an A-segment fit of Eq. 8.

    The stage-1 mean of ErrA is ``ErrH + mean(dAP)·ErrP + mean(dAR)·ErrR``;
    subtracted from the A-segment's residuals it leaves the offset
    ``-(mean(dAP)·ErrP + mean(dAR)·ErrR)``, which a fit through the origin on
    regressor ``x`` turns into ``offset·Σx/Σx²``. With |ErrR|, |ErrP| at most
    ``bound`` (the paper's 24″) the leak is at most
    ``|Σx|/Σx² · (|mean dAP| + |mean dAR|)·bound``: zero when the regressor takes
    both signs in balance (the planned layout), large for targets on one side.

    Args:
        x: The segment's regressor over its selected samples.
        mean_dap: mean(dAP) over all the data.
        mean_dar: mean(dAR) over all the data.
        bound: Largest |ErrR|, |ErrP|, rad.

    Returns:
        The bound, rad.
    """
    sxx = float(np.dot(x, x))
    return abs(float(np.sum(x))) / sxx * (abs(mean_dap) + abs(mean_dar)) * bound


def survey_segments(
    obs: Observations,
    options: SegmentOptions | None = None,
    *,
    blocks: ArrayLike | None = None,
) -> SegmentSurvey:
    """Stage 1 and each segment regression of Eq. 7-8 that the data can give.

    Args:
        obs: Target observations with residuals.
        options: The selection of Eq. 8 (None: the defaults, ε = 0.02).
        blocks: Block id of each observation (samples whose residuals may be
            correlated, :func:`theodolite_comp.method.residuals.time_blocks`) for
            the standard errors; None = every sample independent (the paper's).

    Returns:
        The fitted segments and, for the others, how many samples they had and why
        that is not enough. Never raises for short segments.

    Raises:
        InputError: bad thresholds or estimator name.
    """
    o = options or SegmentOptions()
    er = positive_scalar("eps_roll", o.eps_roll)
    ep = positive_scalar("eps_pitch", o.eps_pitch)
    lev_min = positive_scalar("min_leverage", o.min_leverage, allow_zero=True)
    need = int(finite_scalar("min_samples", o.min_samples, 2, math.inf))
    h0 = stage_one_heading(obs.err_a, o.heading_estimator)

    p = obs.partials
    mean_dap, mean_dar = float(np.mean(p.dap)), float(np.mean(p.dar))
    columns = {"dAR": p.dar, "dAP": p.dap, "dER": p.der, "dEP": p.dep}
    y_a = obs.err_a - h0
    ids = None if blocks is None else np.asarray(blocks).astype(np.int64)
    if ids is not None and ids.shape != (obs.n_samples,):
        raise InputError(f"blocks: expected one id per observation, got shape {ids.shape}")
    fits: dict[str, SegmentFit] = {}
    short: list[tuple[str, int, str]] = []
    for name, vanishing, kind, regressor in SEGMENTS:
        eps = er if kind == "roll" else ep
        mask = np.abs(columns[vanishing]) <= eps
        x = columns[regressor][mask]
        azimuth_segment = name.endswith("_A")
        y = (y_a if azimuth_segment else obs.err_e)[mask]
        n = int(x.size)
        leverage = float(np.sqrt(np.mean(x * x))) if n else 0.0
        selection = f"|{vanishing}| <= {eps:g}"
        if n < need or leverage <= lev_min:
            why = (
                f"{n} sample(s) with {selection}"
                if n < need
                else f"{n} samples with {selection} but RMS |{regressor}| = {leverage:.3g} "
                f"<= {lev_min:g} (no leverage)"
            )
            short.append((name, n, why))
            continue
        b, se, rms_res = _through_origin(x, y, None if ids is None else ids[mask])
        leak = stage_one_leak_bound(x, mean_dap, mean_dar) if azimuth_segment else 0.0
        fits[name] = SegmentFit(name, selection, regressor, b, se, n, leverage, rms_res, leak)

    terms = np.vstack((obs.err_a, p.dap, p.dar))
    cov = np.cov(terms, bias=True) if obs.n_samples > 1 else np.zeros((3, 3))
    return SegmentSurvey(
        fits=fits,
        shortfalls=tuple(short),
        min_samples=need,
        err_heading_initial=h0,
        heading_estimator=o.heading_estimator,
        eps_roll=er,
        eps_pitch=ep,
        n_samples=obs.n_samples,
        mean_err_a=float(np.mean(obs.err_a)),
        mean_dap=mean_dap,
        mean_dar=mean_dar,
        cov_terms=tuple(float(c) for c in np.asarray(cov).ravel()),
        median_roll=float(np.median(obs.R)),
        median_pitch=float(np.median(obs.P)),
    )


def fit_segments(obs: Observations, options: SegmentOptions | None = None) -> SegmentEstimates:
    """Stage 1 and the four segment regressions (Eq. 7-8), all of them or none.

    Args:
        obs: Target observations with residuals.
        options: The selection of Eq. 8 (None: the defaults).

    Returns:
        The four fits and the stage-1 heading.

    Raises:
        InputError: bad thresholds or estimator name.
        SegmentShortfallError: (an EmptySegmentError) a segment has fewer than
            ``min_samples`` samples or too little leverage; the message names every
            such segment, its count, the minimum and the (A, E) sectors that would
            fill it for the data's median roll and pitch.
    """
    o = options or SegmentOptions()
    survey = survey_segments(obs, o)
    if not survey.complete:
        raise survey.shortfall_error(
            positive_scalar("min_leverage", o.min_leverage, allow_zero=True)
        )
    return survey.estimates()


def fuse_segments(
    segments: SegmentEstimates, *, fusion_pitch: float = 0.5, fusion_roll: float = 0.5
) -> SegmentedRegressionResult:
    """Eq. 9: fuse the four segment estimates with weights ∂P, ∂R.

    Args:
        segments: The segment fits (:func:`fit_segments`).
        fusion_pitch: ∂P ∈ [0, 1], weight of ErrP_A.
        fusion_roll: ∂R ∈ [0, 1], weight of ErrR_A.

    Returns:
        ErrR, ErrP, ErrH with standard errors.

    Raises:
        InputError: a weight outside [0, 1].
    """
    wp = finite_scalar("fusion_pitch", fusion_pitch, 0.0, 1.0)
    wr = finite_scalar("fusion_roll", fusion_roll, 0.0, 1.0)
    err_roll, err_pitch, err_heading = segments.fused(wp, wr)
    var_p = (wp * segments.pitch_a.stddev) ** 2 + ((1 - wp) * segments.pitch_e.stddev) ** 2
    var_r = (wr * segments.roll_a.stddev) ** 2 + ((1 - wr) * segments.roll_e.stddev) ** 2
    # Scatter of q = ErrA - dAP·ErrP - dAR·ErrR over the data, then the mean's variance.
    c = np.asarray(segments.cov_terms).reshape(3, 3)
    g = np.array([1.0, -err_pitch, -err_roll])
    var_q = max(float(g @ c @ g), 0.0)
    var_h = var_q / segments.n_samples + segments.mean_dap**2 * var_p + segments.mean_dar**2 * var_r
    return SegmentedRegressionResult(
        errors=AttitudeErrors(err_roll, err_pitch, err_heading),
        stddev=AttitudeErrors(math.sqrt(var_r), math.sqrt(var_p), math.sqrt(var_h)),
        fusion_pitch=wp,
        fusion_roll=wr,
        heading_estimator=segments.heading_estimator,
        segments=segments,
        n_samples=segments.n_samples,
    )


def segmented_regression(
    obs: Observations,
    *,
    fusion_pitch: float = 0.5,
    fusion_roll: float = 0.5,
    options: SegmentOptions | None = None,
) -> SegmentedRegressionResult:
    """The whole segmented dual regression (Eq. 7-9) with given fusion weights.

    The weights come from :func:`theodolite_comp.method.fusion_weights.estimate_fusion_weights`
    (two GPS antennas); 0.5 each when they are not known.

    Args:
        obs: Target observations with residuals.
        fusion_pitch: ∂P ∈ [0, 1].
        fusion_roll: ∂R ∈ [0, 1].
        options: The selection of Eq. 8 (None: the defaults).

    Returns:
        ErrR, ErrP, ErrH with standard errors and the segment fits.

    Raises:
        InputError: bad thresholds, weights or estimator name.
        SegmentShortfallError: a segment cannot be fitted (see :func:`fit_segments`).
    """
    segments = fit_segments(obs, options)
    return fuse_segments(segments, fusion_pitch=fusion_pitch, fusion_roll=fusion_roll)


def heading_error_eq9(obs: Observations, *, err_pitch: float, err_roll: float) -> float:
    """Eq. 9's ErrH = mean(ErrA - dAP·ErrP - dAR·ErrR) over the observations.

    Args:
        obs: Target observations with residuals.
        err_pitch: ErrP, rad.
        err_roll: ErrR, rad.

    Returns:
        ErrH, rad.

    Raises:
        InputError: non-finite errors.
    """
    ep = finite_scalar("err_pitch", err_pitch)
    er = finite_scalar("err_roll", err_roll)
    p = obs.partials
    return eq9_heading(
        float(np.mean(obs.err_a)), float(np.mean(p.dap)), float(np.mean(p.dar)), ep, er
    )


def eq9_heading(
    mean_err_a: float, mean_dap: float, mean_dar: float, err_pitch: float, err_roll: float
) -> float:
    """Eq. 9's heading error, ErrH = mean(ErrA - dAP·ErrP - dAR·ErrR).

    The mean is linear: ``mean(ErrA) - mean(dAP)·ErrP - mean(dAR)·ErrR``, so
    the data enter through three means only.
    """
    return mean_err_a - mean_dap * err_pitch - mean_dar * err_roll
