"""The motion-correlated part of the simulated attitude error (error_model.MotionError).

Every form is checked against its regressor computed here, independently of
the simulator, from the scenario's truth arrays: the swing as true roll minus
the configured list, rates and accelerations by finite differences of the
true roll and pitch at the attitude rate, the delayed swing by a spline of
the true roll at t - d.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from theodolite_comp.cli import EXIT_BAD_INPUT, build_parser, main
from theodolite_comp.commands.simulate import build_config
from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.simulation.bag_output import (
    read_truth,
    simulation_provenance,
    truth_document,
)
from theodolite_comp.simulation.error_model import (
    MOTION_ERROR_FORMS,
    MOTION_ERROR_GAIN_UNITS,
    ErrorModel,
    MotionError,
    Swing,
)
from theodolite_comp.simulation.recorded_motion import read_seapath_log
from theodolite_comp.simulation.scenario import Scenario, simulate

MEAN_ROLL_DEG, MEAN_PITCH_DEG = 1.5, -0.8

#: Gains per form, SI units, sized so that the error is a few arcseconds at sea state 4.
GAINS: dict[str, tuple[float, float, float]] = {
    "swing": (2e-4, 3e-4, -1e-4),
    "rate": (2e-4, -3e-4, 5e-4),
    "acceleration": (5e-4, 4e-4, -6e-4),
    "rectified": (3e-4, -2e-4, 4e-4),
    "squared": (1e-2, 2e-2, -1.5e-2),
    "product": (2e-2, -1e-2, 3e-2),
    "delayed": (2e-4, -3e-4, 1e-4),
    "flexure": (2e-4, -3e-4, 4e-4),
}
DELAY_S = 0.25  # between two 50 Hz attitude samples: the spline is really tested


def _scenario(motion: MotionError, **overrides: object) -> Scenario:
    base: dict[str, object] = {
        "sea_state": 4,
        "duration_s": 120.0,
        "noise": False,
        "errors": replace(ErrorModel.zero(), motion=motion),
        "mean_roll_deg": MEAN_ROLL_DEG,
        "mean_pitch_deg": MEAN_PITCH_DEG,
    }
    base.update(overrides)
    return simulate(**base)  # type: ignore[arg-type]


def _regressors(
    form: str, s: Scenario, t: np.ndarray, mean_roll: float, mean_pitch: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x (roll, pitch, heading axis) at epochs ``t`` from the attitude truth, and a scale.

    Returns (x, scale, where): ``scale`` the size of the regressor (for the
    tolerance of finite differences), ``where`` the epochs it is defined at.
    """
    a = s.attitude
    ta = (a.stamp_ns - a.stamp_ns[0]) * 1e-9
    roll, pitch = np.asarray(a.true_roll), np.asarray(a.true_pitch)
    if form == "rate":
        r_series = np.gradient(roll, ta, edge_order=2)
        p_series = np.gradient(pitch, ta, edge_order=2)
    elif form == "flexure":
        # ΔX advanced by φ at the swing period T: cos φ·ΔX + sin φ·Ẋ·T/2π.
        m = s.config.errors.motion
        assert m.phase_deg is not None and m.period_s is not None
        phi, lead = math.radians(m.phase_deg), m.period_s / (2.0 * math.pi)
        r_series = math.cos(phi) * (roll - mean_roll) + math.sin(phi) * lead * np.gradient(
            roll, ta, edge_order=2
        )
        p_series = math.cos(phi) * (pitch - mean_pitch) + math.sin(phi) * lead * np.gradient(
            pitch, ta, edge_order=2
        )
    elif form == "acceleration":
        r_series = np.gradient(np.gradient(roll, ta, edge_order=2), ta, edge_order=2)
        p_series = np.gradient(np.gradient(pitch, ta, edge_order=2), ta, edge_order=2)
    else:
        r_series, p_series = roll - mean_roll, pitch - mean_pitch
    if form == "delayed":
        dr = CubicSpline(ta, r_series)(t - DELAY_S)
        dp = CubicSpline(ta, p_series)(t - DELAY_S)
        where = t >= DELAY_S
    else:
        dr, dp = np.interp(t, ta, r_series), np.interp(t, ta, p_series)
        # Not within three samples of the ends, where the differences are one-sided.
        where = (t >= ta[3]) & (t <= ta[-4])
    if form == "rectified":
        dr, dp = np.abs(dr), np.abs(dp)
    elif form == "squared":
        dr, dp = dr**2, dp**2
    elif form == "product":
        dr = dp = dr * dp
    x = np.stack([dr, dp, dr], axis=-1)
    return x, np.abs(x).max(axis=0), where


