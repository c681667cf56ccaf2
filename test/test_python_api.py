"""docs/python_api.md's example runs and says what it claims; the method's front door.

The example's code block is read from the document and run as it stands. Its
results are held against the simulated truth written here (not read from the
example's output): ErrR, ErrP, ErrH of 10″, -6″, 35″ and a heading error of
-3e-4 rad per rad/s of roll rate.
"""

from __future__ import annotations

import contextlib
import io
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from method_data import eq6_observations

import theodolite_comp.method as front
from theodolite_comp.config import load_settings
from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, angle_difference
from theodolite_comp.method.attitude import AttitudeDerivatives
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.procedure.calibration import regress
from theodolite_comp.procedure.observations import ObservationSet

from conftest import REPO

DOC = Path(__file__).resolve().parents[1] / "docs" / "python_api.md"
TRUTH = (10.0 * ARCSEC, -6.0 * ARCSEC, 35.0 * ARCSEC)
TERM, COEFFICIENT = "heading:roll_rate", -3e-4


def example_code() -> str:
    """The document's one Python block."""
    blocks: list[str] = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1, "docs/python_api.md: expected one ```python block"
    return blocks[0]


@pytest.fixture(scope="module")
def example() -> dict[str, Any]:
    namespace: dict[str, Any] = {"__name__": "python_api_example"}
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        exec(compile(example_code(), str(DOC), "exec"), namespace)
    namespace["printed"] = printed.getvalue()
    return namespace


def test_the_fit_recovers_the_simulated_errors_and_term(example: dict[str, Any]) -> None:
    model: AttitudeErrorModel = example["model"]
    assert model.calibration_id == "python-example"
    for name, true in zip(("roll", "pitch", "heading"), TRUTH, strict=True):
        sigma = getattr(model, f"err_{name}_stddev")
        assert sigma is not None and 0.0 < sigma < 0.5 * ARCSEC
        assert abs(getattr(model, f"err_{name}") - true) < 4 * sigma + 0.02 * ARCSEC, name
    assert model.motion is not None and model.motion.terms == (TERM,)
    assert model.covariance is not None
    sigma = model.covariance.sigma(TERM)
    assert abs(model.motion.coefficients[0] - COEFFICIENT) < 4 * sigma + 0.02 * abs(COEFFICIENT)
    # The noise the example puts on A and E (2″) is what the fit leaves.
    assert 1.5 * ARCSEC < model.rms_azimuth_after < 2.5 * ARCSEC
    assert 1.5 * ARCSEC < model.rms_elevation_after < 2.5 * ARCSEC


def test_applying_the_model_with_rates_removes_the_error(example: dict[str, Any]) -> None:
    result, (ca, ce) = example["result"], example["truth2"]

    def rms(azimuth: np.ndarray, elevation: np.ndarray) -> tuple[float, float]:
        da, de = angle_difference(azimuth, ca), elevation - ce
        return math.sqrt(np.mean(da * da)), math.sqrt(np.mean(de * de))

    before, after = (
        rms(result.raw_azimuth, result.raw_elevation),
        rms(result.azimuth, result.elevation),
    )
    # Uncorrected, the heading error alone puts ~35″ into every azimuth.
    assert before[0] > 30 * ARCSEC and before[1] > 3 * ARCSEC
    assert after[0] < 0.2 * ARCSEC and after[1] < 0.2 * ARCSEC
    # The σ stated covers what is left, without claiming much more.
    assert np.all(np.isfinite(result.azimuth_stddev))
    assert after[0] < 3 * float(np.max(result.azimuth_stddev)) < 1 * ARCSEC


def test_the_example_prints_the_model(example: dict[str, Any]) -> None:
    out = example["printed"]
    assert "ErrR = " in out and TERM in out and "RMS error after" in out


def test_fit_gives_the_production_calibrations_numbers(example: dict[str, Any]) -> None:
    """The example's fit is what `regress` makes of the same observations with the shipped
    parameter file (the record's errors, covariance, terms, offset, residual RMS)."""
    obs, model = example["obs"], example["model"]
    n = obs.n_samples
    batch = ObservationSet(obs, np.arange(n), np.arange(n, dtype=np.int64), np.full(n, "T1"))
    outcome = regress(batch, load_settings(REPO / "config" / "theodolite_comp.yaml"))
    record = outcome.estimate()
    assert (model.err_roll, model.err_pitch, model.err_heading) == (
        record.errors.roll,
        record.errors.pitch,
        record.errors.heading,
    )
    assert model.covariance == record.covariance
    assert (
        model.err_roll_stddev,
        model.err_pitch_stddev,
        model.err_heading_stddev,
    ) == pytest.approx(
        (record.err_roll_stddev, record.err_pitch_stddev, record.err_heading_stddev), rel=1e-12
    )
    assert model.motion == record.motion and model.time_offset == record.time_offset
    assert model.method == record.estimator
    assert (model.rms_azimuth_after, model.rms_elevation_after) == (
        record.rms_azimuth_after,
        record.rms_elevation_after,
    )


