"""Calibration on any target geometry (METHOD.md §4): ship-like scenarios, end to end.

Targets where the coast puts them (shore markers 1-2° up, GPS targets about
10° up, at no planned bearing), the ship moored or steaming, sea states 1-5,
the R/V Palmer's recorded motion, 1 % gross outliers. Every result is held
against the simulator's truth: the errors within 1.5″ of the true mean error,
and a mission compensated with them within 1.05x of the same mission
compensated with its own true mean error (the true-bias floor).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_runs import run_cli
from scenario_series import ScenarioInputs, scenario_inputs

from theodolite_comp.cli import EXIT_FAILURE, EXIT_OK
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import SegmentShortfallError
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.compensation import COMPENSATED
from theodolite_comp.method.segmented_regression import (
    SegmentOptions,
    fit_segments,
    fuse_segments,
)
from theodolite_comp.procedure.calibration import fusion_weights, merge_observations, regress
from theodolite_comp.simulation.bag_output import (
    PARAMETERS_FILE,
    TRUTH_DIR,
    read_truth,
    write_scenario_bag,
)
from theodolite_comp.simulation.error_model import ErrorModel
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp.simulation.sea_states import ShipResponse
from theodolite_comp.simulation.targets import SimTarget

#: Largest |estimate - true mean error| per axis, ″ (issue 9).
RECOVERY_ARCSEC = 1.5
#: Largest compensated mission RMS relative to its true-bias floor, per axis (issue 9).
FLOOR_RATIO = 1.05
PRE_S = 600.0
MISSION_S = 300.0


def heading_of(seed: int) -> float:
    """A mooring heading of its own per seed (deg)."""
    return float(np.random.default_rng(seed).uniform(0.0, 360.0))


def coastal(seed: int, sea_state: int, *, underway: bool = False, **extra: Any) -> ScenarioInputs:
    return scenario_inputs(
        simulate(
            kind="pre_mission",
            sea_state=sea_state,
            duration_s=PRE_S,
            seed=seed,
            layout="coastal",
            underway=underway,
            heading_deg=heading_of(seed),
            **extra,
        )
    )


def check_calibration(pre: ScenarioInputs, mission: ScenarioInputs) -> str:
    """Regress `pre` by auto and hold the result and the compensated mission to the truth."""
    outcome = regress(pre.observations(), pre.settings, pre.gps_epochs())
    r = outcome.result
    dev = (r.errors.as_array() - pre.true_mean_error()) / ARCSEC
    assert np.all(np.abs(dev) <= RECOVERY_ARCSEC), (r.estimator, dev)
    model = AttitudeErrorModel.from_estimate(r, "test")
    got = mission.rms_after_arcsec(mission.compensate(model))
    floor = mission.floor_rms_arcsec()
    raw = mission.rms_after_arcsec(mission.compensate(None))
    for axis, g, f, b in zip("AE", got, floor, raw, strict=True):
        assert g <= FLOOR_RATIO * f, f"{r.estimator} {axis}: {g:.2f}″ vs floor {f:.2f}″"
        assert b > g, f"{axis}: compensation must help ({b:.2f}″ before, {g:.2f}″ after)"
    return r.estimator


@pytest.mark.parametrize("underway", [False, True], ids=["moored", "underway"])
@pytest.mark.parametrize("sea_state", [1, 2, 3, 4, 5])
def test_unplanned_layouts_are_calibrated_to_the_floor(sea_state: int, underway: bool) -> None:
    estimators = set()
    for seed in (11, 12, 13):
        pre = coastal(seed, sea_state, underway=underway)
        # The paper's method alone cannot use this layout ...
        with pytest.raises(SegmentShortfallError):
            regress(pre.observations(), pre.settings, pre.gps_epochs(), estimator="segmented")
        mission = scenario_inputs(
            simulate(kind="mission", sea_state=sea_state, duration_s=MISSION_S, seed=seed)
        )
        # ... auto calibrates it anyway.
        estimators.add(check_calibration(pre, mission))
    assert "segmented" not in estimators


@pytest.mark.parametrize("seed", [21, 22])
def test_real_ship_motion_with_an_unplanned_layout(seed: int) -> None:
    pre = scenario_inputs(
        simulate(
            kind="pre_mission",
            duration_s=PRE_S,
            seed=seed,
            layout="coastal",
            motion_source="recorded",
        )
    )
    # The mission tracks the aircraft through the same stretch of the recording (same Ks).
    mission = scenario_inputs(
        simulate(kind="mission", duration_s=PRE_S, seed=seed, motion_source="recorded")
    )
    check_calibration(pre, mission)


def test_one_percent_gross_outliers_do_not_move_the_result() -> None:
    pre = coastal(31, 3)
    rng = np.random.default_rng(31)
    th = pre.theodolite
    bad = rng.choice(len(th), len(th) // 100, replace=False)
    azimuth = th.azimuth.copy()
    elevation = th.elevation.copy()
    azimuth[bad] = np.mod(
        azimuth[bad] + rng.choice([-1.0, 1.0], bad.size) * 300 * ARCSEC, 2 * np.pi
    )
    elevation[bad] += rng.choice([-1.0, 1.0], bad.size) * 300 * ARCSEC
    dirty = ScenarioInputs(
        pre.scenario,
        pre.settings,
        type(th)(th.stamp_ns, th.target_id, azimuth, elevation, th.frame_id),
        pre.attitude,
        pre.gps1,
        pre.gps2,
    )
    mission = scenario_inputs(simulate(kind="mission", sea_state=3, duration_s=MISSION_S, seed=31))
    assert check_calibration(dirty, mission) == "joint"


def test_planned_layout_keeps_the_papers_numbers() -> None:
    pre = scenario_inputs(simulate(kind="pre_mission", sea_state=3, duration_s=400.0, seed=5))
    obs_set, gps = pre.observations(), pre.gps_epochs()
    # The three errors alone: the paper's model (the clock offset, issue 11, held at 0 and
    # no motion terms, issue 15: this scenario's error has a part that follows the swing).
    settings = dataclasses.replace(pre.settings, estimate_time_offset=False, motion_terms="none")
    auto = regress(obs_set, settings, gps).result
    paper = regress(obs_set, settings, gps, estimator="segmented").result
    # Today's computation, by the paper's functions directly (Eq. 7-9 with Eq. 10-12 weights).
    segments = fit_segments(
        merge_observations(obs_set), SegmentOptions(min_samples=pre.settings.min_segment_samples)
    )
    weights, _ = fusion_weights(segments, pre.settings, gps)
    today = fuse_segments(
        segments,
        fusion_pitch=weights.fusion_pitch if weights else 0.5,
        fusion_roll=weights.fusion_roll if weights else 0.5,
    )
    expected = today.errors.as_tuple()
    assert auto.estimator == paper.estimator == "segmented"
    assert auto.errors.as_tuple() == expected
    assert paper.errors.as_tuple() == expected


def test_stated_standard_errors_are_honest() -> None:
    # After the settling (the paper observes then): the true mean error is then one number.
    devs, sigmas = [], []
    for seed in range(40):
        pre = coastal(100 + seed, 3, power_on_s=14400.0)
        r = regress(pre.observations(), pre.settings, pre.gps_epochs()).result
        devs.append(r.errors.as_array() - pre.true_mean_error())
        sigmas.append(np.array(r.sigmas))
    d, s = np.abs(np.array(devs)), np.array(sigmas)
    within_1 = float(np.mean(d <= s))
    within_2 = float(np.mean(d <= 2 * s))
    assert 0.58 <= within_1 <= 0.80, within_1  # ~68 % for a normal error
    assert within_2 >= 0.88, within_2  # ~95 %


def test_compensated_angles_carry_an_honest_standard_deviation() -> None:
    pre = coastal(41, 1, power_on_s=14400.0)
    mission = scenario_inputs(
        simulate(kind="mission", sea_state=1, duration_s=MISSION_S, seed=41, power_on_s=14400.0)
    )
    r = regress(pre.observations(), pre.settings, pre.gps_epochs()).result
    batch = mission.compensate(AttitudeErrorModel.from_estimate(r, "test"))
    rms = mission.rms_after_arcsec(batch)
    stated = batch.result.azimuth_stddev / ARCSEC, batch.result.elevation_stddev / ARCSEC
    for axis, actual, sd in zip("AE", rms, stated, strict=True):
        predicted = float(np.sqrt(np.mean(sd * sd)))
        assert 0.75 <= actual / predicted <= 1.33, f"{axis}: {actual:.2f}″ vs σ {predicted:.2f}″"
    raw = mission.compensate(None).result
    assert np.all(raw.azimuth_stddev > batch.result.azimuth_stddev)  # the bounds, not a fit


# -- through the command line, on bags ---------------------------------------------------


def test_regress_and_compensate_a_coastal_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pre, mission = tmp_path / "pre", tmp_path / "mission"
    write_scenario_bag(
        simulate(
            kind="pre_mission",
            sea_state=2,
            duration_s=PRE_S,
            seed=51,
            layout="coastal",
            heading_deg=heading_of(51),
        ),
        pre,
    )
    write_scenario_bag(
        simulate(kind="mission", sea_state=2, duration_s=MISSION_S, seed=51), mission
    )
    config = pre / TRUTH_DIR / PARAMETERS_FILE
    db = f"sqlite:///{tmp_path / 'r.db'}"
    status, out, err = run_cli(
        capsys, "regress", pre, "--config", config, "--database-url", db, "--json", "-", "--quiet"
    )
    assert status == EXIT_OK, err
    result = json.loads(out)
    assert result["estimator"] == "joint"
    names = ["err_roll", "err_pitch", "err_heading", "time_offset"]
    assert result["covariance"]["parameters"] == names  # the clock offset too (none simulated)
    assert result["time_offset"] == 0.0  # estimated within 3σ of none: not applied
    assert 0.0 < result["time_offset_stddev"] < 1e-3 and "within 3σ of none" in result["message"]
    corr = np.array(result["covariance"]["correlation"], dtype=float)
    assert np.allclose(np.diag(corr), 1.0)
    assert result["condition_number"] > 1.0
    truth, _ = read_truth(pre)
    np.testing.assert_allclose(
        [result[k] / ARCSEC for k in ("err_roll", "err_pitch", "err_heading")],
        truth["truth"]["mean_error_arcsec"],
        atol=RECOVERY_ARCSEC,
    )
    assert "estimator: joint" in err and "correlations ErrR-ErrP" in err
    with RegressionDatabase(db) as database:
        stored = database.get(result["calibration_id"])
    assert stored.estimator == "joint" and stored.covariance is not None
    assert stored.covariance.to_json_dict()["matrix"] == result["covariance"]["matrix"]

    status, out, err = run_cli(
        capsys,
        "regress",
        pre,
        "--config",
        config,
        "--estimator",
        "segmented",
        "--no-store",
        "--quiet",
    )
    assert status == EXIT_FAILURE
    assert "segmented regression (Eq. 8) cannot estimate every parameter" in err

    out_bag = tmp_path / "compensated"
    status, out, err = run_cli(
        capsys,
        "compensate",
        mission,
        "--config",
        config,
        "--database-url",
        db,
        "--out",
        out_bag,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    with BagReader(out_bag) as reader:
        msgs = [m.message for m in reader.messages([COMPENSATED_TOPIC])]
    stddev = np.array([(m.azimuth_stddev, m.elevation_stddev) for m in msgs]) / ARCSEC
    compensated = np.array([m.status == COMPENSATED for m in msgs])
    assert compensated.mean() > 0.99  # (an epoch the clock offset moves off the record: INVALID)
    assert np.all((stddev[compensated] > 0.5) & (stddev[compensated] < 10.0))
    assert np.all(np.isnan(stddev[~compensated]))


def test_undetermined_geometry_is_refused_with_the_headings_that_would_help(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Every target on one bearing, near the horizon, and no motion: ErrR and ErrP mix.
    still = ShipResponse(roll_gain=0.0, pitch_gain=0.0, yaw_gain=0.0, heave_gain=0.0)
    lat, lon = 30.0, 122.0
    targets = tuple(
        SimTarget(
            f"M{k + 1}",
            "marker",
            lat + d * math.cos(math.radians(40.0)),
            lon + d * math.sin(math.radians(40.0)) / math.cos(math.radians(lat)),
            h,
        )
        for k, (d, h) in enumerate(((0.08, 180.0), (0.12, 300.0)))
    )
    bag = tmp_path / "still"
    write_scenario_bag(
        simulate(
            kind="pre_mission",
            sea_state=1,
            duration_s=300.0,
            seed=61,
            targets=targets,
            response=still,
            heading_deg=10.0,
        ),
        bag,
    )
    db = f"sqlite:///{tmp_path / 'r.db'}"
    status, out, _ = run_cli(
        capsys,
        "regress",
        bag,
        "--config",
        bag / TRUTH_DIR / PARAMETERS_FILE,
        "--database-url",
        db,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_FAILURE
    record = json.loads(out)
    assert record["decision"] == "failed"
    assert record["err_roll"] is None and record["err_pitch"] is None  # no number
    message = record["message"]
    assert "do not determine" in message and ("ErrR" in message or "ErrP" in message)
    assert "turn to" in message and "to fill ErrP_E with M1" in message
    assert "to fill ErrR_E with M" in message
    with RegressionDatabase(db) as database:
        (stored,) = database.list()
    assert stored.decision == "failed" and math.isnan(stored.err_roll)


def test_one_sided_calibration_says_so_everywhere(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    planned = simulate(kind="pre_mission", sea_state=3, duration_s=1.0, seed=71).targets
    keep = tuple(t for t in planned if t.segment != "ErrP_A")  # no target for ErrP_A
    bag = tmp_path / "one_sided"
    # No motion-correlated error: the constant model, so the paper's one-sided form (with
    # one, the motion terms kept would make it a joint fit, issue 15).
    still = dataclasses.replace(ErrorModel(), periodic_scale=0.0, periodic_accel_s2=0.0)
    write_scenario_bag(
        simulate(
            kind="pre_mission", sea_state=3, duration_s=PRE_S, seed=71, targets=keep, errors=still
        ),
        bag,
    )
    db = f"sqlite:///{tmp_path / 'r.db'}"
    status, out, err = run_cli(
        capsys,
        "regress",
        bag,
        "--config",
        bag / TRUTH_DIR / PARAMETERS_FILE,
        "--database-url",
        db,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    result = json.loads(out)
    assert result["estimator"] == "roll=segmented pitch=one-sided:E heading=segmented"
    assert result["fusion_pitch"] == 0.0
    assert result["err_pitch_from_azimuth"] is None
    assert "ErrP one-sided (Eq. 9 with ∂P = 0)" in result["message"]
    truth, _ = read_truth(bag)
    np.testing.assert_allclose(
        [result[k] / ARCSEC for k in ("err_roll", "err_pitch", "err_heading")],
        truth["truth"]["mean_error_arcsec"],
        atol=RECOVERY_ARCSEC,
    )
    with RegressionDatabase(db) as database:
        assert database.get(result["calibration_id"]).estimator == result["estimator"]


def test_plan_says_what_the_targets_fill_and_which_headings_fill_the_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = tmp_path / "coast"
    scenario = simulate(kind="pre_mission", duration_s=30.0, seed=81, layout="coastal")
    write_scenario_bag(scenario, bag)
    config = bag / TRUTH_DIR / PARAMETERS_FILE
    status, out, err = run_cli(
        capsys,
        "plan",
        "--config",
        config,
        "--heading",
        "45",
        "--position",
        "30,122,15",
        "--json",
        "-",
        "--plot",
        tmp_path / "plan.png",
    )
    assert status == EXIT_OK, err
    plan = json.loads(out)
    assert {t["target_id"] for t in plan["targets"]} == {t.target_id for t in scenario.targets}
    assert plan["determined"] is True
    assert all(s is not None and s < 3.0 for s in plan["joint_sigma_arcsec"])
    # Each advised heading puts that target's deck azimuth on a sector edge-to-edge.
    for segment, advice in plan["headings_to_fill"].items():
        assert segment in plan["missing_segments"]
        for entry in advice:
            target = next(t for t in plan["targets"] if t["target_id"] == entry["target_id"])
            for start, end in entry["headings_deg"]:
                mid = (start + ((end - start) % 360.0) / 2.0) % 360.0
                deck = (target["azimuth_deg"] - mid) % 180.0  # level deck: A = CA - H
                if segment == "ErrP_E":
                    assert min(deck, 180.0 - deck) < 1.2
                if segment == "ErrR_E":
                    assert abs(deck - 90.0) < 1.2
    assert "segments filled" in err and "turn to" in err
    assert (tmp_path / "plan.png").stat().st_size > 10_000
    # From the bag's own GPS fixes instead of a position: the same plan.
    status, out2, _ = run_cli(
        capsys, "plan", "--config", config, "--heading", "45", "--bag", bag, "--json", "-"
    )
    assert status == EXIT_OK
    assert json.loads(out2)["missing_segments"] == plan["missing_segments"]


def test_plan_exits_1_when_the_geometry_determines_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = tmp_path / "one.yaml"
    config.write_text(
        "/**:\n  ros__parameters:\n"
        "    lever_arm_gps1: [12.0, 4.0, -1.5]\n    lever_arm_gps2: [-18.0, 4.5, 2.0]\n"
        '    target_ids: ["M1"]\n    target_latitudes: [30.1]\n'
        "    target_longitudes: [122.1]\n    target_heights: [200.0]\n"
        '    database_url: "sqlite:///x.db"\n',
        encoding="utf-8",
    )
    status, out, err = run_cli(
        capsys, "plan", "--config", config, "--heading", "10", "--position", "30,122,15"
    )
    assert status == EXIT_FAILURE
    assert "does NOT determine every error" in out
    status, _, err = run_cli(
        capsys, "plan", "--config", config, "--heading", "10", "--position", "x"
    )
    assert status == 2 and "--position: expected LAT,LON,H" in err
