"""Segmented dual regression (Eq. 7-9): a hand-computed case, recovery of known errors
within the reported standard errors, honest standard errors, and empty segments."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from method_data import eq6_observations, exact_observations

from theodolite_comp.errors import EmptySegmentError, InputError, SegmentShortfallError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.segmented_regression import (
    SegmentOptions,
    fit_segments,
    fuse_segments,
    heading_error_eq9,
    segmented_regression,
)
from theodolite_comp.method.validation import FloatArray

D = math.radians
TRUE = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC)

# Level deck (R = P = 0), so the partials are the closed forms
# dAR = cos A tan E, dAP = sin A tan E, dER = -sin A, dEP = cos A.
HAND_A = np.radians([90, 270, 90, 0, 180, 0, 45, 270])
HAND_E = np.radians([30, 45, 20, 40, 25, 10, 30, 15])
HAND_ERR_A = np.array([10.0, -20.0, 8.0, 5.0, 3.0, 12.0, 30.0, -6.0]) * ARCSEC
HAND_ERR_E = np.array([-14.0, 16.0, -15.5, -21.0, 19.0, -20.5, 2.0, 13.0]) * ARCSEC


def hand_observations() -> Observations:
    return Observations(
        A=HAND_A, E=HAND_E, R=0.0, P=0.0, H=D(198.0), err_a=HAND_ERR_A, err_e=HAND_ERR_E
    )


def through_origin(x: FloatArray, y: FloatArray) -> tuple[float, float]:
    b = float(np.sum(x * y) / np.sum(x * x))
    se = math.sqrt(np.sum((y - b * x) ** 2) / (x.size - 1) / np.sum(x * x))
    return b, se


def test_hand_computed_case() -> None:
    tan = np.tan(HAND_E)
    dar, dap = np.cos(HAND_A) * tan, np.sin(HAND_A) * tan
    der, dep = -np.sin(HAND_A), np.cos(HAND_A)
    h0 = HAND_ERR_A.mean()
    beam = np.array([0, 1, 2, 7])  # A = 90°/270°: dAR = dEP = 0
    fore_aft = np.array([3, 4, 5])  # A = 0°/180°: dAP = dER = 0
    p_a = through_origin(dap[beam], HAND_ERR_A[beam] - h0)
    r_a = through_origin(dar[fore_aft], HAND_ERR_A[fore_aft] - h0)
    p_e = through_origin(dep[fore_aft], HAND_ERR_E[fore_aft])
    r_e = through_origin(der[beam], HAND_ERR_E[beam])
    wp, wr = 0.3, 0.8
    err_p = wp * p_a[0] + (1 - wp) * p_e[0]
    err_r = wr * r_a[0] + (1 - wr) * r_e[0]
    err_h = np.mean(HAND_ERR_A - dap * err_p - dar * err_r)

    res = segmented_regression(
        hand_observations(), fusion_pitch=wp, fusion_roll=wr, options=SegmentOptions(min_samples=3)
    )
    s = res.segments
    assert s.pitch_a.n_samples == 4
    assert s.roll_a.n_samples == 3
    assert s.pitch_e.n_samples == 3
    assert s.roll_e.n_samples == 4
    for fit, (b, se) in ((s.pitch_a, p_a), (s.roll_a, r_a), (s.pitch_e, p_e), (s.roll_e, r_e)):
        assert math.isclose(fit.value, b, rel_tol=1e-12, abs_tol=1e-18)
        assert math.isclose(fit.stddev, se, rel_tol=1e-9)
    assert math.isclose(s.err_heading_initial, h0, rel_tol=1e-12)
    assert math.isclose(res.errors.pitch, err_p, rel_tol=1e-12)
    assert math.isclose(res.errors.roll, err_r, rel_tol=1e-12)
    assert math.isclose(res.errors.heading, err_h, rel_tol=1e-12)
    assert math.isclose(res.stddev.pitch, math.hypot(wp * p_a[1], (1 - wp) * p_e[1]), rel_tol=1e-12)
    assert res.heading_estimator == "mean"
    assert res.method == "segmented"


def test_hand_case_rms_heading_option() -> None:
    obs = hand_observations()
    res = segmented_regression(obs, options=SegmentOptions(min_samples=3, heading_estimator="rms"))
    assert res.heading_estimator == "rms"
    assert math.isclose(res.segments.err_heading_initial, math.sqrt(np.mean(HAND_ERR_A**2)))
    mean = segmented_regression(obs, options=SegmentOptions(min_samples=3))
    assert res.segments.pitch_a.value != mean.segments.pitch_a.value


def test_heading_eq9_function() -> None:
    obs = hand_observations()
    res = segmented_regression(obs, options=SegmentOptions(min_samples=3))
    assert math.isclose(
        heading_error_eq9(obs, err_pitch=res.errors.pitch, err_roll=res.errors.roll),
        res.errors.heading,
        rel_tol=1e-12,
    )


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("builder", [eq6_observations, exact_observations])
def test_recovers_known_errors_within_three_sigma(
    seed: int, builder: Callable[..., Observations]
) -> None:
    res = segmented_regression(builder(20000, TRUE, seed=seed))
    for est, sig, true in (
        (res.errors.roll, res.stddev.roll, TRUE[0]),
        (res.errors.pitch, res.stddev.pitch, TRUE[1]),
        (res.errors.heading, res.stddev.heading, TRUE[2]),
    ):
        assert abs(est - true) < 3 * sig
        assert sig < 1.0 * ARCSEC  # and the sigma is not inflated into meaninglessness


def test_standard_errors_are_honest() -> None:
    """Over 40 seeds the scatter of the estimates matches the reported errors."""
    est, sig = [], []
    for seed in range(40):
        r = segmented_regression(eq6_observations(4000, TRUE, seed=100 + seed))
        est.append(r.errors.as_tuple())
        sig.append(r.stddev.as_tuple())
    ratio = np.std(est, axis=0, ddof=1) / np.mean(sig, axis=0)
    assert np.all(ratio > 0.6), ratio
    assert np.all(ratio < 1.6), ratio


def test_fusion_weights_change_the_result() -> None:
    seg = fit_segments(eq6_observations(5000, TRUE, seed=9))
    a = fuse_segments(seg, fusion_pitch=1.0, fusion_roll=1.0)
    e = fuse_segments(seg, fusion_pitch=0.0, fusion_roll=0.0)
    assert a.errors.pitch == seg.pitch_a.value
    assert e.errors.roll == seg.roll_e.value
    with pytest.raises(InputError, match="fusion_pitch: expected a value in \\[0, 1\\]"):
        fuse_segments(seg, fusion_pitch=1.5)


def test_empty_segment_names_segment_count_minimum_and_sectors() -> None:
    # Targets only near the bow/stern lines: the A-segment |dAR| <= eps has nothing
    # (except E ~ 0, excluded here), nor does |dEP| <= eps.
    rng = np.random.default_rng(0)
    n = 400
    A = np.where(rng.random(n) < 0.5, 0.0, math.pi) + rng.normal(0, D(2.0), n)
    A = np.mod(A, 2 * math.pi)
    E = np.radians(rng.uniform(10, 60, n))
    obs = Observations(A=A, E=E, R=D(1.0), P=D(-0.5), H=0.0, err_a=np.zeros(n), err_e=np.zeros(n))
    with pytest.raises(SegmentShortfallError) as info:
        fit_segments(obs, SegmentOptions(min_samples=5))
    err = info.value
    assert isinstance(err, EmptySegmentError)
    assert err.segment == "ErrP_A"
    assert err.n_samples == 0
    assert err.min_samples == 5
    names = [s[0] for s in err.shortfalls]
    assert names == ["ErrP_A", "ErrR_E"]
    text = str(err)
    assert "segment ErrP_A: 0 usable sample(s), at least 5 needed" in text
    assert "|dAR| <= 0.02 (fills ErrP_A): E=" in text
    assert "°-" in text  # azimuth intervals
    assert "roll=1.00°" in text


def test_segment_without_leverage_is_refused() -> None:
    # All targets on the horizon: dAP = dAR = 0 everywhere, the A segments have no leverage.
    n = 200
    A = np.linspace(0, 2 * math.pi, n, endpoint=False)
    obs = Observations(A=A, E=0.0, R=0.0, P=0.0, H=0.0, err_a=np.zeros(n), err_e=np.zeros(n))
    with pytest.raises(EmptySegmentError, match="no leverage"):
        fit_segments(obs)


def test_too_few_samples_and_bad_options() -> None:
    obs = hand_observations()
    with pytest.raises(EmptySegmentError, match="at least 5 needed"):
        fit_segments(obs)  # default min_samples = 5 > 4
    with pytest.raises(InputError, match="min_samples"):
        fit_segments(obs, SegmentOptions(min_samples=1))
    with pytest.raises(InputError, match="heading_estimator: expected one of 'mean', 'rms'"):
        fit_segments(obs, SegmentOptions(min_samples=3, heading_estimator="std"))
    with pytest.raises(InputError, match="eps_roll"):
        fit_segments(obs, SegmentOptions(eps_roll=-0.02))
