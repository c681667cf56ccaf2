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
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.covariance import (
    ATTITUDE_PARAMETERS,
    StackedFactor,
    correlation_matrix,
    cr1_correction,
    rank_deficient,
)
from theodolite_comp.method.error_terms import TIME_OFFSET
from theodolite_comp.method.joint_regression import (
    robust_sigma,
    sandwich_covariance,
)
from theodolite_comp.method.motion_terms import (
    CANDIDATES,
    REGRESSORS,
    MotionModel,
    MotionTerm,
    parse_terms,
    reference_of,
    regressor_values,
)
from theodolite_comp.method.partials import eq6_rows
from theodolite_comp.method.residuals import Observations, chunk_bounds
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
        time_offset: (τ, σ) of the kept model's first-order fit when τ was in the base
            model (s), for deciding whether the joint fit needs it.
        time_offset_correlations: τ's correlation with each other parameter of that fit.
    """

    terms: tuple[str, ...]
    model: MotionModel
    verdicts: tuple[TermVerdict, ...]
    cv_rms_constant: float
    cv_rms: float
    time_offset: tuple[float, float] | None = None
    time_offset_correlations: dict[str, float] = field(default_factory=dict)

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

    x: FloatArray | None  # (2n, m): the base columns, then every candidate's (None: blocked)
    y: FloatArray | None  # (2n,) (None: blocked)
    fold_gram: FloatArray  # (K, m, m)
    fold_xy: FloatArray  # (K, m)
    fold_yy: FloatArray  # (K,)
    n_base: int
    rows: int  # 2n
    spreads: dict[str, float]  # RMS of each candidate's centred regressor
    block_gram: FloatArray | None  # (B, m, m): the Gram matrix of each block's rows
    block_xy: FloatArray | None  # (B, m)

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
        if rank_deficient(gram):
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
    return math.sqrt(max(sse, 0.0) / d.rows)


def _fit(d: _Design, cols: list[int]) -> tuple[FloatArray, FloatArray] | None:
    """Coefficients and blocked covariance of a column set on all the data (None: singular).

    The sandwich of ``joint_regression.sandwich_covariance`` for least squares (ψ(u) = u),
    from each block's sums: its score ``Σ x·r = (Xᵀy)_b - (XᵀX)_b·β``.
    """
    idx = np.asarray(cols)
    g = d.gram[np.ix_(idx, idx)]
    beta = _solve(g, d.xy[idx])
    if beta is None:
        return None
    if d.block_gram is None or d.block_xy is None:
        assert d.x is not None and d.y is not None  # held when not blocked
        xs = d.x[:, idx]
        try:
            per_row, _ = sandwich_covariance(
                xs, d.y - xs @ beta, loss="linear", f_scale=1.0, blocks=None
            )
        except np.linalg.LinAlgError:
            return None
        return beta, per_row
    scores = d.block_xy[:, idx] - d.block_gram[:, idx][:, :, idx] @ beta
    try:
        bread = np.linalg.inv(g)
    except np.linalg.LinAlgError:
        return None
    m, p, n_blocks = d.rows, idx.size, d.block_xy.shape[0]
    cov: FloatArray = cr1_correction(m, p, n_blocks) * (bread @ (scores.T @ scores) @ bread)
    return beta, cov


def _block_sums(
    x: FloatArray, yw: FloatArray, blocks: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Each block's XᵀX, Xᵀy and yᵀy (the A and E rows of a sample share its block), in
    block order, and each row's block id."""
    n = yw.size // 2
    ids = np.asarray(blocks)
    _, index = np.unique(ids, return_inverse=True)
    order = np.argsort(index, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(index[order]) != 0])
    bounds = np.r_[starts, n]
    m = x.shape[1]
    gram = np.empty((starts.size, m, m))
    xy = np.empty((starts.size, m))
    yy = np.empty(starts.size)
    for b in range(starts.size):  # per block (a few hundred), not per sample
        samples = order[bounds[b] : bounds[b + 1]]
        rows = np.concatenate((samples, samples + n))
        xb, yb = x[rows], yw[rows]
        gram[b] = xb.T @ xb
        xy[b] = xb.T @ yb
        yy[b] = float(yb @ yb)
    return gram, xy, yy, np.concatenate((ids, ids))


