"""One outlier in range never moves a result (issue 24, items 9 and 10).

A simulated pre-mission run is regressed clean, then with one measurement
made wrong (at 89.5° or 80° elevation, its azimuth turned by 180°) or one
attitude sample glitched in roll: the estimates must stay within 0.3 of the
clean run's standard errors, Ks within 3 % of the clean run's, and what was
left out is counted with its reason and said in the result's message. The
clean run is the reference; genuine data (a target near the zenith, a large
attitude error, a clock offset at sea state 5) must lose nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.outliers import OUTLIER_REASON, spikes
from theodolite_comp.method.sea_state import SPIKE_REASON, estimate_sea_state
from theodolite_comp.procedure.calibration import (
    RegressionOutcome,
    conditions_of,
    record_from_outcome,
    regress,
    sea_state_of,
    with_sea_state_spikes,
)
from theodolite_comp.procedure.series import sorted_attitude_series
from theodolite_comp.simulation import simulate
from theodolite_comp.simulation.error_model import ErrorModel
from theodolite_comp.simulation.targets import SimTarget

#: Largest shift of an estimate one outlier may cause, in the clean run's σ.
MAX_SHIFT_SIGMA = 0.3
#: Largest relative change of Ks one attitude glitch may cause.
MAX_KS_CHANGE = 0.03


@pytest.fixture(scope="module")
def run() -> ScenarioInputs:
    return scenario_inputs(simulate(kind="pre_mission", duration_s=200.0, sea_state=3, seed=1))


@pytest.fixture(scope="module")
def clean(run: ScenarioInputs) -> RegressionOutcome:
    return regress(run.observations(), run.settings, run.gps_epochs())


def _outcome(run: ScenarioInputs) -> RegressionOutcome:
    return regress(run.observations(), run.settings, run.gps_epochs())


def _shifts(got: AttitudeErrors, clean: RegressionOutcome) -> list[float]:
    """Each estimate's shift from the clean run's, in the clean run's σ."""
    ref = clean.result
    return [abs(g - e) / s for g, e, s in zip(got, ref.errors, ref.stddev, strict=True)]


