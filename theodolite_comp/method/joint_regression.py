"""Two reference estimators of (ErrR, ErrP, ErrH) on the same observations.

* :func:`conventional_regression`: the "conventional" multiple regression of
  Eq. 6 the paper argues against: ordinary least squares of the stacked
  residuals ``[ErrA; ErrE]`` on ``[[dAR, dAP, 1], [dER, dEP, 0]]``. It reports
  the design's condition number, the paper's point being that the columns are
  strongly correlated.
* :func:`joint_robust_fit`: the exact model (Eq. 1-3 with the corrected
  attitude ``R - ErrR``, ``P - ErrP``, ``H - ErrH`` against the true
  directions, not the first-order Eq. 6) by bounded, weighted, robust least
  squares (``scipy.optimize.least_squares``, ``soft_l1`` or ``huber`` loss),
  bounds the paper's ±24″, ±24″, ±72″ widened by a factor. The A and E rows
  are weighted by robust (MAD) estimates of their own noise unless given.

Standard errors of the joint fit are those of an M-estimator (Huber's
sandwich ``H⁻¹ S H⁻¹``, with ``H = Σ ψ'(u)·JᵀJ`` and ``S`` the outer product of
the scores ``ψ(u)·J``), summed over **blocks** of samples before the outer
product when blocks are given: residuals of one block (a time window longer
than the swing period) may be correlated, those of different blocks are
taken as independent. Without blocks every sample is its own. The periodic
part of the attitude error (Fig. 4) and the slow settling make neighbouring
residuals correlated, so per-sample standard errors would be too small.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import (
    ATTITUDE_PARAMETERS,
    StackedFactor,
    correlation_matrix,
    cr1_correction,
    negligible,
    null_direction,
    singular_values,
)
from theodolite_comp.method.error_terms import ErrorTerms
from theodolite_comp.method.frames import (
    AnglePair,
    Vector3,
    _deck_to_station,
    direction_vector,
    level,
    levelled_to_station,
)
from theodolite_comp.method.partials import _from_levelled, _partials, eq6_rows
from theodolite_comp.method.residuals import Observations, chunk_bounds
from theodolite_comp.method.validation import FloatArray, choice, positive_scalar

#: The paper's attitude-error bounds |ErrR|, |ErrP|, |ErrH| (rad).
PAPER_BOUNDS: tuple[float, float, float] = (24.0 * ARCSEC, 24.0 * ARCSEC, 72.0 * ARCSEC)

#: Robust losses offered (scipy names).
ROBUST_LOSSES: tuple[str, ...] = ("soft_l1", "huber", "linear")

#: Normal-consistent scale of the median absolute deviation.
MAD_SCALE: float = 1.4826

#: Range a joint fit searches for the clock offset, s (far beyond any plausible one: an
#: offset near it is a clock fault, refused by the procedure's bound).
TIME_OFFSET_SEARCH_S: float = 0.5

#: Range a joint fit searches for a motion term's coefficient: the one that moves δ by this
#: much RMS over the samples, rad (far beyond the paper's attitude-error bounds).
MOTION_EFFECT_SEARCH: float = 100.0 * ARCSEC


@dataclass(frozen=True)
class ReferenceFitResult:
    """(ErrR, ErrP, ErrH) from a reference estimator.

    Attributes:
        errors: ErrR, ErrP, ErrH, rad.
        stddev: Their standard errors, rad.
        covariance: 3x3 parameter covariance (order R, P, H), rad², read-only.
        n_samples: Observations used (each gives an A and an E row).
        rms_residual_azimuth: RMS of the A rows after the fit, rad.
        rms_residual_elevation: RMS of the E rows after the fit, rad.
        condition_number: 2-norm condition number of the (weighted) design.
        method: "conventional" or "joint_robust".
        loss: scipy loss used ("linear" for the conventional fit).
        at_bound: Per parameter (R, P, H), whether the estimate sits on a bound.
        message: Solver message ("" for the closed-form fit).
        n_blocks: Independent blocks behind the covariance (samples when not blocked).
        parameters: Names of the fitted parameters, in covariance order (the three
            errors first; ``time_offset`` when the fit estimated it; then the motion
            terms, ``"<axis>:<regressor>"``).
        values: Their values (rad, s), in that order.
        whole_series: Why the joint robust fit held the whole series at once rather than
            going through it in chunks ("" when it went in chunks, or for another method).
    """

    errors: AttitudeErrors
    stddev: AttitudeErrors
    covariance: FloatArray
    n_samples: int
    rms_residual_azimuth: float
    rms_residual_elevation: float
    condition_number: float
    method: str
    loss: str
    at_bound: tuple[bool, bool, bool]
    message: str
    n_blocks: int = 0
    parameters: tuple[str, ...] = ATTITUDE_PARAMETERS
    values: tuple[float, ...] = ()
    whole_series: str = ""

    @property
    def correlation(self) -> FloatArray:
        """Correlation matrix of the parameters."""
        return correlation_matrix(self.covariance)

    def value(self, name: str) -> float:
        """A parameter's value (NaN when it was not fitted)."""
        if name in self.parameters:
            return float(self.values[self.parameters.index(name)])
        return math.nan

    def sigma(self, name: str) -> float:
        """A parameter's standard error (NaN when it was not fitted)."""
        if name in self.parameters:
            i = self.parameters.index(name)
            return math.sqrt(max(float(self.covariance[i, i]), 0.0))
        return math.nan


