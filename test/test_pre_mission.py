"""The pre-mission state machine, every transition, on a fake clock."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import DatabaseError, EstimationError, InputError, TransitionError
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.method.sea_state import SeaState, estimate_sea_state
from theodolite_comp.procedure.attempt_records import RegressionEstimate
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.procedure.pre_mission import (
    TRANSITIONS,
    Abort,
    Observation,
    PreMission,
    PreMissionClock,
    PreMissionConfig,
    PreMissionWork,
    Start,
    State,
    Tick,
)

ARCSEC = math.radians(1.0 / 3600.0)
TOL = 5.0 * ARCSEC
WARM_UP = 600.0
RETRY = 300.0
TIMEOUT = 900.0
MIN_SAMPLES = 100

Batch = list[float]


class FakeClock:
    """Seconds that move only when told."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def estimate(
    roll: float, pitch: float, heading: float, *, se: float | None = None
) -> RegressionEstimate:
    return RegressionEstimate(
        errors=AttitudeErrors(roll * ARCSEC, pitch * ARCSEC, heading * ARCSEC),
        samples=MIN_SAMPLES,
        fusion_roll=0.6,
        fusion_pitch=0.5,
        rms_azimuth_before=30 * ARCSEC,
        rms_elevation_before=20 * ARCSEC,
        rms_azimuth_after=8 * ARCSEC,
        rms_elevation_after=4 * ARCSEC,
        err_roll_stddev=se,
        err_pitch_stddev=se,
        err_heading_stddev=se,
        err_pitch_from_azimuth=pitch * ARCSEC,
        samples_pitch_from_azimuth=30,
    )


def wt(roll: float, pitch: float, heading: float, ks: float = 0.76) -> ExtrapolatedErrors:
    return ExtrapolatedErrors(
        ks=ks,
        errors=AttitudeErrors(roll * ARCSEC, pitch * ARCSEC, heading * ARCSEC),
        stddev=AttitudeErrors(2 * ARCSEC, 2 * ARCSEC, 3 * ARCSEC),
        outside_range=False,
        points=6,
    )


SEA = SeaState(
    ks=0.76,
    swing_roll_deg=0.5,
    swing_pitch_deg=0.3,
    period_s=9.0,
    roll_period_s=9.0,
    pitch_period_s=9.0,
    method="periodogram",
    samples=MIN_SAMPLES,
)


