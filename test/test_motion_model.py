"""Attitude errors that follow the motion, against floors from the simulator's truth (issue 15).

Scenarios with a motion-correlated part of every form the simulator offers
(``simulation.error_model.MotionError``: the swing, its rate, acceleration,
rectified and squared swing, the roll-pitch product, a delayed swing), sea
states 1-5, the planned and the coastal layout; a 10 min pre-mission
recording calibrated as configured (motion terms on), a 5 min mission at the
same sea state compensated with it. Held against (``motion_scenarios``):

* the **constant-bias floor** (the mission compensated with its own true mean
  error): never above 1.02 times it;
* the **ideal** (the floor of the same mission without its motion part):
  where the motion part is at least two thirds of the floor's RMS, at most
  0.8 times the floor. (Removing a part that is a fraction f of the floor's
  RMS leaves at best sqrt(1 - f²) of it: 0.8 needs f ≥ 0.6 even for a perfect
  model, so a third of the error could never give it.)
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from cli_runs import regress_bag
from motion_scenarios import DELAY_S, GAINS, NO_MOTION, MotionCase, error_model, run_case

from theodolite_comp.cli import EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.method.extrapolation import SimilarityKernel
from theodolite_comp.method.motion_terms import CANDIDATES
from theodolite_comp.procedure.regression_history import fit_extrapolation
from theodolite_comp.simulation.bag_output import write_scenario_bag
from theodolite_comp.simulation.error_model import MotionError
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp.simulation.sea_states import ShipResponse

#: Never above the constant-bias floor by more than this (issue 15).
NEVER_ABOVE = 1.02
#: Where the motion part is large enough, at most this times the floor (issue 15).
BELOW = 0.8
#: "Large enough": the motion part's share of the floor's RMS.
LARGE_SHARE = 2.0 / 3.0


def strong(form: str) -> MotionError:
    """Three times the reference gains: a motion part that dominates at sea states 3-5."""
    gains = tuple(3.0 * g for g in GAINS[form])
    return MotionError(form, gains, DELAY_S if form == "delayed" else 0.1)  # type: ignore[arg-type]


def check(case: MotionCase) -> None:
    for axis, name in ((0, "A"), (1, "E")):
        label = f"{case.form} ss{case.sea_state} {case.layout} {name}"
        ratio = case.ratio(axis)
        assert ratio <= NEVER_ABOVE, f"{label}: {ratio:.3f} of the floor; {case.terms}"
        if case.motion_share(axis) >= LARGE_SHARE:
            assert ratio <= BELOW, f"{label}: {ratio:.3f}, motion share {case.motion_share(axis)}"


@pytest.mark.parametrize("layout", ["planned", "coastal"])
@pytest.mark.parametrize("form", list(GAINS))
def test_every_form_at_every_sea_state_reaches_below_the_constant_floor(
    form: str, layout: str
) -> None:
    large = 0
    for sea_state in (1, 2, 3, 4, 5):
        for errors in (error_model(form), dataclasses.replace(NO_MOTION, motion=strong(form))):
            case = run_case(form, sea_state, layout, 60 + sea_state, errors=errors)
            check(case)
            large += int(min(case.motion_share(0), case.motion_share(1)) >= LARGE_SHARE)
    assert large >= 1, "the sweep must include cases where the motion part dominates"


def test_no_term_is_kept_without_a_motion_part() -> None:
    kept: list[str] = []
    for sea_state in (1, 2, 3, 4, 5):
        for layout in ("planned", "coastal"):
            for seed in (0, 1, 2):
                case = run_case("none", sea_state, layout, 700 + 10 * sea_state + seed)
                check(case)
                kept.extend(case.terms)
                assert case.verdicts.count("dropped") == len(CANDIDATES)
    assert kept == []


def test_the_reference_attitude_systems_swing_error_is_modelled() -> None:
    # The default error model's periodic part (Fig. 4: k_s·ΔR - k_a·R̈ on roll and pitch).
    for sea_state in (3, 5):
        case = run_case(
            "default", sea_state, "planned", 80 + sea_state, errors=NO_MOTION.__class__()
        )
        check(case)
        assert case.terms, case.verdicts
        assert case.ratio(1) < 0.97  # the elevation carries most of a roll/pitch error


def test_real_ship_motion_with_a_motion_part(tmp_path: Path) -> None:
    errors = dataclasses.replace(NO_MOTION, motion=strong("acceleration"))
    pre = simulate(
        kind="pre_mission", duration_s=600.0, seed=91, motion_source="recorded", errors=errors
    )
    mission = simulate(
        kind="mission", duration_s=600.0, seed=92, motion_source="recorded", errors=errors
    )
    from scenario_series import scenario_inputs

    from theodolite_comp.method.attitude_error import AttitudeErrorModel
    from theodolite_comp.procedure.calibration import regress

    p, m = scenario_inputs(pre), scenario_inputs(mission)
    result = regress(p.observations(), p.settings, p.gps_epochs()).result
    after = m.rms_after_arcsec(m.compensate(AttitudeErrorModel.from_estimate(result, "x")))
    floor = m.floor_rms_arcsec()
    assert result.motion_terms
    for a, f in zip(after, floor, strict=True):
        assert a <= NEVER_ABOVE * f
    assert after[1] < 0.9 * floor[1], (after, floor, result.motion_terms)


def test_flat_sea_terms_are_dropped_with_the_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    flat = ShipResponse(roll_gain=0.1, pitch_gain=0.05, yaw_gain=0.05)
    bag = tmp_path / "flat"
    errors = dataclasses.replace(NO_MOTION, motion=strong("swing"))
    write_scenario_bag(
        simulate(
            kind="pre_mission", sea_state=1, duration_s=600.0, seed=95, response=flat, errors=errors
        ),
        bag,
    )
    db = f"sqlite:///{tmp_path / 'r.db'}"
    status, record, err = regress_bag(capsys, bag, "--database-url", db)
    assert status == EXIT_OK, err
    assert record["motion"] is None
    lines = record["motion_selection"].splitlines()
    assert len(lines) == len(CANDIDATES) + 1
    undetermined = [x for x in lines if "dropped: not determined" in x]
    assert len(undetermined) >= len(CANDIDATES) // 2, record["motion_selection"]
    assert all("too little motion" in x for x in undetermined), record["motion_selection"]
    with RegressionDatabase(db) as store:
        stored = store.list()[0]
    assert stored.motion is None and stored.motion_selection == record["motion_selection"]


def test_a_campaign_carries_the_terms_to_another_sea_state(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Eq. 14 for the terms: a mission at sea state 5 compensated with the coefficients
    extrapolated from calibrations at sea states 2-4 (none made at 5)."""
    from scenario_series import scenario_inputs

    from theodolite_comp.method.attitude_error import AttitudeErrorModel
    from theodolite_comp.procedure.calibration import (
        conditions_of,
        record_from_outcome,
        regress,
        sea_state_of,
    )

    errors = dataclasses.replace(NO_MOTION, motion=strong("acceleration"))
    records = []
    for k, sea_state in enumerate((2, 3, 3, 4, 4)):
        s = scenario_inputs(
            simulate(
                kind="swing_table",
                sea_state=sea_state,
                duration_s=600.0,
                seed=120 + k,
                errors=errors,
            )
        )
        outcome = regress(s.observations(), s.settings, s.gps_epochs())
        conditions = conditions_of(
            sea_state_of(s.attitude), source="swing_table", power_on_s=1800.0
        )
        records.append(record_from_outcome(outcome, decision="accepted", conditions=conditions))
    assert all(r.motion is not None for r in records[2:])
    mission = scenario_inputs(
        simulate(kind="mission", sea_state=5, duration_s=300.0, seed=130, errors=errors)
    )
    ks = sea_state_of(mission.attitude).ks
    wt = fit_extrapolation(records, ks, 1800.0).estimate
    assert wt.motion is not None
    model = AttitudeErrorModel(
        wt.errors.roll, wt.errors.pitch, wt.errors.heading, calibration_id="wt", motion=wt.motion
    )
    constants = AttitudeErrorModel(
        wt.errors.roll, wt.errors.pitch, wt.errors.heading, calibration_id="c"
    )
    after = mission.rms_after_arcsec(mission.compensate(model))
    without = mission.rms_after_arcsec(mission.compensate(constants))
    floor = mission.floor_rms_arcsec()
    assert after[1] < 0.8 * floor[1], (after, floor)
    assert after[0] < without[0] and after[1] < without[1]
    assert np.all(np.isfinite(after))

    # db fit shows the same, each coefficient by Eq. 14 over the results with those terms.
    url = f"sqlite:///{tmp_path / 'campaign.db'}"
    with RegressionDatabase(url) as db:
        for r in records:
            db.store(r)
    capsys.readouterr()
    status = main(
        ["db", "fit", "--database-url", url, "--ks", f"{ks}", "--power-on", "1800.0", "--json"]
    )
    out, err = capsys.readouterr()
    assert status == EXIT_OK, err
    motion = json.loads(out)["motion"]
    kernel = SimilarityKernel()
    same = [r for r in records if r.motion is not None and r.motion.terms == wt.motion.terms]
    assert motion["terms"] == list(wt.motion.terms)
    w = np.array([kernel.weight(r.sea_state_ks, 1800.0, ks, 1800.0) for r in same])
    x = np.array([r.sea_state_ks for r in same])
    for k in range(len(motion["terms"])):
        y = np.array([r.motion.coefficients[k] for r in same])  # type: ignore[union-attr]
        if len(set(np.round(x, 9))) >= 3:
            expected = np.polyval(np.polyfit(x, y, 2, w=np.sqrt(w)), ks)
        else:
            expected = np.average(y, weights=w)
        assert np.isclose(motion["coefficients"][k], expected, rtol=1e-6), (k, motion)


def test_regress_motion_terms_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "swing"
    errors = dataclasses.replace(NO_MOTION, motion=strong("acceleration"))
    write_scenario_bag(
        simulate(kind="pre_mission", sea_state=4, duration_s=400.0, seed=97, errors=errors), bag
    )
    records = {}
    for terms in ("auto", "none", "roll:roll_accel,pitch:pitch_accel"):
        status, records[terms], err = regress_bag(
            capsys, bag, "--no-store", "--motion-terms", terms
        )
        assert status == EXIT_OK, err
    assert records["auto"]["motion"] is not None
    assert records["none"]["motion"] is None and records["none"]["motion_selection"] == ""
    chosen = records["roll:roll_accel,pitch:pitch_accel"]
    assert set(chosen["motion"]["terms"]) <= {"roll:roll_accel", "pitch:pitch_accel"}
    assert len(chosen["motion_selection"].splitlines()) == 3  # two candidates and the summary
    status, _, err = regress_bag(capsys, bag, "--no-store", "--motion-terms", "roll:yaw")
    assert status == 2
    assert "--motion-terms: motion_terms: 'roll:yaw' is not a term" in err
