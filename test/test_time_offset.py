"""The clock offset between the attitude system and the theodolite (METHOD.md §9).

The simulator stamps the theodolite ``clock_offset_s`` ahead of the attitude
system, so the CONTRACT ``time_offset`` (attitude stamp minus measurement
epoch) is ``-clock_offset_s``. Every scenario figure is held against the
simulator's truth: the offset itself, and the "synchronised floor": the
same mission compensated with the true mean error at the true epochs.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_runs import regress_bag
from method_data import swing_attitude
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.cli import EXIT_FAILURE, EXIT_OK
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import attitude_derivatives
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.error_terms import TIME_OFFSET, ErrorTerms
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.method.joint_regression import RobustFitOptions, joint_robust_fit
from theodolite_comp.method.residuals import Observations
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.attempt_records import RegressionEstimate
from theodolite_comp.procedure.calibration import regress
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.pre_mission import (
    Observation,
    PreMission,
    PreMissionClock,
    PreMissionConfig,
    PreMissionWork,
    Start,
    State,
    Tick,
)
from theodolite_comp.simulation.bag_output import write_scenario_bag
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp.simulation.sea_states import ShipResponse

D = math.radians
#: Largest |τ estimate - truth| (issue 11), s.
TAU_TOLERANCE_S = 0.2e-3
#: Largest compensated elevation RMS relative to the synchronised floor (issue 11).
ELEVATION_FLOOR_RATIO = 1.10


def _motion(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A sea-state-4-like swing with its exact derivatives (analytic)."""
    w = 2 * np.pi / 8.0
    R = D(5.0) * np.sin(w * t)
    P = D(2.0) * np.cos(1.3 * w * t)
    H = D(120.0) + 0.002 * t
    return R, P, H


def test_rates_follow_an_analytic_swing() -> None:
    t = np.arange(0.0, 60.0, 0.02)
    R, P, H = _motion(t)
    noisy = R + np.random.default_rng(0).normal(0.0, 1 * ARCSEC, t.size)
    tq = np.linspace(1.0, 59.0, 500)
    d = attitude_derivatives(tq, t, noisy, P, H)
    w = 2 * np.pi / 8.0
    rate = D(5.0) * w * np.cos(w * tq)
    accel = -D(5.0) * w * w * np.sin(w * tq)
    assert np.sqrt(np.mean((d.rate[0] - rate) ** 2)) < 1e-3 * np.max(np.abs(rate))
    assert np.sqrt(np.mean((d.acceleration[0] - accel) ** 2)) < 2e-2 * np.max(np.abs(accel))
    np.testing.assert_allclose(d.rate[2], 0.002, rtol=1e-6)


def test_shifted_observations_equal_the_attitude_at_the_later_epoch() -> None:
    rng = np.random.default_rng(1)
    t = np.sort(rng.uniform(0.0, 60.0, 400))
    A, E = rng.uniform(0, 2 * np.pi, t.size), np.radians(rng.uniform(0, 40, t.size))
    R, P, H = _motion(t)
    w = 2 * np.pi / 8.0
    rates = (D(5.0) * w * np.cos(w * t), -1.3 * w * D(2.0) * np.sin(1.3 * w * t), 0.002 + 0 * t)
    accels = (-(w**2) * R, -((1.3 * w) ** 2) * P, 0 * t)
    ca, ce = deck_to_station(A, E, R, P, H)  # truth: the attitude is right at t
    obs = Observations.from_targets(
        A, E, R, P, H, ca_true=ca, ce_true=ce, t=t, rates=rates, accelerations=accels
    )
    tau = 0.01
    R2, P2, H2 = _motion(t + tau)
    ca2, ce2 = deck_to_station(A, E, R2, P2, H2)
    shifted = obs.shifted(tau)
    # Independently: the residuals the attitude at t + τ would have, Eq. 1-3 exactly.
    assert np.max(np.abs((shifted.err_e - (ce2 - ce)) / ARCSEC)) < 0.05
    assert np.max(np.abs(np.angle(np.exp(1j * (shifted.err_a - (ca2 - ca)))) / ARCSEC)) < 0.05
    assert obs.shifted(0.0) is obs


