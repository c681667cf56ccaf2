"""Fusion weights ∂P, ∂R from two GPS antennas (Eq. 10-12, METHOD.md §5).

Each antenna j gives the station T in ECEF through its deck-frame lever arm
``c_j`` and the *corrected* attitude (R - ErrR, P - ErrP, H - ErrH), which
depends on ∂P, ∂R through Eq. 9::

    x_sj = M(R - ErrR, P - ErrP, H - ErrH) · c_j            (Eq. 10, N-U-E)
    RX_j = ECEF(GB_j, GL_j, GH_j) + C_enu→ecef(GB_j, GL_j) · x_sj   (Eq. 11)
    RX_1 = RX_2                                              (Eq. 12)

Over the epochs, ∂P, ∂R ∈ [0, 1] minimise Σ|RX_1 - RX_2|² (bounded nonlinear
least squares with the exact model and an analytic Jacobian; the paper's
small-angle quadratic expansion is not needed). The data are weak: with a 30 m
baseline, 24″ moves T by about 3 mm, while differential GPS is good to about
5 cm an epoch. A weight whose standard error exceeds ``max_stddev``, or on
which the disagreement does not depend (ErrP_A = ErrP_E, or a rank-deficient
Jacobian), falls back to ``fallback`` (0.5) and the result says so and why.

ErrH: by default Eq. 9's ``mean(ErrA) - mean(dAP)·ErrP - mean(dAR)·ErrR``,
which moves with the weights; pass ``err_heading`` to hold it fixed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from theodolite_comp.errors import EstimationError
from theodolite_comp.method.attitude import Attitude
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import rank_deficient
from theodolite_comp.method.frames import _attitude_matrices
from theodolite_comp.method.geodesy import Geodetic, enu_to_ecef_rotation, geodetic_to_ecef
from theodolite_comp.method.segmented_regression import SegmentEstimates
from theodolite_comp.method.validation import (
    HALF_PI,
    FloatArray,
    azimuth_array,
    elevation_array,
    finite_array,
    finite_scalar,
    lever_arm,
    positive_scalar,
    same_length_1d,
)

#: Default bound on a weight's standard error above which it falls back.
DEFAULT_MAX_STDDEV: float = 0.2

#: Fewest epochs accepted (three equations each, two unknowns).
MIN_EPOCHS: int = 3

#: Below this sensitivity (m of disagreement per unit weight, RMS over epochs)
#: a weight is taken as not entering the equations at all.
MIN_SENSITIVITY: float = 1e-9

PARAMS: tuple[str, str] = ("fusion_pitch", "fusion_roll")


@dataclass(frozen=True)
class FallbackRule:
    """When a fusion weight is not taken from the GPS, and what it is then (METHOD.md §5).

    Checked where used (:func:`estimate_fusion_weights`: InputError names the field).

    Attributes:
        max_stddev: A weight with a larger standard error (or none: not in Eq. 12,
            rank-deficient) falls back.
        weight: The fallback weight, in [0, 1] (0.5: the mean of the two segments).
    """

    max_stddev: float = DEFAULT_MAX_STDDEV
    weight: float = 0.5

    def checked(self) -> FallbackRule:
        """The rule with its values checked (a bound > 0, a weight in [0, 1])."""
        return FallbackRule(
            positive_scalar("fallback.max_stddev", self.max_stddev),
            finite_scalar("fallback.weight", self.weight, 0.0, 1.0),
        )


@dataclass(frozen=True)
class FusionWeights:
    """∂P, ∂R with their uncertainty, and the attitude errors they give (Eq. 9).

    Attributes:
        fusion_pitch: ∂P ∈ [0, 1].
        fusion_roll: ∂R ∈ [0, 1].
        fusion_pitch_stddev: Standard error of ∂P (``inf`` when it does not enter the equations).
        fusion_roll_stddev: Standard error of ∂R.
        pitch_fallback: ∂P is the fallback value, not an estimate.
        roll_fallback: ∂R is the fallback value.
        reason: Why a weight fell back ("" when neither did).
        errors: ErrR, ErrP of Eq. 9 with these weights and ErrH (Eq. 9 or the given
            value), rad.
        heading_source: "eq9" or "given".
        n_epochs: Epochs used.
        rms_disagreement_before: RMS |RX_1 - RX_2| with the measured attitude, m.
        rms_disagreement_after: RMS |RX_1 - RX_2| with the corrected attitude, m.
    """

    fusion_pitch: float
    fusion_roll: float
    fusion_pitch_stddev: float
    fusion_roll_stddev: float
    pitch_fallback: bool
    roll_fallback: bool
    reason: str
    errors: AttitudeErrors
    heading_source: str
    n_epochs: int
    rms_disagreement_before: float
    rms_disagreement_after: float

    @property
    def fallback(self) -> bool:
        """Either weight fell back."""
        return self.pitch_fallback or self.roll_fallback


def _rotations(lat: FloatArray, lon: FloatArray) -> FloatArray:
    """C_enu→ecef at each epoch as (n, 3, 3) matrices, from pymap3d's rotation."""
    eye = np.eye(3)
    cols = [
        enu_to_ecef_rotation(np.broadcast_to(eye[k], (lat.size, 3)), lat, lon) for k in range(3)
    ]
    return np.stack(cols, axis=-1)


