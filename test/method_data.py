"""Synthetic data for the method tests: observations built from Eq. 6 or from the
exact geometry, with known attitude errors and seeded noise."""

from __future__ import annotations

import math

import numpy as np

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.partials import attitude_partials
from theodolite_comp.method.residuals import Observations

D = math.radians


def swing_attitude(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roll and pitch swinging about zero (swing-table-like), heading near 198°."""
    t = np.arange(n) * 0.2
    R = D(3.0) * np.sin(2 * np.pi * t / 9.0 + rng.uniform(0, 2 * np.pi))
    P = D(2.0) * np.sin(2 * np.pi * t / 7.0 + rng.uniform(0, 2 * np.pi))
    H = D(198.0) + D(0.5) * np.sin(2 * np.pi * t / 60.0)
    return R, P, H


def targets(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Deck directions spread over every azimuth and E in [-5°, 65°] (the paper's Fig. 1)."""
    return rng.uniform(0.0, 2 * np.pi, n), np.radians(rng.uniform(-5.0, 65.0, n))


def eq6_observations(
    n: int,
    errors: tuple[float, float, float] = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC),
    noise: float = 5 * ARCSEC,
    seed: int = 0,
) -> Observations:
    """Residuals straight from Eq. 6 (partials at the measured attitude) plus Gaussian noise.

    The partials are the closed forms of the test (finite differences of Eq. 1-3
    would do as well); here they come from the code's partials, which
    test_partials checks against the paper's numbers and finite differences.
    """
    rng = np.random.default_rng(seed)
    A, E = targets(n, rng)
    R, P, H = swing_attitude(n, rng)
    p = attitude_partials(A, E, R, P)
    er, ep, eh = errors
    err_a = p.dar * er + p.dap * ep + eh + rng.normal(0.0, noise, n)
    err_e = p.der * er + p.dep * ep + rng.normal(0.0, noise, n)
    return Observations(A=A, E=E, R=R, P=P, H=H, err_a=err_a, err_e=err_e)


def exact_observations(
    n: int,
    errors: tuple[float, float, float] = (15 * ARCSEC, -20 * ARCSEC, 50 * ARCSEC),
    noise: float = 5 * ARCSEC,
    seed: int = 0,
) -> Observations:
    """Residuals from the exact geometry: true direction with the true attitude."""
    rng = np.random.default_rng(seed)
    A, E = targets(n, rng)
    R, P, H = swing_attitude(n, rng)  # measured
    er, ep, eh = errors
    ca_true, ce_true = deck_to_station(A, E, R - er, P - ep, H - eh)
    ca_true = np.mod(ca_true - rng.normal(0.0, noise, n), 2 * np.pi)
    ce_true = ce_true - rng.normal(0.0, noise, n)
    return Observations.from_targets(A, E, R, P, H, ca_true=ca_true, ce_true=ce_true)