def _one_measurement(
    run: ScenarioInputs,
    *,
    azimuth: Callable[[float], float] | None = None,
    elevation: float | None = None,
) -> ScenarioInputs:
    """The run with one measurement of a cooperative target changed (the middle one)."""
    th = run.theodolite
    known = np.flatnonzero(th.target_id != "")
    k = int(known[known.size // 2])
    a, e = th.azimuth.copy(), th.elevation.copy()
    if azimuth is not None:
        a[k] = azimuth(float(a[k]))
    if elevation is not None:
        e[k] = elevation
    return replace(run, theodolite=replace(th, azimuth=a, elevation=e))


@pytest.mark.parametrize(
    ("case", "change"),
    [
        ("89.5° elevation", {"elevation": math.radians(89.5)}),
        ("80° elevation", {"elevation": math.radians(80.0)}),
        ("azimuth + 180°", {"azimuth": lambda a: (a + math.pi) % (2.0 * math.pi)}),
    ],
)
def test_one_wrong_measurement_moves_no_estimate(
    run: ScenarioInputs, clean: RegressionOutcome, case: str, change: dict[str, Any]
) -> None:
    outcome = _outcome(_one_measurement(run, **change))
    shifts = _shifts(outcome.result.errors, clean)
    assert max(shifts) <= MAX_SHIFT_SIGMA, f"{case}: shifts {shifts} σ"
    assert outcome.result.n_samples == clean.result.n_samples - 1, case
    key = f"{run.theodolite.source_topic}: {OUTLIER_REASON}"
    assert outcome.excluded[key] == 1, case
    assert key not in clean.excluded
    assert "1 measurement(s) not used: " + OUTLIER_REASON in outcome.message, case


def _glitched(run: ScenarioInputs, roll_deg: float) -> ScenarioInputs:
    """The run with one attitude sample's roll off by ``roll_deg`` (the middle one)."""
    a = run.attitude
    roll = a.roll.copy()
    roll[len(a) // 2] += math.radians(roll_deg)
    return replace(
        run, attitude=sorted_attitude_series(a.stamp_ns, roll, a.pitch, a.heading, "attitude")
    )


@pytest.mark.parametrize("roll_deg", [10.0, 90.0, -3.0])
def test_one_roll_glitch_moves_neither_ks_nor_the_estimates(
    run: ScenarioInputs, clean: RegressionOutcome, roll_deg: float
) -> None:
    clean_sea = sea_state_of(run.attitude)
    glitched = _glitched(run, roll_deg)
    sea = sea_state_of(glitched.attitude)
    assert sea.ks == pytest.approx(clean_sea.ks, rel=MAX_KS_CHANGE)
    assert (sea.spikes_roll, sea.spikes_pitch) == (1, 0)
    assert (clean_sea.spikes_roll, clean_sea.spikes_pitch) == (0, 0)

    outcome = _outcome(glitched)
    assert max(_shifts(outcome.result.errors, clean)) <= MAX_SHIFT_SIGMA
    record = with_sea_state_spikes(
        record_from_outcome(
            outcome, decision="accepted", conditions=conditions_of(sea, source="pre_mission")
        ),
        sea,
        "attitude",
    )
    assert record.excluded[f"attitude: roll {SPIKE_REASON}"] == 1
    assert f"Ks without 1 roll sample(s): {SPIKE_REASON}" in record.message
    assert record.sea_state_ks == pytest.approx(clean_sea.ks, rel=MAX_KS_CHANGE)


@settings(max_examples=25, deadline=None)
@given(
    where=st.integers(0, 5999),
    size_deg=st.floats(0.5, 90.0),
    sign=st.sampled_from([-1.0, 1.0]),
    axis=st.sampled_from(["roll", "pitch"]),
)
@example(where=0, size_deg=1.0, sign=1.0, axis="roll")
@example(where=1, size_deg=1.0, sign=-1.0, axis="roll")
@example(where=5998, size_deg=2.0, sign=1.0, axis="pitch")
@example(where=5999, size_deg=2.0, sign=-1.0, axis="pitch")
def test_a_single_spike_in_sea_state_5_motion_is_the_one_found(
    where: int, size_deg: float, sign: float, axis: str
) -> None:
    # Sea state 5 at 100 Hz: two swells, an INS's arcsecond noise.
    rng = np.random.default_rng(where)
    t = np.arange(6000, dtype=np.float64) * 0.01
    roll = np.radians(6.0 * np.sin(2 * math.pi * t / 9.0) + 1.5 * np.sin(2 * math.pi * t / 5.3 + 1))
    pitch = np.radians(2.5 * np.sin(2 * math.pi * t / 7.0 + 0.4))
    roll += rng.normal(0.0, 5e-6, t.size)
    pitch += rng.normal(0.0, 5e-6, t.size)
    reference = estimate_sea_state(t, roll, pitch)
    hit = (roll if axis == "roll" else pitch).copy()
    hit[where] += sign * math.radians(size_deg)
    glitched = (hit, pitch) if axis == "roll" else (roll, hit)
    assert np.flatnonzero(spikes(t, hit)).tolist() == [where]
    assert not spikes(t, roll).any() and not spikes(t, pitch).any()
    sea = estimate_sea_state(t, *glitched)
    assert sea.ks == pytest.approx(reference.ks, rel=MAX_KS_CHANGE)


def test_genuine_data_loses_nothing() -> None:
    # A target 2° from the zenith, an attitude error beyond the paper's bounds, the clock
    # 20 ms off, sea state 5: large residuals, all consistent.
    base = simulate(duration_s=200.0, seed=2)
    cfg = base.config
    rise = 3000.0 / math.tan(math.radians(88.0))
    zenith = SimTarget(
        "Z1",
        "gps",
        cfg.origin_latitude_deg + rise / 111_000.0,
        cfg.origin_longitude_deg,
        cfg.origin_height_m + 3000.0,
    )
    run = scenario_inputs(
        simulate(
            duration_s=200.0,
            seed=2,
            sea_state=5,
            clock_offset_s=0.02,
            targets=(*base.targets, zenith),
            errors=replace(ErrorModel(), bias=(1.5e-3, -1.5e-3, 3e-3)),
        )
    )
    observations = run.observations()
    assert "Z1" in set(observations.target_id.tolist())
    outcome = regress(observations, run.settings, run.gps_epochs())
    assert outcome.result.n_samples == len(observations)
    assert not any(OUTLIER_REASON in k for k in outcome.excluded)
    sea = sea_state_of(run.attitude)
    assert (sea.spikes_roll, sea.spikes_pitch) == (0, 0)