def design_matrix(obs: Observations) -> FloatArray:
    """The stacked design of Eq. 6: rows ``[dAR, dAP, 1]`` then ``[dER, dEP, 0]``.

    Args:
        obs: Observations.

    Returns:
        Array of shape (2n, 3), columns (ErrR, ErrP, ErrH).
    """
    return np.vstack(eq6_rows(obs.partials))


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class _FitReport:
    """How a fit went, as :class:`ReferenceFitResult` reports it beside the estimates."""

    method: str
    loss: str
    condition_number: float
    at_bound: tuple[bool, bool, bool]
    message: str
    n_blocks: int
    whole_series: str = ""


def _result(
    x: FloatArray,
    cov: FloatArray,
    obs: Observations,
    report: _FitReport,
    *,
    residuals: FloatArray | None = None,
    parameters: tuple[str, ...] = ATTITUDE_PARAMETERS,
) -> ReferenceFitResult:
    """The result of estimates ``x`` (over ``parameters``) with covariance ``cov``; the RMS
    from ``residuals`` (None: Eq. 6's at ``x``)."""
    r = (
        np.concatenate((obs.err_a, obs.err_e)) - design_matrix(obs) @ x
        if residuals is None
        else residuals
    )
    n = obs.n_samples
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return ReferenceFitResult(
        errors=AttitudeErrors(float(x[0]), float(x[1]), float(x[2])),
        stddev=AttitudeErrors(float(sig[0]), float(sig[1]), float(sig[2])),
        covariance=_readonly(cov),
        n_samples=n,
        rms_residual_azimuth=float(np.sqrt(np.mean(r[:n] ** 2))),
        rms_residual_elevation=float(np.sqrt(np.mean(r[n:] ** 2))),
        condition_number=report.condition_number,
        method=report.method,
        loss=report.loss,
        at_bound=report.at_bound,
        message=report.message,
        n_blocks=report.n_blocks,
        parameters=parameters,
        whole_series=report.whole_series,
        values=tuple(float(v) for v in x),
    )


def _require_rank(x: FloatArray, what: str) -> float:
    """The design's condition number; refused when it is rank-deficient (covariance.RANK_RTOL)."""
    return _require_rank_of(singular_values(x), what)


def _require_rank_of(s: FloatArray, what: str) -> float:
    """:func:`_require_rank` of the design's singular values ``s`` (largest first)."""
    if negligible(s)[-1]:
        raise EstimationError(
            f"{what}: the design [dAR, dAP, 1; dER, dEP, 0] is rank-deficient "
            f"(singular values {', '.join(f'{v:.3g}' for v in s)}); the observations "
            "do not separate roll, pitch and heading errors - observe targets in more "
            "(A, E) directions"
        )
    return float(s[0] / s[-1])


def conventional_regression(obs: Observations) -> ReferenceFitResult:
    """Ordinary least squares of Eq. 6 (the "conventional" multiple regression).

    Args:
        obs: Observations (at least 2: 4 rows for 3 parameters).

    Returns:
        Estimates, covariance ``s²(XᵀX)⁻¹`` with ``s² = RSS/(2n-3)``, condition number.

    Raises:
        EstimationError: fewer than 2 observations, or a rank-deficient design.
    """
    n = obs.n_samples
    if n < 2:
        raise EstimationError(
            f"conventional regression: {n} observation(s), at least 2 needed (3 parameters)"
        )
    x = design_matrix(obs)
    y = np.concatenate((obs.err_a, obs.err_e))
    cond = _require_rank(x, "conventional regression")
    beta = np.asarray(np.linalg.lstsq(x, y, rcond=None)[0], dtype=np.float64)
    r = y - x @ beta
    s2 = float(r @ r) / (2 * n - 3)
    cov = np.asarray(s2 * np.linalg.inv(x.T @ x), dtype=np.float64)
    return _result(
        beta, cov, obs, _FitReport("conventional", "linear", cond, (False, False, False), "", n)
    )


