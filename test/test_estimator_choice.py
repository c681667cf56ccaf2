"""Which estimator gives each attitude error (METHOD.md §4): on synthetic observations.

The truth is known exactly here; every comparison is against it or against an
independent computation (plain least squares, a hand-written sandwich, a
Monte Carlo of the exact transform).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from method_data import exact_observations, swing_attitude

from theodolite_comp.errors import EstimationError, InputError, SegmentShortfallError
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.method.compensation import (
    AttitudeErrorAt,
    MeasurementNoise,
    RandomError,
    angle_uncertainty,
)
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.estimator_choice import (
    DeterminationRule,
    UndeterminedError,
    estimate_attitude_errors,
)
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.joint_regression import (
    RobustFitOptions,
    expected_covariance,
    joint_robust_fit,
    sandwich_covariance,
)
from theodolite_comp.method.residuals import Observations, time_blocks
from theodolite_comp.method.segmented_regression import (
    NEGLECTED_TERM_TOLERANCE,
    SegmentOptions,
    fit_segments,
    fuse_segments,
    stage_one_leak_bound,
    survey_segments,
)
from theodolite_comp.method.target_sectors import headings_filling, segments_filled_at

D = math.radians
TRUE = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC)


def observations_at(
    A: np.ndarray,
    E: np.ndarray,
    *,
    errors: tuple[float, float, float] = TRUE,
    noise: float = 2 * ARCSEC,
    seed: int = 0,
    motion: bool = True,
) -> Observations:
    """Exact-geometry observations of the given deck directions (one sample each)."""
    rng = np.random.default_rng(seed)
    n = A.size
    if motion:
        R, P, H = swing_attitude(n, rng)
    else:
        R, P, H = np.zeros(n), np.zeros(n), np.full(n, D(30.0))
    er, ep, eh = errors
    ca, ce = deck_to_station(A, E, R - er, P - ep, H - eh)
    ca = np.mod(ca - rng.normal(0.0, noise, n), 2 * np.pi)
    ce = ce - rng.normal(0.0, noise, n)
    return Observations.from_targets(A, E, R, P, H, ca_true=ca, ce_true=ce, t=np.arange(n) * 0.1)


def low_targets(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Five directions 1-2° and ~10° up, away from every Eq. 8 sector (none fills a segment)."""
    azimuths = np.radians([31.0, 52.0, 130.0, 166.0, 293.0])
    elevations = np.radians([1.3, 1.9, 1.5, 9.2, 8.0])
    k = np.random.default_rng(seed).integers(0, 5, n)
    return azimuths[k], elevations[k]


def test_full_layout_auto_is_the_papers_segmented_regression() -> None:
    obs = exact_observations(4000, TRUE, seed=3)
    auto = estimate_attitude_errors(obs, segments=SegmentOptions(min_samples=20))
    segments = fit_segments(obs, SegmentOptions(min_samples=20))
    paper = fuse_segments(segments)  # ∂ = 0.5 without GPS weights
    assert auto.estimator == "segmented"
    assert auto.errors.as_tuple() == (
        paper.errors.roll,
        paper.errors.pitch,
        paper.errors.heading,
    )
    assert auto.fusion_roll == auto.fusion_pitch == 0.5


def test_no_segment_filled_gives_the_joint_fit_and_the_truth() -> None:
    A, E = low_targets(3000, seed=1)
    obs = observations_at(A, E, seed=1)
    survey = survey_segments(obs, SegmentOptions(min_samples=20))
    assert not survey.complete
    est = estimate_attitude_errors(
        obs, segments=SegmentOptions(min_samples=20), blocks=time_blocks(obs)
    )
    assert est.estimator == "joint" and est.method == "joint"
    assert est.joint is not None and est.segmented is None
    assert math.isnan(est.fusion_roll) and math.isnan(est.fusion_pitch)
    for got, sigma, true in zip(est.errors.as_tuple(), est.sigmas, TRUE, strict=True):
        assert abs(got - true) < 4 * sigma, (got / ARCSEC, sigma / ARCSEC)
        assert sigma < 0.5 * ARCSEC
    assert any("joint robust fit" in n for n in est.notes)
    corr = est.correlation
    assert np.allclose(np.diag(corr), 1.0) and np.all(np.abs(corr) <= 1.0 + 1e-12)


