"""Extrapolation of the attitude errors over the sea state (Eq. 14).

For each of ΔR, ΔP, ΔH (ErrR, ErrP, ErrH):

    Δ(Ks) = a·Ks² + b·Ks + c                                  (Eq. 14)

fitted by weighted least squares over stored regression results, and
evaluated at the current Ks. METHOD.md §6: results measured under similar
conditions (Ks, power-on duration) are the ones to weigh most; the weights
come from `SimilarityKernel`.

Which stored results enter the fit is the procedure's business
(:mod:`theodolite_comp.procedure.regression_history`); this module fits
arrays of (Ks, error, weight).

Motion terms (M1) are carried the same way: each coefficient and each centre
of the terms against Ks (:func:`fit_trend`: Eq. 14 where three distinct Ks
carry weight, else the weighted mean), so that a mission at another sea
state uses extrapolated coefficients, as it does the constants
(:class:`MotionTrend`).

Uncertainty: a weight is read as an inverse relative variance (a result
measured under other conditions predicts today's errors less well). The
residual variance σ² of an observation of weight 1 (identical conditions,
for the kernel) is estimated from the weighted residuals with n - 3 degrees
of freedom, and the parameter
covariance is ``σ² (XᵀWX)⁻¹``. The standard error of the curve at Ks is
``sqrt(xᵀ C x)`` with ``x = (Ks², Ks, 1)``; the prediction standard error of
a new observation made under the reference conditions (weight 1) adds σ².
With exactly three points (no degree of freedom) σ, and hence every band,
is NaN: the curve passes through the points and says nothing of its error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.motion_terms import MotionModel

MIN_DISTINCT_KS: Final = 3
"""Eq. 14 has three coefficients: it needs results at three distinct Ks at least."""

KS_RESOLUTION: Final = 1e-9
"""Ks values closer than this count as the same Ks."""

_MAX_CONDITION: Final = 1e12
"""Largest condition number of the weighted design matrix accepted."""


@dataclass(frozen=True)
class SimilarityKernel:
    """Weight of a stored result by the similarity of its conditions.

    A product of Gaussians in Ks and in power-on duration:

        w = exp(-½·((Ks - Ks₀)/ks_scale)²) · exp(-½·((T - T₀)/power_on_scale_s)²)

    where Ks₀, T₀ are the conditions now. When either power-on duration is
    unknown the second factor is `unknown_power_on_factor` (by default
    exp(-½), as if one scale apart). The Ks scale is wide on purpose: Eq. 14
    models the trend over Ks, the kernel only makes the fit local where the
    quadratic is not exact. Narrow it when many results near the current Ks
    exist; widen `power_on_scale_s` when the attitude system settles quickly.

    Attributes:
        ks_scale: Ks difference (degrees) at which the weight falls to exp(-½).
        power_on_scale_s: the same for the power-on duration (s).
        unknown_power_on_factor: the power-on factor when a duration is unknown.
    """

    ks_scale: float = 5.0
    power_on_scale_s: float = 4.0 * 3600.0
    unknown_power_on_factor: float = math.exp(-0.5)

    def __post_init__(self) -> None:
        for name in ("ks_scale", "power_on_scale_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"SimilarityKernel.{name}: must be finite and > 0, got {value}")
        if not 0.0 < self.unknown_power_on_factor <= 1.0:
            raise InputError(
                "SimilarityKernel.unknown_power_on_factor: must be in (0, 1], "
                f"got {self.unknown_power_on_factor}"
            )

    def weight(
        self,
        ks: float,
        power_on_s: float | None,
        reference_ks: float,
        reference_power_on_s: float | None,
    ) -> float:
        """Similarity in (0, 1] of conditions (ks, power_on_s) to the reference ones."""
        w = math.exp(-0.5 * ((ks - reference_ks) / self.ks_scale) ** 2)
        if power_on_s is None or reference_power_on_s is None:
            return w * self.unknown_power_on_factor
        dt = (power_on_s - reference_power_on_s) / self.power_on_scale_s
        return w * math.exp(-0.5 * dt * dt)


@dataclass(frozen=True)
class QuadraticFit:
    """``a·Ks² + b·Ks + c`` fitted by weighted least squares, with its covariance.

    Attributes:
        a, b, c: the coefficients of Eq. 14.
        covariance: 3x3 covariance of (a, b, c); NaN when `dof` is 0.
        residual_std: σ of an observation of weight 1; NaN when `dof` is 0.
        points: observations used (positive weight).
        distinct_ks: distinct Ks among them.
        dof: degrees of freedom, points - 3.
        ks_min, ks_max: range of Ks fitted; outside it the fit extrapolates.
    """

    a: float
    b: float
    c: float
    covariance: NDArray[np.float64] = field(repr=False)
    residual_std: float
    points: int
    distinct_ks: int
    dof: int
    ks_min: float
    ks_max: float

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(a, b, c)."""
        return (self.a, self.b, self.c)

    def value(self, ks: float) -> float:
        """The fitted Δ at Ks."""
        return self.a * ks * ks + self.b * ks + self.c

    def standard_error(self, ks: float) -> float:
        """Standard error of the fitted curve at Ks (NaN when dof is 0)."""
        x = np.array([ks * ks, ks, 1.0])
        return math.sqrt(max(float(x @ self.covariance @ x), 0.0))

    def prediction_standard_error(self, ks: float, weight: float = 1.0) -> float:
        """Standard error of a new observation at Ks with the given similarity weight."""
        if not weight > 0.0:
            raise InputError(f"weight: must be > 0, got {weight}")
        se = self.standard_error(ks)
        return math.sqrt(se * se + self.residual_std**2 / weight)

    def band(self, ks: float, z: float = 1.96) -> tuple[float, float]:
        """Prediction band ``value ± z · prediction_standard_error`` at Ks."""
        value = self.value(ks)
        half = z * self.prediction_standard_error(ks)
        return (value - half, value + half)


