"""The causal attitude rates against the centred ones on ship motion (issue 23, item 3).

Simulated (sea state 5) and recorded (the Seapath log) missions at the
simulator's 50 Hz attitude with its noise: the one-sided fit's rates and
accelerations at the measurement epochs against the centred fit's, and the
compensated angles under a calibration with terms in rates and accelerations
with each ``rate_filter``, within the bounds docs/method.md states ("Rates at
the measurement"; ``bench/bench_rate_filter.py`` prints the figures). The fits
against exact derivatives: test_attitude.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from motion_scenarios import RATE_TERMS
from scenario_series import scenario_inputs

from theodolite_comp.errors import InputError
from theodolite_comp.method.angles import ARCSEC, to_arcsec, wrap_pi
from theodolite_comp.method.attitude import attitude_derivatives, causal_attitude_derivatives
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.scenario import simulate

CALIBRATION = AttitudeErrorModel(
    10 * ARCSEC, -6 * ARCSEC, 35 * ARCSEC, calibration_id="terms", motion=RATE_TERMS
)


def _relative_rms(got: np.ndarray, want: np.ndarray) -> float:
    return float(np.sqrt(np.mean((got - want) ** 2)) / np.sqrt(np.mean(want**2)))


@pytest.mark.parametrize(
    ("overrides", "rate_bound", "accel_bound"),
    [
        ({"sea_state": 5}, 0.01, 0.12),
        ({"motion_source": "recorded", "recording_start_s": 60.0}, 0.02, 0.25),
    ],
    ids=["sea-state-5", "seapath"],
)
def test_causal_rates_and_answers_are_within_the_stated_bounds_of_the_centred(
    overrides: dict[str, Any], rate_bound: float, accel_bound: float
) -> None:
    inputs = scenario_inputs(simulate(kind="mission", duration_s=120.0, seed=3, **overrides))
    att, th = inputs.attitude, inputs.theodolite
    t = (th.stamp_ns - att.stamp_ns[0]) * 1e-9
    ta = (att.stamp_ns - att.stamp_ns[0]) * 1e-9
    inside = (t > 1.0) & (t < ta[-1] - 1.0)
    series = (ta, att.roll, att.pitch, att.heading)
    centred = attitude_derivatives(t[inside], *series)
    causal = causal_attitude_derivatives(t[inside], *series)
    for axis in (0, 1):
        assert _relative_rms(causal.rate[axis], centred.rate[axis]) < rate_bound
        assert _relative_rms(causal.acceleration[axis], centred.acceleration[axis]) < accel_bound

    out = {
        f: compensate_measurements(th, att, CALIBRATION, CompensationOptions(rate_filter=f))
        for f in ("centred", "causal")
    }
    ok = inside & (out["centred"].result.status == COMPENSATED)
    assert ok.mean() > 0.95 and np.array_equal(
        out["causal"].result.status, out["centred"].result.status
    )
    for name in ("azimuth", "elevation"):
        diff = to_arcsec(
            wrap_pi(getattr(out["causal"].result, name) - getattr(out["centred"].result, name))
        )[ok]
        assert np.sqrt(np.mean(diff**2)) < 0.2, name
        assert np.max(np.abs(diff)) < 1.0, name
        assert np.sqrt(np.mean(diff**2)) > 1e-3, name  # the filters differ: this is their gap


def test_an_unknown_rate_filter_is_refused_with_the_choices() -> None:
    with pytest.raises(InputError, match=r"rate_filter: expected one of causal, centred, got 'x'"):
        CompensationOptions(rate_filter="x")
