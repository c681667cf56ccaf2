"""AttitudeErrors: the three attitude errors as one value (roll, pitch, heading order)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from theodolite_comp.method import AttitudeErrors


def test_order_is_roll_pitch_heading() -> None:
    e = AttitudeErrors(1e-5, -2e-5, 3e-4)
    assert tuple(e) == e.as_tuple() == (1e-5, -2e-5, 3e-4)
    r, p, h = e
    assert (r, p, h) == (e.roll, e.pitch, e.heading)
    arr = e.as_array()
    assert arr.dtype == np.float64 and arr.tolist() == [1e-5, -2e-5, 3e-4]


def test_from_array_round_trips_bit_for_bit() -> None:
    e = AttitudeErrors(0.1 + 0.2, -1.0 / 3.0, 7e-300)
    back = AttitudeErrors.from_array(e.as_array())
    assert back == e and all(isinstance(v, float) for v in back)


def test_is_a_frozen_value() -> None:
    e = AttitudeErrors(0.0, 0.0, 0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.roll = 1.0  # type: ignore[misc]
    assert e == AttitudeErrors(0.0, 0.0, 0.0) and hash(e) == hash(AttitudeErrors(0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        AttitudeErrors.from_array([1.0, 2.0])