#: Tolerance on the regressor, relative to its size: rounding for the forms read
#: directly off the truth, the finite differences' truncation for the derivatives,
#: the spline for the delayed swing.
REL_TOL: dict[str, float] = {
    "swing": 1e-12,
    "rectified": 1e-12,
    "squared": 1e-12,
    "product": 1e-12,
    "rate": 1e-4,
    "acceleration": 1e-3,
    "delayed": 1e-5,
    "flexure": 1e-4,
}


def _check_errors(
    s: Scenario, form: str, gain: tuple[float, float, float], mean_roll: float, mean_pitch: float
) -> None:
    a, th = s.attitude, s.theodolite
    t0 = a.stamp_ns[0]
    for stamps, err in (
        (a.stamp_ns, np.stack([a.err_roll, a.err_pitch, a.err_heading], axis=-1)),
        (th.true_time_ns, np.stack([th.err_roll, th.err_pitch, th.err_heading], axis=-1)),
    ):
        t = (stamps - t0) * 1e-9
        x, scale, where = _regressors(form, s, t, mean_roll, mean_pitch)
        expected = x * np.array(gain)
        tol = REL_TOL[form] * scale * np.abs(np.array(gain))
        assert np.all(np.abs(err[where] - expected[where]) <= tol + 1e-18), form
        # The error is there, and of the size meant (a few arcseconds at most).
        assert np.abs(err).max() > 0.05 * ARCSEC, form
        assert np.abs(err).max() < 60.0 * ARCSEC, form


@pytest.mark.parametrize("form", [f for f in MOTION_ERROR_FORMS if f != "none"])
def test_each_form_adds_gain_times_its_regressor(form: str) -> None:
    gain = GAINS[form]
    motion = MotionError(form, gain, DELAY_S) if form == "delayed" else MotionError(form, gain)
    s = _scenario(motion)
    if form == "flexure":  # the phase drawn, the period the roll's: recorded in the config
        resolved = s.config.errors.motion
        assert resolved.phase_deg is not None and 0.0 <= resolved.phase_deg < 360.0
        assert resolved.period_s == pytest.approx(10.0, rel=0.05)  # the natural roll period
        assert replace(resolved, phase_deg=None, period_s=None) == motion
    else:
        assert s.config.errors.motion == motion
    _check_errors(s, form, gain, math.radians(MEAN_ROLL_DEG), math.radians(MEAN_PITCH_DEG))


def test_flexure_phase_is_drawn_per_run_and_kept_when_given() -> None:
    motion = MotionError("flexure", GAINS["flexure"])
    phases = {_scenario(motion, seed=seed).config.errors.motion.phase_deg for seed in range(6)}
    assert len(phases) == 6  # a calibration and a mission (two seeds) see different relations
    fixed = replace(motion, phase_deg=123.0)
    assert _scenario(fixed, seed=3).config.errors.motion.phase_deg == 123.0
    # The same seed draws the same phase; other forms draw nothing (their noise is unchanged).
    assert (
        _scenario(motion, seed=2).config.errors.motion.phase_deg
        == _scenario(motion, seed=2).config.errors.motion.phase_deg
    )
    with pytest.raises(InputError, match="phase_deg: only for form 'flexure'"):
        MotionError("swing", (1.0, 1.0, 1.0), phase_deg=10.0)
    with pytest.raises(InputError, match="period_s"):
        MotionError("flexure", (1.0, 1.0, 1.0), period_s=0.0)


def test_delayed_evaluates_the_sinusoids_before_the_start() -> None:
    """Simulated motion holds before t = 0: the first d seconds are not clamped."""
    s = _scenario(MotionError("delayed", (1.0, 1.0, 1.0), 2.0), duration_s=30.0)
    a = s.attitude
    first = np.asarray(a.err_roll[: int(2.0 * 50)])  # t < d: ΔR(t - d), t - d < 0
    assert np.ptp(first) > 1e-4  # varies: the motion itself, not one clamped value