def robust_sigma(r: FloatArray) -> float:
    """The MAD estimate of a residual's σ (1.4826 × the median absolute deviation)."""
    mad = float(np.median(np.abs(r - np.median(r))))
    return MAD_SCALE * mad


def _psi(loss: str, u: FloatArray, c: float) -> tuple[FloatArray, FloatArray]:
    """ψ(u) and ψ'(u) of scipy's loss ρ applied as ρ((u/c)²)·c² (u in σ units)."""
    z = (u / c) ** 2
    if loss == "soft_l1":
        return u / np.sqrt(1.0 + z), (1.0 + z) ** -1.5
    if loss == "huber":
        inlier = z <= 1.0
        return np.where(inlier, u, c * np.sign(u)), inlier.astype(np.float64)
    return u, np.ones_like(u)


def _cost(loss: str, u: FloatArray, c: float) -> float:
    """``Σ ½·ρ((u/c)²)·c²``, the objective whose gradient is ``Σ ψ(u)·∂u`` (:func:`_psi`)."""
    z = (u / c) ** 2
    if loss == "soft_l1":
        rho = 2.0 * (np.sqrt(1.0 + z) - 1.0)
    elif loss == "huber":
        rho = np.where(z <= 1.0, z, 2.0 * np.sqrt(z) - 1.0)
    else:
        rho = z
    return 0.5 * c * c * float(np.sum(rho))


def sandwich_covariance(
    jac: FloatArray, u: FloatArray, *, loss: str, f_scale: float, blocks: ArrayLike | None
) -> tuple[FloatArray, int]:
    """Huber's sandwich covariance of an M-estimate, blocked (see the module docstring).

    Args:
        jac: Jacobian of the standardized residuals at the solution, (m, p).
        u: Standardized residuals at the solution, (m,).
        loss: The scipy loss used.
        f_scale: Its inlier scale (σ units).
        blocks: Block id of each residual row (m,), or None: every row its own.

    Returns:
        The (p, p) covariance, and the number of blocks.

    Raises:
        np.linalg.LinAlgError: singular H (every row an outlier).
    """
    m, p = jac.shape
    psi, dpsi = _psi(loss, u, f_scale)
    scores = jac * psi[:, None]
    if blocks is None:
        n_blocks = m
        summed = scores
    else:
        ids, index = np.unique(blocks, return_inverse=True)
        n_blocks = int(ids.size)
        summed = np.zeros((n_blocks, p))
        np.add.at(summed, index, scores)
    cov = _sandwich(
        (jac * dpsi[:, None]).T @ jac, summed.T @ summed, m, None if blocks is None else n_blocks
    )
    return cov, n_blocks


def _sandwich(hessian: FloatArray, meat: FloatArray, m: int, clusters: int | None) -> FloatArray:
    """``H⁻¹ S H⁻¹`` with the CR1 factor, of ``H = Σ ψ'·JᵀJ`` and the outer product ``S`` of
    the (block-summed) scores over ``m`` rows (``clusters`` blocks, None: every row its own).

    Raises:
        np.linalg.LinAlgError: singular H.
    """
    bread = np.linalg.inv(hessian)
    cov: FloatArray = cr1_correction(m, hessian.shape[0], clusters) * (bread @ meat @ bread)
    return cov


def exact_residuals(
    obs: Observations, theta: FloatArray, truth: AnglePair, terms: ErrorTerms | None = None
) -> FloatArray:
    """Residuals of the exact model: Eq. 1-3 with the corrected attitude minus the truth.

    Args:
        obs: Observations (deck angles and measured attitude).
        theta: Parameter values of ``terms`` (default: (ErrR, ErrP, ErrH)), rad, s.
        truth: True (CA, CE) of each observation.
        terms: The error model (:class:`~theodolite_comp.method.error_terms.ErrorTerms`).

    Returns:
        ``[wrap(CA(A, E, attitude - δ) - CA_true); CE(...) - CE_true]``, rad, (2n,).
    """
    return _ExactModel(obs, terms).residuals(theta, truth)


def exact_jacobian(
    obs: Observations, theta: FloatArray, terms: ErrorTerms | None = None
) -> FloatArray:
    """Jacobian of :func:`exact_residuals` in the parameters, (2n, p).

    Minus Eq. 4-6 at the corrected attitude, ``-[dAR, dAP, 1]`` and
    ``-[dER, dEP, 0]``, times ``dδ/dθ`` of the error model.
    """
    return _ExactModel(obs, terms).jacobian(theta)


