"""The mission measures its own motion-correlated error (issue 20), against the truth.

Each case calibrates a 10 min pre-mission recording as configured and compensates a
5 min mission four ways (``in_mission_scenarios``): the constant model, the
calibration's terms as they are, the in-mission estimate offline (smoothed) and as
the node runs it (causal, judged after its first 2 minutes); every RMS is divided by
the mission's constant-bias floor (its own true mean attitude error). The full sweep
(sea states 2-5, moored and underway, both layouts, three seeds) is
``bench/bench_in_mission.py``; here a part of it, with the same thresholds:

* the failing family (a flexure whose phase to the roll is drawn per run): azimuth
  <= 0.8 of the floor offline and <= 0.85 live, elevation <= 1.0;
* errors that do follow the motion (the earlier forms): no worse than the
  calibration's terms by more than 0.05 of the floor;
* no motion error: <= 1.02; an object swaying 0.5 m at 12 s: <= 1.02 of the
  calibration's terms; a flat sea: the calibration's terms exactly, said so;
* the outputs' σ: 60-76 % of the errors within 1σ, 90-98 % within 2σ.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from in_mission_scenarios import InMissionCase, flexure_errors, run_in_mission_case
from motion_scenarios import NO_MOTION, error_model

from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.mission_motion import IN_MISSION, PRIOR_LITTLE_MOTION
from theodolite_comp.procedure.in_mission import CAUSAL, SMOOTHED
from theodolite_comp.simulation.error_model import ErrorModel, MotionError
from theodolite_comp.simulation.scenario import simulate
from theodolite_comp.simulation.targets import AircraftTrack

#: Issue 20's thresholds.
OFFLINE_AZIMUTH = 0.8
LIVE_AZIMUTH = 0.85
ELEVATION = 1.0
NO_WORSE = 0.05
NEUTRAL = 1.02


def _coverage_ok(case: InMissionCase, way: str) -> None:
    o = case.outcomes[way]
    for axis in (0, 1):
        assert 0.60 <= o.within_1sigma[axis] <= 0.76, (case.label, way, o)
        assert 0.90 <= o.within_2sigma[axis] <= 0.98, (case.label, way, o)


@pytest.mark.parametrize(
    ("sea_state", "underway", "layout"),
    [(2, False, "planned"), (3, True, "coastal"), (4, False, "coastal"), (5, True, "planned")],
)
def test_a_phase_changing_error_is_measured_in_the_mission(
    sea_state: int, underway: bool, layout: str
) -> None:
    case = run_in_mission_case(sea_state, 1000 * sea_state + 11, layout=layout, underway=underway)
    assert case.report.estimate.status == IN_MISSION, case.report.describe()
    assert case.ratio(SMOOTHED, 0) <= OFFLINE_AZIMUTH, case.line()
    assert case.ratio(CAUSAL, 0) <= LIVE_AZIMUTH, case.line()
    for way in (SMOOTHED, CAUSAL):
        assert case.ratio(way, 1) <= ELEVATION, case.line()
        _coverage_ok(case, way)


def test_the_family_defeats_the_calibrations_terms() -> None:
    """The cases are the failing ones: a relation fitted before the mission is wrong in it."""
    worse = 0
    for seed in (2011, 2021, 2031, 3021):
        case = run_in_mission_case(seed // 1000, seed, underway=True)
        worse += case.ratio("terms", 0) > case.ratio("constant", 0)
        assert case.ratio(SMOOTHED, 0) < min(case.ratio("terms", 0), case.ratio("constant", 0))
    assert worse >= 2


@pytest.mark.parametrize("form", ["swing", "rate", "acceleration", "delayed", "product"])
def test_errors_that_follow_the_motion_lose_nothing(form: str) -> None:
    case = run_in_mission_case(4, 704, errors=error_model(form))
    for way in (SMOOTHED, CAUSAL):
        for axis in (0, 1):
            assert case.ratio(way, axis) <= case.ratio("terms", axis) + NO_WORSE, case.line()


def test_no_motion_error_and_an_object_that_sways_of_its_own() -> None:
    for sea_state in (3, 5):
        plain = run_in_mission_case(sea_state, 800 + sea_state, errors=NO_MOTION)
        swaying = run_in_mission_case(
            sea_state,
            800 + sea_state,
            errors=ErrorModel(),  # the reference system's swing error: the terms are right
            aircraft=AircraftTrack(sway_m=(0.5, 0.0, 0.0), sway_period_s=12.0),
        )
        for way in (SMOOTHED, CAUSAL):
            for axis in (0, 1):
                assert plain.ratio(way, axis) <= NEUTRAL, plain.line()
                assert swaying.ratio(way, axis) <= NEUTRAL * swaying.ratio("terms", axis), (
                    swaying.line()
                )


def test_a_flat_sea_keeps_the_calibrations_terms_and_says_so() -> None:
    case = run_in_mission_case(1, 901, errors=flexure_errors(1))
    assert case.report.estimate.status == PRIOR_LITTLE_MOTION, case.report.describe()
    assert "too little motion" in "\n".join(case.report.describe())
    for axis in (0, 1):
        assert case.outcomes[SMOOTHED].rms[axis] == pytest.approx(
            case.outcomes["terms"].rms[axis], rel=1e-9
        )


def test_a_clock_offset_and_a_phase_change() -> None:
    """The calibration estimates the offset; the mission its own terms (and what remains of
    the offset's effect, through the rate terms)."""
    errors = flexure_errors(4)
    case = run_in_mission_case(4, 4041, errors=errors, clock_offset_s=-0.004)
    assert case.ratio(SMOOTHED, 0) <= OFFLINE_AZIMUTH, case.line()
    assert case.ratio(SMOOTHED, 1) <= ELEVATION, case.line()


def test_a_real_ships_motion() -> None:
    """The R/V Palmer's Seapath log drives both recordings (its swing: 1.5° of roll, 5.8° of
    pitch): the flexure of the family sized to it, the estimate works on a real ship's
    broadband motion too. (The recording's Ks differs between its two stretches; the
    constant bias does not follow Ks here, so that the floor is the terms' alone.)"""
    swing = simulate(kind="mission", duration_s=300.0, seed=6, motion_source="recorded")
    sea = swing.truth.sea_state
    r, p, h = (4.0 * ARCSEC, 3.0 * ARCSEC, 8.0 * ARCSEC)
    roll, pitch = math.radians(sea.swing_roll_deg), math.radians(sea.swing_pitch_deg)
    errors = dataclasses.replace(
        NO_MOTION,
        bias_per_ks=(0.0, 0.0, 0.0),
        bias_per_ks2=(0.0, 0.0, 0.0),
        motion=MotionError("flexure", (r / roll, p / pitch, h / roll)),
    )
    case = run_in_mission_case(2, 5, errors=errors, motion_source="recorded")
    assert case.report.estimate.status == IN_MISSION, case.report.describe()
    assert case.ratio(SMOOTHED, 0) <= OFFLINE_AZIMUTH, case.line()
    assert case.ratio(SMOOTHED, 1) <= ELEVATION, case.line()


def test_the_family_is_what_it_claims() -> None:
    """Its error is the same size at every sea state (gains scale with 1/the swing)."""
    for sea_state in (2, 5):
        model = flexure_errors(sea_state)
        assert model.motion.form == "flexure" and model.motion.phase_deg is None
        assert dataclasses.replace(model, motion=NO_MOTION.motion) == NO_MOTION
    assert flexure_errors(2).motion.gain[2] == pytest.approx(
        flexure_errors(5).motion.gain[2] * 3.98356 / 0.61508, rel=1e-3
    )


def test_a_long_mission_far_from_where_it_began() -> None:
    """30 min under way (three legs, two turns), 9 km from its start: the station's path,
    seen against a circling object, is the trend's, not an attitude error (it was, through
    the heave's column, when that took the station's position about the origin)."""
    plain = run_in_mission_case(3, 833, errors=NO_MOTION, mission_s=1800.0)
    swing = run_in_mission_case(3, 833, errors=ErrorModel(), mission_s=1800.0)
    flexure = run_in_mission_case(3, 3051, mission_s=1800.0)
    for way in (SMOOTHED, CAUSAL):
        for axis in (0, 1):
            assert plain.ratio(way, axis) <= NEUTRAL, plain.line()
            assert swing.ratio(way, axis) <= swing.ratio("terms", axis) + NO_WORSE, swing.line()
        assert flexure.ratio(way, 0) <= (OFFLINE_AZIMUTH if way == SMOOTHED else LIVE_AZIMUTH)
        assert flexure.ratio(way, 1) <= ELEVATION, flexure.line()