def test_recorded_motion_with_rate_and_delayed_forms() -> None:
    log = read_seapath_log()
    mean_roll, mean_pitch = float(np.mean(log.roll)), float(np.mean(log.pitch))
    gain = (3e-3, -2e-3, 4e-3)  # the recorded sea is calm: larger gains for arcseconds
    s = _scenario(MotionError("rate", gain), motion_source="recorded", recording_start_s=50.0)
    _check_errors(s, "rate", gain, mean_roll, mean_pitch)
    # Delayed at the recording's very start: t - d before it is clamped to its first sample.
    d = 3.0
    s = _scenario(
        MotionError("delayed", (1.0, 1.0, 1.0), d), motion_source="recorded", duration_s=30.0
    )
    a = s.attitude
    t = (a.stamp_ns - a.stamp_ns[0]) * 1e-9
    early = t < d
    np.testing.assert_allclose(a.err_roll[early], a.true_roll[0] - mean_roll, rtol=0, atol=1e-15)
    np.testing.assert_allclose(a.err_pitch[early], a.true_pitch[0] - mean_pitch, rtol=0, atol=1e-15)
    late = np.flatnonzero(t >= d + 1.0)
    back = late - round(d * s.config.rates.attitude)  # d is a whole number of samples
    np.testing.assert_allclose(a.err_roll[late], a.true_roll[back] - mean_roll, rtol=0, atol=1e-12)


def test_form_none_adds_exactly_nothing() -> None:
    n = 7
    rng = np.random.default_rng(0)
    arrays = {k: rng.standard_normal(n) for k in ("roll_deviation", "pitch_deviation")}
    zero = MotionError().error(**arrays)
    assert zero.shape == (n, 3) and np.all(zero == 0.0)
    # The default scenario with no motion error, and with one of gain 0: the same numbers.
    default = simulate(duration_s=60.0, noise=False)
    assert default.config.errors.motion == MotionError()
    nil = simulate(
        duration_s=60.0,
        noise=False,
        errors=replace(ErrorModel(), motion=MotionError("swing", (0.0, 0.0, 0.0))),
    )
    for name in ("err_roll", "err_pitch", "err_heading"):
        np.testing.assert_array_equal(getattr(default.attitude, name), getattr(nil.attitude, name))
        np.testing.assert_array_equal(
            getattr(default.theodolite, name), getattr(nil.theodolite, name)
        )
    # And the default error is still bias + settling + periodic, from the truth alone.
    model, a = ErrorModel(), default.attitude
    t = (a.stamp_ns - a.stamp_ns[0]) * 1e-9
    dev_r, dev_p = np.asarray(a.true_roll), np.asarray(a.true_pitch)  # list and trim are 0
    acc_r = np.gradient(np.gradient(dev_r, t, edge_order=2), t, edge_order=2)
    acc_p = np.gradient(np.gradient(dev_p, t, edge_order=2), t, edge_order=2)
    expected = (
        model.constant_bias(default.truth.ks)
        + model.settling_bias(t, default.config.power_on_s)
        + model.periodic(dev_r, dev_p, acc_r, acc_p)
    )
    err = np.stack([a.err_roll, a.err_pitch, a.err_heading], axis=-1)
    assert np.abs(err - expected)[5:-5].max() < 1e-3 * ARCSEC  # the differences, not the model


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"form": "sine", "gain": (1.0, 1.0, 1.0)}, "MotionError.form"),
        ({"form": "swing", "gain": (1.0, math.nan, 0.0)}, "MotionError.gain"),
        ({"form": "swing", "gain": (1.0, math.inf, 0.0)}, "MotionError.gain"),
        ({"form": "swing", "gain": (1.0, 2.0)}, "MotionError.gain"),
        ({"form": "swing", "gain": (True, 0.0, 0.0)}, "MotionError.gain"),
        ({"form": "swing", "gain": "1,2,3"}, "MotionError.gain"),
        ({"form": "none", "gain": (1e-4, 0.0, 0.0)}, "MotionError.gain"),
        ({"form": "delayed", "gain": (1.0, 1.0, 1.0), "delay_s": 0.0}, "MotionError.delay_s"),
        ({"form": "delayed", "gain": (1.0, 1.0, 1.0), "delay_s": -0.1}, "MotionError.delay_s"),
        ({"form": "swing", "gain": (1.0, 1.0, 1.0), "delay_s": math.nan}, "MotionError.delay_s"),
        ({"form": "swing", "gain": (1.0, 1.0, 1.0), "delay_s": 0.5}, "MotionError.delay_s"),
    ],
)
def test_invalid_motion_errors_name_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        MotionError(**kwargs)  # type: ignore[arg-type]


def test_error_model_checks_its_motion_and_needs_the_arrays_of_a_form() -> None:
    with pytest.raises(InputError, match=r"ErrorModel\.motion"):
        ErrorModel(motion="swing")  # type: ignore[arg-type]
    x = np.zeros(3)
    with pytest.raises(ValueError, match="roll_rate"):
        MotionError("rate", (1.0, 1.0, 1.0)).error(roll_deviation=x, pitch_deviation=x)
    with pytest.raises(ValueError, match="delayed_roll_deviation"):
        ErrorModel(motion=MotionError("delayed", (1.0, 1.0, 1.0))).deterministic(
            x,
            ks=1.0,
            power_on_s=0.0,
            swing=Swing(
                roll_deviation=x, pitch_deviation=x, roll_acceleration=x, pitch_acceleration=x
            ),
        )
    assert ErrorModel.zero().motion.form == "none"
    assert ErrorModel.random(np.random.default_rng(4)).motion.form == "none"