@dataclass
class Fakes:
    """The injected work, scripted per attempt."""

    regressions: list[RegressionEstimate | Exception] = field(default_factory=list)
    extrapolation: ExtrapolatedErrors | Exception = field(
        default_factory=lambda: EstimationError("Eq. 14 needs results at 3 distinct Ks")
    )
    sea: SeaState | Exception = SEA
    stored: list[CalibrationRecord] = field(default_factory=list)
    store_error: bool = False
    regress_calls: int = 0
    extrapolate_calls: list[tuple[float, float | None]] = field(default_factory=list)
    rescored: list[tuple[float, float, float]] = field(default_factory=list)

    def regress(self, batches: Sequence[Batch]) -> RegressionEstimate:
        assert sum(len(b) for b in batches) >= MIN_SAMPLES
        result = self.regressions[min(self.regress_calls, len(self.regressions) - 1)]
        self.regress_calls += 1
        if isinstance(result, Exception):
            raise result
        return result

    def sea_state(self, batches: Sequence[Batch]) -> SeaState:
        if isinstance(self.sea, Exception):
            raise self.sea
        return self.sea

    def extrapolate(self, ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        self.extrapolate_calls.append((ks, power_on_s))
        if isinstance(self.extrapolation, Exception):
            raise self.extrapolation
        return self.extrapolation

    def store(self, record: CalibrationRecord) -> None:
        if self.store_error:
            raise DatabaseError("cannot reach the regression database sqlite:///x.db")
        self.stored.append(record)

    def rescore(
        self, batches: Sequence[Batch], errors: AttitudeErrors, /, motion: object = None
    ) -> tuple[float, float]:
        self.rescored.append(errors.as_tuple())
        return (7 * ARCSEC, 3 * ARCSEC)


def config(**overrides: object) -> PreMissionConfig:
    values: dict[str, object] = {
        "tolerance_roll": TOL,
        "tolerance_pitch": TOL,
        "tolerance_heading": 2 * TOL,
        "warm_up_s": WARM_UP,
        "min_samples": MIN_SAMPLES,
        "observe_timeout_s": TIMEOUT,
        "retry_delay_s": RETRY,
        "max_attempts": 3,
        "ship_id": "ship-1",
        "device_id": "theo-A",
        "sea_state": 1,
    }
    values.update(overrides)
    return PreMissionConfig(**values)  # type: ignore[arg-type]


def machine(
    fakes: Fakes, clock: FakeClock, *, deadline: float | None = None, **overrides: object
) -> PreMission[Batch]:
    counter = iter(range(1, 1000))
    return PreMission(
        config(**overrides),
        PreMissionWork(
            regress=fakes.regress,
            sea_state=fakes.sea_state,
            extrapolate=fakes.extrapolate,
            store=fakes.store,
            rescore=fakes.rescore,
        ),
        PreMissionClock(
            clock,
            power_on_at=clock.now,
            deadline=deadline,
            wall_clock_ns=lambda: 1_700_000_000_000_000_000 + int(clock.now * 1e9),
        ),
        new_id=lambda: f"id-{next(counter)}",
    )


def to_observe(pm: PreMission[Any], clock: FakeClock) -> None:
    assert pm.handle(Start()) is State.WARM_UP
    clock.advance(WARM_UP)
    assert pm.handle(Tick()) is State.OBSERVE


def one_attempt(pm: PreMission[Batch], clock: FakeClock) -> State:
    """Observe enough, regress, check; return the state after the check."""
    assert pm.state is State.OBSERVE
    assert pm.handle(Observation([0.0] * MIN_SAMPLES)) is State.REGRESS
    clock.advance(1.0)
    state = pm.handle(Tick())
    if state is State.CHECK:
        clock.advance(1.0)
        state = pm.handle(Tick())
    return state


def retry(pm: PreMission[Batch], clock: FakeClock) -> None:
    assert pm.state is State.WAIT
    clock.advance(RETRY - 1.0)
    assert pm.handle(Tick()) is State.WAIT
    clock.advance(1.0)
    assert pm.handle(Tick()) is State.OBSERVE


# -- the paths --------------------------------------------------------------------------


def test_accepted_on_the_first_attempt() -> None:
    clock, fakes = (
        FakeClock(),
        Fakes(regressions=[estimate(10, -8, 40)], extrapolation=wt(12, -6, 45)),
    )
    pm = machine(fakes, clock)
    assert pm.state is State.IDLE
    assert pm.progress == 0.0
    assert pm.handle(Start()) is State.WARM_UP
    clock.advance(WARM_UP / 2)
    assert pm.handle(Tick()) is State.WARM_UP
    assert pm.progress == pytest.approx(0.1)
    clock.advance(WARM_UP / 2)
    assert pm.handle(Tick()) is State.OBSERVE
    assert pm.attempt == 1
    assert pm.wants_observations
    assert pm.handle(Observation([0.0] * 40)) is State.OBSERVE
    assert pm.samples == 40
    assert pm.handle(Observation([0.0] * 60)) is State.REGRESS
    assert pm.handle(Tick()) is State.CHECK
    assert pm.handle(Tick()) is State.ACCEPTED
    assert pm.progress == 1.0

    assert [r.decision for r in fakes.stored] == ["accepted"]
    record = fakes.stored[0]
    assert pm.outcome == record
    assert (record.err_roll, record.err_pitch, record.err_heading) == (
        10 * ARCSEC,
        -8 * ARCSEC,
        40 * ARCSEC,
    )
    assert record.sea_state_ks == 0.76
    assert record.conditions.power_on_s == pytest.approx(WARM_UP)
    assert record.conditions.source == "pre_mission"
    assert record.conditions.swing_period_s == 9.0
    assert record.samples_pitch_from_azimuth == 30
    assert "agrees with the extrapolation" in record.message
    [(ks, power_on_s)] = fakes.extrapolate_calls
    assert ks == 0.76
    assert power_on_s == pytest.approx(WARM_UP)
    assert [(t.source, t.event, t.target) for t in pm.history if t.source is not t.target] == [
        (State.IDLE, "Start", State.WARM_UP),
        (State.WARM_UP, "Tick", State.OBSERVE),
        (State.OBSERVE, "Observation", State.REGRESS),
        (State.REGRESS, "Tick", State.CHECK),
        (State.CHECK, "Tick", State.ACCEPTED),
    ]


def test_disagreement_waits_and_retries_then_accepts() -> None:
    fakes = Fakes(
        regressions=[estimate(30, -8, 40), estimate(11, -7, 42)], extrapolation=wt(12, -6, 45)
    )
    clock = FakeClock()
    pm = machine(fakes, clock)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT
    assert "disagrees" in pm.message
    assert "|ΔR| = 18.0″" in pm.message
    retry(pm, clock)
    assert pm.attempt == 2
    assert pm.samples == 0
    assert one_attempt(pm, clock) is State.ACCEPTED

    assert [r.decision for r in fakes.stored] == ["failed", "accepted"]
    rejected = fakes.stored[0]
    assert rejected.err_roll == 30 * ARCSEC  # kept, so that it joins the next Eq. 14 fit
    assert "attempt 1 of 3" in rejected.message
    assert pm.outcome is fakes.stored[1]
    assert fakes.stored[1].err_roll == 11 * ARCSEC


def test_exhausted_attempts_blend_by_eq_15() -> None:
    fj = [estimate(30, -8, 40, se=1.0), estimate(31, -9, 41, se=1.0), estimate(29, -20, 60, se=1.0)]
    extrapolated = wt(12, -6, 45)
    fakes = Fakes(regressions=list(fj), extrapolation=extrapolated)
    clock = FakeClock()
    pm = machine(fakes, clock)
    to_observe(pm, clock)
    progress = [pm.progress]
    for attempt in (1, 2):
        assert one_attempt(pm, clock) is State.WAIT
        progress.append(pm.progress)
        retry(pm, clock)
        progress.append(pm.progress)
        assert pm.attempt == attempt + 1
    assert one_attempt(pm, clock) is State.BLENDED
    progress.append(pm.progress)
    assert progress == sorted(progress)
    assert progress[-1] == 1.0

    assert [r.decision for r in fakes.stored] == ["failed", "failed", "failed", "blended"]
    blended = fakes.stored[-1]
    assert pm.outcome == blended
    last = fj[-1]
    # Eq. 15, by hand: 0.8·fj + 0.2·wt with fj the latest observation.
    assert blended.err_roll == pytest.approx(
        0.8 * last.errors.roll + 0.2 * extrapolated.errors.roll
    )
    assert blended.err_pitch == pytest.approx(
        0.8 * last.errors.pitch + 0.2 * extrapolated.errors.pitch
    )
    assert blended.err_heading == pytest.approx(
        0.8 * last.errors.heading + 0.2 * extrapolated.errors.heading
    )
    assert blended.err_roll == pytest.approx((0.8 * 29 + 0.2 * 12) * ARCSEC, rel=1e-12)
    assert blended.err_heading_stddev == pytest.approx(math.hypot(0.8 * 1.0, 0.2 * 3 * ARCSEC))
    assert blended.rms_azimuth_before == last.rms_azimuth_before
    assert (blended.rms_azimuth_after, blended.rms_elevation_after) == (7 * ARCSEC, 3 * ARCSEC)
    assert fakes.rescored == [(blended.err_roll, blended.err_pitch, blended.err_heading)]
    assert "attempts exhausted" in blended.message
    assert "Eq. 15" in blended.message


def test_blend_weight_is_configurable() -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=1, fj_weight=0.5)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.BLENDED
    assert pm.outcome is not None
    assert pm.outcome.err_roll == pytest.approx(20 * ARCSEC)