def test_one_segment_short_fuses_one_sided_and_says_so() -> None:
    obs = exact_observations(6000, TRUE, seed=5)
    p = obs.partials
    # Drop every sample that could fill ErrP_A (|dAR| small with leverage): only ErrP_E gives ErrP.
    keep = ~((np.abs(p.dar) <= 0.02) & (np.abs(p.dap) > 0.0))
    cut = Observations(
        **{k: getattr(obs, k)[keep] for k in ("A", "E", "R", "P", "H", "err_a", "err_e")}
    )
    est = estimate_attitude_errors(cut, segments=SegmentOptions(min_samples=20))
    assert est.sources == ("segmented", "one-sided:E", "segmented")
    assert est.estimator == "roll=segmented pitch=one-sided:E heading=segmented"
    assert est.fusion_pitch == 0.0
    assert est.survey is not None
    assert est.errors.pitch == est.survey.fits["ErrP_E"].value  # ∂P = 0: ErrP_E alone
    assert abs(est.errors.pitch - TRUE[1]) < 4 * est.stddev.pitch
    assert any("one-sided" in n for n in est.notes)


def test_a_one_sided_azimuth_segment_leaks_the_stage_one_heading() -> None:
    # Hand check of the leak bound: |Σx|/Σx² · (|mean dAP| + |mean dAR|) · 24″.
    x = np.array([0.3, 0.4, 0.5])
    assert math.isclose(
        stage_one_leak_bound(x, 0.1, -0.05), 1.2 / 0.5 * 0.15 * 24 * ARCSEC, rel_tol=1e-12
    )
    assert stage_one_leak_bound(np.array([0.3, -0.3]), 0.1, 0.1) == 0.0
    # One GPS target on one side fills ErrP_A with a one-signed regressor: auto leaves it out.
    A = np.radians(np.r_[np.full(500, 90.0), np.full(500, 20.0), np.full(500, 200.0)])
    E = np.radians(np.r_[np.full(500, 35.0), np.full(500, 1.5), np.full(500, 1.2)])
    obs = observations_at(A, E, seed=2)
    survey = survey_segments(obs, SegmentOptions(min_samples=20))
    assert "ErrP_A" in survey.fits
    assert survey.fits["ErrP_A"].leak_bound > NEGLECTED_TERM_TOLERANCE
    est = estimate_attitude_errors(obs, segments=SegmentOptions(min_samples=20))
    assert "pitch=segmented" not in est.estimator
    assert any("ErrP_A" in n and "leak" in n for n in est.notes)


