"""The motion-term error model (M1) and its selection, on synthetic observations.

The observations are made here from their definition: a true attitude (an
analytic swing with exact derivatives), a measured attitude that is the true
one plus δ = constants + c·(regressor of the measured attitude), targets at
random deck directions, true directions from Eq. 1-3 with the true attitude.
Every figure is held against those chosen numbers, never the code's output.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from theodolite_comp.config import MOTION_REGRESSORS
from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.method.attitude import AttitudeDerivatives
from theodolite_comp.method.compensation import RandomError, compensate
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.estimator_choice import estimate_attitude_errors
from theodolite_comp.method.extrapolation import fit_motion_trend
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.motion_selection import SelectionOptions, select_motion_terms
from theodolite_comp.method.motion_terms import (
    CANDIDATES,
    REGRESSORS,
    MotionModel,
    MotionTerm,
    parse_terms,
)
from theodolite_comp.method.residuals import Observations, time_blocks

D = math.radians


def swing(t: np.ndarray, amplitude_deg: float) -> dict[str, np.ndarray]:
    """Two-frequency roll and pitch, a slow turn; values, rates and accelerations (analytic)."""
    w1, w2 = 2 * np.pi / 8.0, 2 * np.pi / 11.0
    a = D(amplitude_deg)
    roll = a * np.sin(w1 * t) + 0.4 * a * np.sin(w2 * t + 1.0)
    pitch = 0.5 * a * np.cos(1.3 * w1 * t) + 0.2 * a * np.sin(0.7 * w2 * t)
    return {
        "R": roll + D(1.0),
        "P": pitch - D(0.5),
        "H": np.mod(D(70.0) + 0.001 * t, 2 * np.pi),
        "rr": a * w1 * np.cos(w1 * t) + 0.4 * a * w2 * np.cos(w2 * t + 1.0),
        "rp": -0.5 * a * 1.3 * w1 * np.sin(1.3 * w1 * t)
        + 0.2 * a * 0.7 * w2 * np.cos(0.7 * w2 * t),
        "rh": np.full(t.size, 0.001),
        "ar": -a * w1**2 * np.sin(w1 * t) - 0.4 * a * w2**2 * np.sin(w2 * t + 1.0),
        "ap": -0.5 * a * (1.3 * w1) ** 2 * np.cos(1.3 * w1 * t)
        - 0.2 * a * (0.7 * w2) ** 2 * np.sin(0.7 * w2 * t),
        "ah": np.zeros(t.size),
    }


CONSTANTS = (10 * ARCSEC, -6 * ARCSEC, 35 * ARCSEC)


def observations(
    terms: dict[str, float],
    *,
    amplitude_deg: float = 5.0,
    noise_arcsec: float = 2.0,
    seed: int = 0,
    n: int = 6000,
) -> tuple[Observations, dict[str, np.ndarray]]:
    """Observations whose measured attitude errs by CONSTANTS + Σ c·(x - mean x)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.1
    m = swing(t, amplitude_deg)
    # δ from the measured attitude's own regressors (as the model defines them), by hand.
    dr, dp = m["R"] - m["R"].mean(), m["P"] - m["P"].mean()
    values = {
        "roll": dr,
        "pitch": dp,
        "abs_roll": np.abs(dr),
        "abs_pitch": np.abs(dp),
        "roll_pitch": dr * dp,
        "roll_rate": m["rr"],
        "pitch_rate": m["rp"],
        "heading_rate": m["rh"],
        "roll_accel": m["ar"],
        "pitch_accel": m["ap"],
    }
    delta = np.tile(np.array(CONSTANTS), (n, 1))
    for name, c in terms.items():
        axis, _, regressor = name.partition(":")
        x = values[regressor]
        delta[:, ("roll", "pitch", "heading").index(axis)] += c * (x - x.mean())
    A = rng.uniform(0.0, 2 * np.pi, n)
    E = np.radians(rng.uniform(0.5, 40.0, n))
    ca, ce = deck_to_station(A, E, m["R"] - delta[:, 0], m["P"] - delta[:, 1], m["H"] - delta[:, 2])
    noise = noise_arcsec * ARCSEC
    obs = Observations.from_targets(
        np.mod(A + rng.normal(0, noise, n), 2 * np.pi),
        E + rng.normal(0, noise, n),
        m["R"],
        m["P"],
        m["H"],
        ca_true=np.mod(ca, 2 * np.pi),
        ce_true=ce,
        t=t,
        rates=(m["rr"], m["rp"], m["rh"]),
        accelerations=(m["ar"], m["ap"], m["ah"]),
    )
    return obs, {"A": A, "E": E, "ca": ca, "ce": ce, **m}


