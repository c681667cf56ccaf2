"""Which motion terms a calibration keeps: only those that earn their place (METHOD.md §3).

Forward selection over candidate terms of (M1)
(:mod:`theodolite_comp.method.motion_terms`), on the first-order model of
Eq. 6 with the terms' columns (``ErrA += (dAR, dAP, 1)·dδ``, ``ErrE += (dER,
dEP, 0)·dδ``), rows weighted by the robust noise of A and E and by Huber
weights (3σ) of the constant model's residuals, so that a few wild samples
cannot buy a term. Each round adds the candidate that best predicts data it
was not fitted on, and keeps it only when all of these hold (TPOINT's rule,
tested out of sample):

1. **determined**: its coefficient's standard error (blocked over time
   windows, like the constants') times a working motion
   (:data:`REFERENCE_MOTION`: 5° of roll, 2° of pitch, 3°/s of roll rate, ...) is at most
   ``max_effect_sigma`` (3″, the constants' limit): a coefficient that could
   not predict the error at sea is not kept; a flat sea determines none;
2. **significant**: ``|c| ≥ significance·σ`` (3σ);
3. **better on held-out data**: the cross-validated RMS of the weighted
   residuals, over ``folds`` contiguous blocks of time (each block predicted
   by a fit of the others), falls by at least ``min_gain`` (1 %).

It stops when no candidate passes or at ``max_terms``. Every candidate gets a
verdict: kept (with the gain and coefficient) or why not, judged against the
final model. Without attitude rates the candidates in rates and accelerations
cannot be tried (said so). The constant model is the answer when no term
passes. The clock offset τ, when estimated, is part of the base model, so a
term in a rate is kept only for what a common τ does not explain.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.error_terms import ErrorTerms
from theodolite_comp.method.joint_regression import (
    MAD_SCALE,
    exact_jacobian,
    sandwich_covariance,
)
from theodolite_comp.method.motion_terms import (
    CANDIDATES,
    REGRESSORS,
    MotionModel,
    MotionTerm,
    centred_model,
    parse_terms,
    regressor_values,
)
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.validation import FloatArray, positive_scalar

#: A working motion per regressor, for the "determined" test: what a coefficient must
#: predict at sea (a ship rolls more than it pitches: 5° of roll, 2° of pitch swing; 3°/s
#: and 1.5°/s of their rates; 3°/s² and 1.5°/s²; 1°/s of turn).
REFERENCE_MOTION: dict[str, float] = {
    "roll": math.radians(5.0),
    "pitch": math.radians(2.0),
    "abs_roll": math.radians(5.0),
    "abs_pitch": math.radians(2.0),
    "roll_pitch": math.radians(5.0) * math.radians(2.0),
    "roll_rate": math.radians(3.0),
    "pitch_rate": math.radians(1.5),
    "heading_rate": math.radians(1.0),
    "roll_accel": math.radians(3.0),
    "pitch_accel": math.radians(1.5),
}

#: Huber's cut of the selection's row weights, in σ.
HUBER_CUT: float = 3.0


@dataclass(frozen=True)
class SelectionOptions:
    """The selection rule's thresholds (module docstring).

    Attributes:
        candidates: Terms that may be kept (names ``"<axis>:<regressor>"``).
        min_gain: Least relative fall of the cross-validated RMS for a term to stay.
        max_terms: Most terms kept.
        significance: Least ``|c|/σ`` of a kept term.
        max_effect_sigma: Largest σ of a term's effect at :data:`REFERENCE_MOTION`, rad.
        folds: Contiguous time blocks of the cross-validation.
    """

    candidates: tuple[str, ...] = CANDIDATES
    min_gain: float = 0.01
    max_terms: int = 6
    significance: float = 3.0
    max_effect_sigma: float = 3.0 * ARCSEC
    folds: int = 5

    def __post_init__(self) -> None:
        """Require known candidates and sensible thresholds."""
        object.__setattr__(self, "candidates", tuple(t.name for t in parse_terms(self.candidates)))
        gain = float(self.min_gain)
        if not (math.isfinite(gain) and 0.0 <= gain < 1.0):
            raise InputError(
                f"motion_min_gain: expected a fraction in [0, 1), got {self.min_gain!r}"
            )
        for name, least in (("max_terms", 0), ("folds", 2)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise InputError(f"motion_{name}: expected an integer >= {least}, got {value!r}")
        positive_scalar("significance", self.significance)
        positive_scalar("max_effect_sigma", self.max_effect_sigma)


@dataclass(frozen=True)
class TermVerdict:
    """What the selection made of one candidate.

    Attributes:
        term: Its name.
        kept: Whether it is in the model.
        reason: Why (kept: the round, the gain and the coefficient; else the test it failed).
        coefficient: Its coefficient in the final model with it (NaN when not fitted).
        sigma: Its standard error (NaN when not fitted).
        gain: Relative fall of the cross-validated RMS it brought (NaN when not fitted).
    """

    term: str
    kept: bool
    reason: str
    coefficient: float = math.nan
    sigma: float = math.nan
    gain: float = math.nan

    def describe(self) -> str:
        """``roll:roll_rate: kept (...)`` / ``pitch:abs_pitch: dropped: ...``."""
        return f"{self.term}: {'kept' if self.kept else 'dropped'}: {self.reason}"


@dataclass(frozen=True)
class MotionSelection:
    """The terms kept and the verdict on every candidate.

    Attributes:
        terms: The terms kept, in the order they were added.
        model: Their model, centred on the observations (coefficients of the
            first-order selection fit; the joint fit refines them).
        verdicts: One per candidate, in candidate order.
        cv_rms_constant: Cross-validated RMS of the weighted residuals of the
            constant model (σ units).
        cv_rms: That of the kept model.
    """

    terms: tuple[str, ...]
    model: MotionModel
    verdicts: tuple[TermVerdict, ...]
    cv_rms_constant: float
    cv_rms: float

    def describe(self) -> str:
        """One line per candidate, then the cross-validated RMS before and after."""
        lines = [v.describe() for v in self.verdicts]
        lines.append(
            f"held-out RMS {self.cv_rms_constant:.4f} σ with the constants, "
            f"{self.cv_rms:.4f} σ with {len(self.terms)} term(s)"
        )
        return "\n".join(lines)


@dataclass(frozen=True)
class _Design:
    """The weighted first-order design of every column, with its per-fold sums."""

    x: FloatArray  # (2n, m): the base columns, then every candidate's
    y: FloatArray  # (2n,)
    fold_gram: FloatArray  # (K, m, m)
    fold_xy: FloatArray  # (K, m)
    fold_yy: FloatArray  # (K,)
    n_base: int
    rows_blocks: FloatArray | None
    spreads: dict[str, float]  # RMS of each candidate's centred regressor

    @property
    def gram(self) -> FloatArray:
        out: FloatArray = self.fold_gram.sum(axis=0)
        return out

    @property
    def xy(self) -> FloatArray:
        out: FloatArray = self.fold_xy.sum(axis=0)
        return out


def _solve(gram: FloatArray, xy: FloatArray) -> FloatArray | None:
    try:
        s = np.linalg.svd(gram, compute_uv=False)
        if s[-1] <= 1e-12 * s[0]:
            return None
        out: FloatArray = np.asarray(np.linalg.solve(gram, xy), dtype=np.float64)
        return out
    except np.linalg.LinAlgError:
        return None


def _cv_rms(d: _Design, cols: list[int]) -> float:
    """Cross-validated RMS of the weighted residuals of a column set (σ units)."""
    idx = np.asarray(cols)
    total_g, total_b = d.gram[np.ix_(idx, idx)], d.xy[idx]
    sse = 0.0
    for f in range(d.fold_gram.shape[0]):
        g_f, b_f = d.fold_gram[f][np.ix_(idx, idx)], d.fold_xy[f][idx]
        beta = _solve(total_g - g_f, total_b - b_f)
        if beta is None:
            return math.inf
        sse += float(d.fold_yy[f] - 2.0 * beta @ b_f + beta @ g_f @ beta)
    return math.sqrt(max(sse, 0.0) / d.y.size)


def _fit(d: _Design, cols: list[int]) -> tuple[FloatArray, FloatArray] | None:
    """Coefficients and blocked covariance of a column set on all the data (None: singular)."""
    idx = np.asarray(cols)
    beta = _solve(d.gram[np.ix_(idx, idx)], d.xy[idx])
    if beta is None:
        return None
    xs = d.x[:, idx]
    r = d.y - xs @ beta
    try:
        cov, _ = sandwich_covariance(xs, r, loss="linear", f_scale=1.0, blocks=d.rows_blocks)
    except np.linalg.LinAlgError:
        return None
    return beta, cov


def _design(
    obs: Observations,
    candidates: Sequence[MotionTerm],
    *,
    time_offset: bool,
    blocks: ArrayLike | None,
    folds: int,
) -> tuple[_Design, MotionModel]:
    n = obs.n_samples
    base = ErrorTerms(time_offset=time_offset)
    model = centred_model(obs, [t.name for t in candidates])
    x_base = -exact_jacobian(obs, np.zeros(len(base.parameters)), base)
    x_cand = -exact_jacobian(obs, np.zeros(3 + len(candidates)), ErrorTerms(motion=model))[:, 3:]
    y = np.concatenate((obs.err_a, obs.err_e))
    beta0, *_ = np.linalg.lstsq(x_base, y, rcond=None)
    r0 = y - x_base @ beta0
    # Row scales: the robust noise of A and E rows, then Huber weights of the constant model.
    scale = np.ones(2 * n)
    for part in (slice(0, n), slice(n, 2 * n)):
        mad = MAD_SCALE * float(np.median(np.abs(r0[part] - np.median(r0[part]))))
        scale[part] = max(mad, 1e-3 * ARCSEC)
    u = r0 / scale
    huber = np.minimum(1.0, HUBER_CUT / np.maximum(np.abs(u), 1e-300))
    w = np.sqrt(huber) / scale
    x = np.column_stack((x_base, x_cand)) * w[:, None]
    yw = y * w
    order = np.argsort(obs.t, kind="stable") if obs.t is not None else np.arange(n)
    fold_of_sample = np.empty(n, dtype=np.int64)
    fold_of_sample[order] = (np.arange(n) * folds) // n
    fold_rows = np.concatenate((fold_of_sample, fold_of_sample))
    m = x.shape[1]
    gram = np.zeros((folds, m, m))
    xy = np.zeros((folds, m))
    yy = np.zeros(folds)
    for f in range(folds):
        rows = fold_rows == f
        gram[f] = x[rows].T @ x[rows]
        xy[f] = x[rows].T @ yw[rows]
        yy[f] = float(yw[rows] @ yw[rows])
    rows_blocks = None
    if blocks is not None:
        ids = np.asarray(blocks)
        rows_blocks = np.concatenate((ids, ids))
    x_motion = regressor_values(obs, candidates, model.reference) - np.asarray(model.centres)
    spreads = {
        t.name: float(np.sqrt(np.mean(x_motion[:, k] ** 2))) for k, t in enumerate(candidates)
    }
    return _Design(x, yw, gram, xy, yy, x_base.shape[1], rows_blocks, spreads), model


def select_motion_terms(
    obs: Observations,
    options: SelectionOptions | None = None,
    *,
    time_offset: bool = False,
    blocks: ArrayLike | None = None,
) -> MotionSelection:
    """The motion terms the observations support (module docstring).

    Args:
        obs: Target observations (with attitude rates for the terms in rates).
        options: The rule's thresholds and candidates (default :class:`SelectionOptions`).
        time_offset: The clock offset τ is part of the base model.
        blocks: Block id of each observation for the standard errors (time windows).

    Returns:
        The kept terms (none: the constant model), and a verdict per candidate.

    Raises:
        InputError: bad options.
    """
    opts = options or SelectionOptions()
    all_terms = parse_terms(opts.candidates)
    has_rates = obs.rates is not None and obs.accelerations is not None
    usable = [t for t in all_terms if has_rates or not REGRESSORS[t.regressor].needs_derivatives]
    time_offset = time_offset and has_rates
    folds = min(opts.folds, max(2, obs.n_samples // 10))
    if not usable or obs.n_samples < 20:
        reason = (
            "not tried: too few observations"
            if obs.n_samples < 20
            else "not tried: the observations carry no attitude rates"
        )
        verdicts = tuple(TermVerdict(t.name, False, reason) for t in all_terms)
        empty = MotionModel((), (), (), (0.0, 0.0))
        return MotionSelection((), empty, verdicts, math.nan, math.nan)
    d, model = _design(obs, usable, time_offset=time_offset, blocks=blocks, folds=folds)
    base = list(range(d.n_base))
    column = {t.name: d.n_base + k for k, t in enumerate(usable)}
    kept: list[str] = []
    gains: dict[str, float] = {}
    current = _cv_rms(d, base)
    cv_constant = current
    while len(kept) < opts.max_terms:
        tried = sorted(
            (
                (_cv_rms(d, base + [column[k] for k in kept] + [column[t.name]]), t.name)
                for t in usable
                if t.name not in kept
            ),
        )
        added = None
        for score, name in tried:
            gain = 1.0 - score / current if current > 0 else 0.0
            if gain < opts.min_gain:
                break
            if _failure(d, base, kept, name, column, opts) is None:
                added, gains[name] = name, gain
                current = score
                break
        if added is None:
            break
        kept.append(added)
    verdicts = _verdicts(d, base, kept, gains, column, opts, all_terms, current)
    final = _fit(d, base + [column[k] for k in kept]) if kept else None
    coefficients = tuple(float(v) for v in final[0][d.n_base :]) if final is not None else ()
    index = {t.name: k for k, t in enumerate(usable)}
    kept_model = MotionModel(
        terms=tuple(kept),
        coefficients=coefficients if kept else (),
        centres=tuple(model.centres[index[k]] for k in kept),
        reference=model.reference,
    )
    return MotionSelection(tuple(kept), kept_model, verdicts, cv_constant, current)


def _failure(
    d: _Design,
    base: list[int],
    kept: list[str],
    name: str,
    column: dict[str, int],
    opts: SelectionOptions,
) -> str | None:
    """Why a term cannot join the kept ones (tests 1 and 2), None when it can."""
    cols = base + [column[k] for k in kept if k != name] + [column[name]]
    fitted = _fit(d, cols)
    regressor = MotionTerm.parse(name).regressor
    reference = REFERENCE_MOTION[regressor]
    if fitted is None:
        if d.spreads[name] < 0.5 * reference:
            return (
                f"not determined: the {REGRESSORS[regressor].meaning} is "
                f"{_motion_text(regressor, d.spreads[name])} RMS here: too little motion"
            )
        return "not determined: collinear with the constants and the kept terms"
    beta, cov = fitted
    c, sigma = float(beta[-1]), math.sqrt(max(float(cov[-1, -1]), 0.0))
    if sigma * reference > opts.max_effect_sigma:
        spread = d.spreads[name]
        why = (
            "too little motion"
            if spread < 0.5 * reference
            else "not separable from the constants and the kept terms"
        )
        return (
            f"not determined: ±{sigma * reference / ARCSEC:.1f}″ at "
            f"{_motion_text(regressor, reference)} (limit {opts.max_effect_sigma / ARCSEC:.1f}″); "
            f"the {REGRESSORS[regressor].meaning} is {_motion_text(regressor, spread)} "
            f"RMS here: {why}"
        )
    if abs(c) < opts.significance * sigma:
        return f"not significant: {c:.3g} ± {sigma:.2g} (< {opts.significance:g}σ)"
    return None


def _motion_text(regressor: str, value: float) -> str:
    """A regressor's value in degrees (``5°``, ``3°/s``, ``(5°)²``)."""
    unit = REGRESSORS[regressor].unit
    if unit == "rad²":
        return f"{math.degrees(math.degrees(value)):.3g} deg²"
    return f"{math.degrees(value):.3g}°{unit[3:]}"


