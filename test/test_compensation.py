"""Compensation (Eq. 6 and 16): linearized against exact, recovery of the true
station angles, per-sample status, and input checks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, angle_difference
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED, INVALID, UNCOMPENSATED, compensate
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.validation import FloatArray

D = math.radians
MODEL = AttitudeErrorModel(24 * ARCSEC, -24 * ARCSEC, 72 * ARCSEC, calibration_id="cal-7")

errors = st.tuples(
    st.floats(-24 * ARCSEC, 24 * ARCSEC),
    st.floats(-24 * ARCSEC, 24 * ARCSEC),
    st.floats(-72 * ARCSEC, 72 * ARCSEC),
)


def random_angles(n: int, seed: int, e_max: float = 70.0) -> tuple[FloatArray, ...]:
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(0, 2 * np.pi, n),
        np.radians(rng.uniform(-5.0, e_max, n)),
        np.radians(rng.uniform(-10.0, 10.0, n)),
        np.radians(rng.uniform(-5.0, 5.0, n)),
        rng.uniform(0, 2 * np.pi, n),
    )


@settings(max_examples=50, deadline=None)
@given(errors, st.integers(0, 2**31))
def test_linearized_and_exact_agree_below_a_tenth_arcsec(
    err: tuple[float, float, float], seed: int
) -> None:
    """|errors| within the paper's bounds, E < 70°: the two forms agree to < 0.1″."""
    model = AttitudeErrorModel(*err)
    A, E, R, P, H = random_angles(2000, seed)
    lin = compensate(A, E, R, P, H, calibration=model, method="linearized")
    ex = compensate(A, E, R, P, H, calibration=model, method="exact")
    assert np.max(np.abs(angle_difference(lin.azimuth, ex.azimuth))) < 0.1 * ARCSEC
    assert np.max(np.abs(lin.elevation - ex.elevation)) < 0.1 * ARCSEC


def test_linearized_and_exact_disagree_near_zenith() -> None:
    """The bound above is not vacuous: the linearization breaks down near the zenith."""
    A, E, R, P, H = random_angles(20000, 1, e_max=89.0)
    lin = compensate(A, E, R, P, H, calibration=MODEL, method="linearized")
    ex = compensate(A, E, R, P, H, calibration=MODEL, method="exact")
    assert np.max(np.abs(angle_difference(lin.azimuth, ex.azimuth))) > 0.1 * ARCSEC


def test_compensation_recovers_true_angles() -> None:
    A, E, R, P, H = random_angles(5000, 2)  # R, P, H are the measured attitude
    ca_true, ce_true = deck_to_station(
        A, E, R - MODEL.err_roll, P - MODEL.err_pitch, H - MODEL.err_heading
    )
    ex = compensate(A, E, R, P, H, calibration=MODEL, method="exact")
    assert np.max(np.abs(angle_difference(ex.azimuth, ca_true))) < 1e-9
    assert np.max(np.abs(ex.elevation - ce_true)) < 1e-9
    lin = compensate(A, E, R, P, H, calibration=MODEL)
    assert np.max(np.abs(angle_difference(lin.azimuth, ca_true))) < 0.1 * ARCSEC
    # The raw angles were off by up to ~ 100″.
    assert np.max(np.abs(angle_difference(lin.raw_azimuth, ca_true))) > 50 * ARCSEC


def test_result_fields_and_correction_wraps() -> None:
    # Pick a direction whose raw azimuth is just east of north: REA wraps to just below 2π.
    A, E, R, P, H = D(10.0), D(5.0), 0.0, 0.0, D(350.0) + 30 * ARCSEC
    res = compensate(A, E, R, P, H, calibration=MODEL, method="exact")
    assert float(res.raw_azimuth) < 1e-3
    assert float(res.azimuth) > 2 * math.pi - 1e-3
    assert abs(float(res.correction_azimuth)) < 100 * ARCSEC  # wrapped, not ~2π
    assert math.isclose(
        float(angle_difference(res.raw_azimuth, res.azimuth)), float(res.correction_azimuth)
    )
    assert res.calibration_id == "cal-7"
    assert res.method == "exact"
    assert int(res.status) == COMPENSATED


def test_linearized_correction_is_eq6() -> None:
    res = compensate(D(100.0), D(10.0), D(3.0), D(-3.0), D(198.0), calibration=MODEL)
    er, ep, eh = MODEL.err_roll, MODEL.err_pitch, MODEL.err_heading
    assert abs(float(res.correction_azimuth) - (0.0303843 * er + 0.1307495 * ep + eh)) < 1e-11
    assert abs(float(res.correction_elevation) - (-0.9848088 * er - 0.1657949 * ep)) < 1e-11
    assert abs(float(res.raw_azimuth) - D(297.54341308)) < 1e-7


def test_status_per_sample() -> None:
    A = np.array([0.1, 0.2, np.nan, 0.4, 0.5])
    R = np.array([0.0, np.nan, 0.0, 0.0, 0.0])
    H = np.array([1.0, 1.0, 1.0, np.inf, 1.0])
    res = compensate(A, 0.2, R, 0.0, H, calibration=MODEL)
    assert res.status.dtype == np.uint8
    assert res.status.tolist() == [COMPENSATED, INVALID, INVALID, INVALID, COMPENSATED]
    bad = res.status == INVALID
    for arr in (
        res.azimuth,
        res.elevation,
        res.raw_azimuth,
        res.raw_elevation,
        res.correction_azimuth,
        res.correction_elevation,
    ):
        assert np.isnan(arr[bad]).all()
        assert np.isfinite(arr[~bad]).all()


def test_no_calibration_passes_raw_through() -> None:
    A, E, R, P, H = random_angles(10, 3)
    R[4] = np.nan
    res = compensate(A, E, R, P, H, calibration=None)
    ok = np.arange(10) != 4
    assert res.status.tolist() == [UNCOMPENSATED] * 4 + [INVALID] + [UNCOMPENSATED] * 5
    assert np.array_equal(res.azimuth[ok], res.raw_azimuth[ok])
    assert np.all(res.correction_azimuth[ok] == 0.0)
    assert np.isnan(res.azimuth[4])
    assert res.calibration_id == ""


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"E": np.array([0.1, 1.7])}, r"^E: expected values in"),
        ({"H": np.array([0.1, 359.0])}, r"^H: .*degrees passed as radians"),
        ({"A": np.zeros(3)}, r"mismatched array shapes: A \(3,\)"),
        ({"A": None}, r"^A: missing"),
    ],
)
def test_bad_input_raises(change: dict[str, Any], match: str) -> None:
    args: dict[str, Any] = {"A": np.zeros(2), "E": np.zeros(2), "R": 0.0, "P": 0.0, "H": 0.0}
    args.update(change)
    with pytest.raises(InputError, match=match):
        compensate(**args, calibration=MODEL)


def test_bad_method_and_calibration() -> None:
    with pytest.raises(InputError, match="method: expected one of 'linearized', 'exact'"):
        compensate(0.0, 0.0, 0.0, 0.0, 0.0, calibration=MODEL, method="fast")

    class Broken:
        err_roll = math.nan
        err_pitch = 0.0
        err_heading = 0.0
        calibration_id = "x"
        covariance = None
        time_offset = 0.0
        motion = None

    with pytest.raises(InputError, match=r"calibration\.err_roll"):
        compensate(0.0, 0.0, 0.0, 0.0, 0.0, calibration=Broken())