def test_term_names_and_the_configuration_agree() -> None:
    assert tuple(REGRESSORS) == MOTION_REGRESSORS  # config validates with its own copy
    assert len(CANDIDATES) == len(set(CANDIDATES)) == 18
    assert MotionTerm.parse("roll:roll_rate").unit == "rad per rad/s"
    for bad in ("roll", "yaw:roll", "roll:yaw_rate", ""):
        with pytest.raises(InputError, match="expected '<axis>:<regressor>'"):
            MotionTerm.parse(bad)
    with pytest.raises(InputError, match="each term once"):
        parse_terms(["roll:roll", "roll:roll"])
    with pytest.raises(InputError, match="motion coefficients: expected 1 finite"):
        MotionModel(("roll:roll",), (math.nan,), (0.0,))


@pytest.mark.parametrize(
    "truth",
    [
        {"roll:roll_accel": -8e-4, "pitch:pitch_accel": -6e-4},
        {"heading:roll": 3e-4},
        {"roll:roll_rate": 4e-4, "heading:roll_rate": -3e-4},
        {"pitch:abs_pitch": 6e-4},
    ],
    ids=["acceleration", "heading-roll", "rates", "rectified"],
)
def test_selection_keeps_the_true_terms_and_recovers_them(truth: dict[str, float]) -> None:
    obs, _ = observations(truth, seed=1)
    result = estimate_attitude_errors(
        obs, estimator="auto", blocks=time_blocks(obs), motion=SelectionOptions()
    )
    assert result.motion is not None
    assert set(result.motion_terms) == set(truth), result.motion_selection.describe()  # type: ignore[union-attr]
    for name, c in truth.items():
        k = result.motion_terms.index(name)
        got, sigma = result.motion.coefficients[k], result.motion_sigmas[k]
        assert abs(got - c) <= 4 * sigma + 0.02 * abs(c), (name, got, c, sigma)
    dev = result.errors.as_array() - CONSTANTS
    assert np.all(np.abs(dev) < 1.0 * ARCSEC), dev / ARCSEC
    kept = [v for v in result.motion_selection.verdicts if v.kept]  # type: ignore[union-attr]
    assert all("held-out RMS -" in v.reason for v in kept)


def test_no_term_is_kept_where_the_error_has_no_motion_part() -> None:
    kept: list[str] = []
    for seed in range(12):
        obs, _ = observations({}, seed=100 + seed, n=3000)
        sel = select_motion_terms(obs, time_offset=True, blocks=time_blocks(obs))
        kept.extend(sel.terms)
        assert len(sel.verdicts) == len(CANDIDATES)
        assert all(not v.kept and v.reason for v in sel.verdicts)
    assert kept == []


def test_a_flat_sea_determines_no_term_and_says_why() -> None:
    obs, _ = observations({"roll:roll_accel": -8e-4}, amplitude_deg=0.03, seed=3)
    sel = select_motion_terms(obs, time_offset=True, blocks=time_blocks(obs))
    assert sel.terms == ()
    undetermined = [v for v in sel.verdicts if v.reason.startswith("not determined")]
    assert len(undetermined) >= len(CANDIDATES) - 4, sel.describe()
    assert any("too little motion" in v.reason for v in undetermined)
    result = estimate_attitude_errors(obs, blocks=time_blocks(obs), motion=SelectionOptions())
    assert result.motion is None and "no motion term kept" in " ".join(result.notes)


def test_terms_in_rates_need_the_rates() -> None:
    obs, _ = observations({"heading:roll": 3e-4}, seed=4, n=3000)
    bare = Observations(
        A=obs.A, E=obs.E, R=obs.R, P=obs.P, H=obs.H, err_a=obs.err_a, err_e=obs.err_e, t=obs.t
    )
    sel = select_motion_terms(bare, blocks=time_blocks(bare))
    assert sel.terms == ("heading:roll",)
    rate_verdicts = [
        v for v in sel.verdicts if REGRESSORS[v.term.partition(":")[2]].needs_derivatives
    ]
    assert rate_verdicts and all("no attitude rates" in v.reason for v in rate_verdicts)


