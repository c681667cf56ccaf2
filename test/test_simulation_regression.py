"""Smoke test: the segmented dual regression (Eq. 7-9) recovers the simulator's injected biases."""

from __future__ import annotations

import numpy as np
import pytest

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import interpolate_attitude
from theodolite_comp.method.residuals import Observations
from theodolite_comp.simulation.scenario import simulate

segmented_regression = pytest.importorskip("theodolite_comp.method.segmented_regression")


@pytest.mark.parametrize(("kind", "sea_state"), [("pre_mission", 2), ("swing_table", 5)])
def test_segmented_regression_recovers_injected_biases(kind: str, sea_state: int) -> None:
    # Two cycles over the 8 planned targets (paper: "cycled twice"), full error model and noise.
    s = simulate(kind=kind, sea_state=sea_state, duration_s=400.0, seed=21)
    a, th = s.attitude, s.theodolite
    t0 = int(a.stamp_ns[0])
    att = interpolate_attitude(
        (th.stamp_ns - t0) * 1e-9, (a.stamp_ns - t0) * 1e-9, a.roll, a.pitch, a.heading
    )
    obs = Observations.from_targets(
        th.azimuth,
        th.elevation,
        att.roll,
        att.pitch,
        att.heading,
        ca_true=th.ca_true,
        ce_true=th.ce_true,
    )
    result = segmented_regression.segmented_regression(obs)
    estimate = result.errors.as_array()
    injected = np.array(s.truth.constant_bias)
    assert np.abs(injected).min() > 5.0 * ARCSEC  # something to find
    np.testing.assert_allclose(estimate, injected, atol=2.0 * ARCSEC)
