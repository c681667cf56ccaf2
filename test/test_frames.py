"""Deck to station transform (Eq. 1-3): METHOD.md's test vector, the whole-product
inverse, the inverse transform, and an independent construction of Eq. 3."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.errors import InputError
from theodolite_comp.method.frames import (
    attitude_matrix,
    attitude_matrix_derivatives,
    deck_to_station,
    deck_vector_to_station,
    direction_vector,
    station_to_deck,
)
from theodolite_comp.method.validation import FloatArray

D = math.radians
A0, E0, R0, P0, H0 = D(100.0), D(10.0), D(3.0), D(-3.0), D(198.0)


def rx(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def rz(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


def ry(a: float) -> FloatArray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def eq3_whole_inverse(R: float, P: float, H: float) -> FloatArray:
    """Eq. 3 as printed, the inverse applied to the whole product (METHOD.md §2)."""
    return np.asarray(np.linalg.inv(rx(R) @ rz(P) @ ry(H)), dtype=np.float64)


def eq3_literal(R: float, P: float, H: float) -> FloatArray:
    """The literal reading: inverse on the last factor only (rejected by METHOD.md)."""
    return rx(R) @ rz(P) @ np.linalg.inv(ry(H))


def angles_of(m: FloatArray, A: float, E: float) -> tuple[float, float]:
    d = np.array([math.cos(E) * math.cos(A), math.sin(E), math.cos(E) * math.sin(A)])
    s = m @ d
    return math.atan2(s[2], s[0]) % (2 * math.pi), math.asin(s[1])


def test_method_test_vector() -> None:
    ca, ce = deck_to_station(A0, E0, R0, P0, H0)
    assert abs(float(ca) - D(297.54341308)) < 1e-7
    assert abs(float(ce) - D(7.55247998)) < 1e-7
    # Printed to 8 decimals of a degree: agreement to half the last digit.
    assert abs(math.degrees(float(ca)) - 297.54341308) < 5e-9
    assert abs(math.degrees(float(ce)) - 7.55247998) < 5e-9


def test_heading_derivatives_are_one_and_zero() -> None:
    """Eq. 4-5: dCA/dH = 1 and dCE/dH = 0, numerically, to 1e-9."""
    h = 1e-4
    ca_p, ce_p = deck_to_station(A0, E0, R0, P0, H0 + h)
    ca_m, ce_m = deck_to_station(A0, E0, R0, P0, H0 - h)
    assert abs((float(ca_p) - float(ca_m)) / (2 * h) - 1.0) < 1e-9
    assert abs((float(ce_p) - float(ce_m)) / (2 * h)) < 1e-9


def test_literal_reading_would_fail_the_heading_test() -> None:
    """The test above can fail: the literal Eq. 3 gives 0.9938 and 0.0705 (METHOD.md §2)."""
    h = 1e-6
    ca_p, ce_p = angles_of(eq3_literal(R0, P0, H0 + h), A0, E0)
    ca_m, ce_m = angles_of(eq3_literal(R0, P0, H0 - h), A0, E0)
    assert abs((ca_p - ca_m) / (2 * h) - 0.9938) < 1e-4
    assert abs((ce_p - ce_m) / (2 * h) - 0.0705) < 1e-4


def test_matrix_is_whole_product_inverse() -> None:
    m = attitude_matrix(R0, P0, H0)
    assert np.allclose(m, eq3_whole_inverse(R0, P0, H0), atol=1e-15)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-15)


att = st.tuples(
    st.floats(0.0, 2 * math.pi),  # A
    st.floats(-D(89.0), D(89.0)),  # E
    st.floats(-D(30.0), D(30.0)),  # R
    st.floats(-D(30.0), D(30.0)),  # P
    st.floats(0.0, 2 * math.pi),  # H
)


@settings(max_examples=200, deadline=None)
@given(att)
def test_matches_independent_eq3(x: tuple[float, ...]) -> None:
    A, E, R, P, H = x
    m = eq3_whole_inverse(R, P, H)
    d = np.array([math.cos(E) * math.cos(A), math.sin(E), math.cos(E) * math.sin(A)])
    s_ref = m @ d
    ca, ce = deck_to_station(A, E, R, P, H)
    s = np.array(direction_vector(ca, ce))
    assert np.allclose(s, s_ref, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(att)
def test_transform_then_inverse_is_identity(x: tuple[float, ...]) -> None:
    A, E, R, P, H = x
    ca, ce = deck_to_station(A, E, R, P, H)
    a, e = station_to_deck(ca, ce, R, P, H)
    d0 = np.array(direction_vector(np.array(A), np.array(E)))
    d1 = np.array(direction_vector(a, e))
    assert np.allclose(d1, d0, atol=1e-12)
    if abs(E) < D(85.0):
        assert abs((float(a) - A + math.pi) % (2 * math.pi) - math.pi) < 1e-11
        assert abs(float(e) - E) < 1e-12


@settings(max_examples=100, deadline=None)
@given(att)
def test_heading_derivative_everywhere(x: tuple[float, ...]) -> None:
    A, E, R, P, H = x
    H = min(H, 2 * math.pi - 1e-3)  # keep H ± 1e-4 inside the accepted [-2π, 2π]
    ca_p, ce_p = deck_to_station(A, E, R, P, H + 1e-4)
    ca_m, ce_m = deck_to_station(A, E, R, P, H - 1e-4)
    dca = ((float(ca_p) - float(ca_m) + math.pi) % (2 * math.pi) - math.pi) / 2e-4
    assert abs(dca - 1.0) < 1e-9
    assert abs((float(ce_p) - float(ce_m)) / 2e-4) < 1e-9


def test_matrix_derivatives_match_finite_differences() -> None:
    h = 1e-6
    derivs = attitude_matrix_derivatives(R0, P0, H0)
    for k, dm in enumerate(derivs):
        plus = [R0, P0, H0]
        minus = [R0, P0, H0]
        plus[k] += h
        minus[k] -= h
        fd = (attitude_matrix(*plus) - attitude_matrix(*minus)) / (2 * h)
        assert np.allclose(dm, fd, atol=1e-9)


def test_vectorised_shapes_and_lever_arm_rotation() -> None:
    A = np.linspace(0, 2 * np.pi, 7)
    ca, ce = deck_to_station(A, E0, R0, P0, H0)
    assert ca.shape == ce.shape == (7,)
    v = deck_vector_to_station(np.array([1.0, 0.0, 0.0]), 0.0, 0.0, D(90.0))
    # Bow pointing east at heading 90°: station (N, U, E) = (0, 0, 1).
    assert np.allclose(v, [0.0, 0.0, 1.0], atol=1e-15)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"E": D(91.0)}, "E"),
        ({"R": np.nan}, "R"),
        ({"P": math.inf}, "P"),
        ({"H": 198.0}, "H"),  # degrees passed as radians
        ({"A": None}, "A"),
        ({"A": "north"}, "A"),
    ],
)
def test_bad_input_names_the_argument(kwargs: dict[str, Any], name: str) -> None:
    args: dict[str, Any] = {"A": A0, "E": E0, "R": R0, "P": P0, "H": H0}
    args.update(kwargs)
    with pytest.raises(InputError, match=rf"^{name}\b"):
        deck_to_station(**args)


def test_mismatched_lengths() -> None:
    with pytest.raises(InputError, match="mismatched array shapes: A \\(3,\\), E \\(2,\\)"):
        deck_to_station(np.zeros(3), np.zeros(2), 0.0, 0.0, 0.0)