class _ExactModel:
    """:func:`exact_residuals` and :func:`exact_jacobian` of one set of observations.

    Both level the deck vectors with the corrected attitude (Eq. 3 without the
    heading) and differ only in what they take from the levelled vectors
    (Eq. 2, or Eq. 4-5): a fit asks for both at each point it accepts, the
    residuals first, so the deck vectors (the same at every point) are kept,
    and δ and the levelled vectors of the last point until its Jacobian is
    taken (a 24 h record's are some 600 MB). The operations are those of
    :func:`~theodolite_comp.method.frames._deck_to_station` and
    :func:`~theodolite_comp.method.partials._partials`, in the same order.
    """

    def __init__(self, obs: Observations, terms: ErrorTerms | None) -> None:
        self.obs = obs
        self.terms = terms or ErrorTerms()
        self._deck: Vector3 | None = None
        self._last: tuple[bytes, FloatArray, FloatArray, Vector3, Vector3, FloatArray] | None = None

    def _levelled(
        self, theta: FloatArray
    ) -> tuple[bytes, FloatArray, FloatArray, Vector3, Vector3, FloatArray]:
        key = np.asarray(theta, dtype=np.float64).tobytes()
        if self._last is None or self._last[0] != key:
            obs = self.obs
            delta, d_delta = self.terms.error(obs, theta)
            if self._deck is None:
                self._deck = direction_vector(obs.A, obs.E)
            d = self._deck
            pitch = obs.P - delta[:, 1]
            u, w = level(d.x, d.y, d.z, obs.R - delta[:, 0], pitch)
            self._last = (key, delta, d_delta, u, w, pitch)
        return self._last

    def residuals(self, theta: FloatArray, truth: AnglePair) -> FloatArray:
        _, delta, _, _, w, _ = self._levelled(theta)
        ca, ce = levelled_to_station(w, self.obs.H - delta[:, 2])
        out: FloatArray = np.concatenate((wrap_pi(ca - truth.azimuth), ce - truth.elevation))
        return out

    def jacobian(self, theta: FloatArray) -> FloatArray:
        state = self._levelled(theta)
        self._last = None  # the solver moves on from a point once it has its Jacobian
        d_delta = state[2]
        p = _from_levelled(*state[3:])
        del state  # the levelled vectors, before the stacking's temporaries
        top, bottom = eq6_rows(p)
        out: FloatArray = -np.vstack(
            (np.einsum("ni,nip->np", top, d_delta), np.einsum("ni,nip->np", bottom, d_delta))
        )
        return out


def true_directions(obs: Observations) -> AnglePair:
    """The true (CA, CE) behind the residuals: computed angles minus ErrA, ErrE."""
    ca, ce = _deck_to_station(obs.A, obs.E, obs.R, obs.P, obs.H)
    return AnglePair(ca - obs.err_a, ce - obs.err_e)


@dataclass(frozen=True)
class RobustFitOptions:
    """How the joint robust fit weighs its rows, treats outliers and bounds its search.

    Checked by :func:`joint_robust_fit` (InputError names the field).

    Attributes:
        loss: "soft_l1" (default), "huber", or "linear" (plain weighted LSQ).
        f_scale: Inlier scale, in units of each row's σ.
        bound_factor: The bounds ``bounds`` are multiplied by this (>= 1 keeps
            the paper's range inside).
        bounds: Half-widths for (ErrR, ErrP, ErrH), rad (paper: 24″, 24″, 72″).
        sigma_azimuth: σ_A, rad; None = robust (MAD) estimate from an OLS fit.
        sigma_elevation: σ_E, rad; None = likewise.
    """

    loss: str = "soft_l1"
    f_scale: float = 1.5
    bound_factor: float = 3.0
    bounds: tuple[float, float, float] = PAPER_BOUNDS
    sigma_azimuth: float | None = None
    sigma_elevation: float | None = None


