"""Partials of Eq. 4-5 (analytic) against the paper's numbers and finite differences,
and the error model of Eq. 6."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.partials import angle_errors, attitude_partials

D = math.radians
A0, E0, R0, P0, H0 = D(100.0), D(10.0), D(3.0), D(-3.0), D(198.0)


def fd_partials(
    A: float, E: float, R: float, P: float, H: float, h: float = 1e-6
) -> tuple[float, float, float, float]:
    """Central differences of Eq. 1-3 in R and P (azimuth differences wrapped)."""
    out = []
    for k in (2, 3):
        x_p = [A, E, R, P, H]
        x_m = [A, E, R, P, H]
        x_p[k] += h
        x_m[k] -= h
        ca_p, ce_p = deck_to_station(*x_p)
        ca_m, ce_m = deck_to_station(*x_m)
        dca = (float(ca_p) - float(ca_m) + math.pi) % (2 * math.pi) - math.pi
        out.append((dca / (2 * h), (float(ce_p) - float(ce_m)) / (2 * h)))
    (dar, der), (dap, dep) = out
    return dar, dap, der, dep


def test_method_test_vector_partials() -> None:
    p = attitude_partials(A0, E0, R0, P0)
    # Printed to 7 decimals: agreement to half a unit of the last digit.
    assert abs(float(p.dar) - 0.0303843) < 5e-8
    assert abs(float(p.dap) - 0.1307495) < 5e-8
    assert abs(float(p.der) - -0.9848088) < 5e-8
    assert abs(float(p.dep) - -0.1657949) < 5e-8


def test_test_vector_finite_differences() -> None:
    p = attitude_partials(A0, E0, R0, P0)
    fd = fd_partials(A0, E0, R0, P0, H0)
    assert np.allclose([p.dar, p.dap, p.der, p.dep], fd, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(
    st.floats(0.0, 2 * math.pi),
    st.floats(-D(80.0), D(80.0)),
    st.floats(-D(20.0), D(20.0)),
    st.floats(-D(20.0), D(20.0)),
    st.floats(0.0, 2 * math.pi),
)
def test_analytic_equals_finite_differences(
    A: float, E: float, R: float, P: float, H: float
) -> None:
    _, ce = deck_to_station(A, E, R, P, H)
    if abs(float(ce)) > D(80.0):  # azimuth partials blow up near the station zenith
        return
    p = attitude_partials(A, E, R, P)
    fd = fd_partials(A, E, R, P, H)
    scale = 1.0 / math.cos(float(ce)) ** 2
    assert np.allclose([p.dar, p.dap, p.der, p.dep], fd, atol=2e-8 * scale)


def test_level_deck_closed_forms() -> None:
    """At R = P = 0: dAR = cos A tan E, dAP = sin A tan E, dER = -sin A, dEP = cos A."""
    A = np.linspace(0, 2 * np.pi, 13)
    E = D(25.0)
    p = attitude_partials(A, E, 0.0, 0.0)
    assert np.allclose(p.dar, np.cos(A) * math.tan(E), atol=1e-15)
    assert np.allclose(p.dap, np.sin(A) * math.tan(E), atol=1e-15)
    assert np.allclose(p.der, -np.sin(A), atol=1e-15)
    assert np.allclose(p.dep, np.cos(A), atol=1e-15)


def test_zenith_stays_finite() -> None:
    p = attitude_partials(0.0, D(90.0), 0.0, 0.0)
    assert all(np.isfinite(v) for v in (p.dar, p.dap, p.der, p.dep))


def test_eq6_at_test_vector() -> None:
    er, ep, eh = 24 * ARCSEC, -24 * ARCSEC, 72 * ARCSEC
    ea, ee = angle_errors(A0, E0, R0, P0, AttitudeErrors(er, ep, eh))
    tol = 3e-6 * ARCSEC  # 5e-8 of printed-digit error times 48″
    assert abs(float(ea) - (0.0303843 * er + 0.1307495 * ep + eh)) < tol
    assert abs(float(ee) - (-0.9848088 * er - 0.1657949 * ep)) < tol


def test_eq6_is_first_order_of_the_exact_transform() -> None:
    er, ep, eh = 24 * ARCSEC, -24 * ARCSEC, 72 * ARCSEC
    ca, ce = deck_to_station(A0, E0, R0, P0, H0)
    ca_t, ce_t = deck_to_station(A0, E0, R0 - er, P0 - ep, H0 - eh)
    ea, ee = angle_errors(A0, E0, R0, P0, AttitudeErrors(er, ep, eh))
    assert abs(float(ca - ca_t) - float(ea)) < 0.01 * ARCSEC
    assert abs(float(ce - ce_t) - float(ee)) < 0.01 * ARCSEC


def test_bad_error_value() -> None:
    with pytest.raises(InputError, match=r"errors\.pitch"):
        angle_errors(A0, E0, R0, P0, AttitudeErrors(0.0, math.nan, 0.0))