def test_a_model_with_rate_terms_needs_the_rates(example: dict[str, Any]) -> None:
    model: AttitudeErrorModel = example["model"]
    attitude, rates = example["attitude2"], example["rates2"]
    A2, E2 = example["A2"], example["E2"]
    with pytest.raises(InputError, match="need the attitude rates"):
        model.apply(A2, E2, *attitude)
    # offset is Eq. 6 of δ at each sample: the linearized compensation's correction.
    derivatives = AttitudeDerivatives.of(rates)
    ea, ee = model.offset(A2, E2, *attitude, derivatives=derivatives)
    result = model.apply(A2, E2, *attitude, derivatives=derivatives)
    assert np.array_equal(ea, result.correction_azimuth)
    assert np.array_equal(ee, result.correction_elevation)


def test_fit_chooses_the_estimator() -> None:
    obs = eq6_observations(4000, TRUTH, seed=5)
    paper = AttitudeErrorModel.fit(obs, "segmented", calibration_id="s")
    joint = AttitudeErrorModel.fit(obs, "joint")
    assert paper.method == "segmented" and joint.method == "joint"
    for model in (paper, joint):
        assert model.covariance is not None
        assert model.covariance.parameters == ATTITUDE_PARAMETERS
        errors = np.array([model.err_roll, model.err_pitch, model.err_heading])
        sigmas = np.array([model.err_roll_stddev, model.err_pitch_stddev, model.err_heading_stddev])
        assert np.all(np.abs(errors - TRUTH) < 4 * sigmas)
    with pytest.raises(InputError, match="estimator"):
        AttitudeErrorModel.fit(obs, "best")


def test_one_covariance_the_sigmas_read_from_it() -> None:
    cov = ParameterCovariance.of(ATTITUDE_PARAMETERS, np.diag([4.0, 9.0, 16.0]) * ARCSEC**2)
    model = AttitudeErrorModel(*TRUTH, covariance=cov)
    assert (
        model.err_roll_stddev,
        model.err_pitch_stddev,
        model.err_heading_stddev,
    ) == pytest.approx((2 * ARCSEC, 3 * ARCSEC, 4 * ARCSEC))
    # Three sigmas alone make the diagonal covariance; given beside one, they must be its own.
    by_sigmas = AttitudeErrorModel(
        *TRUTH,
        err_roll_stddev=2 * ARCSEC,
        err_pitch_stddev=3 * ARCSEC,
        err_heading_stddev=4 * ARCSEC,
    )
    assert by_sigmas.covariance is not None
    assert np.allclose(by_sigmas.covariance.array, cov.array, rtol=1e-12, atol=0.0)
    assert AttitudeErrorModel(*TRUTH, err_pitch_stddev=3 * ARCSEC, covariance=cov) == model
    with pytest.raises(InputError, match=r"err_roll_stddev: .* not the covariance's"):
        AttitudeErrorModel(*TRUTH, err_roll_stddev=1 * ARCSEC, covariance=cov)
    with pytest.raises(InputError, match="err_pitch_stddev, err_heading_stddev: missing"):
        AttitudeErrorModel(*TRUTH, err_roll_stddev=1 * ARCSEC)
    assert AttitudeErrorModel(*TRUTH).err_roll_stddev is None
    # A record keeps its sigma fields (read from the covariance) and reads back the same.
    record = model.to_dict()
    assert record["err_heading_stddev"] == pytest.approx(4 * ARCSEC)
    assert AttitudeErrorModel.from_dict(record) == model


def test_the_front_door_is_light_and_complete() -> None:
    for name in front.__all__:
        assert getattr(front, name) is not None, name
    assert set(front.__all__) <= set(dir(front))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        front.nothing  # noqa: B018
    # Importing the package, or one submodule, loads no estimator and no scipy.
    probe = (
        "import sys, theodolite_comp.method, theodolite_comp.method.angles; "
        "print(sorted(m for m in sys.modules if m.startswith('scipy') "
        "or m.endswith('estimator_choice') or m.endswith('attitude_error')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"