def test_compensation_with_the_terms_reaches_the_noise() -> None:
    truth = {"roll:roll_accel": -8e-4, "heading:roll": 3e-4}
    obs, m = observations(truth, seed=5)
    result = estimate_attitude_errors(obs, blocks=time_blocks(obs), motion=SelectionOptions())
    constant = estimate_attitude_errors(obs, blocks=time_blocks(obs))

    class Model:
        calibration_id = "m"
        time_offset = 0.0

        def __init__(self, r: object) -> None:
            self.err_roll, self.err_pitch, self.err_heading = r.errors  # type: ignore[attr-defined]
            self.motion = getattr(r, "motion", None)
            self.covariance = ParameterCovariance.of(r.parameters, r.covariance)  # type: ignore[attr-defined]

    def rms(r: object) -> float:
        out = compensate(
            obs.A,
            obs.E,
            obs.R,
            obs.P,
            obs.H,
            calibration=Model(r),
            derivatives=AttitudeDerivatives(
                (m["rr"], m["rp"], m["rh"]), (m["ar"], m["ap"], m["ah"])
            ),
        )
        return float(np.sqrt(np.mean(wrap_pi(out.azimuth - np.mod(m["ca"], 2 * np.pi)) ** 2)))

    # 2″ of theodolite noise in A (and E through the levelling) is the floor here.
    assert rms(result) < 2.3 * ARCSEC
    assert rms(result) < 0.8 * rms(constant)


def test_stated_uncertainty_includes_the_terms() -> None:
    """σ of a compensated angle vs a Monte Carlo of the calibration's parameters (exact δ)."""
    model = MotionModel(
        ("roll:roll_accel", "heading:roll"), (-8e-4, 3e-4), (0.0, 0.01), (0.01, 0.0)
    )
    names = ("err_roll", "err_pitch", "err_heading", "time_offset", *model.terms)
    rng = np.random.default_rng(6)
    g = rng.normal(size=(6, 6))
    scale = np.array([2 * ARCSEC, 2 * ARCSEC, 3 * ARCSEC, 1e-4, 2e-5, 1e-5])
    cov = (g @ g.T / 6 + np.eye(6)) * np.outer(scale, scale)

    class Cal:
        calibration_id, time_offset = "c", 0.0
        err_roll, err_pitch, err_heading = CONSTANTS
        motion = model
        covariance = ParameterCovariance.of(names, cov)

    A, E, R, P, H = D(100.0), D(25.0), D(4.0), D(-2.0), D(198.0)
    rates, accels = (D(3.0), D(-1.0), D(0.5)), (D(-4.0), D(2.0), 0.0)
    out = compensate(
        A,
        E,
        R,
        P,
        H,
        calibration=Cal(),
        derivatives=AttitudeDerivatives.of(rates, accels),
        random=RandomError(),
    )
    draws = rng.multivariate_normal(np.zeros(6), cov, 200_000)
    # δ by hand: constants, τ through the rates, the two terms at this sample.
    x_accel, x_roll = accels[0] - 0.0, (R - 0.01) - 0.01
    dr = draws[:, 0] - draws[:, 3] * rates[0] + draws[:, 4] * x_accel
    dp = draws[:, 1] - draws[:, 3] * rates[1]
    dh = draws[:, 2] - draws[:, 3] * rates[2] + draws[:, 5] * x_roll
    ca0, ce0 = deck_to_station(A, E, R, P, H)
    ca, ce = deck_to_station(A, E, R - dr, P - dp, H - dh)
    assert math.isclose(float(out.azimuth_stddev), float(np.std(wrap_pi(ca - ca0))), rel_tol=0.01)
    assert math.isclose(float(out.elevation_stddev), float(np.std(ce - ce0)), rel_tol=0.01)
    with pytest.raises(InputError, match="need the attitude rates"):
        compensate(A, E, R, P, H, calibration=Cal())


def test_extrapolated_coefficients_follow_eq14_over_the_results_with_the_same_terms() -> None:
    ks = np.array([1.0, 2.5, 4.0, 6.0, 3.0])
    coef = 1e-4 * (2.0 + 0.5 * ks - 0.05 * ks**2)
    models = [
        MotionModel(("roll:roll_accel",), (c,), (0.001 * k,), (0.0, 0.0))
        for c, k in zip(coef, ks, strict=True)
    ]
    other = MotionModel(("heading:roll",), (1.0,), (0.0,), (0.0, 0.0))
    weights = np.array([0.5, 0.9, 1.0, 0.6, 0.2])
    trend = fit_motion_trend(
        [*models, other, None],
        np.append(ks, [3.5, 3.6]),
        np.append(weights, [0.1, 0.1]),
        [*"abcde", "f", "g"],
    )
    assert trend is not None and trend.terms == ("roll:roll_accel",)
    assert trend.calibration_ids == tuple("abcde")
    expected = np.polyval(np.polyfit(ks, coef, 2, w=np.sqrt(weights)), 5.0)
    at = trend.at(5.0)
    assert math.isclose(at.coefficients[0], float(expected), rel_tol=1e-9)
    assert math.isclose(at.centres[0], 0.005, rel_tol=1e-9)
    # The most similar result has no terms: the constants only.
    assert fit_motion_trend([models[0], None], [1.0, 2.0], [0.1, 0.9], ["a", "b"]) is None
    # Fewer than three sea states: the weighted mean.
    two = fit_motion_trend(models[:2], ks[:2], weights[:2], ["a", "b"])
    assert two is not None
    assert math.isclose(
        two.at(6.0).coefficients[0], float(np.average(coef[:2], weights=weights[:2]))
    )