def test_joint_fit_recovers_the_offset_and_the_errors_exactly_without_noise() -> None:
    rng = np.random.default_rng(2)
    n = 3000
    t = np.arange(n) * 0.1
    A, E = rng.uniform(0, 2 * np.pi, n), np.radians(rng.uniform(-5, 65, n))
    R, P, H = swing_attitude(n, rng)
    rr, rp, rh = (np.gradient(x, t) for x in (R, P, np.unwrap(H)))
    rates = (rr, rp, rh)
    ar, ap, ah = (np.gradient(v, t) for v in rates)
    accels = (ar, ap, ah)
    er, ep, eh, tau = 12 * ARCSEC, -7 * ARCSEC, 40 * ARCSEC, 0.006
    # Measured attitude: the true one τ earlier (to second order) plus the constant errors.
    true_r = R + tau * rates[0] + 0.5 * tau**2 * accels[0]
    true_p = P + tau * rates[1] + 0.5 * tau**2 * accels[1]
    true_h = H + tau * rates[2] + 0.5 * tau**2 * accels[2]
    ca, ce = deck_to_station(A, E, true_r - er, true_p - ep, np.mod(true_h - eh, 2 * np.pi))
    obs = Observations.from_targets(
        A, E, R, P, H, ca_true=ca, ce_true=ce, t=t, rates=rates, accelerations=accels
    )
    fit = joint_robust_fit(obs, RobustFitOptions(loss="linear"), terms=ErrorTerms(time_offset=True))
    assert fit.parameters == ("err_roll", "err_pitch", "err_heading", TIME_OFFSET)
    assert abs(fit.value(TIME_OFFSET) - tau) < 1e-8
    assert max(
        abs(fit.errors.roll - er), abs(fit.errors.pitch - ep), abs(fit.errors.heading - eh)
    ) < (1e-4 * ARCSEC)
    with pytest.raises(Exception, match="no attitude rates"):
        joint_robust_fit(
            Observations(A=A, E=E, R=R, P=P, H=H, err_a=obs.err_a, err_e=obs.err_e),
            terms=ErrorTerms(time_offset=True),
        )


# -- scenarios --------------------------------------------------------------------------


def pair(
    layout: str, sea_state: int, clock_offset_s: float, seed: int
) -> tuple[ScenarioInputs, ScenarioInputs]:
    heading = float(np.random.default_rng(seed).uniform(0.0, 360.0))
    kw: dict[str, Any] = {"sea_state": sea_state, "seed": seed, "clock_offset_s": clock_offset_s}
    pre = scenario_inputs(
        simulate(kind="pre_mission", duration_s=600.0, layout=layout, heading_deg=heading, **kw)
    )
    mission = scenario_inputs(simulate(kind="mission", duration_s=300.0, **kw))
    # The constant model of issue 11: motion terms in the rates (issue 15) could stand in for
    # the offset, and they are held to their own floors in test_motion_model.
    return dataclasses.replace(pre, settings=replace_settings(pre)), mission


def replace_settings(pre: ScenarioInputs) -> Any:
    return dataclasses.replace(pre.settings, motion_terms="none")


def synchronised_floor(mission: ScenarioInputs, tau: float) -> tuple[float, float]:
    """The mission compensated with its true mean error at the true epochs."""
    return mission.floor_rms_arcsec(time_offset=tau)


def calibrated(pre: ScenarioInputs, *, estimate: bool = True) -> AttitudeErrorModel:
    settings = dataclasses.replace(pre.settings, estimate_time_offset=estimate)
    outcome = regress(pre.observations(), settings, pre.gps_epochs())
    model = AttitudeErrorModel.from_estimate(outcome.result, "test")
    return dataclasses.replace(model, time_offset=outcome.time_offset)


CASES = [
    ("planned", 2, -0.010),
    ("coastal", 2, 0.002),
    ("planned", 3, 0.005),
    ("coastal", 3, -0.010),
    ("planned", 4, 0.010),
    ("coastal", 4, -0.002),
    ("planned", 5, -0.005),
    ("coastal", 5, 0.010),
]


@pytest.mark.parametrize(("layout", "sea_state", "clock_offset_s"), CASES)
def test_offset_is_estimated_and_compensated_to_the_synchronised_floor(
    layout: str, sea_state: int, clock_offset_s: float
) -> None:
    pre, mission = pair(layout, sea_state, clock_offset_s, seed=400 + sea_state)
    tau_true = -clock_offset_s
    model = calibrated(pre)
    assert abs(model.time_offset - tau_true) < TAU_TOLERANCE_S, model.time_offset
    floor = synchronised_floor(mission, tau_true)
    got = mission.rms_after_arcsec(mission.compensate(model))
    today = mission.rms_after_arcsec(mission.compensate(calibrated(pre, estimate=False)))
    assert got[1] <= ELEVATION_FLOOR_RATIO * floor[1], (got, floor)
    assert got[0] <= 1.01 * today[0], (got, today)  # azimuth: no worse than without it
    assert today[1] > got[1]  # the offset mattered: compensation without it leaves some


