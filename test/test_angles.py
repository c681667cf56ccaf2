"""Angle units and wrapping."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from theodolite_comp.method.angles import (
    ARCSEC,
    angle_difference,
    from_arcsec,
    to_arcsec,
    wrap_pi,
    wrap_two_pi,
)

angles = st.floats(-100.0, 100.0, allow_nan=False)


def test_arcsec_constant() -> None:
    assert math.isclose(ARCSEC, 4.8481368110953599e-6, rel_tol=1e-15)
    assert math.isclose(float(to_arcsec(math.radians(1.0))), 3600.0, rel_tol=1e-14)
    assert math.isclose(float(from_arcsec(3600.0)), math.radians(1.0), rel_tol=1e-14)


def test_wrap_pi_ends() -> None:
    # (-π, π]: +π stays, -π maps to +π.
    assert float(wrap_pi(math.pi)) == math.pi
    assert float(wrap_pi(-math.pi)) == math.pi
    assert float(wrap_pi(0.0)) == 0.0
    assert math.isclose(float(wrap_pi(2 * math.pi - 0.001)), -0.001, abs_tol=1e-12)


def test_wrap_two_pi_tiny_negative_is_zero() -> None:
    # np.mod(-1e-17, 2π) rounds to 2π exactly; the range is [0, 2π).
    assert float(wrap_two_pi(-1e-17)) < 2 * math.pi
    assert float(wrap_two_pi(-1e-17)) == 0.0


def test_nan_propagates() -> None:
    assert np.isnan(wrap_pi(np.nan))
    assert np.isnan(wrap_two_pi(np.nan))


@settings(max_examples=200, deadline=None)
@given(angles)
def test_wrap_ranges(a: float) -> None:
    w2 = float(wrap_two_pi(a))
    w1 = float(wrap_pi(a))
    assert 0.0 <= w2 < 2 * math.pi
    assert -math.pi < w1 <= math.pi
    # Same direction as the input.
    assert math.isclose(math.cos(w2), math.cos(a), abs_tol=1e-12)
    assert math.isclose(math.sin(w1), math.sin(a), abs_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(angles, angles)
def test_angle_difference_is_shortest(a: float, b: float) -> None:
    d = float(angle_difference(a, b))
    assert -math.pi < d <= math.pi
    assert math.isclose(math.cos(b + d), math.cos(a), abs_tol=1e-9)
    assert math.isclose(math.sin(b + d), math.sin(a), abs_tol=1e-9)
