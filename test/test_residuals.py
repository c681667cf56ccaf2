"""Residuals of target observations: wrapping across 0/2π and the shared input checks."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.residuals import Observations, angle_residuals, rms

D = math.radians


def test_azimuth_residual_wraps_across_north() -> None:
    r = angle_residuals(
        [0.001, 2 * math.pi - 0.001], [0.1, 0.1], [2 * math.pi - 0.001, 0.001], [0.1, 0.1]
    )
    assert np.allclose(r.err_a, [0.002, -0.002], atol=1e-12)
    assert np.all(r.err_a > -math.pi)
    assert np.all(r.err_a <= math.pi)


def test_residual_half_turn_is_plus_pi() -> None:
    r = angle_residuals([math.pi], [0.0], [0.0], [0.0])
    assert float(r.err_a[0]) == math.pi


def test_from_targets_gives_eq6_residuals() -> None:
    er, ep, eh = 20 * ARCSEC, -10 * ARCSEC, 60 * ARCSEC
    A, E, R, P, H = D(100.0), D(10.0), D(3.0), D(-3.0), D(359.99)  # heading near north
    ca_t, ce_t = deck_to_station(A, E, R - er, P - ep, H - eh)
    obs = Observations.from_targets(A, E, R, P, H, ca_true=ca_t, ce_true=ce_t)
    p = obs.partials
    assert obs.n_samples == 1
    assert abs(float(obs.err_a[0]) - float(p.dar[0] * er + p.dap[0] * ep + eh)) < 0.01 * ARCSEC
    assert abs(float(obs.err_e[0]) - float(p.der[0] * er + p.dep[0] * ep)) < 0.01 * ARCSEC


def test_observations_broadcast_scalars() -> None:
    obs = Observations(A=np.zeros(4), E=0.1, R=0.0, P=0.0, H=1.0, err_a=np.zeros(4), err_e=0.0)
    assert obs.R.shape == (4,)
    assert obs.partials.dar.shape == (4,)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"err_a": np.array([0.0, np.nan, 0.0])}, r"^err_a: expected finite values, got 1"),
        ({"E": np.array([0.0, 2.0, 0.0])}, r"^E: expected values in"),
        ({"A": np.zeros(2)}, r"mismatched array shapes: A \(2,\)"),
        ({"R": None}, r"^R: missing"),
        ({"H": np.full(3, 300.0)}, r"^H: .*degrees passed as radians"),
    ],
)
def test_observations_reject_bad_input(change: dict[str, Any], match: str) -> None:
    args: dict[str, Any] = {
        "A": np.zeros(3),
        "E": 0.1,
        "R": 0.0,
        "P": 0.0,
        "H": 1.0,
        "err_a": np.zeros(3),
        "err_e": np.zeros(3),
    }
    args.update(change)
    with pytest.raises(InputError, match=match):
        Observations(**args)


def test_empty_observations() -> None:
    with pytest.raises(InputError, match="expected at least 1 samples, got 0"):
        Observations(A=[], E=[], R=[], P=[], H=[], err_a=[], err_e=[])


def test_rms() -> None:
    assert math.isclose(rms([3.0, -4.0]), math.sqrt(12.5))
    with pytest.raises(InputError, match="x: expected at least 1"):
        rms([])
