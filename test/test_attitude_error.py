"""The AttitudeErrorModel domain object: offset, apply, reverse, fits, records."""

from __future__ import annotations

import math

import numpy as np
import pytest
from method_data import eq6_observations

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_error import PARAMETERS, AttitudeErrorModel
from theodolite_comp.method.frames import deck_to_station

D = math.radians
TRUE = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC)
MODEL = AttitudeErrorModel(*TRUE, calibration_id="c1")


def test_offset_is_eq6_with_the_papers_partials() -> None:
    ea, ee = MODEL.offset(D(100.0), D(10.0), D(3.0), D(-3.0), D(198.0))
    er, ep, eh = TRUE
    assert abs(float(ea) - (0.0303843 * er + 0.1307495 * ep + eh)) < 1e-11
    assert abs(float(ee) - (-0.9848088 * er - 0.1657949 * ep)) < 1e-11


def test_reverse_inverts_exact_apply() -> None:
    rng = np.random.default_rng(0)
    A, E = rng.uniform(0, 2 * np.pi, 100), np.radians(rng.uniform(-5, 80, 100))
    R, P, H = D(4.0), D(-2.0), D(10.0)
    res = MODEL.apply(A, E, R, P, H, method="exact")
    a, e = MODEL.reverse(res.azimuth, res.elevation, R, P, H)
    assert np.allclose(np.cos(a), np.cos(A), atol=1e-12)
    assert np.allclose(np.sin(a), np.sin(A), atol=1e-12)
    assert np.allclose(e, E, atol=1e-12)


def test_reverse_points_at_a_true_direction() -> None:
    # Where must the theodolite point to see true (CA, CE) with a biased attitude?
    R, P, H = D(2.0), D(1.0), D(45.0)
    a, e = MODEL.reverse(D(120.0), D(20.0), R, P, H)
    ca, ce = deck_to_station(a, e, R - TRUE[0], P - TRUE[1], H - TRUE[2])
    assert abs(float(ca) - D(120.0)) < 1e-12
    assert abs(float(ce) - D(20.0)) < 1e-12


@pytest.mark.parametrize("fit", ["fit_segmented", "fit_conventional", "fit_joint"])
def test_fits_return_models_with_standard_errors(fit: str) -> None:
    obs = eq6_observations(10000, TRUE, seed=3)
    model = getattr(AttitudeErrorModel, fit)(obs, calibration_id="run-1")
    assert model.calibration_id == "run-1"
    assert model.method in ("segmented", "conventional", "joint_robust")
    for name, true in zip(("roll", "pitch", "heading"), TRUE, strict=True):
        sigma = getattr(model, f"err_{name}_stddev")
        assert sigma is not None
        assert 0 < sigma < 1 * ARCSEC
        assert abs(getattr(model, f"err_{name}") - true) < 3 * sigma


def test_record_round_trip_and_display() -> None:
    rec = MODEL.to_dict()
    assert {"err_roll", "err_pitch", "err_heading", "calibration_id"} <= set(rec)
    rec["decision"] = "accepted"  # CONTRACT fields the model ignores
    assert AttitudeErrorModel.from_dict(rec) == MODEL
    assert str(MODEL) == "ErrR = 15.00″, ErrP = -20.00″, ErrH = 50.00″ [id c1]"
    assert set(PARAMETERS) == {"err_roll", "err_pitch", "err_heading"}


def test_bad_model_values() -> None:
    with pytest.raises(InputError, match="err_heading"):
        AttitudeErrorModel(0.0, 0.0, math.inf)
    with pytest.raises(InputError, match="err_roll_stddev"):
        AttitudeErrorModel(err_roll_stddev=-1.0)
    with pytest.raises(InputError, match="missing field\\(s\\) err_pitch"):
        AttitudeErrorModel.from_dict({"err_roll": 0.0, "err_heading": 0.0})