def test_every_regression_failing_gives_extrapolated() -> None:
    fakes = Fakes(
        regressions=[EstimationError("segment ErrP_A: 3 usable samples, 20 needed")],
        extrapolation=wt(12, -6, 45),
    )
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=2)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT
    assert "regression failed: segment ErrP_A" in pm.message
    retry(pm, clock)
    assert one_attempt(pm, clock) is State.EXTRAPOLATED

    assert [r.decision for r in fakes.stored] == ["failed", "failed", "extrapolated"]
    assert math.isnan(fakes.stored[0].err_roll)
    outcome = fakes.stored[-1]
    assert (outcome.err_roll, outcome.err_pitch, outcome.err_heading) == (
        12 * ARCSEC,
        -6 * ARCSEC,
        45 * ARCSEC,
    )
    assert outcome.err_heading_stddev == 3 * ARCSEC
    assert outcome.sea_state_ks == 0.76
    assert math.isnan(outcome.fusion_roll)
    assert "extrapolated only" in outcome.message


def test_no_observation_and_no_extrapolation_fails() -> None:
    fakes = Fakes(regressions=[estimate(0, 0, 0)])
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=2)
    to_observe(pm, clock)
    assert pm.handle(Observation([0.0] * 10)) is State.OBSERVE
    clock.advance(TIMEOUT - 1.0)
    assert pm.handle(Tick()) is State.OBSERVE
    clock.advance(1.0)
    assert pm.handle(Tick()) is State.WAIT
    assert "no observation possible: 10 of 100 samples in 900 s" in pm.message
    retry(pm, clock)
    clock.advance(TIMEOUT)
    assert pm.handle(Tick()) is State.FAILED

    assert fakes.regress_calls == 0
    assert [r.decision for r in fakes.stored] == ["failed", "failed", "failed"]
    outcome = fakes.stored[-1]
    assert pm.outcome == outcome
    assert (
        "no regression, and no sea state (Ks) to extrapolate the stored results to"
        in outcome.message
    )
    assert outcome.samples == 0


