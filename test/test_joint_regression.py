"""The conventional regression (Eq. 6 by OLS) and the joint bounded robust fit."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from method_data import eq6_observations, exact_observations

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.joint_regression import (
    ReferenceFitResult,
    RobustFitOptions,
    conventional_regression,
    design_matrix,
    joint_robust_fit,
)
from theodolite_comp.method.residuals import Observations

TRUE = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC)


def check_within_three_sigma(
    res: ReferenceFitResult, true: tuple[float, float, float] = TRUE
) -> None:
    for est, sig, t in (
        (res.errors.roll, res.stddev.roll, true[0]),
        (res.errors.pitch, res.stddev.pitch, true[1]),
        (res.errors.heading, res.stddev.heading, true[2]),
    ):
        assert abs(est - t) < 3 * sig, (est / ARCSEC, sig / ARCSEC, t / ARCSEC)
        assert sig < 0.5 * ARCSEC


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("fit", [conventional_regression, joint_robust_fit])
def test_recover_known_errors(seed: int, fit: Callable[[Observations], ReferenceFitResult]) -> None:
    check_within_three_sigma(fit(eq6_observations(3000, TRUE, seed=seed)))


@pytest.mark.parametrize("fit", [conventional_regression, joint_robust_fit])
def test_recover_known_errors_exact_geometry(
    fit: Callable[[Observations], ReferenceFitResult],
) -> None:
    check_within_three_sigma(fit(exact_observations(3000, TRUE, seed=7)))


def test_conventional_matches_numpy_lstsq_by_hand() -> None:
    obs = eq6_observations(50, TRUE, seed=4)
    p = obs.partials
    x = np.vstack(
        (
            np.column_stack((p.dar, p.dap, np.ones(50))),
            np.column_stack((p.der, p.dep, np.zeros(50))),
        )
    )
    y = np.concatenate((obs.err_a, obs.err_e))
    beta = np.linalg.solve(x.T @ x, x.T @ y)
    r = y - x @ beta
    cov = (r @ r) / (100 - 3) * np.linalg.inv(x.T @ x)
    res = conventional_regression(obs)
    assert np.allclose(list(res.errors), beta, atol=1e-15)
    assert np.allclose(res.covariance, cov, rtol=1e-9)
    assert np.array_equal(design_matrix(obs), x)
    assert res.method == "conventional"


def test_robust_fit_resists_outliers() -> None:
    obs = eq6_observations(3000, TRUE, seed=11)
    rng = np.random.default_rng(0)
    bad = rng.choice(3000, 150, replace=False)  # 5 % gross errors of 300″
    err_a = obs.err_a.copy()
    err_a[bad] += 300 * ARCSEC * rng.choice([-1, 1], 150)
    dirty = Observations(A=obs.A, E=obs.E, R=obs.R, P=obs.P, H=obs.H, err_a=err_a, err_e=obs.err_e)
    robust = joint_robust_fit(dirty)
    check_within_three_sigma(robust)
    plain = conventional_regression(dirty)
    # OLS is dragged by the outliers: its errors are much larger.
    assert plain.stddev.heading > 3 * robust.stddev.heading


def test_bounds_are_enforced_and_reported() -> None:
    big = (15 * ARCSEC, -20 * ARCSEC, 100 * ARCSEC)  # ErrH beyond the paper's 72″
    res = joint_robust_fit(eq6_observations(2000, big, seed=5), RobustFitOptions(bound_factor=1.0))
    assert res.at_bound == (False, False, True)
    assert math.isclose(res.errors.heading, 72 * ARCSEC, rel_tol=1e-9)
    res = joint_robust_fit(eq6_observations(2000, big, seed=5))  # default widening x3
    assert res.at_bound == (False, False, False)


def test_degenerate_design_is_refused() -> None:
    # One direction only: three unknowns, two independent equations.
    obs = Observations(
        A=np.full(10, 1.0), E=0.3, R=0.0, P=0.0, H=0.0, err_a=np.zeros(10), err_e=np.zeros(10)
    )
    for fit in (conventional_regression, joint_robust_fit):
        with pytest.raises(EstimationError, match="rank-deficient"):
            fit(obs)


def test_too_few_and_bad_options() -> None:
    one = Observations(A=1.0, E=0.3, R=0.0, P=0.0, H=0.0, err_a=0.0, err_e=0.0)
    with pytest.raises(EstimationError, match="at least 2 needed"):
        conventional_regression(one)
    obs = eq6_observations(100, TRUE, seed=1)
    with pytest.raises(InputError, match="loss: expected one of"):
        joint_robust_fit(obs, RobustFitOptions(loss="cauchyish"))
    with pytest.raises(InputError, match="bound_factor"):
        joint_robust_fit(obs, RobustFitOptions(bound_factor=0.0))


def test_the_fits_shared_levelling_gives_every_bit_of_eq_1_to_6() -> None:
    """exact_residuals and exact_jacobian share the levelling of a point; the bits are Eq. 1-6's.

    The reference is the plain composition: Eq. 1-3 (`_deck_to_station`) and Eq. 4-5
    (`_partials`) at the corrected attitude, as the fit computed them before.
    """
    from theodolite_comp.method.angles import wrap_pi
    from theodolite_comp.method.error_terms import ErrorTerms
    from theodolite_comp.method.frames import _deck_to_station
    from theodolite_comp.method.joint_regression import (
        _ExactModel,
        exact_jacobian,
        exact_residuals,
        true_directions,
    )
    from theodolite_comp.method.partials import _partials

    rng = np.random.default_rng(11)
    obs = exact_observations(2000, TRUE, seed=8)
    n = obs.n_samples
    obs = Observations.from_targets(
        obs.A,
        obs.E,
        obs.R,
        obs.P,
        obs.H,
        ca_true=true_directions(obs).azimuth,
        ce_true=true_directions(obs).elevation,
        t=np.arange(n) * 0.1,
        rates=tuple(rng.normal(0, 0.05, n) for _ in range(3)),  # type: ignore[arg-type]
        accelerations=tuple(rng.normal(0, 0.02, n) for _ in range(3)),  # type: ignore[arg-type]
    )
    truth = true_directions(obs)
    terms = ErrorTerms(time_offset=True)
    shared = _ExactModel(obs, terms)
    for theta in (np.zeros(4), np.array([*TRUE, 0.004]), np.array([-1e-4, 2e-5, 3e-4, -0.01])):
        delta, d_delta = terms.error(obs, theta)
        ca, ce = _deck_to_station(
            obs.A, obs.E, obs.R - delta[:, 0], obs.P - delta[:, 1], obs.H - delta[:, 2]
        )
        residuals = np.concatenate((wrap_pi(ca - truth.azimuth), ce - truth.elevation))
        p = _partials(obs.A, obs.E, obs.R - delta[:, 0], obs.P - delta[:, 1])
        top = np.stack((p.dar, p.dap, np.ones(n)), axis=-1)
        bottom = np.stack((p.der, p.dep, np.zeros(n)), axis=-1)
        jacobian = -np.vstack(
            (np.einsum("ni,nip->np", top, d_delta), np.einsum("ni,nip->np", bottom, d_delta))
        )
        for got in (shared.residuals(theta, truth), exact_residuals(obs, theta, truth, terms)):
            np.testing.assert_array_equal(got, residuals)
        for got in (shared.jacobian(theta), exact_jacobian(obs, theta, terms)):
            np.testing.assert_array_equal(got, jacobian)


def test_shared_levelling_changes_no_bit_of_the_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The fit with its residuals and Jacobian sharing a point's levelling, and without."""
    from theodolite_comp.method import joint_regression

    obs = exact_observations(3000, TRUE, seed=9)
    shared = joint_robust_fit(obs)
    real = joint_regression._ExactModel._levelled

    def fresh(self: joint_regression._ExactModel, theta: np.ndarray) -> object:
        self._last = None  # nothing kept: every call levels anew
        return real(self, theta)

    monkeypatch.setattr(joint_regression._ExactModel, "_levelled", fresh)
    alone = joint_robust_fit(obs)
    assert repr(shared) == repr(alone)
    np.testing.assert_array_equal(shared.covariance, alone.covariance)
    assert [v.hex() for v in shared.values] == [v.hex() for v in alone.values]


@pytest.mark.parametrize("loss", ["soft_l1", "huber", "linear"])
def test_trf_returns_the_residuals_of_its_solution_bit_for_bit(loss: str) -> None:
    """joint_robust_fit takes the residuals at the solution from the solver (``sol.fun``)."""
    from scipy.optimize import least_squares

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 5000)
    y = 2.0 * np.exp(-0.3 * t) + rng.normal(0.0, 0.05, t.size)
    y[::50] += 3.0  # outliers, so that the robust scaling has work to do

    def fun(q: np.ndarray) -> np.ndarray:
        out: np.ndarray = q[0] * np.exp(-q[1] * t) - y
        return out

    def jac(q: np.ndarray) -> np.ndarray:
        e = np.exp(-q[1] * t)
        return np.column_stack((e, -q[0] * t * e))

    sol = least_squares(fun, [1.0, 0.1], jac=jac, bounds=([0, 0], [5, 5]), loss=loss)
    assert np.asarray(sol.fun).tobytes() == fun(sol.x).tobytes()