def test_stated_coefficient_errors_are_honest() -> None:
    """Over many seeds about 68 % of the coefficients fall within one stated σ of the truth."""
    truth = {"roll:roll_accel": -8e-4, "heading:roll": 3e-4}
    within = []
    for seed in range(40):
        obs, _ = observations(truth, seed=200 + seed, n=4000)
        result = estimate_attitude_errors(
            obs,
            blocks=time_blocks(obs),
            motion=SelectionOptions(candidates=tuple(truth)),
        )
        assert set(result.motion_terms) == set(truth)
        for name, c in truth.items():
            k = result.motion_terms.index(name)
            within.append(abs(result.motion.coefficients[k] - c) <= result.motion_sigmas[k])  # type: ignore[union-attr]
    assert 0.55 <= float(np.mean(within)) <= 0.85, np.mean(within)


def test_bad_motion_terms_are_refused_with_what_was_wrong(tmp_path: Path) -> None:
    from theodolite_comp.config import settings_from_parameters
    from theodolite_comp.errors import ConfigError
    from theodolite_comp.nodes.messages import result_in_force
    from theodolite_comp.procedure.calibration_record import (
        CalibrationRecord,
    )
    from theodolite_comp_msgs.msg import CalibrationResult

    base = {
        "lever_arm_gps1": [1.0, 0.0, 0.0],
        "lever_arm_gps2": [-1.0, 0.0, 0.0],
        "target_ids": ["M1"],
        "target_latitudes": [30.0],
        "target_longitudes": [122.0],
        "target_heights": [0.0],
        "database_url": "sqlite:///x.db",
    }
    for key, value, words in (
        ("motion_terms", "roll:yaw_rate", "motion_terms: 'roll:yaw_rate' is not a term"),
        ("motion_terms", 3, "motion_terms must be 'auto', 'none' or a list of terms"),
        ("motion_min_gain", 1.5, "motion_min_gain must be in [0, 1), got 1.5"),
        ("motion_max_terms", -1, "motion_max_terms must be an integer in [0, 30], got -1"),
    ):
        with pytest.raises(ConfigError, match=re.escape(words)):
            settings_from_parameters({**base, key: value}, "cfg.yaml")
    chosen = settings_from_parameters({**base, "motion_terms": "roll:roll_accel, heading:roll"})
    assert chosen.motion_terms == "roll:roll_accel, heading:roll"

    # A result whose terms cannot be evaluated is not put in force (the node keeps its own).
    msg = CalibrationResult(
        calibration_id="x", decision="accepted", err_roll=0.0, err_pitch=0.0, err_heading=0.0
    )
    msg.motion_terms = ["roll:roll_accel"]
    msg.motion_coefficients = [1e-4, 2e-4]
    msg.motion_centres = [0.0]
    msg.motion_reference = [0.0, 0.0]
    assert result_in_force(msg) is None
    msg.motion_coefficients = [1e-4]
    model = result_in_force(msg)
    assert model is not None and model.motion is not None
    assert model.motion.terms == ("roll:roll_accel",)

    # A stored result with a malformed model is refused naming the field.
    record = {"motion": {"terms": ["roll:roll"], "coefficients": ["x"], "centres": [0.0]}}
    with pytest.raises(InputError, match="field 'motion'"):
        CalibrationRecord.from_json_dict({**_minimal_record(), **record})


def _minimal_record() -> dict[str, object]:
    from theodolite_comp.procedure.calibration_record import (
        RECORD_FIELD_KINDS,
        CalibrationRecord,
        Conditions,
    )

    rec = CalibrationRecord(
        calibration_id="r",
        decision="accepted",
        err_roll=0.0,
        err_pitch=0.0,
        err_heading=0.0,
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=math.nan,
        rms_azimuth_before=math.nan,
        rms_elevation_before=math.nan,
        rms_azimuth_after=math.nan,
        rms_elevation_after=math.nan,
        samples=1,
        message="",
        stamp_ns=1,
        conditions=Conditions(),
    )
    assert "motion" in RECORD_FIELD_KINDS
    return rec.to_json_dict()