def test_parse_round_trip_and_bad_text() -> None:
    assert MotionError.parse("swing:2e-4,2e-4,1e-4") == MotionError("swing", (2e-4, 2e-4, 1e-4))
    assert MotionError.parse("none") == MotionError() == MotionError.parse("none:0,0,0")
    assert MotionError.parse("delayed:1e-4,0,-1e-4:0.5") == MotionError(
        "delayed", (1e-4, 0.0, -1e-4), 0.5
    )
    assert MotionError.parse("delayed:1,1,1").delay_s == 0.1
    for form in MOTION_ERROR_FORMS:
        assert form in MOTION_ERROR_GAIN_UNITS
        gain = (0.0, 0.0, 0.0) if form == "none" else (1.25e-4, -3e-7, 0.1)
        e = MotionError(form, gain, 0.37) if form == "delayed" else MotionError(form, gain)
        assert MotionError.parse(e.text()) == e
        if form == "flexure":
            e = MotionError(form, gain, phase_deg=42.5)
            assert MotionError.parse(e.text()) == e
        assert MotionError.from_dict(json.loads(json.dumps(e.to_dict()))) == e
    for bad in (
        "swing",
        "swing:1,2",
        "swing:1,2,x",
        "swing:1,2,3:0.5",
        "wobble:1,2,3",
        "delayed:1,2,3:0",
        "delayed:1,2,3:soon",
        "swing:1,nan,3",
        "",
    ):
        with pytest.raises(InputError, match="--motion-error"):
            MotionError.parse(bad, name="--motion-error")


def test_cli_sets_the_motion_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    def config(*argv: str) -> ErrorModel:
        args = build_parser(["simulate"]).parse_args(["simulate", "out", *argv])
        return build_config(args).errors

    errors = config("--motion-error", "swing:2e-4,2e-4,1e-4")
    assert errors == replace(ErrorModel(), motion=MotionError("swing", (2e-4, 2e-4, 1e-4)))
    errors = config("--errors", "none", "--motion-error", "delayed:1e-4,1e-4,0:0.3")
    assert errors == replace(ErrorModel.zero(), motion=MotionError("delayed", (1e-4, 1e-4, 0), 0.3))
    assert config("--bias", "1,2,3").motion == MotionError()
    # Bad text: exit 2, one line naming the option; nothing written.
    bag = tmp_path / "bad"
    assert main(["simulate", str(bag), "--motion-error", "rate:1,2", "--quiet"]) == EXIT_BAD_INPUT
    assert "--motion-error" in capsys.readouterr().err and not bag.exists()
    # A bag: the truth file and the bag's provenance carry it and read back.
    bag = tmp_path / "run"
    argv = ["--kind", "swing_table", "--duration", "10", "--storage", "sqlite3", "--quiet"]
    assert main(["simulate", str(bag), *argv, "--motion-error", "rate:1e-3,2e-3,3e-3"]) == 0
    assert "injected motion-correlated error: rate:0.001,0.002,0.003" in capsys.readouterr().out
    doc, _ = read_truth(bag)
    assert ErrorModel.from_dict(doc["config"]["errors"]).motion == MotionError(
        "rate", (1e-3, 2e-3, 3e-3)
    )


def test_error_model_records_round_trip() -> None:
    motion = MotionError("product", (1e-2, -2e-2, 3e-2))
    s = _scenario(motion, duration_s=20.0)
    doc = json.loads(json.dumps(truth_document(s)))
    assert ErrorModel.from_dict(doc["config"]["errors"]) == s.config.errors
    options = json.loads(json.dumps(simulation_provenance(s).options))
    assert ErrorModel.from_dict(options["errors"]) == s.config.errors
    model = ErrorModel.random(np.random.default_rng(2))
    assert ErrorModel.from_dict(json.loads(json.dumps(model.to_dict()))) == model
    # A record written before the motion part existed reads as none.
    old = model.to_dict()
    del old["motion"]
    assert ErrorModel.from_dict(old).motion == MotionError()
    with pytest.raises(InputError, match="missing keys"):
        ErrorModel.from_dict({"bias": [0.0, 0.0, 0.0]})
    with pytest.raises(InputError, match="unknown keys"):
        MotionError.from_dict({"form": "swing", "gains": [1, 2, 3]})