def joint_robust_fit(
    obs: Observations,
    options: RobustFitOptions | None = None,
    *,
    blocks: ArrayLike | None = None,
    terms: ErrorTerms | None = None,
    whole_series: bool = False,
) -> ReferenceFitResult:
    """Bounded, weighted, robust least squares of the attitude errors on the exact model.

    Residual rows ``wrap(CA(A, E, attitude - δ) - CA_true) / σ_A`` and
    ``(CE(...) - CE_true) / σ_E`` (:func:`exact_residuals`, δ of ``terms``: the
    three constants, optionally the clock offset τ and motion terms (M1)); the loss treats rows
    beyond ``f_scale`` (in σ) as outliers. Started from the OLS of Eq. 6 (with
    the first-order columns of τ and the terms). Covariance: the (blocked) sandwich
    of the module docstring.

    The observations are gone through in chunks (:data:`CHUNK_SAMPLES`): the OLS start
    and the design's rank by QR updates, the minimum by Gauss-Newton steps each made of
    the chunks' sums (``Σ ψ'·JᵀJ``, ``Σ Jᵀψ``: the loss' exact gradient, its Hessian to
    first order in the residuals' curvature), and the covariance from the same sums at
    the minimum, so that no more than a chunk's Jacobian is held at a time. Where that
    cannot apply (the minimum on or beyond a bound of the search, no convergence), and
    with ``whole_series``, scipy's ``least_squares`` (trf) takes the whole series at once,
    as before the chunks; the result says why (``whole_series``). The two agree to the
    solvers' convergence (test_joint_regression: within 1e-4 of a standard error on the
    estimates, 1e-6 relative on the covariance).

    Args:
        obs: Observations (at least 2).
        options: Loss, inlier scale, bounds and row σ (None: the defaults).
        blocks: Block id of each observation (e.g. a time window), for the
            covariance; None = every observation its own block.
        terms: What to estimate beyond the constants (default: nothing).
        whole_series: Solve on the whole series at once (scipy's trf), not in chunks.

    Returns:
        Estimates with standard errors, and which sit on a bound.

    Raises:
        InputError: a bad loss name, scale, factor, bound, sigma or block array;
            a time offset asked for without attitude rates.
        EstimationError: fewer than 2 observations, rank-deficient design, or the
            solver failed.
    """
    o = options or RobustFitOptions()
    model = terms or ErrorTerms()
    model.check(obs)
    choice("loss", o.loss, ROBUST_LOSSES)
    o = replace(o, f_scale=positive_scalar("f_scale", o.f_scale))
    factor = positive_scalar("bound_factor", o.bound_factor)
    half3 = np.array([positive_scalar(f"bounds[{i}]", b) for i, b in enumerate(o.bounds)]) * factor
    n = obs.n_samples
    if n < 2:
        raise EstimationError(f"joint robust fit: {n} observation(s), at least 2 needed")
    block_rows = _block_rows(blocks, n)
    if whole_series:
        return _whole_series_fit(obs, o, model, half3, block_rows, "asked for")
    chunked = _ChunkedFit(obs, o, model, block_rows)
    half = _search_half_widths(model, half3, chunked.scale)
    solved = chunked.solve(np.clip(chunked.beta0, -half, half), half)
    if isinstance(solved, str):
        return _whole_series_fit(obs, o, model, half3, block_rows, solved)
    est, point, steps = solved
    try:
        cov = point.covariance()
    except np.linalg.LinAlgError as exc:
        raise EstimationError(
            "joint robust fit: singular Jacobian at the solution (every row an outlier?)"
        ) from exc
    report = _FitReport(
        "joint_robust",
        o.loss,
        chunked.condition_number,
        (False, False, False),
        f"chunked Gauss-Newton: {steps} step(s) over {len(chunked.chunks)} chunk(s)",
        point.n_blocks,
    )
    return _result(
        est, cov, obs, report, residuals=chunked.unweighted(point.u), parameters=model.parameters
    )