def _fold_sums(
    x: FloatArray, yw: FloatArray, order: NDArray[np.intp], folds: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """XᵀX, Xᵀy, yᵀy of ``folds`` contiguous runs of samples in time ``order``."""
    n = yw.size // 2
    m = x.shape[1]
    gram, xy, yy = np.empty((folds, m, m)), np.empty((folds, m)), np.empty(folds)
    for f in range(folds):
        samples = order[(f * n) // folds : ((f + 1) * n) // folds]
        rows = np.concatenate((samples, samples + n))
        xf, yf = x[rows], yw[rows]
        gram[f], xy[f], yy[f] = xf.T @ xf, xf.T @ yf, float(yf @ yf)
    return gram, xy, yy


def _columns(
    obs: Observations, candidates: Sequence[MotionTerm], values: FloatArray, time_offset: bool
) -> FloatArray:
    """The first-order design: Eq. 6 with each parameter's dδ/dθ, ``ErrA += (dAR, dAP, 1)·dδ``
    and ``ErrE += (dER, dEP, 0)·dδ``: the constants, τ (δ = -τ·rate), then each term
    (its centred regressor ``values`` on its axis). Shape (2n, 3 + τ + k)."""
    n = obs.n_samples
    p = obs.partials
    along = ((p.dar, p.der), (p.dap, p.dep), (None, None))  # A and E partials of each axis
    n_base = 3 + int(time_offset)
    x = np.zeros((2 * n, n_base + len(candidates)), order="F")  # filled a column at a time
    x[:n, :3], x[n:, :3] = eq6_rows(p)
    if time_offset:
        assert obs.rates is not None
        rr, rp, rh = obs.rates
        x[:n, 3] = -(p.dar * rr + p.dap * rp + rh)
        x[n:, 3] = -(p.der * rr + p.dep * rp)
    for j, term in enumerate(candidates):
        pa, pe = along[term.axis_index]
        c = values[:, j]
        x[:n, n_base + j] = c if pa is None else pa * c
        if pe is not None:
            x[n:, n_base + j] = pe * c
    return x


def _design(
    obs: Observations,
    candidates: Sequence[MotionTerm],
    *,
    time_offset: bool,
    blocks: ArrayLike | None,
    folds: int,
    whole_series: bool = False,
) -> tuple[_Design, MotionModel]:
    """The weighted design's sums (:func:`_chunked_design`), or the whole design held (with
    ``whole_series``, or without two blocks: the per-row covariance needs its rows)."""
    if whole_series or blocks is None or np.unique(np.asarray(blocks)).size < 2:
        return _whole_design(obs, candidates, time_offset=time_offset, blocks=blocks, folds=folds)
    return _chunked_design(obs, candidates, time_offset=time_offset, blocks=blocks, folds=folds)


def _chunked_design(
    obs: Observations,
    candidates: Sequence[MotionTerm],
    *,
    time_offset: bool,
    blocks: ArrayLike,
    folds: int,
) -> tuple[_Design, MotionModel]:
    """:func:`_whole_design`'s sums, a chunk of observations at a time (``CHUNK_SAMPLES``):
    the regressors' centres and spreads from their sums, the constant model's first pass by
    QR updates, its residuals (two floats a sample) for the robust scales and the Huber
    weights, then each block's sums of the weighted design of every column; no more than a
    chunk's design is held."""
    n = obs.n_samples
    reference = reference_of(obs)
    chunks = obs.chunks()
    k = len(candidates)
    total = np.zeros(k)
    for c in chunks:
        total += regressor_values(c, candidates, reference).sum(axis=0)
    centres = total / n
    model = MotionModel(
        tuple(t.name for t in candidates), (0.0,) * len(candidates), tuple(centres), reference
    )
    n_base = 3 + int(time_offset)
    stack = StackedFactor(n_base + 1)
    for c in chunks:
        stack.add(np.column_stack((_base_columns(c, time_offset), _y(c))))
    beta0 = stack.solve()
    r0 = [_y(c) - _base_columns(c, time_offset) @ beta0 for c in chunks]
    # Row scales: the robust noise of A and E rows, then Huber weights of the constant model.
    sa, se = _row_scales(r0)
    _, index = np.unique(np.asarray(blocks), return_inverse=True)
    index = index.reshape(-1)
    n_blocks = int(index.max()) + 1
    m = n_base + k
    block_gram, block_xy = np.zeros((n_blocks, m, m)), np.zeros((n_blocks, m))
    block_yy = np.zeros(n_blocks)
    squares = np.zeros(k)
    for c, r, (a, b) in zip(chunks, r0, chunk_bounds(n), strict=True):
        values = regressor_values(c, candidates, reference) - centres
        squares += np.sum(values**2, axis=0)
        x = _columns(c, candidates, values, time_offset)
        scale = np.concatenate((np.full(b - a, sa), np.full(b - a, se)))
        huber = np.minimum(1.0, HUBER_CUT / np.maximum(np.abs(r / scale), 1e-300))
        w = np.sqrt(huber) / scale
        x *= w[:, None]
        gram, xy, yy, _ = _block_sums(x, _y(c) * w, index[a:b])
        present = np.unique(index[a:b])
        block_gram[present] += gram
        block_xy[present] += xy
        block_yy[present] += yy
    spreads = {t.name: float(np.sqrt(squares[j] / n)) for j, t in enumerate(candidates)}
    gram, xy, yy = _folds_of_blocks(block_gram, block_xy, block_yy, folds)
    design = _Design(None, None, gram, xy, yy, n_base, 2 * n, spreads, block_gram, block_xy)
    return design, model


def _base_columns(obs: Observations, time_offset: bool) -> FloatArray:
    """The first-order design of the base model (the constants, τ) alone."""
    return _columns(obs, (), np.empty((obs.n_samples, 0)), time_offset)


def _row_scales(r0: Sequence[FloatArray]) -> tuple[float, float]:
    """The robust noise of the A and E rows of some chunks' residuals (each chunk's A rows,
    then its E rows), floored."""
    a = np.concatenate([r[: r.size // 2] for r in r0])
    e = np.concatenate([r[r.size // 2 :] for r in r0])
    return max(robust_sigma(a), 1e-3 * ARCSEC), max(robust_sigma(e), 1e-3 * ARCSEC)


def _y(obs: Observations) -> FloatArray:
    """``[ErrA; ErrE]``."""
    return np.concatenate((obs.err_a, obs.err_e))


def _folds_of_blocks(
    block_gram: FloatArray, block_xy: FloatArray, block_yy: FloatArray, folds: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The folds' sums: contiguous runs of whole blocks (the ids grow with time)."""
    k = min(folds, block_xy.shape[0])
    fold = (np.arange(block_xy.shape[0]) * k) // block_xy.shape[0]
    gram = np.stack([block_gram[fold == f].sum(axis=0) for f in range(k)])
    xy = np.stack([block_xy[fold == f].sum(axis=0) for f in range(k)])
    yy = np.array([block_yy[fold == f].sum() for f in range(k)])
    return gram, xy, yy


def _whole_design(
    obs: Observations,
    candidates: Sequence[MotionTerm],
    *,
    time_offset: bool,
    blocks: ArrayLike | None,
    folds: int,
) -> tuple[_Design, MotionModel]:
    """The weighted first-order design of every column, held whole, and its sums."""
    n = obs.n_samples
    reference = reference_of(obs)
    values = regressor_values(obs, candidates, reference)
    centres = values.mean(axis=0)
    values -= centres
    model = MotionModel(
        tuple(t.name for t in candidates), (0.0,) * len(candidates), tuple(centres), reference
    )
    x = _columns(obs, candidates, values, time_offset)
    n_base = 3 + int(time_offset)
    y = np.concatenate((obs.err_a, obs.err_e))
    beta0, *_ = np.linalg.lstsq(x[:, :n_base], y, rcond=None)
    r0 = y - x[:, :n_base] @ beta0
    # Row scales: the robust noise of A and E rows, then Huber weights of the constant model.
    scale = np.ones(2 * n)
    for part in (slice(0, n), slice(n, 2 * n)):
        mad = robust_sigma(r0[part])
        scale[part] = max(mad, 1e-3 * ARCSEC)
    u = r0 / scale
    huber = np.minimum(1.0, HUBER_CUT / np.maximum(np.abs(u), 1e-300))
    w = np.sqrt(huber) / scale
    x *= w[:, None]
    yw = y * w
    spreads = {t.name: float(np.sqrt(np.mean(values[:, k] ** 2))) for k, t in enumerate(candidates)}
    block_gram = block_xy = None
    if blocks is not None and np.unique(np.asarray(blocks)).size >= 2:
        block_gram, block_xy, block_yy, _ = _block_sums(x, yw, blocks)
        gram, xy, yy = _folds_of_blocks(block_gram, block_xy, block_yy, folds)
    else:
        order = np.argsort(obs.t, kind="stable") if obs.t is not None else np.arange(n)
        gram, xy, yy = _fold_sums(x, yw, order, folds)
    design = _Design(x, yw, gram, xy, yy, n_base, 2 * n, spreads, block_gram, block_xy)
    return design, model


def select_motion_terms(
    obs: Observations,
    options: SelectionOptions | None = None,
    *,
    time_offset: bool = False,
    blocks: ArrayLike | None = None,
    whole_series: bool = False,
) -> MotionSelection:
    """The motion terms the observations support (module docstring).

    Args:
        obs: Target observations (with attitude rates for the terms in rates).
        options: The rule's thresholds and candidates (default :class:`SelectionOptions`).
        time_offset: The clock offset τ is part of the base model.
        blocks: Block id of each observation for the standard errors (time windows).
        whole_series: Hold the whole weighted design (else, with two blocks or more, only
            its per-block sums are made, a chunk of observations at a time; the same
            sums to rounding).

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
    d, model = _design(
        obs, usable, time_offset=time_offset, blocks=blocks, folds=folds, whole_series=whole_series
    )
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
            cols = base + [column[k] for k in kept] + [column[name]]
            if _failure(d, name, _fit(d, cols), opts) is None:
                added, gains[name] = name, gain
                current = score
                break
        if added is None:
            break
        kept.append(added)
    final = _fit(d, base + [column[k] for k in kept]) if kept else None
    forward = _Forward(base, column, kept, gains, current)
    verdicts = _verdicts(d, forward, final, opts, all_terms)
    coefficients = tuple(float(v) for v in final[0][d.n_base :]) if final is not None else ()
    index = {t.name: k for k, t in enumerate(usable)}
    kept_model = MotionModel(
        terms=tuple(kept),
        coefficients=coefficients,
        centres=tuple(model.centres[index[k]] for k in kept),
        reference=model.reference,
    )
    tau = None
    correlations: dict[str, float] = {}
    if final is not None and time_offset:
        beta, cov = final
        tau = (float(beta[3]), math.sqrt(max(float(cov[3, 3]), 0.0)))
        corr = correlation_matrix(cov)[3]
        names = (*ATTITUDE_PARAMETERS, TIME_OFFSET, *kept)
        correlations = {
            p: float(c)
            for j, (p, c) in enumerate(zip(names, corr, strict=True))
            if j != 3 and math.isfinite(c)
        }
    return MotionSelection(
        tuple(kept), kept_model, verdicts, cv_constant, current, tau, correlations
    )


def _failure(
    d: _Design,
    name: str,
    fitted: tuple[FloatArray, FloatArray] | None,
    opts: SelectionOptions,
) -> str | None:
    """Why a term cannot join the kept ones (tests 1 and 2), None when it can.

    Args:
        d: The design.
        name: The term.
        fitted: The fit of the constants, the kept terms and this one, last (:func:`_fit`).
        opts: The rule's thresholds.
    """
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


@dataclass(frozen=True)
class _Forward:
    """Where the forward selection ended.

    Attributes:
        base: The design's columns of the base model.
        column: Each usable candidate's column.
        kept: The terms kept, in the order added.
        gains: Each kept term's held-out gain when it was added.
        current: The held-out RMS of the final model.
    """

    base: list[int]
    column: dict[str, int]
    kept: list[str]
    gains: dict[str, float]
    current: float


def _verdicts(
    d: _Design,
    forward: _Forward,
    final: tuple[FloatArray, FloatArray] | None,
    opts: SelectionOptions,
    all_terms: Sequence[MotionTerm],
) -> tuple[TermVerdict, ...]:
    """Every candidate's verdict against the final model (``final``: its fit)."""
    base, column, kept, gains = forward.base, forward.column, forward.kept, forward.gains
    current = forward.current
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
        reason = _failure(d, name, fitted, opts)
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
