"""Two reference estimators of (ErrR, ErrP, ErrH) on the same observations.

* :func:`conventional_regression`: the "conventional" multiple regression of
  Eq. 6 the paper argues against: ordinary least squares of the stacked
  residuals ``[ErrA; ErrE]`` on ``[[dAR, dAP, 1], [dER, dEP, 0]]``. It reports
  the design's condition number, the paper's point being that the columns are
  strongly correlated.
* :func:`joint_robust_fit`: the same model by bounded, weighted, robust least
  squares (``scipy.optimize.least_squares``, ``soft_l1`` or ``huber`` loss),
  bounds the paper's ±24″, ±24″, ±72″ widened by a factor. The A and E rows
  are weighted by robust (MAD) estimates of their own noise unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from theodolite_comp.errors import EstimationError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.validation import FloatArray, choice, positive_scalar

#: The paper's attitude-error bounds |ErrR|, |ErrP|, |ErrH| (rad).
PAPER_BOUNDS: tuple[float, float, float] = (24.0 * ARCSEC, 24.0 * ARCSEC, 72.0 * ARCSEC)

#: Robust losses offered (scipy names).
ROBUST_LOSSES: tuple[str, ...] = ("soft_l1", "huber", "linear")

#: Normal-consistent scale of the median absolute deviation.
MAD_SCALE: float = 1.4826


@dataclass(frozen=True)
class ReferenceFitResult:
    """(ErrR, ErrP, ErrH) from a reference estimator.

    Attributes:
        err_roll: ErrR, rad.
        err_pitch: ErrP, rad.
        err_heading: ErrH, rad.
        sigma_roll: Standard error of ErrR, rad.
        sigma_pitch: Standard error of ErrP, rad.
        sigma_heading: Standard error of ErrH, rad.
        covariance: 3x3 parameter covariance (order R, P, H), rad², read-only.
        n_samples: Observations used (each gives an A and an E row).
        rms_residual_azimuth: RMS of the A rows after the fit, rad.
        rms_residual_elevation: RMS of the E rows after the fit, rad.
        condition_number: 2-norm condition number of the (weighted) design.
        method: "conventional" or "joint_robust".
        loss: scipy loss used ("linear" for the conventional fit).
        at_bound: Per parameter (R, P, H), whether the estimate sits on a bound.
        message: Solver message ("" for the closed-form fit).
    """

    err_roll: float
    err_pitch: float
    err_heading: float
    sigma_roll: float
    sigma_pitch: float
    sigma_heading: float
    covariance: FloatArray
    n_samples: int
    rms_residual_azimuth: float
    rms_residual_elevation: float
    condition_number: float
    method: str
    loss: str
    at_bound: tuple[bool, bool, bool]
    message: str


def design_matrix(obs: Observations) -> FloatArray:
    """The stacked design of Eq. 6: rows ``[dAR, dAP, 1]`` then ``[dER, dEP, 0]``.

    Args:
        obs: Observations.

    Returns:
        Array of shape (2n, 3), columns (ErrR, ErrP, ErrH).
    """
    p = obs.partials
    n = obs.n_samples
    top = np.column_stack((p.dar, p.dap, np.ones(n)))
    bottom = np.column_stack((p.der, p.dep, np.zeros(n)))
    return np.vstack((top, bottom))


def _readonly(a: FloatArray) -> FloatArray:
    a.setflags(write=False)
    return a


def _result(
    x: FloatArray,
    cov: FloatArray,
    obs: Observations,
    cond: float,
    *,
    method: str,
    loss: str,
    at_bound: tuple[bool, bool, bool],
    message: str,
) -> ReferenceFitResult:
    r = np.concatenate((obs.err_a, obs.err_e)) - design_matrix(obs) @ x
    n = obs.n_samples
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return ReferenceFitResult(
        err_roll=float(x[0]),
        err_pitch=float(x[1]),
        err_heading=float(x[2]),
        sigma_roll=float(sig[0]),
        sigma_pitch=float(sig[1]),
        sigma_heading=float(sig[2]),
        covariance=_readonly(cov),
        n_samples=n,
        rms_residual_azimuth=float(np.sqrt(np.mean(r[:n] ** 2))),
        rms_residual_elevation=float(np.sqrt(np.mean(r[n:] ** 2))),
        condition_number=cond,
        method=method,
        loss=loss,
        at_bound=at_bound,
        message=message,
    )


def _require_rank(x: FloatArray, what: str, rcond: float = 1e-10) -> float:
    s = np.linalg.svd(x, compute_uv=False)
    if s[-1] <= rcond * s[0]:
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
        beta,
        cov,
        obs,
        cond,
        method="conventional",
        loss="linear",
        at_bound=(False, False, False),
        message="",
    )


def _robust_sigma(r: FloatArray) -> float:
    mad = float(np.median(np.abs(r - np.median(r))))
    return MAD_SCALE * mad


def joint_robust_fit(
    obs: Observations,
    *,
    loss: str = "soft_l1",
    f_scale: float = 1.5,
    bound_factor: float = 3.0,
    bounds: tuple[float, float, float] = PAPER_BOUNDS,
    sigma_azimuth: float | None = None,
    sigma_elevation: float | None = None,
) -> ReferenceFitResult:
    """Bounded, weighted, robust least squares of (ErrR, ErrP, ErrH) over all residuals.

    Residual rows ``(ErrA - dAR·R - dAP·P - H) / σ_A`` and ``(ErrE - dER·R - dEP·P) / σ_E``;
    the loss treats rows beyond ``f_scale`` (in σ) as outliers. Covariance: the
    Gauss-Newton ``(JᵀJ)⁻¹`` of the loss-weighted Jacobian at the solution,
    scaled by ``2·cost/(m-3)`` (the reduced robust chi-square).

    Args:
        obs: Observations (at least 2).
        loss: "soft_l1" (default), "huber", or "linear" (plain weighted LSQ).
        f_scale: Inlier scale, in units of each row's σ.
        bound_factor: The bounds ``bounds`` are multiplied by this (>= 1 keeps
            the paper's range inside).
        bounds: Half-widths for (ErrR, ErrP, ErrH), rad (paper: 24″, 24″, 72″).
        sigma_azimuth: σ_A, rad; None = robust (MAD) estimate from an OLS fit.
        sigma_elevation: σ_E, rad; None = likewise.

    Returns:
        Estimates with standard errors, and which sit on a bound.

    Raises:
        InputError: a bad loss name, scale, factor, bound or sigma.
        EstimationError: fewer than 2 observations, rank-deficient design, or the
            solver failed.
    """
    choice("loss", loss, ROBUST_LOSSES)
    fs = positive_scalar("f_scale", f_scale)
    factor = positive_scalar("bound_factor", bound_factor)
    half = np.array([positive_scalar(f"bounds[{i}]", b) for i, b in enumerate(bounds)]) * factor
    n = obs.n_samples
    if n < 2:
        raise EstimationError(f"joint robust fit: {n} observation(s), at least 2 needed")
    x = design_matrix(obs)
    y = np.concatenate((obs.err_a, obs.err_e))
    _require_rank(x, "joint robust fit")

    # Row weights from a first OLS pass, robustly, unless the caller knows the noise.
    beta0, *_ = np.linalg.lstsq(x, y, rcond=None)
    r0 = y - x @ beta0
    sa = (
        positive_scalar("sigma_azimuth", sigma_azimuth)
        if sigma_azimuth is not None
        else _robust_sigma(r0[:n])
    )
    se = (
        positive_scalar("sigma_elevation", sigma_elevation)
        if sigma_elevation is not None
        else _robust_sigma(r0[n:])
    )
    floor = 1e-3 * ARCSEC  # noise-free synthetic data would otherwise give σ = 0
    sa, se = max(sa, floor), max(se, floor)
    w = np.concatenate((np.full(n, 1.0 / sa), np.full(n, 1.0 / se)))
    xw, yw = x * w[:, None], y * w
    cond = float(np.linalg.cond(xw))

    # Scale parameters to arcseconds so the solver's tolerances are meaningful.
    scale = ARCSEC
    x0 = np.clip(beta0, -half, half) / scale

    def fun(p: FloatArray) -> FloatArray:
        out: FloatArray = xw @ (p * scale) - yw
        return out

    def jac(p: FloatArray) -> FloatArray:
        out: FloatArray = xw * scale
        return out

    # Imported here: scipy.optimize costs 0.3-1 s of start-up to every node importing this module.
    from scipy.optimize import least_squares  # noqa: PLC0415

    sol = least_squares(
        fun,
        x0,
        jac=jac,
        bounds=(-half / scale, half / scale),
        loss=loss,
        f_scale=fs,
        method="trf",
        x_scale=1.0,
    )
    if sol.status <= 0:
        raise EstimationError(f"joint robust fit: solver failed: {sol.message}")
    j = np.asarray(sol.jac, dtype=np.float64) / scale
    dof = 2 * n - 3
    s2 = 2.0 * float(sol.cost) / dof if dof > 0 else math.inf
    try:
        cov = np.asarray(s2 * np.linalg.inv(j.T @ j), dtype=np.float64)
    except np.linalg.LinAlgError as exc:
        raise EstimationError(
            "joint robust fit: singular Jacobian at the solution (every row an outlier?)"
        ) from exc
    est = np.asarray(sol.x, dtype=np.float64) * scale
    at_bound = tuple(bool(abs(abs(v) - h) <= 1e-9 * h) for v, h in zip(est, half, strict=True))
    return _result(
        est,
        cov,
        obs,
        cond,
        method="joint_robust",
        loss=loss,
        at_bound=(at_bound[0], at_bound[1], at_bound[2]),
        message=str(sol.message),
    )