class _Problem:
    """Eq. 10-12 for all epochs, as residuals and Jacobian in the weights."""

    def __init__(
        self,
        *,
        diff_ecef: FloatArray,
        rot1: FloatArray,
        rot2: FloatArray,
        attitude: tuple[FloatArray, FloatArray, FloatArray],
        c1: FloatArray,
        c2: FloatArray,
        segments: SegmentEstimates,
        err_heading: float | None,
    ) -> None:
        self.diff = diff_ecef
        self.rot1, self.rot2 = rot1, rot2
        self.R, self.P, self.H = attitude
        self.c1, self.c2 = c1, c2
        self.seg = segments
        self.err_heading = err_heading
        # Derivatives of (ErrP, ErrR, ErrH) with respect to (∂P, ∂R).
        dp = segments.pitch_a.value - segments.pitch_e.value
        dr = segments.roll_a.value - segments.roll_e.value
        self.d_err_p = (dp, 0.0)
        self.d_err_r = (0.0, dr)
        self.d_err_h = (
            (-segments.mean_dap * dp, -segments.mean_dar * dr)
            if err_heading is None
            else (0.0, 0.0)
        )
        # The solver asks for the residuals and the Jacobian at the same weights, and the
        # weights' loop refits from the same points: the last few results are kept.
        self._matrices_at: dict[tuple[float, float, float], tuple[FloatArray, ...]] = {}
        self._jacobian_at: dict[tuple[float, float], FloatArray] = {}

    def errors(self, wp: float, wr: float) -> tuple[float, float, float]:
        err_roll, err_pitch, err_h = self.seg.fused(wp, wr)
        return err_roll, err_pitch, err_h if self.err_heading is None else self.err_heading

    def _lever(self, m: FloatArray, c: FloatArray, rot: FloatArray) -> FloatArray:
        x_s = m @ c  # (n, 3) station frame N, U, E
        enu = x_s[:, [2, 0, 1]]
        out: FloatArray = np.einsum("nij,nj->ni", rot, enu)
        return out

    def _matrices(self, err: tuple[float, float, float]) -> tuple[FloatArray, ...]:
        """M and dM/dR, dM/dP, dM/dH at the corrected attitude (kept for the last few errors)."""
        key = (float(err[0]), float(err[1]), float(err[2]))
        found: tuple[FloatArray, ...] | None = _recall(self._matrices_at, key)
        if found is None:
            found = _attitude_matrices(self.R - err[0], self.P - err[1], self.H - err[2])
            _keep(self._matrices_at, key, found)
        return found

    def disagreement(self, err: tuple[float, float, float]) -> FloatArray:
        m = self._matrices(err)[0]
        out: FloatArray = (
            self.diff + self._lever(m, self.c1, self.rot1) - self._lever(m, self.c2, self.rot2)
        )
        return out

    def residual(self, w: tuple[float, float]) -> FloatArray:
        return self.disagreement(self.errors(*w)).ravel()

    def jacobian(self, w: tuple[float, float]) -> FloatArray:
        key = (float(w[0]), float(w[1]))
        found: FloatArray | None = _recall(self._jacobian_at, key)
        if found is not None:
            return found.copy()
        e = self.errors(*w)
        _, d_r, d_p, d_h = self._matrices(e)
        cols = []
        for k in range(2):
            # Corrected angle = measured - error, hence the minus signs.
            dm = -(d_r * self.d_err_r[k] + d_p * self.d_err_p[k] + d_h * self.d_err_h[k])
            col = self._lever(dm, self.c1, self.rot1) - self._lever(dm, self.c2, self.rot2)
            cols.append(col.ravel())
        out: FloatArray = np.column_stack(cols)
        _keep(self._jacobian_at, key, out.copy())
        return out


#: Results kept per cache of :class:`_Problem`, the least recently used dropped: the
#: solver's point, its trial, and the weights every fit starts from (0.5, 0.5).
_KEPT = 3