def test_no_observation_with_expected_ks_but_no_extrapolation_fails_with_the_reason() -> None:
    fakes = Fakes()
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=1, expected_ks=1.2)
    to_observe(pm, clock)
    clock.advance(TIMEOUT)
    assert pm.handle(Tick()) is State.FAILED
    [(ks, power_on_s)] = fakes.extrapolate_calls
    assert ks == 1.2
    assert power_on_s == pytest.approx(WARM_UP + TIMEOUT)
    assert "no extrapolation (Eq. 14 needs results at 3 distinct Ks)" in pm.message


def test_no_extrapolation_accepts_unchecked() -> None:
    fakes = Fakes(regressions=[estimate(10, -8, 40)])
    clock = FakeClock()
    pm = machine(fakes, clock)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.ACCEPTED
    assert pm.outcome is not None
    assert "accepted unchecked" in pm.outcome.message
    assert "3 distinct Ks" in pm.outcome.message


def test_no_extrapolation_with_require_extrapolation_fails() -> None:
    fakes = Fakes(regressions=[estimate(10, -8, 40)])
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=2, require_extrapolation=True)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT
    assert "cannot check: no extrapolation" in pm.message
    retry(pm, clock)
    assert one_attempt(pm, clock) is State.FAILED
    assert [r.decision for r in fakes.stored] == ["failed", "failed", "failed"]
    assert "could not be checked or blended" in fakes.stored[-1].message
    assert math.isnan(fakes.stored[-1].err_roll)


