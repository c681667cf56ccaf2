"""Eq. 14: weighted quadratic fits over Ks, their bands, and the refusal below 3 Ks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.method.extrapolation import SimilarityKernel, fit_quadratic
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions, Decision
from theodolite_comp.procedure.regression_history import (
    fit_extrapolation,
    usable_for_extrapolation,
)

ARCSEC = math.radians(1.0 / 3600.0)
KS = np.array([0.3, 0.76, 1.5, 2.4, 3.1, 4.8, 6.0, 7.5])
TRUE = {  # (a, b, c) per axis, rad: tens of arcseconds, as the paper's errors
    "roll": (0.4 * ARCSEC, -2.0 * ARCSEC, 12.0 * ARCSEC),
    "pitch": (-0.3 * ARCSEC, 1.5 * ARCSEC, -8.0 * ARCSEC),
    "heading": (0.1 * ARCSEC, 3.0 * ARCSEC, 40.0 * ARCSEC),
}


def quadratic(coefficients: tuple[float, float, float], ks: np.ndarray) -> np.ndarray:
    a, b, c = coefficients
    return a * ks**2 + b * ks + c


def test_exact_quadratic_recovers_the_coefficients() -> None:
    coefficients = (0.3, -1.2, 4.0)
    fit = fit_quadratic(KS, quadratic(coefficients, KS))
    assert fit.coefficients == pytest.approx(coefficients, abs=1e-9)
    assert fit.points == KS.size
    assert fit.distinct_ks == KS.size
    assert fit.dof == KS.size - 3
    assert fit.residual_std < 1e-12
    assert fit.value(10.0) == pytest.approx(0.3 * 100 - 12.0 + 4.0, abs=1e-9)


def test_exact_quadratic_with_arbitrary_weights() -> None:
    weights = np.linspace(0.1, 1.0, KS.size)
    fit = fit_quadratic(KS, quadratic(TRUE["roll"], KS), weights)
    assert fit.coefficients == pytest.approx(TRUE["roll"], abs=1e-9 * ARCSEC)


def test_noisy_quadratic_lies_within_the_band() -> None:
    rng = np.random.default_rng(7)
    sigma = 2.0 * ARCSEC
    ks = np.repeat(KS, 3)
    truth = quadratic(TRUE["heading"], ks)
    fit = fit_quadratic(ks, truth + rng.normal(0.0, sigma, ks.size))
    assert fit.residual_std == pytest.approx(sigma, rel=0.5)
    for k in (0.5, 2.0, 5.0, 7.0):
        true_value = float(quadratic(TRUE["heading"], np.array([k]))[0])
        low, high = fit.band(k)
        assert low < true_value < high
        assert abs(fit.value(k) - true_value) < 3.0 * fit.standard_error(k)
        assert fit.prediction_standard_error(k) > fit.standard_error(k)


def test_confidence_band_has_its_nominal_coverage() -> None:
    """Over many noisy data sets, the 95 % band of the curve holds the truth ~95 % of the time."""
    rng = np.random.default_rng(11)
    sigma = 1.0
    truth = (0.2, -0.5, 3.0)
    k0 = 3.7
    true_value = 0.2 * k0**2 - 0.5 * k0 + 3.0
    trials = 400
    hits = 0
    for _ in range(trials):
        ks = np.repeat(KS, 4)  # 32 points, 29 dof: z = 1.96 is close to Student's t
        fit = fit_quadratic(ks, quadratic(truth, ks) + rng.normal(0.0, sigma, ks.size))
        hits += abs(fit.value(k0) - true_value) <= 1.96 * fit.standard_error(k0)
    # Binomial(400, 0.95): standard deviation 1.1 %; allow about 3.5 of them.
    assert 0.91 <= hits / trials <= 0.99


def test_refuses_below_three_distinct_ks() -> None:
    ks = np.array([0.5, 0.5, 1.0, 1.0, 1.0 + 1e-12])
    with pytest.raises(EstimationError, match=r"3 distinct Ks at least; have 2 \(Ks = 0\.5, 1\)"):
        fit_quadratic(ks, np.zeros(ks.size))
    with pytest.raises(EstimationError, match="have 0"):
        fit_quadratic(np.array([]), np.array([]))


def test_zero_weights_do_not_count_as_ks() -> None:
    ks = np.array([0.5, 1.0, 2.0, 3.0])
    with pytest.raises(EstimationError, match="have 2"):
        fit_quadratic(ks, np.zeros(4), np.array([1.0, 1.0, 0.0, 0.0]))


def test_three_points_fit_exactly_but_have_no_band() -> None:
    ks = np.array([0.5, 1.0, 2.0])
    fit = fit_quadratic(ks, quadratic((1.0, 2.0, 3.0), ks))
    assert fit.coefficients == pytest.approx((1.0, 2.0, 3.0), abs=1e-9)
    assert fit.dof == 0
    assert math.isnan(fit.residual_std)
    assert all(math.isnan(x) for x in fit.band(1.0))


def test_weights_pull_the_fit_toward_the_heavy_points() -> None:
    ks = np.array([0.5, 1.0, 2.0, 3.0, 4.0])
    values = np.array([0.0, 0.0, 0.0, 0.0, 1.0])
    light = fit_quadratic(ks, values, np.array([1.0, 1.0, 1.0, 1.0, 0.01]))
    heavy = fit_quadratic(ks, values)
    assert abs(light.value(4.0) - 1.0) > abs(heavy.value(4.0) - 1.0)


def test_input_errors() -> None:
    with pytest.raises(InputError, match="shapes"):
        fit_quadratic(np.zeros(4), np.zeros(3))
    with pytest.raises(InputError, match="values: must be finite"):
        fit_quadratic(np.arange(4.0), np.array([0.0, math.nan, 0.0, 0.0]))
    with pytest.raises(InputError, match="weights: must be >= 0"):
        fit_quadratic(np.arange(4.0), np.zeros(4), np.array([1.0, -1.0, 1.0, 1.0]))


def test_similarity_kernel_by_hand() -> None:
    kernel = SimilarityKernel(ks_scale=2.0, power_on_scale_s=3600.0)
    expected = math.exp(-0.5 * (1.0 / 2.0) ** 2) * math.exp(-0.5 * (1800.0 / 3600.0) ** 2)
    assert kernel.weight(1.76, 7200.0, 0.76, 5400.0) == pytest.approx(expected, rel=1e-15)
    assert kernel.weight(0.76, 5400.0, 0.76, 5400.0) == 1.0
    assert kernel.weight(0.76, None, 0.76, 5400.0) == pytest.approx(math.exp(-0.5))
    with pytest.raises(InputError, match="ks_scale"):
        SimilarityKernel(ks_scale=0.0)


def record(
    index: int,
    ks: float | None,
    errors: tuple[float, float, float],
    decision: Decision = "accepted",
    power_on_s: float | None = 3600.0,
) -> CalibrationRecord:
    return CalibrationRecord(
        calibration_id=f"r{index}",
        decision=decision,
        err_roll=errors[0],
        err_pitch=errors[1],
        err_heading=errors[2],
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=math.nan if ks is None else ks,
        rms_azimuth_before=math.nan,
        rms_elevation_before=math.nan,
        rms_azimuth_after=math.nan,
        rms_elevation_after=math.nan,
        samples=100,
        message="attempt" if decision == "failed" else "",
        stamp_ns=index,
        conditions=Conditions(ks=ks, power_on_s=power_on_s, source="swing_table"),
    )


def truth_at(ks: float) -> tuple[float, float, float]:
    k = np.array([ks])
    return (
        float(quadratic(TRUE["roll"], k)[0]),
        float(quadratic(TRUE["pitch"], k)[0]),
        float(quadratic(TRUE["heading"], k)[0]),
    )


def test_fit_extrapolation_recovers_three_quadratics_from_records() -> None:
    records = [record(i, float(k), truth_at(float(k))) for i, k in enumerate(KS)]
    # Derived, unknown-Ks or non-finite results must not enter the fit.
    records += [
        record(100, 1.0, (1.0, 1.0, 1.0), decision="blended"),
        record(101, 2.0, (1.0, 1.0, 1.0), decision="extrapolated"),
        record(102, None, (1.0, 1.0, 1.0)),
        record(103, 2.5, (math.nan, math.nan, math.nan), decision="failed"),
    ]
    # A rejected pre-mission attempt with finite numbers does enter it.
    records.append(record(104, 5.5, truth_at(5.5), decision="failed"))

    extrapolation = fit_extrapolation(records, ks=0.76, power_on_s=3600.0)

    assert extrapolation.roll.coefficients == pytest.approx(TRUE["roll"], abs=1e-9 * ARCSEC)
    assert extrapolation.pitch.coefficients == pytest.approx(TRUE["pitch"], abs=1e-9 * ARCSEC)
    assert extrapolation.heading.coefficients == pytest.approx(TRUE["heading"], abs=1e-9 * ARCSEC)
    assert len(extrapolation.calibration_ids) == KS.size + 1
    assert "r104" in extrapolation.calibration_ids
    estimate = extrapolation.estimate
    assert estimate.ks == 0.76
    assert estimate.errors.as_tuple() == pytest.approx(truth_at(0.76), abs=1e-9 * ARCSEC)
    assert not estimate.outside_range
    assert extrapolation.at(9.0).outside_range


def test_fit_extrapolation_weights_by_similarity() -> None:
    kernel = SimilarityKernel(ks_scale=1.0, power_on_scale_s=1000.0)
    records = [
        record(0, 0.5, (0.0, 0.0, 0.0), power_on_s=100.0),
        record(1, 1.0, (0.0, 0.0, 0.0), power_on_s=5000.0),
        record(2, 3.0, (0.0, 0.0, 0.0), power_on_s=None),
    ]
    extrapolation = fit_extrapolation(records, ks=0.5, power_on_s=100.0, kernel=kernel)
    expected = (
        1.0,
        math.exp(-0.5 * 0.5**2) * math.exp(-0.5 * 4.9**2),
        math.exp(-0.5 * 2.5**2) * math.exp(-0.5),
    )
    assert extrapolation.weights == pytest.approx(expected, rel=1e-12)


def test_fit_extrapolation_refuses_clearly() -> None:
    records = [record(i, k, (0.0, 0.0, 0.0)) for i, k in enumerate([0.5, 0.5, 1.0])]
    records.append(record(9, 2.0, (0.0, 0.0, 0.0), decision="blended"))
    with pytest.raises(EstimationError, match=r"ErrR from 3 usable stored result\(s\).*have 2"):
        fit_extrapolation(records, ks=0.7)
    with pytest.raises(InputError, match="ks"):
        fit_extrapolation(records, ks=math.nan)


def test_usable_for_extrapolation() -> None:
    assert usable_for_extrapolation(record(0, 1.0, (0.0, 0.0, 0.0)))
    assert not usable_for_extrapolation(record(0, None, (0.0, 0.0, 0.0)))
    assert not usable_for_extrapolation(record(0, 1.0, (0.0, 0.0, 0.0), decision="blended"))