def fit_quadratic(
    ks: ArrayLike, values: ArrayLike, weights: ArrayLike | None = None
) -> QuadraticFit:
    """Weighted least-squares fit of ``a·Ks² + b·Ks + c`` (Eq. 14).

    Args:
        ks: Ks of each observation.
        values: the observed Δ (any unit; the fit keeps it).
        weights: weights >= 0, inverse relative variances (None: all 1);
            zero-weight points are left out. σ refers to weight 1.

    Returns:
        The fit with its covariance (see the module docstring).

    Raises:
        InputError: shapes differ, values are not finite, weights negative.
        EstimationError: fewer than three distinct Ks carry weight, or the
            system is numerically singular.
    """
    x = np.asarray(ks, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    if x.ndim != 1 or x.shape != y.shape or x.shape != w.shape:
        raise InputError(
            f"ks, values, weights: expected 1-D arrays of one length, got shapes "
            f"{x.shape}, {y.shape}, {w.shape}"
        )
    for name, array in (("ks", x), ("values", y), ("weights", w)):
        if not np.all(np.isfinite(array)):
            raise InputError(f"{name}: must be finite")
    if np.any(w < 0.0):
        raise InputError("weights: must be >= 0")
    keep = w > 0.0
    x, y, w = x[keep], y[keep], w[keep]
    distinct = _distinct_ks(x)
    if distinct.size < MIN_DISTINCT_KS:
        shown = ", ".join(f"{k:.4g}" for k in distinct) or "none"
        raise EstimationError(
            f"Eq. 14 needs results at {MIN_DISTINCT_KS} distinct Ks at least; "
            f"have {distinct.size} (Ks = {shown})"
        )
    root_w = np.sqrt(w)
    # Eq. 14's design, rows (K², K, 1), built once: weighted for the fit, as is for the residuals.
    vander = np.column_stack([x * x, x, np.ones_like(x)])
    q, r = np.linalg.qr(vander * root_w[:, None])
    singular = np.linalg.svd(r, compute_uv=False)
    if not singular[-1] > 0.0 or singular[0] / singular[-1] > _MAX_CONDITION:
        raise EstimationError(
            f"Eq. 14 is numerically singular for Ks in [{x.min():.4g}, {x.max():.4g}]"
        )
    beta = np.linalg.solve(r, q.T @ (y * root_w))
    residuals = y - vander @ beta
    dof = int(x.size) - 3
    r_inv = np.linalg.inv(r)
    unscaled = r_inv @ r_inv.T
    if dof > 0:
        sigma = math.sqrt(float(np.sum(w * residuals**2)) / dof)
        covariance = sigma * sigma * unscaled
    else:
        sigma = math.nan
        covariance = np.full((3, 3), math.nan)
    return QuadraticFit(
        a=float(beta[0]),
        b=float(beta[1]),
        c=float(beta[2]),
        covariance=covariance,
        residual_std=sigma,
        points=int(x.size),
        distinct_ks=int(distinct.size),
        dof=dof,
        ks_min=float(x.min()),
        ks_max=float(x.max()),
    )


def fit_trend(ks: ArrayLike, values: ArrayLike, weights: ArrayLike | None = None) -> QuadraticFit:
    """Eq. 14 where it can be fitted (three distinct Ks), else the weighted mean as a constant.

    For quantities that may have been measured at fewer sea states than the
    constants (a motion term's coefficient: only calibrations that kept it).

    Raises:
        InputError: as :func:`fit_quadratic`; no point with weight.
    """
    try:
        return fit_quadratic(ks, values, weights)
    except EstimationError:
        x = np.asarray(ks, dtype=np.float64)
        y = np.asarray(values, dtype=np.float64)
        w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
        keep = w > 0.0
        if not np.any(keep) or x.shape != y.shape or x.shape != w.shape:
            raise InputError("values: expected at least one point with weight > 0") from None
        mean = float(np.average(y[keep], weights=w[keep]))
        return QuadraticFit(
            a=0.0,
            b=0.0,
            c=mean,
            covariance=np.full((3, 3), math.nan),
            residual_std=math.nan,
            points=int(np.count_nonzero(keep)),
            distinct_ks=int(_distinct_ks(x[keep]).size),
            dof=0,
            ks_min=float(x[keep].min()),
            ks_max=float(x[keep].max()),
        )


@dataclass(frozen=True)
class MotionTrend:
    """The motion terms of stored results against Ks: each coefficient and centre by
    :func:`fit_trend`.

    Attributes:
        terms: The term set (of the most similar stored result that has terms).
        coefficients: One trend per term's coefficient.
        centres: One trend per term's centre.
        reference: The weighted mean reference (R₀, P₀), rad.
        calibration_ids: The results fitted (those with exactly this term set).
    """

    terms: tuple[str, ...]
    coefficients: tuple[QuadraticFit, ...]
    centres: tuple[QuadraticFit, ...]
    reference: tuple[float, float]
    calibration_ids: tuple[str, ...]

    def at(self, ks: float) -> MotionModel:
        """The terms with their coefficients and centres at Ks."""
        return MotionModel(
            terms=self.terms,
            coefficients=tuple(f.value(ks) for f in self.coefficients),
            centres=tuple(f.value(ks) for f in self.centres),
            reference=self.reference,
        )


def fit_motion_trend(
    models: Sequence[MotionModel | None],
    ks: ArrayLike,
    weights: ArrayLike,
    calibration_ids: Sequence[str],
) -> MotionTrend | None:
    """The terms of the most similar result that has any, against Ks over the results with the
    same term set (None when the most similar result has none: the constants only)."""
    w = np.asarray(weights, dtype=np.float64)
    x = np.asarray(ks, dtype=np.float64)
    if not len(models):
        return None
    first = int(np.argmax(w))
    chosen = models[first]
    if chosen is None:
        return None
    same = [(i, m) for i, m in enumerate(models) if m is not None and m.terms == chosen.terms]
    pick = np.array([i for i, _ in same])
    coefficients = np.array([m.coefficients for _, m in same])  # (results, terms)
    centres = np.array([m.centres for _, m in same])
    xs, ws = x[pick], w[pick]
    by_term = [
        (fit_trend(xs, coefficients[:, k], ws), fit_trend(xs, centres[:, k], ws))
        for k in range(len(chosen.terms))
    ]
    refs = np.array([m.reference for _, m in same])
    ref = np.average(refs, axis=0, weights=ws) if float(ws.sum()) > 0 else refs[0]
    return MotionTrend(
        terms=chosen.terms,
        coefficients=tuple(c for c, _ in by_term),
        centres=tuple(c for _, c in by_term),
        reference=(float(ref[0]), float(ref[1])),
        calibration_ids=tuple(calibration_ids[i] for i, _ in same),
    )


def _distinct_ks(ks: NDArray[np.float64]) -> NDArray[np.float64]:
    ordered = np.sort(ks)
    if ordered.size == 0:
        return ordered
    gaps = np.diff(ordered) > KS_RESOLUTION
    return np.concatenate([ordered[:1], ordered[1:][gaps]])


@dataclass(frozen=True)
class ExtrapolatedErrors:
    """ErrR, ErrP, ErrH from Eq. 14 at one Ks (rad), with prediction standard errors.

    Attributes:
        ks: the Ks evaluated at.
        errors: the extrapolated ErrR, ErrP, ErrH (rad).
        stddev: their prediction standard errors of an observation under the reference
            conditions (rad; NaN when a fit has no degree of freedom).
        outside_range: True when ks lies outside the Ks range of the data.
        points: the number of stored results fitted.
        motion: the motion terms at ks (:class:`MotionTrend`), None: constants only.
    """

    ks: float
    errors: AttitudeErrors
    stddev: AttitudeErrors
    outside_range: bool
    points: int
    motion: MotionModel | None = None


@dataclass(frozen=True)
class Extrapolation:
    """The three fits of Eq. 14, weighted for one set of reference conditions.

    Attributes:
        roll, pitch, heading: the fits of ErrR, ErrP, ErrH over Ks.
        reference_ks: the Ks the weights were computed for.
        reference_power_on_s: the power-on duration they were computed for.
        kernel: the similarity kernel used.
        calibration_ids: the stored results fitted, in input order.
        weights: their relative weights.
        motion: the motion terms' trends (None: the most similar result has none).
    """

    roll: QuadraticFit
    pitch: QuadraticFit
    heading: QuadraticFit
    reference_ks: float
    reference_power_on_s: float | None
    kernel: SimilarityKernel
    calibration_ids: tuple[str, ...]
    weights: tuple[float, ...]
    motion: MotionTrend | None = None

    def at(self, ks: float) -> ExtrapolatedErrors:
        """The fitted errors at Ks (the weights stay those of the reference conditions)."""
        fits = (self.roll, self.pitch, self.heading)
        return ExtrapolatedErrors(
            ks=ks,
            errors=AttitudeErrors(*(f.value(ks) for f in fits)),
            stddev=AttitudeErrors(*(f.prediction_standard_error(ks) for f in fits)),
            outside_range=not self.roll.ks_min <= ks <= self.roll.ks_max,
            points=min(f.points for f in fits),
            motion=self.motion.at(ks) if self.motion is not None else None,
        )

    @property
    def estimate(self) -> ExtrapolatedErrors:
        """The fitted errors at the reference Ks: the ``wt`` of Eq. 15."""
        return self.at(self.reference_ks)