def test_extrapolation_appearing_later_is_used_for_the_blend() -> None:
    """Stored attempts join the fit: an extrapolation may exist only by the end."""

    class LateExtrapolation(Fakes):
        def extrapolate(self, ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
            self.extrapolate_calls.append((ks, power_on_s))
            if len(self.extrapolate_calls) <= 2:  # the two checks
                raise EstimationError("have 2 distinct Ks")
            return wt(10, 1, 1)

    fakes = LateExtrapolation(regressions=[estimate(30, 0, 0)])
    clock = FakeClock()
    pm = machine(fakes, clock, max_attempts=2, require_extrapolation=True)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT
    retry(pm, clock)
    assert one_attempt(pm, clock) is State.BLENDED
    assert len(fakes.extrapolate_calls) == 3
    assert pm.outcome is not None
    assert pm.outcome.err_roll == pytest.approx((0.8 * 30 + 0.2 * 10) * ARCSEC)


def test_sea_state_failure_falls_back_on_the_expected_ks() -> None:
    fakes = Fakes(
        regressions=[estimate(10, -8, 40)],
        extrapolation=wt(11, -8, 41, ks=0.9),
        sea=EstimationError("segment too short"),
    )
    clock = FakeClock()
    pm = machine(fakes, clock, expected_ks=0.9)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.ACCEPTED
    assert fakes.extrapolate_calls[0][0] == 0.9
    assert pm.outcome is not None
    assert pm.outcome.sea_state_ks == 0.9
    assert pm.outcome.conditions.swing_roll_deg is None
    assert "Ks not measured (segment too short), expected Ks 0.9 used" in pm.outcome.message


# -- deadlines --------------------------------------------------------------------------


def test_deadline_during_warm_up_extrapolates_at_the_expected_ks() -> None:
    fakes = Fakes(extrapolation=wt(12, -6, 45, ks=1.1))
    clock = FakeClock()
    pm = machine(fakes, clock, deadline=clock.now + 100.0, expected_ks=1.1)
    pm.handle(Start())
    clock.advance(99.0)
    assert pm.handle(Tick()) is State.WARM_UP
    clock.advance(1.0)
    assert pm.handle(Tick()) is State.EXTRAPOLATED
    assert pm.attempt == 0
    outcome = fakes.stored[-1]
    assert outcome.decision == "extrapolated"
    assert outcome.sea_state_ks == 1.1
    assert "deadline came during the warm-up" in outcome.message


def test_deadline_while_waiting_blends() -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = machine(fakes, clock, deadline=clock.now + WARM_UP + 2.0 + RETRY + 50.0)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT  # time is left for a retry: 2 + 300 < 352
    clock.advance(RETRY)
    assert pm.handle(Tick()) is State.OBSERVE
    clock.advance(50.0)
    assert pm.handle(Tick()) is State.BLENDED
    assert "deadline came while attempt 2 observed" in pm.message


def test_no_time_to_retry_finalizes_at_once() -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = machine(fakes, clock, deadline=clock.now + WARM_UP + 100.0)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.BLENDED
    assert "no time to retry" in pm.message


def test_deadline_in_wait_state() -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = machine(fakes, clock, deadline=clock.now + WARM_UP + 2.0 + RETRY + 1.0)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.WAIT
    clock.advance(RETRY + 1.0)  # past the deadline before the retry began
    assert pm.handle(Tick()) is State.BLENDED
    assert "deadline came while waiting" in pm.message


# -- abort, illegal events, storage trouble ---------------------------------------------


def drive_to(state: State, fakes: Fakes, clock: FakeClock) -> PreMission[Batch]:
    pm = machine(fakes, clock)
    if state is State.IDLE:
        return pm
    pm.handle(Start())
    if state is State.WARM_UP:
        return pm
    clock.advance(WARM_UP)
    pm.handle(Tick())
    if state is State.OBSERVE:
        return pm
    pm.handle(Observation([0.0] * MIN_SAMPLES))
    if state is State.REGRESS:
        return pm
    pm.handle(Tick())
    if state is State.CHECK:
        return pm
    pm.handle(Tick())
    assert pm.state is state
    return pm


@pytest.mark.parametrize(
    "state",
    [State.IDLE, State.WARM_UP, State.OBSERVE, State.REGRESS, State.CHECK, State.WAIT],
)
def test_abort_from_every_live_state(state: State) -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = drive_to(state, fakes, clock)
    assert pm.state is state
    stored = len(fakes.stored)
    assert pm.handle(Abort("operator pressed stop")) is State.ABORTED
    assert pm.message == "operator pressed stop"
    assert len(fakes.stored) == stored
    assert pm.progress == 1.0
    for event in (Tick(), Start(), Abort(), Observation([1.0])):
        with pytest.raises(TransitionError, match="not accepted in state 'aborted'"):
            pm.handle(event)


@pytest.mark.parametrize(
    ("state", "event"),
    [
        (State.IDLE, Tick()),
        (State.IDLE, Observation([1.0])),
        (State.WARM_UP, Start()),
        (State.WARM_UP, Observation([1.0])),
        (State.OBSERVE, Start()),
        (State.REGRESS, Observation([1.0])),
        (State.CHECK, Start()),
        (State.WAIT, Observation([1.0])),
        (State.ACCEPTED, Tick()),
    ],
)
def test_illegal_events_raise_and_change_nothing(state: State, event: object) -> None:
    fakes = Fakes(regressions=[estimate(30, 0, 0)], extrapolation=wt(10, 0, 0))
    if state is State.ACCEPTED:
        fakes.regressions = [estimate(10, 0, 0)]
    pm = drive_to(state, fakes, FakeClock())
    history = len(pm.history)
    with pytest.raises(
        TransitionError, match=f"{type(event).__name__} is not accepted in state '{state.value}'"
    ):
        pm.handle(event)  # type: ignore[arg-type]
    assert pm.state is state
    assert len(pm.history) == history


def test_transition_table_is_complete() -> None:
    for state in State:
        events = {e for s, e in TRANSITIONS if s is state}
        if state.terminal:
            assert events == set(), state
        else:
            assert Abort in events, state
    assert {s for s, e in TRANSITIONS if e is Observation} == {State.OBSERVE}


def test_store_failure_keeps_the_record_and_goes_on() -> None:
    fakes = Fakes(
        regressions=[estimate(10, -8, 40)], extrapolation=wt(10, -8, 40), store_error=True
    )
    clock = FakeClock()
    pm = machine(fakes, clock)
    to_observe(pm, clock)
    assert one_attempt(pm, clock) is State.ACCEPTED
    assert fakes.stored == []
    assert len(pm.unstored) == 1
    record, why = pm.unstored[0]
    assert record == pm.outcome
    assert "cannot reach" in why


def test_unexpected_errors_propagate_and_leave_the_state() -> None:
    fakes = Fakes(regressions=[ZeroDivisionError("bug")], extrapolation=wt(10, 0, 0))
    clock = FakeClock()
    pm = machine(fakes, clock)
    to_observe(pm, clock)
    pm.handle(Observation([0.0] * MIN_SAMPLES))
    with pytest.raises(ZeroDivisionError):
        pm.handle(Tick())
    assert pm.state is State.REGRESS


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"tolerance_roll": -1.0}, "tolerance_roll"),
        ({"tolerance_heading": math.nan}, "tolerance_heading"),
        ({"max_attempts": 0}, "max_attempts"),
        ({"min_samples": 0}, "min_samples"),
        ({"retry_delay_s": -5.0}, "retry_delay_s"),
        ({"fj_weight": 1.5}, "fj_weight"),
        ({"expected_ks": -1.0}, "expected_ks"),
        ({"sea_state": 9}, "sea_state"),
    ],
)
def test_config_validation(overrides: dict[str, object], field: str) -> None:
    with pytest.raises(InputError, match=field):
        config(**overrides)