def _verdicts(
    d: _Design,
    base: list[int],
    kept: list[str],
    gains: dict[str, float],
    column: dict[str, int],
    opts: SelectionOptions,
    all_terms: Sequence[MotionTerm],
    current: float,
) -> tuple[TermVerdict, ...]:
    final = _fit(d, base + [column[k] for k in kept]) if kept else None
    out = []
    for term in all_terms:
        name = term.name
        if name not in column:
            out.append(
                TermVerdict(name, False, "not tried: the observations carry no attitude rates")
            )
            continue
        if name in kept and final is not None:
            k = kept.index(name)
            c = float(final[0][d.n_base + k])
            s = math.sqrt(max(float(final[1][d.n_base + k, d.n_base + k]), 0.0))
            out.append(
                TermVerdict(
                    name,
                    True,
                    f"round {k + 1}: held-out RMS -{100 * gains[name]:.1f} %, "
                    f"{c:.3g} ± {s:.2g} {term.unit}",
                    c,
                    s,
                    gains[name],
                )
            )
            continue
        cols = base + [column[k] for k in kept] + [column[name]]
        fitted = _fit(d, cols)
        c = s = math.nan
        if fitted is not None:
            c = float(fitted[0][-1])
            s = math.sqrt(max(float(fitted[1][-1, -1]), 0.0))
        reason = _failure(d, base, kept, name, column, opts)
        gain = 1.0 - _cv_rms(d, cols) / current if current > 0 else 0.0
        if reason is None:
            reason = (
                f"no gain on held-out data (held-out RMS {-100 * gain:+.1f} %, "
                f"at least -{100 * opts.min_gain:g} % needed)"
                if gain < opts.min_gain
                else f"not added: at most {opts.max_terms} terms (motion_max_terms)"
            )
        out.append(TermVerdict(name, False, reason, c, s, gain))
    return tuple(out)