def test_undetermined_geometry_is_refused_naming_the_parameter() -> None:
    # One bearing, no motion, near the horizon: roll and pitch are not separable.
    n = 800
    A = np.full(n, D(40.0))
    E = np.radians(np.r_[np.full(n // 2, 1.2), np.full(n - n // 2, 1.8)])
    obs = observations_at(A, E, motion=False, seed=4)
    with pytest.raises(UndeterminedError) as info:
        estimate_attitude_errors(obs, segments=SegmentOptions(min_samples=20))
    err = info.value
    assert "roll" in err.parameters or "pitch" in err.parameters
    text = str(err)
    assert "ErrR" in text or "ErrP" in text
    assert "ErrP_E" in text and "ErrR_E" in text  # the sectors that would determine them
    # A single direction: the design itself is rank-deficient.
    one = observations_at(np.full(300, D(40.0)), np.full(300, D(1.5)), motion=False, seed=5)
    with pytest.raises(UndeterminedError, match="rank-deficient"):
        estimate_attitude_errors(one, estimator="joint")


def test_standard_error_limit_refuses_and_the_advice_is_used() -> None:
    A, E = low_targets(200, seed=3)
    obs = observations_at(A, E, noise=200 * ARCSEC, seed=3)
    calls: list[tuple[str, ...]] = []

    def advice(parameters: object) -> str:
        calls.append(tuple(parameters))  # type: ignore[arg-type]
        return "turn to 288.0° ± 1.1° to fill ErrP_E with M2"

    with pytest.raises(UndeterminedError, match=re.escape("turn to 288.0° ± 1.1°")) as info:
        estimate_attitude_errors(
            obs,
            segments=SegmentOptions(min_samples=20),
            determination=DeterminationRule(3 * ARCSEC, advice),
        )
    assert calls and set(calls[0]) == set(info.value.parameters)
    assert all(s > 3 * ARCSEC for s in info.value.sigmas)


def test_explicit_segmented_refuses_what_auto_accepts() -> None:
    A, E = low_targets(2000, seed=6)
    obs = observations_at(A, E, seed=6)
    with pytest.raises(SegmentShortfallError, match="cannot estimate every parameter"):
        estimate_attitude_errors(
            obs, estimator="segmented", segments=SegmentOptions(min_samples=20)
        )
    assert (
        estimate_attitude_errors(obs, segments=SegmentOptions(min_samples=20)).estimator == "joint"
    )
    with pytest.raises(InputError, match="estimator: expected one of"):
        estimate_attitude_errors(obs, estimator="best")


def test_exact_model_recovers_noise_free_errors_to_the_microarcsecond() -> None:
    A, E = low_targets(500, seed=7)
    big = (24 * ARCSEC, -24 * ARCSEC, 72 * ARCSEC)  # the paper's bounds: second order matters
    obs = observations_at(A, E, errors=big, noise=0.0, seed=7)
    fit = joint_robust_fit(obs, RobustFitOptions(loss="linear"))
    got = fit.errors.as_array()
    assert np.max(np.abs(got - np.array(big))) < 1e-6 * ARCSEC


def test_sandwich_matches_a_hand_computed_white_estimator() -> None:
    rng = np.random.default_rng(8)
    m, p = 400, 3
    jac = rng.normal(size=(m, p))
    u = rng.normal(size=m) * (1.0 + np.abs(jac[:, 0]))  # heteroscedastic
    cov, n_blocks = sandwich_covariance(jac, u, loss="linear", f_scale=1.0, blocks=None)
    bread = np.linalg.inv(jac.T @ jac)
    meat = (jac * u[:, None]).T @ (jac * u[:, None])
    assert n_blocks == m
    np.testing.assert_allclose(cov, bread @ meat @ bread * (m - 1) / (m - p), rtol=1e-10)
    blocks = np.repeat(np.arange(40), 10)
    cov_b, n_b = sandwich_covariance(jac, u, loss="linear", f_scale=1.0, blocks=blocks)
    g = np.zeros((40, p))
    np.add.at(g, blocks, jac * u[:, None])
    expect = bread @ (g.T @ g) @ bread * (m - 1) / (m - p) * 40 / 39
    assert n_b == 40
    np.testing.assert_allclose(cov_b, expect, rtol=1e-10)


def test_blocked_errors_grow_with_correlated_noise() -> None:
    # The same white noise, once independent and once as 30-sample runs of one value.
    A, E = low_targets(3000, seed=9)
    rng = np.random.default_rng(9)
    base = observations_at(A, E, noise=0.0, seed=9)
    runs = np.repeat(rng.normal(0.0, 2 * ARCSEC, 100), 30)
    shifted = Observations(
        A=base.A,
        E=base.E,
        R=base.R,
        P=base.P,
        H=base.H,
        err_a=wrap_pi(base.err_a + runs),
        err_e=base.err_e + np.roll(runs, 7),
        t=base.t,
    )
    per_sample = joint_robust_fit(shifted, RobustFitOptions(loss="linear"))
    blocked = joint_robust_fit(
        shifted, RobustFitOptions(loss="linear"), blocks=np.arange(3000) // 30
    )
    assert blocked.stddev.heading > 3 * per_sample.stddev.heading
    assert blocked.n_blocks == 100


def test_expected_covariance_is_least_squares_and_flags_the_null_space() -> None:
    A, E = low_targets(1000, seed=10)
    R, P = np.zeros(1000), np.zeros(1000)
    cov = expected_covariance(A, E, R, P, 2 * ARCSEC, 2 * ARCSEC)
    obs = observations_at(A, E, motion=False, seed=10)
    x = np.vstack(
        (
            np.column_stack((obs.partials.dar, obs.partials.dap, np.ones(1000))),
            np.column_stack((obs.partials.der, obs.partials.dep, np.zeros(1000))),
        )
    ) / (2 * ARCSEC)
    np.testing.assert_allclose(cov, np.linalg.inv(x.T @ x), rtol=1e-8)
    one = expected_covariance(np.full(10, 0.7), np.full(10, 0.02), R[:10], P[:10], 1e-5, 1e-5)
    assert np.isinf(np.diag(one)).any()


def test_headings_that_fill_a_segment_put_the_target_in_its_sector() -> None:
    ca, ce = D(288.0), D(1.5)
    found = headings_filling("ErrP_E", ca, ce)
    centres = sorted(round(math.degrees(i.centre), 1) for i in found)
    assert centres == [108.0, 288.0]  # bow or stern on the target
    # Independently: on a level deck the target is at A = CA - H; |dER| = |sin A|·cosE/cosE.
    half = math.degrees(math.asin(0.02))
    assert all(abs(math.degrees(i.width) / 2 - half) < 0.1 for i in found)
    for i in found:
        a = ca - i.centre
        assert "ErrP_E" in segments_filled_at(a, ce)
        assert "ErrP_E" not in segments_filled_at(a + D(3.0), ce)
    assert headings_filling("ErrR_A", ca, ce) == ()  # no leverage on the horizon
    with pytest.raises(InputError, match="segment: expected one of"):
        headings_filling("ErrX", ca, ce)


def test_angle_uncertainty_matches_a_monte_carlo_of_the_exact_transform() -> None:
    rng = np.random.default_rng(11)
    A, E, R, P, H = D(100.0), D(25.0), D(3.0), D(-2.0), D(198.0)
    cov = np.array([[4.0, 1.0, -2.0], [1.0, 9.0, 0.5], [-2.0, 0.5, 16.0]]) * ARCSEC**2
    noise = MeasurementNoise(
        theodolite=2 * ARCSEC, roll=1 * ARCSEC, pitch=1.5 * ARCSEC, heading=3 * ARCSEC
    )
    # The constants alone: dδ/dθ the identity.
    error = AttitudeErrorAt(np.zeros((1, 3)), np.eye(3)[None], cov, ATTITUDE_PARAMETERS)
    sigma = angle_uncertainty(
        np.array([A]), np.array([E]), np.array([R]), np.array([P]), error, RandomError(noise)
    )
    n = 200_000
    cal = rng.multivariate_normal(np.zeros(3), cov, n)
    att = rng.normal(0.0, 1.0, (n, 3)) * np.array([noise.roll, noise.pitch, noise.heading])
    theo = rng.normal(0.0, noise.theodolite, (n, 2))
    ca0, ce0 = deck_to_station(A, E, R, P, H)
    ca, ce = deck_to_station(
        A + theo[:, 0],
        E + theo[:, 1],
        R + cal[:, 0] + att[:, 0],
        P + cal[:, 1] + att[:, 1],
        H + cal[:, 2] + att[:, 2],
    )
    mc_a = float(np.std(wrap_pi(ca - ca0)))
    mc_e = float(np.std(ce - ce0))
    assert math.isclose(float(sigma.azimuth[0]), mc_a, rel_tol=0.01)
    assert math.isclose(float(sigma.elevation[0]), mc_e, rel_tol=0.01)


def test_parameter_covariance_checks_and_round_trips() -> None:
    c = ParameterCovariance.of(ATTITUDE_PARAMETERS, np.diag([1.0, 4.0, 9.0]) * 1e-12)
    assert c.sigma("err_pitch") == pytest.approx(2e-6)
    assert ParameterCovariance.from_json_dict(c.to_json_dict()) == c
    sub = c.restricted(("err_heading", "time_offset"))
    np.testing.assert_allclose(sub, np.array([[9e-12, 0.0], [0.0, 0.0]]))
    with pytest.raises(InputError, match="not symmetric"):
        ParameterCovariance(("a", "b"), (1.0, 0.5, 0.0, 1.0))
    with pytest.raises(InputError, match="expected 2x2 = 4 values"):
        ParameterCovariance(("a", "b"), (1.0, 0.0, 1.0))
    with pytest.raises(InputError, match="variance is negative"):
        ParameterCovariance(("a",), (-1.0,))
    with pytest.raises(EstimationError):
        raise UndeterminedError(["roll"], [math.inf], "because")