def _whole_series_fit(
    obs: Observations,
    o: RobustFitOptions,
    model: ErrorTerms,
    half3: FloatArray,
    block_rows: NDArray[Any] | None,
    why: str,
) -> ReferenceFitResult:
    """:func:`joint_robust_fit` on the whole series at once (scipy's trf; ``why``: the reason
    said in the result)."""
    fs = float(o.f_scale)
    exact = _ExactModel(obs, model)
    p = len(model.parameters)
    # The first-order design: Eq. 6, with the columns of τ and of the motion terms (M1).
    x = design_matrix(obs) if p == 3 else -exact.jacobian(np.zeros(p))
    y = np.concatenate((obs.err_a, obs.err_e))
    _require_rank(x, "joint robust fit")
    beta0, w = _row_weights(x, y, o)
    cond = float(np.linalg.cond(design_matrix(obs) * w[:, None]))
    scaled = _ScaledProblem(exact, true_directions(obs), w, model.scales(obs))
    half = _search_half_widths(model, half3, scaled.scale)
    sol = scaled.solve(np.clip(beta0, -half, half), half, loss=o.loss, f_scale=fs)
    est = np.asarray(sol.x, dtype=np.float64) * scaled.scale
    # The residuals at the solution: trf's own evaluation of fun there (the very bits a new
    # call would give), kept before its in-place robust scaling.
    u = np.array(sol.fun, dtype=np.float64)
    try:
        cov, n_blocks = sandwich_covariance(
            scaled.jac(sol.x) / scaled.scale, u, loss=o.loss, f_scale=fs, blocks=block_rows
        )
    except np.linalg.LinAlgError as exc:
        raise EstimationError(
            "joint robust fit: singular Jacobian at the solution (every row an outlier?)"
        ) from exc
    at_bound = tuple(bool(abs(abs(v) - h) <= 1e-9 * h) for v, h in zip(est, half, strict=True))
    report = _FitReport(
        "joint_robust",
        o.loss,
        cond,
        (at_bound[0], at_bound[1], at_bound[2]),
        str(sol.message),
        n_blocks,
        f"the whole series at once: {why}",
    )
    return _result(est, cov, obs, report, residuals=u / w, parameters=model.parameters)


#: Most Gauss-Newton steps of the chunked joint fit before it leaves the fit to the whole
#: series (near-linear: a handful suffice).
CHUNKED_MAX_STEPS: int = 50
#: The chunked fit has converged when no parameter moves by more than this, in the
#: solver's units (1″, 1 ms, 1″ of motion effect: :meth:`ErrorTerms.scales`).
CHUNKED_STEP_TOLERANCE: float = 1e-9


@dataclass(frozen=True)
class _ChunkSums:
    """One pass of the chunked joint fit at a point: the objective, its gradient and
    Gauss-Newton Hessian, the block-summed scores, the standardized residuals."""

    cost: float
    gradient: FloatArray  # Σ Jᵀψ (SI parameter units)
    hessian: FloatArray  # Σ ψ'·JᵀJ
    meat: FloatArray  # outer product of the (block-summed) scores
    u: FloatArray  # (2n,) standardized residuals, the A rows then the E rows
    n_blocks: int
    clusters: int | None

    def covariance(self) -> FloatArray:
        """The sandwich at this point (:func:`sandwich_covariance`'s, from the sums)."""
        return _sandwich(self.hessian, self.meat, self.u.size, self.clusters)