def _recall(cache: dict[Any, Any], key: Any) -> Any:
    """The value stored for `key` (now the most recently used), or None."""
    value = cache.pop(key, None)
    if value is not None:
        cache[key] = value
    return value


def _keep(cache: dict[Any, Any], key: Any, value: Any) -> None:
    """Store `value`, dropping the least recently used entries beyond `_KEPT`."""
    cache[key] = value
    while len(cache) > _KEPT:
        del cache[next(iter(cache))]


def _fit(
    problem: _Problem, free: list[int], fixed: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Fit the free weights with the others at ``fixed``; (weights, sigmas, residuals)."""
    full = np.full(2, fixed)

    def expand(x: FloatArray) -> tuple[float, float]:
        w = full.copy()
        w[free] = x
        return float(w[0]), float(w[1])

    # Imported here: scipy.optimize costs 0.3-1 s of start-up to every node importing this module.
    from scipy.optimize import least_squares  # noqa: PLC0415

    if free:
        sol = least_squares(
            lambda x: problem.residual(expand(x)),
            np.full(len(free), 0.5),
            jac=lambda x: problem.jacobian(expand(x))[:, free],
            bounds=(0.0, 1.0),
            method="trf",
            x_scale="jac",
        )
        if sol.status <= 0:
            raise EstimationError(f"fusion weights: solver failed: {sol.message}")
        full[free] = sol.x
    w = (float(full[0]), float(full[1]))
    r = problem.residual(w)
    sig = np.full(2, math.inf)
    if free:
        j = problem.jacobian(w)[:, free]
        dof = r.size - len(free)
        s2 = float(r @ r) / dof
        if not rank_deficient(j):
            sig[free] = np.sqrt(np.diag(s2 * np.linalg.inv(j.T @ j)))
    return full, sig, r


def estimate_fusion_weights(
    antenna1: Geodetic,
    antenna2: Geodetic,
    attitude: Attitude,
    segments: SegmentEstimates,
    *,
    lever_arm_1: ArrayLike | None,
    lever_arm_2: ArrayLike | None,
    err_heading: float | None = None,
    fallback: FallbackRule | None = None,
) -> FusionWeights:
    """∂P, ∂R by bounded least squares of Eq. 12 over GPS epochs.

    Args:
        antenna1: G1 positions per epoch (lat, lon rad; h m).
        antenna2: G2 positions at the same epochs.
        attitude: Measured attitude at the same epochs, rad.
        segments: The four segment estimates (and Eq. 9's terms) of
            :func:`theodolite_comp.method.segmented_regression.fit_segments`.
        lever_arm_1: T as seen from G1, deck frame (x bow, y up, z starboard), m.
        lever_arm_2: T as seen from G2, m.
        err_heading: ErrH to hold fixed, rad; None = Eq. 9 with the weights.
        fallback: When a weight falls back and to what (None: :class:`FallbackRule`'s
            defaults, a standard error above 0.2 falls back to 0.5).

    Returns:
        The weights, their standard errors, fallback flags with the reason, and
        the fused attitude errors.

    Raises:
        InputError: missing lever arms, bad coordinates or attitude, mismatched
            lengths, fewer than 3 epochs, bad bounds.
        EstimationError: the solver failed.
    """
    c1 = lever_arm("lever_arm_1", lever_arm_1)
    c2 = lever_arm("lever_arm_2", lever_arm_2)
    rule = (fallback or FallbackRule()).checked()
    fixed_h = None if err_heading is None else finite_scalar("err_heading", err_heading)
    diff, rot1, rot2, angles = _epochs(antenna1, antenna2, attitude)
    problem = _Problem(
        diff_ecef=diff,
        rot1=rot1,
        rot2=rot2,
        attitude=angles,
        c1=c1,
        c2=c2,
        segments=segments,
        err_heading=fixed_h,
    )
    n = int(problem.diff.shape[0])
    before = problem.disagreement((0.0, 0.0, 0.0))
    rms_before = float(np.sqrt(np.mean(np.sum(before**2, axis=1))))
    free, reasons = _weights_in_eq12(problem, segments)
    w, sig = _determined_weights(problem, free, rule, reasons)
    wp, wr = float(w[0]), float(w[1])
    err = problem.errors(wp, wr)
    after = problem.disagreement(err)
    return FusionWeights(
        fusion_pitch=wp,
        fusion_roll=wr,
        fusion_pitch_stddev=float(sig[0]),
        fusion_roll_stddev=float(sig[1]),
        pitch_fallback=0 not in free,
        roll_fallback=1 not in free,
        reason="; ".join(reasons + ([f"fallback weight {rule.weight:g}"] if reasons else [])),
        errors=AttitudeErrors(*err),
        heading_source="eq9" if fixed_h is None else "given",
        n_epochs=n,
        rms_disagreement_before=rms_before,
        rms_disagreement_after=float(np.sqrt(np.mean(np.sum(after**2, axis=1)))),
    )


def _epochs(
    antenna1: Geodetic, antenna2: Geodetic, attitude: Attitude
) -> tuple[FloatArray, FloatArray, FloatArray, tuple[FloatArray, FloatArray, FloatArray]]:
    """The checked epochs as :class:`_Problem` takes them: G1 - G2 in ECEF, the local
    rotations at each antenna, the measured attitude (R, P, H).

    Raises:
        InputError: bad coordinates or attitude, mismatched lengths, fewer than 3 epochs.
    """
    arrays = same_length_1d(
        MIN_EPOCHS,
        **{
            "antenna1.lat": finite_array("antenna1.lat", antenna1.lat, -HALF_PI, HALF_PI),
            "antenna1.lon": azimuth_array("antenna1.lon", antenna1.lon),
            "antenna1.h": finite_array("antenna1.h", antenna1.h, -11000.0, 100000.0, "m"),
            "antenna2.lat": finite_array("antenna2.lat", antenna2.lat, -HALF_PI, HALF_PI),
            "antenna2.lon": azimuth_array("antenna2.lon", antenna2.lon),
            "antenna2.h": finite_array("antenna2.h", antenna2.h, -11000.0, 100000.0, "m"),
            "attitude.roll": elevation_array("attitude.roll", attitude.roll),
            "attitude.pitch": elevation_array("attitude.pitch", attitude.pitch),
            "attitude.heading": azimuth_array("attitude.heading", attitude.heading),
        },
    )
    lat1, lon1, h1, lat2, lon2, h2, R, P, H = arrays
    diff = geodetic_to_ecef(Geodetic(lat1, lon1, h1)) - geodetic_to_ecef(Geodetic(lat2, lon2, h2))
    return diff, _rotations(lat1, lon1), _rotations(lat2, lon2), (R, P, H)


def _weights_in_eq12(problem: _Problem, segments: SegmentEstimates) -> tuple[list[int], list[str]]:
    """The weights (0: ∂P, 1: ∂R) that enter Eq. 12, and why each other cannot be estimated."""
    reasons: list[str] = []
    free: list[int] = []
    j0 = problem.jacobian((0.5, 0.5))
    segs = (
        (segments.pitch_a, segments.pitch_e),
        (segments.roll_a, segments.roll_e),
    )
    for k in range(2):
        sens = float(np.sqrt(np.mean(j0[:, k] ** 2)))
        if sens < MIN_SENSITIVITY:
            a, e = segs[k]
            reasons.append(
                f"{PARAMS[k]}: the GPS disagreement does not depend on it "
                f"({a.name} = {a.value:.3g} rad and {e.name} = {e.value:.3g} rad give the "
                f"same attitude, sensitivity {sens:.2g} m per unit weight)"
            )
        else:
            free.append(k)
    return free, reasons


def _determined_weights(
    problem: _Problem, free: list[int], rule: FallbackRule, reasons: list[str]
) -> tuple[FloatArray, FloatArray]:
    """The fit of Eq. 12 over the weights in ``free``, dropping the least determined one (its
    standard error above ``rule.max_stddev``) until all are determined; a dropped weight is
    ``rule.weight`` with the σ it had. ``free`` loses the dropped ones, ``reasons`` says why.

    Returns:
        (∂P, ∂R) and their standard errors.
    """
    n = int(problem.diff.shape[0])
    fb, bound = rule.weight, rule.max_stddev
    sigma_at_fallback = [math.inf, math.inf]
    while True:
        w, sig, r = _fit(problem, free, fb)
        bad = [k for k in free if not sig[k] <= bound]
        if not bad:
            break
        worst = max(bad, key=lambda k: sig[k])
        if math.isfinite(sig[worst]):
            reasons.append(
                f"{PARAMS[worst]}: standard error {sig[worst]:.3g} > {bound:g} over {n} epochs "
                f"(estimate {w[worst]:.3f}; GPS scatter {math.sqrt(float(r @ r) / r.size):.3g} "
                "m per axis): the data cannot determine it"
            )
        else:
            reasons.append(
                f"{PARAMS[worst]}: rank-deficient Jacobian over {n} epochs (the weights act "
                "alike on the GPS disagreement and cannot be separated)"
            )
        sigma_at_fallback[worst] = float(sig[worst])
        free.remove(worst)

    for k in range(2):
        if k not in free:
            w[k] = fb
            sig[k] = sigma_at_fallback[k]
    return w, sig
