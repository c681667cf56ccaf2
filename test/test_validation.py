"""Shared input checks: the message names the argument and what was expected."""

from __future__ import annotations

import math

import numpy as np
import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.method.validation import (
    as_float_array,
    broadcast,
    choice,
    elevation_array,
    finite_array,
    finite_scalar,
    lever_arm,
    positive_scalar,
    same_length_1d,
)


def test_missing_and_non_numeric() -> None:
    with pytest.raises(InputError, match=r"^x: missing \(got None\)"):
        as_float_array("x", None)
    with pytest.raises(InputError, match=r"^x: expected real numbers, got an array of dtype <U"):
        as_float_array("x", ["a", "b"])
    with pytest.raises(InputError, match=r"^x: expected real numbers"):
        as_float_array("x", [1 + 2j])


def test_non_finite_reports_count_and_index() -> None:
    with pytest.raises(
        InputError,
        match=r"^E: expected finite values, got 2 non-finite "
        r"\(first at index 1: ",
    ):
        elevation_array("E", [0.0, math.nan, math.inf])


def test_out_of_range_reports_value_and_hint() -> None:
    with pytest.raises(
        InputError,
        match=r"^E: expected values in \[-1.5708, 1.5708\] rad, got 10.0 "
        r"at index 0 \(1 out of range\) - degrees passed",
    ):
        elevation_array("E", [10.0])
    with pytest.raises(InputError, match=r"out of range\)$"):
        elevation_array("E", [1.6])  # no degrees hint for a value that is plausibly radians


def test_lengths() -> None:
    with pytest.raises(InputError, match=r"mismatched array shapes: a \(3,\), b \(4,\)"):
        broadcast(a=np.zeros(3), b=np.zeros(4))
    with pytest.raises(InputError, match=r"a, b: expected at least 5 samples, got 3"):
        same_length_1d(5, a=np.zeros(3), b=np.zeros(3))
    with pytest.raises(InputError, match=r"expected 1-D arrays"):
        same_length_1d(1, a=np.zeros((2, 2)))
    _, b = same_length_1d(1, a=np.zeros(3), b=np.array(2.0))
    assert b.shape == (3,)


def test_lever_arm_and_scalars() -> None:
    with pytest.raises(
        InputError, match=r"^lever_arm_gps1: lever arm missing, expected \[x, y, z\]"
    ):
        lever_arm("lever_arm_gps1", None)
    with pytest.raises(InputError, match=r"^lever_arm_gps1: expected 3 numbers"):
        lever_arm("lever_arm_gps1", [1.0, 2.0, 3.0, 4.0])
    with pytest.raises(InputError, match=r"^k: expected a finite number > 0"):
        positive_scalar("k", -1.0)
    with pytest.raises(InputError, match=r"^w: expected a value in \[0, 1\], got 2.0"):
        finite_scalar("w", 2.0, 0.0, 1.0)
    with pytest.raises(InputError, match=r"^w: expected a single number"):
        finite_scalar("w", [1.0, 2.0])  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^m: expected one of 'a', 'b', got 'c'"):
        choice("m", "c", ("a", "b"))
    assert finite_array("d", [1.0, 2.0], 0.0, 3.0, unit="m").dtype == np.float64


def test_roll_accepts_the_whole_euler_range() -> None:
    """A rolled INS mount (the robot_localization recording: roll ≈ 90°) is valid; 4 rad is not."""
    from theodolite_comp.method.validation import roll_array

    assert roll_array("R", [1.5716, -3.0, 3.14159]).tolist() == [1.5716, -3.0, 3.14159]
    with pytest.raises(InputError, match="R"):
        roll_array("R", 4.0)


def test_roll_interpolates_across_pi() -> None:
    from theodolite_comp.method.attitude import interpolate_attitude

    out = interpolate_attitude([0.5], [0.0, 1.0], [3.1, -3.1], [0.0, 0.0], [0.0, 0.0])
    assert abs(abs(float(out.roll[0])) - 3.14159265) < 1e-6