class _ChunkedFit:
    """:func:`joint_robust_fit` a chunk of observations at a time (its docstring)."""

    def __init__(
        self,
        obs: Observations,
        options: RobustFitOptions,
        model: ErrorTerms,
        block_rows: NDArray[Any] | None,
    ) -> None:
        self.obs, self.options, self.model = obs, options, model
        self.chunks = obs.chunks()
        n = obs.n_samples
        self.bounds = chunk_bounds(n)
        self.index: NDArray[np.intp] | None = None
        self.n_blocks = 2 * n
        if block_rows is not None:
            ids, index = np.unique(block_rows[:n], return_inverse=True)
            self.index, self.n_blocks = index.reshape(-1), int(ids.size)
        p = len(model.parameters)
        stack = StackedFactor(p + 1)
        for c in self.chunks:
            stack.add(np.column_stack((self._first_order(c), _stacked(c))))
        _require_rank_of(singular_values(stack.r[:p, :p]), "joint robust fit")
        self.beta0 = stack.solve()
        first = [_stacked(c) - self._first_order(c) @ self.beta0 for c in self.chunks]
        sa, se = _row_sigmas(
            np.concatenate([r[: r.size // 2] for r in first]),
            np.concatenate([r[r.size // 2 :] for r in first]),
            options,
        )
        del first
        self.sigmas = (sa, se)
        weighted = StackedFactor(3)
        for c in self.chunks:
            top, bottom = eq6_rows(c.partials)
            weighted.add(np.vstack((top / sa, bottom / se)))
        s = singular_values(weighted.r)
        self.condition_number = float(s[0] / s[-1]) if s[-1] > 0 else math.inf
        self.truths = [true_directions(c) for c in self.chunks]
        self.scale = model.scales(obs, self.chunks)

    def unweighted(self, u: FloatArray) -> FloatArray:
        """Standardized residuals ``u`` (2n) back in radians (``u / w``)."""
        n = self.obs.n_samples
        sa, se = self.sigmas
        out: FloatArray = np.empty_like(u)  # each half written in place: no halves held
        np.divide(u[:n], 1.0 / sa, out=out[:n])
        np.divide(u[n:], 1.0 / se, out=out[n:])
        return out

    def _first_order(self, chunk: Observations) -> FloatArray:
        """The first-order design of a chunk: Eq. 6, with the columns of τ and the terms."""
        p = len(self.model.parameters)
        if p == 3:
            return design_matrix(chunk)
        return -_ExactModel(chunk, self.model).jacobian(np.zeros(p))

    def sums(self, theta: FloatArray) -> _ChunkSums:
        """One pass over the chunks at ``theta`` (SI units)."""
        p = len(self.model.parameters)
        loss, c = self.options.loss, float(self.options.f_scale)
        sa, se = self.sigmas
        n = self.obs.n_samples
        u = np.empty(2 * n)
        cost = 0.0
        gradient, hessian, meat = np.zeros(p), np.zeros((p, p)), np.zeros((p, p))
        summed = np.zeros((self.n_blocks, p)) if self.index is not None else None
        for chunk, truth, (a, b) in zip(self.chunks, self.truths, self.bounds, strict=True):
            exact = _ExactModel(chunk, self.model)
            m = b - a
            w = np.concatenate((np.full(m, 1.0 / sa), np.full(m, 1.0 / se)))
            f = exact.residuals(theta, truth) * w
            jac = exact.jacobian(theta) * w[:, None]
            psi, dpsi = _psi(loss, f, c)
            cost += _cost(loss, f, c)
            scores = jac * psi[:, None]
            gradient += scores.sum(axis=0)
            hessian += (jac * dpsi[:, None]).T @ jac
            if summed is None:
                meat += scores.T @ scores
            else:
                assert self.index is not None
                rows = np.concatenate((self.index[a:b], self.index[a:b]))
                for j in range(p):  # per parameter (a few), not per sample
                    summed[:, j] += np.bincount(rows, scores[:, j], self.n_blocks)
            u[a:b], u[n + a : n + b] = f[:m], f[m:]
        if summed is not None:
            meat = summed.T @ summed
        clusters = None if summed is None else self.n_blocks
        return _ChunkSums(cost, gradient, hessian, meat, u, self.n_blocks, clusters)

    def solve(
        self, start: FloatArray, half: FloatArray
    ) -> tuple[FloatArray, _ChunkSums, int] | str:
        """Gauss-Newton steps from ``start`` (SI units) within ±``half``, halved until the
        objective does not rise: the minimum, the sums there and the steps taken; or why
        the whole series must be solved instead."""
        scale = self.scale
        q = start / scale
        limit = half / scale
        point = self.sums(q * scale)
        for step_no in range(1, CHUNKED_MAX_STEPS + 1):
            hessian = point.hessian * scale[:, None] * scale[None, :]
            try:
                step = -np.linalg.solve(hessian, point.gradient * scale)
            except np.linalg.LinAlgError:
                return "a singular Gauss-Newton step"
            trial, fraction = point, 1.0
            for _ in range(30):
                moved = q + fraction * step
                if np.any(np.abs(moved) >= limit):
                    return "the minimum is at or beyond a bound of the search"
                trial = self.sums(moved * scale)
                if trial.cost <= point.cost:
                    break
                fraction *= 0.5
            if trial.cost > point.cost:  # no lower point along the step: at the minimum
                return q * scale, point, step_no
            q, point = moved, trial
            if float(np.max(np.abs(fraction * step))) <= CHUNKED_STEP_TOLERANCE:
                return q * scale, point, step_no
        return f"no convergence in {CHUNKED_MAX_STEPS} Gauss-Newton steps"


def _stacked(obs: Observations) -> FloatArray:
    """``[ErrA; ErrE]`` of some observations."""
    return np.concatenate((obs.err_a, obs.err_e))


def _block_rows(blocks: ArrayLike | None, n: int) -> NDArray[Any] | None:
    """The block id of each residual row (the A rows, then the E rows), checked."""
    if blocks is None:
        return None
    ids = np.asarray(blocks)
    if ids.shape != (n,):
        raise InputError(
            f"blocks: expected one block id per observation ({n}), got shape {ids.shape}"
        )
    return np.concatenate((ids, ids))


def _row_weights(
    x: FloatArray, y: FloatArray, options: RobustFitOptions
) -> tuple[FloatArray, FloatArray]:
    """The first OLS pass of the first-order design, and the row weights 1/σ_A, 1/σ_E: the
    given σ, else robust (MAD) estimates from that pass's residuals."""
    n = y.size // 2
    beta0, *_ = np.linalg.lstsq(x, y, rcond=None)
    r0 = y - x @ beta0
    sa, se = _row_sigmas(r0[:n], r0[n:], options)
    weights = np.concatenate((np.full(n, 1.0 / sa), np.full(n, 1.0 / se)))
    return np.asarray(beta0, dtype=np.float64), weights


def _row_sigmas(
    r_azimuth: FloatArray, r_elevation: FloatArray, options: RobustFitOptions
) -> tuple[float, float]:
    """σ_A, σ_E: the given ones, else robust (MAD) estimates from the first pass' residuals."""
    sa = (
        positive_scalar("sigma_azimuth", options.sigma_azimuth)
        if options.sigma_azimuth is not None
        else robust_sigma(r_azimuth)
    )
    se = (
        positive_scalar("sigma_elevation", options.sigma_elevation)
        if options.sigma_elevation is not None
        else robust_sigma(r_elevation)
    )
    floor = 1e-3 * ARCSEC  # noise-free synthetic data would otherwise give σ = 0
    return max(sa, floor), max(se, floor)


def _search_half_widths(model: ErrorTerms, half3: FloatArray, scale: FloatArray) -> FloatArray:
    """Half-widths of the search for every parameter: the constants' bounds, τ's search range,
    and for a motion term the coefficient that moves δ by ``MOTION_EFFECT_SEARCH`` RMS."""
    return np.concatenate(
        (
            half3,
            [TIME_OFFSET_SEARCH_S] if model.time_offset else [],
            MOTION_EFFECT_SEARCH / ARCSEC * scale[3 + int(model.time_offset) :],
        )
    )


class _ScaledProblem:
    """The weighted exact residuals in solver units: parameters in arcseconds, milliseconds
    and arcseconds of motion effect (:meth:`ErrorTerms.scales`), so that the solver's
    tolerances are meaningful."""

    def __init__(
        self, exact: _ExactModel, truth: AnglePair, w: FloatArray, scale: FloatArray
    ) -> None:
        self.exact, self.truth, self.w, self.scale = exact, truth, w, scale

    def fun(self, q: FloatArray) -> FloatArray:
        out: FloatArray = self.exact.residuals(q * self.scale, self.truth) * self.w
        return out

    def jac(self, q: FloatArray) -> FloatArray:
        out: FloatArray = self.exact.jacobian(q * self.scale) * self.w[:, None] * self.scale
        return out

    def solve(self, start: FloatArray, half: FloatArray, *, loss: str, f_scale: float) -> Any:
        """scipy's trf from ``start`` within ±``half`` (parameter units).

        Raises:
            EstimationError: the solver failed.
        """
        # Imported here: scipy.optimize costs 0.3-1 s of start-up to every node importing
        # this module.
        from scipy.optimize import least_squares  # noqa: PLC0415

        sol = least_squares(
            self.fun,
            start / self.scale,
            jac=self.jac,
            bounds=(-half / self.scale, half / self.scale),
            loss=loss,
            f_scale=f_scale,
            method="trf",
            x_scale=1.0,
        )
        if sol.status <= 0:
            raise EstimationError(f"joint robust fit: solver failed: {sol.message}")
        return sol


def expected_covariance(
    A: ArrayLike,
    E: ArrayLike,
    R: ArrayLike,
    P: ArrayLike,
    sigma_azimuth: float,
    sigma_elevation: float,
) -> FloatArray:
    """Covariance a joint fit of (ErrR, ErrP, ErrH) would have for observations at these angles.

    The least-squares ``(XᵀWX)⁻¹`` of the Eq. 6 design for independent noise of
    ``sigma_azimuth`` and ``sigma_elevation`` per sample: a planning figure (the
    fit's own blocked covariance is larger when residuals are correlated).
    Parameters the geometry does not determine get an infinite variance.

    Args:
        A: Deck azimuths of the samples, rad.
        E: Deck elevations, rad.
        R: Roll at each, rad.
        P: Pitch at each, rad.
        sigma_azimuth: σ of an azimuth residual, rad.
        sigma_elevation: σ of an elevation residual, rad.

    Returns:
        The 3x3 covariance, rad².
    """
    p = _partials(*(np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (A, E, R, P)))
    top, bottom = eq6_rows(p)
    x = np.vstack(
        (
            top / positive_scalar("sigma_azimuth", sigma_azimuth),
            bottom / positive_scalar("sigma_elevation", sigma_elevation),
        )
    )
    info = x.T @ x
    cov = np.asarray(np.linalg.pinv(info), dtype=np.float64)
    null = null_direction(x)
    if null is not None:
        undetermined = np.abs(null) > 0.1
        cov[undetermined, :] = np.inf
        cov[:, undetermined] = np.inf
    return cov
