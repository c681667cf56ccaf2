"""The shared numeric kernels against independent computations: the Eq. 6 rows
(partials.eq6_rows), the rank test (covariance.RANK_RTOL), the CR1 factor, the
MAD σ (joint_regression.robust_sigma) and the clock-offset verdict."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import median_abs_deviation

from theodolite_comp.method.covariance import (
    RANK_RTOL,
    cr1_correction,
    negligible,
    null_direction,
    numerical_rank,
    rank_deficient,
    singular_values,
)
from theodolite_comp.method.estimator_choice import (
    TIME_OFFSET_SIGNIFICANCE,
    TimeOffsetError,
    TimeOffsetOptions,
    time_offset_verdict,
)
from theodolite_comp.method.joint_regression import design_matrix, robust_sigma
from theodolite_comp.method.partials import attitude_partials, eq6_rows
from theodolite_comp.method.residuals import Observations

D = math.radians


def test_eq6_rows_on_a_level_deck_are_the_hand_computed_ones() -> None:
    # Level deck (R = P = 0): w = u = d = (cos E cos A, sin E, cos E sin A), so
    # dAR = cos A·tan E, dAP = sin A·tan E, dER = -sin A, dEP = cos A.
    A, E = np.radians([30.0, 120.0, -75.0]), np.radians([45.0, 10.0, 60.0])
    top, bottom = eq6_rows(attitude_partials(A, E, 0.0, 0.0))
    expected_top = np.column_stack((np.cos(A) * np.tan(E), np.sin(A) * np.tan(E), np.ones(3)))
    expected_bottom = np.column_stack((-np.sin(A), np.cos(A), np.zeros(3)))
    np.testing.assert_allclose(top, expected_top, rtol=0, atol=1e-15)
    np.testing.assert_allclose(bottom, expected_bottom, rtol=0, atol=1e-15)
    # A = 30°, E = 45° by hand.
    np.testing.assert_allclose(top[0], [math.sqrt(3) / 2, 0.5, 1.0], atol=1e-15)
    np.testing.assert_allclose(bottom[0], [-0.5, math.sqrt(3) / 2, 0.0], atol=1e-15)


def test_eq6_rows_keep_the_partials_shape_and_make_the_design() -> None:
    A = np.radians(np.linspace(0.0, 300.0, 12)).reshape(3, 4)
    p = attitude_partials(A, D(20.0), D(2.0), D(-1.5))
    top, bottom = eq6_rows(p)
    assert top.shape == bottom.shape == (3, 4, 3)
    np.testing.assert_array_equal(top[..., 0], p.dar)
    np.testing.assert_array_equal(bottom[..., 1], p.dep)
    obs = Observations(
        A=A.ravel(), E=D(20.0), R=D(2.0), P=D(-1.5), H=0.0, err_a=np.zeros(12), err_e=np.zeros(12)
    )
    x = design_matrix(obs)
    q = obs.partials
    # The stacked design of Eq. 6, written out column by column.
    np.testing.assert_array_equal(
        x,
        np.vstack(
            (
                np.column_stack((q.dar, q.dap, np.ones(12))),
                np.column_stack((q.der, q.dep, np.zeros(12))),
            )
        ),
    )


@pytest.mark.parametrize(
    "matrix",
    [
        np.eye(3),
        np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [1.0, 0.0, 1.0]]),  # rank 2
        np.outer(np.arange(1.0, 6.0), [1.0, -2.0, 0.5]),  # rank 1
        np.zeros((4, 2)),
        np.random.default_rng(3).normal(size=(50, 4)),
    ],
)
def test_rank_agrees_with_numpy(matrix: np.ndarray) -> None:
    expected = int(np.linalg.matrix_rank(matrix, rtol=RANK_RTOL))
    assert numerical_rank(matrix) == expected
    assert rank_deficient(matrix) == (expected < matrix.shape[1])
    gram = matrix.T @ matrix
    assert numerical_rank(gram, hermitian=True) == int(
        np.linalg.matrix_rank(gram, hermitian=True, rtol=RANK_RTOL)
    )


def test_the_tolerance_is_relative_and_the_null_direction_is_the_dependence() -> None:
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=40), rng.normal(size=40)
    # Column 3 = column 1 - 2·column 2: null direction ∝ (1, -2, -1).
    x = np.column_stack((a, b, a - 2.0 * b))
    null = null_direction(x * 1e-9)  # units do not matter
    assert null is not None
    np.testing.assert_allclose(np.abs(null), np.abs([1.0, -2.0, -1.0]) / math.sqrt(6.0), atol=1e-9)
    assert rank_deficient(x * 1e12)
    assert null_direction(np.column_stack((a, b))) is None
    # A smallest singular value just above / below the tolerance.
    s = np.array([1.0, 0.5, 2.0 * RANK_RTOL])
    assert not negligible(s)[-1] and negligible(np.array([1.0, 0.5, 0.5 * RANK_RTOL]))[-1]
    np.testing.assert_allclose(singular_values(np.diag([3.0, 1.0, 2.0])), [3.0, 2.0, 1.0])


def test_cr1_correction_by_hand() -> None:
    assert cr1_correction(101, 3, None) == pytest.approx(100 / 98)
    assert cr1_correction(101, 3, 11) == pytest.approx(100 / 98 * 11 / 10)
    assert cr1_correction(50, 1, 10) == pytest.approx(10 / 9)  # one slope: G/(G-1) alone
    assert cr1_correction(3, 3, 1) == 2.0  # divisors floored at 1, the factor finite


def test_robust_sigma_is_scipys_normal_scaled_mad() -> None:
    rng = np.random.default_rng(11)
    r = np.concatenate((rng.normal(2.0, 3.0, 999), [500.0, -800.0]))  # outliers, an offset
    expected = float(median_abs_deviation(r, scale="normal"))
    # MAD_SCALE is 1.4826, scipy's 1/Φ⁻¹(3/4) = 1.482602...: equal to 2e-6.
    assert robust_sigma(r) == pytest.approx(expected, rel=2e-6)
    assert robust_sigma(r) == pytest.approx(3.0, rel=0.1)


OPTIONS = TimeOffsetOptions(max_sigma=0.2e-3, bound=0.05)


@pytest.mark.parametrize(
    ("tau", "sigma", "status"),
    [
        (2e-3, 0.1e-3, "estimated"),
        (-2e-3, 0.1e-3, "estimated"),
        (TIME_OFFSET_SIGNIFICANCE * 0.1e-3, 0.1e-3, "not significant"),  # |τ| = 3σ: not applied
        (0.1e-3, 0.1e-3, "not significant"),
        (2e-3, 0.3e-3, "not determined"),
        (2e-3, math.nan, "not determined"),
        (0.2, 0.3e-3, "not determined"),  # undetermined before the bound is looked at
    ],
)
def test_time_offset_verdict(tau: float, sigma: float, status: str) -> None:
    got, note = time_offset_verdict(tau, sigma, OPTIONS)
    assert got == status
    assert ("not applied" in note) == (status != "estimated")


def test_time_offset_verdict_refuses_beyond_the_bound() -> None:
    with pytest.raises(TimeOffsetError, match="beyond the 50 ms bound"):
        time_offset_verdict(0.06, 0.1e-3, OPTIONS)
    assert time_offset_verdict(0.04, 0.1e-3, OPTIONS)[0] == "estimated"