def test_no_offset_changes_nothing_and_is_found_within_its_sigma() -> None:
    within, relative = [], []
    for seed in range(12):
        pre, mission = pair("planned" if seed % 2 else "coastal", 3, 0.0, seed=500 + seed)
        settings = pre.settings
        with_tau = regress(pre.observations(), settings, pre.gps_epochs())
        without = regress(
            pre.observations(),
            dataclasses.replace(settings, estimate_time_offset=False),
            pre.gps_epochs(),
        )
        r = with_tau.result
        within.append(abs(r.time_offset_estimate) <= r.time_offset_stddev)
        assert abs(r.time_offset_estimate) <= 3 * r.time_offset_stddev
        assert with_tau.time_offset == 0.0 and r.time_offset_status == "not significant"
        a = r.errors.as_array()
        b = np.array(list(without.result.errors))
        relative.append(float(np.max(np.abs(a - b) / np.abs(b))))
        got = mission.rms_after_arcsec(mission.compensate(calibrated(pre)))
        before = mission.rms_after_arcsec(mission.compensate(calibrated(pre, estimate=False)))
        assert np.allclose(got, before, rtol=0.01)
    assert max(relative) < 0.01, relative  # the same numbers as without it, within 1 %
    assert 0.5 <= np.mean(within) <= 0.9, within  # ~68 % within one stated σ


def test_flat_sea_leaves_the_offset_undetermined_and_unapplied(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat = ShipResponse(roll_gain=0.1, pitch_gain=0.05, yaw_gain=0.05)
    bag = tmp_path / "flat"
    write_scenario_bag(
        simulate(
            kind="pre_mission",
            sea_state=1,
            duration_s=600.0,
            seed=61,
            response=flat,
            clock_offset_s=-0.004,
        ),
        bag,
    )
    status, record, err = regress_bag(
        capsys, bag, "--database-url", f"sqlite:///{tmp_path / 'r.db'}"
    )
    assert status == EXIT_OK, err
    assert record["time_offset"] == 0.0 and record["time_offset_stddev"] is None
    assert "time offset not determined" in record["message"]
    assert "not applied" in record["message"]


def test_an_offset_beyond_the_bound_is_a_clock_fault(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "late"
    write_scenario_bag(
        simulate(kind="pre_mission", sea_state=3, duration_s=400.0, seed=71, clock_offset_s=-0.08),
        bag,
    )
    status, record, _ = regress_bag(capsys, bag, "--database-url", f"sqlite:///{tmp_path / 'r.db'}")
    assert status == EXIT_FAILURE
    assert record["decision"] == "failed" and record["err_roll"] is None
    assert "+80." in record["message"] and "clock fault" in record["message"]
    with RegressionDatabase(f"sqlite:///{tmp_path / 'r.db'}") as db:
        assert db.list()[0].decision == "failed"


def test_a_jump_of_the_offset_between_attempts_is_reported() -> None:
    clock = [0.0]
    offsets = iter([(0.004, 1e-5), (0.0065, 1e-5)])
    stored: list[CalibrationRecord] = []

    def fake_regress(batches: object, /) -> RegressionEstimate:
        tau, sigma = next(offsets)
        return RegressionEstimate(
            errors=AttitudeErrors(1e-5, 1e-5, 1e-4),
            samples=10,
            time_offset=tau,
            time_offset_stddev=sigma,
        )

    def no_extrapolation(ks: float, power_on: float | None, /) -> Any:
        from theodolite_comp.errors import EstimationError

        raise EstimationError("none stored")

    machine: PreMission[list[int]] = PreMission(
        PreMissionConfig(
            tolerance_roll=1.0,
            tolerance_pitch=1.0,
            tolerance_heading=1.0,
            warm_up_s=0.0,
            min_samples=1,
            max_attempts=2,
            require_extrapolation=True,
            retry_delay_s=0.0,
        ),
        PreMissionWork(
            regress=fake_regress,
            sea_state=lambda b, /: SeaState(1.0, 1.0, 1.0, 8.0, 8.0, 8.0, "periodogram", 10),
            extrapolate=no_extrapolation,
            store=stored.append,
        ),
        PreMissionClock(lambda: clock[0], power_on_at=0.0),
    )
    machine.handle(Start())
    for _ in range(20):
        if machine.state.terminal:
            break
        clock[0] += 1.0
        if machine.wants_observations:
            machine.handle(Observation([1]))
        else:
            machine.handle(Tick())
    assert machine.state is State.FAILED
    (jump,) = machine.time_offset_warnings
    assert "+4.000 ms (attempt 1) to +6.500 ms (attempt 2)" in jump
    assert "check the time synchronisation" in jump
    assert any(jump in r.message for r in stored)