def test_regression_estimate_must_be_finite() -> None:
    with pytest.raises(InputError, match=r"errors\.pitch"):
        RegressionEstimate(errors=AttitudeErrors(0.0, math.nan, 0.0), samples=1)


# -- wired to the real sea state, database and extrapolation ----------------------------


@dataclass(frozen=True)
class AttitudeBatch:
    """A batch as a node might deliver it: times and attitude of the samples."""

    t: np.ndarray
    roll: np.ndarray
    pitch: np.ndarray

    def __len__(self) -> int:
        return int(self.t.size)


def test_wired_to_the_real_modules(tmp_path: Path) -> None:
    truth = (0.5 * ARCSEC, -1.0 * ARCSEC, 20.0 * ARCSEC)  # a·Ks² + b·Ks + c, every axis

    def on_curve(ks: float) -> float:
        return truth[0] * ks**2 + truth[1] * ks + truth[2]

    with RegressionDatabase(f"sqlite:///{tmp_path / 'regression.db'}") as db:
        for i, ks in enumerate([0.5, 2.0, 4.0, 6.0]):
            v = on_curve(ks)
            db.store(
                CalibrationRecord(
                    calibration_id=f"table-{i}",
                    decision="accepted",
                    err_roll=v,
                    err_pitch=v,
                    err_heading=v,
                    fusion_roll=0.5,
                    fusion_pitch=0.5,
                    sea_state_ks=ks,
                    rms_azimuth_before=math.nan,
                    rms_elevation_before=math.nan,
                    rms_azimuth_after=math.nan,
                    rms_elevation_after=math.nan,
                    samples=500,
                    message="swing table",
                    stamp_ns=i,
                    conditions=Conditions(ks=ks, power_on_s=WARM_UP, source="swing_table"),
                ),
                campaign="swing-table",
            )

        def sea(batches: Sequence[AttitudeBatch]) -> SeaState:
            return estimate_sea_state(
                np.concatenate([b.t for b in batches]),
                np.concatenate([b.roll for b in batches]),
                np.concatenate([b.pitch for b in batches]),
            )

        expected_ks = 1.5 * math.exp(-8.0 / 60.0)
        close = on_curve(expected_ks) + 1.0 * ARCSEC  # within the 5″ tolerance

        def regress(batches: Sequence[AttitudeBatch]) -> RegressionEstimate:
            return RegressionEstimate(errors=AttitudeErrors(close, close, close), samples=1)

        clock = FakeClock()
        pm: PreMission[AttitudeBatch] = PreMission(
            config(min_samples=1200),
            PreMissionWork(
                regress=regress,
                sea_state=sea,
                extrapolate=lambda ks, power_on_s: db.extrapolate(ks, power_on_s).estimate,
                store=lambda record: db.store(record, campaign="voyage", run="pre-mission"),
            ),
            PreMissionClock(clock, power_on_at=clock.now),
        )
        to_observe(pm, clock)
        t = np.arange(0.0, 120.0, 0.1)
        w = 2.0 * math.pi / 8.0
        assert (
            pm.handle(
                Observation(
                    AttitudeBatch(
                        t, np.radians(1.0 * np.sin(w * t)), np.radians(0.5 * np.cos(w * t))
                    )
                )
            )
            is State.REGRESS
        )
        assert pm.handle(Tick()) is State.CHECK
        assert pm.handle(Tick()) is State.ACCEPTED

        assert pm.outcome is not None
        assert pm.outcome.sea_state_ks == pytest.approx(expected_ks, rel=0.01)
        assert db.latest_in_force() == pm.outcome
        assert db.list(campaign="voyage") == [pm.outcome]
