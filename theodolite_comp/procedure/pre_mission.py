"""The pre-mission decision (METHOD.md §7 b-c) as a pure state machine.

No ROS, no threads, no sleeping: the machine changes state only when given an
event (`Start`, `Tick`, `Observation`, `Abort`) and reads time only from an
injected clock. The work it orders is injected too: the segmented dual
regression (`Regressor`), the sea state (`SeaStateEstimator`), the Eq. 14
extrapolation (`Extrapolator`) and the database store (`Store`), so it
depends on none of their implementations. Each event makes at most one
transition; `TRANSITIONS` lists them all, and any other (state, event) pair
raises `TransitionError`.

    idle ──Start──▶ warm_up ──Tick, powered on ≥ warm_up_s──▶ observe
    observe ──Observation, samples ≥ min_samples──▶ regress
    observe ──Tick, observe_timeout_s passed──▶ (attempt failed)
    observe ──Observation, nothing received in the window──▶ (attempt failed)
    regress ──Tick: sea state + regression──▶ check      (or attempt failed)
    check ──Tick: |fj - wt| ≤ tolerance on every axis──▶ accepted
    check ──Tick: disagrees──▶ (attempt failed)
    (attempt failed) ──attempts left, time left──▶ wait ──Tick, retry_delay_s──▶ observe
    (attempt failed) ──no attempts or no time left──▶ (finalize)
    warm_up / observe / wait ──Tick, deadline passed──▶ (finalize)
    any non-terminal ──Abort──▶ aborted

Finalizing (attempts exhausted, or the mission deadline reached):

* a regression succeeded and an extrapolation is available: **blended**,
  ``ErrRPH = 0.8·fj + 0.2·wt`` (Eq. 15) with fj the latest successful
  regression and wt the extrapolation at that attempt's Ks;
* no regression succeeded (no observation possible, or every regression
  failed) but an extrapolation is available at the last known Ks (or the
  configured `expected_ks`): **extrapolated**, the extrapolation alone;
* otherwise **failed**, with the reasons.

When no extrapolation is available at the check (fewer than three distinct Ks
stored, or the Ks is unknown) the observation cannot be compared with
anything: by default it is **accepted unchecked** (the message says so);
with ``require_extrapolation=True`` the attempt fails instead, and, if no
extrapolation ever becomes available, so does the procedure.

Every completed attempt is stored (`Store`): a disagreeing or failed attempt
as decision "failed" (with its regression numbers when it had them, so that
it joins the next Eq. 14 fit, as the paper does), the outcome as "accepted",
"blended", "extrapolated" or "failed". An aborted attempt is not stored. A
store that raises `DatabaseError` does not stop the procedure: the record is
kept in `unstored` for the caller to retry.
"""

from __future__ import annotations

import enum
import math
import time
import uuid
from collections.abc import Callable, Mapping, Sequence, Sized
from dataclasses import dataclass
from typing import Any, Final, Generic, Protocol, TypeVar

import numpy as np

from theodolite_comp.errors import (
    DatabaseError,
    EstimationError,
    InputError,
    TransitionError,
)
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude_errors import AttitudeErrors
from theodolite_comp.method.covariance import ATTITUDE_PARAMETERS, ParameterCovariance
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.method.sea_state import SeaState
from theodolite_comp.procedure.attempt_records import (
    Attempt,
    AttemptRecords,
    DecidedErrors,
    RegressionEstimate,
)
from theodolite_comp.procedure.calibration_record import (
    CalibrationRecord,
    Conditions,
    Source,
)
from theodolite_comp.procedure.regression_history import StoredTerm, term_disagreements

B = TypeVar("B", bound=Sized)
B_contra = TypeVar("B_contra", bound=Sized, contravariant=True)

WARM_UP_SHARE: Final = 0.2
"""Share of `PreMission.progress` given to the warm-up."""


class State(enum.Enum):
    """The states of the pre-mission procedure."""

    IDLE = "idle"
    WARM_UP = "warm_up"
    OBSERVE = "observe"
    REGRESS = "regress"
    CHECK = "check"
    WAIT = "wait"
    ACCEPTED = "accepted"
    BLENDED = "blended"
    EXTRAPOLATED = "extrapolated"
    FAILED = "failed"
    ABORTED = "aborted"

    @property
    def terminal(self) -> bool:
        """True when no event is accepted any more."""
        return self in TERMINAL_STATES


TERMINAL_STATES: Final = frozenset(
    {State.ACCEPTED, State.BLENDED, State.EXTRAPOLATED, State.FAILED, State.ABORTED}
)


# -- events ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Start:
    """Begin the procedure (the attitude system's power-on time is given at construction)."""


@dataclass(frozen=True)
class Tick:
    """Time has passed: let the machine look at the clock and do its next step."""


@dataclass(frozen=True)
class Observation(Generic[B]):
    """A batch of target observations; ``len(batch)`` is its number of samples."""

    batch: B


@dataclass(frozen=True)
class Abort:
    """Stop the procedure now (nothing further is stored)."""

    reason: str = "aborted by the operator"


Event = Start | Tick | Observation[Any] | Abort


# -- injected work --------------------------------------------------------------------


class Regressor(Protocol[B_contra]):
    """The segmented dual regression over an attempt's batches.

    Raises EstimationError (e.g. an empty segment) or InputError when the
    data cannot give the errors; the attempt then fails with that message.
    """

    def __call__(self, batches: Sequence[B_contra], /) -> RegressionEstimate: ...


class SeaStateEstimator(Protocol[B_contra]):
    """Ks and the swing (Eq. 13) of an attempt's batches (`sea_state.estimate_sea_state`)."""

    def __call__(self, batches: Sequence[B_contra], /) -> SeaState: ...


class Extrapolator(Protocol):
    """Eq. 14 at (Ks, power-on duration): e.g. ``db.extrapolate(ks, t).estimate``.

    Raises EstimationError when no extrapolation is available.
    """

    def __call__(self, ks: float, power_on_s: float | None, /) -> ExtrapolatedErrors: ...


class TermHistory(Protocol):
    """The stored results' motion terms at (Ks, power-on duration): e.g.
    ``db.stored_terms`` (`regression_history.stored_terms`)."""

    def __call__(self, ks: float, power_on_s: float | None, /) -> Mapping[str, StoredTerm]: ...


class Store(Protocol):
    """Keeps a record: e.g. ``lambda r: db.store(r, campaign=..., run=...)``."""

    def __call__(self, record: CalibrationRecord, /) -> None: ...


class Rescorer(Protocol[B_contra]):
    """Residual RMS (azimuth, elevation; rad) of the batches after correcting by errors."""

    def __call__(
        self,
        batches: Sequence[B_contra],
        errors: AttitudeErrors,
        /,
        motion: MotionModel | None = None,
    ) -> tuple[float, float]: ...


@dataclass(frozen=True)
class PreMissionWork(Generic[B]):
    """The work the procedure orders, injected (it depends on none of their implementations).

    Attributes:
        regress: the segmented dual regression.
        sea_state: Ks of the batches.
        extrapolate: Eq. 14 at (Ks, power-on duration).
        store: keeps every record.
        rescore: optional; residual RMS after an Eq. 15 blend.
        term_history: optional; the stored results' motion terms, against which each
            successful regression's terms are checked (`PreMission.motion_warnings`).
    """

    regress: Regressor[B]
    sea_state: SeaStateEstimator[B]
    extrapolate: Extrapolator
    store: Store
    rescore: Rescorer[B] | None = None
    term_history: TermHistory | None = None


@dataclass(frozen=True)
class PreMissionClock:
    """The procedure's times: where it reads the time, and its fixed instants.

    Attributes:
        clock: monotonic time in seconds (injected; tests use a fake).
        power_on_at: clock time at which the attitude system was powered on.
        deadline: clock time of the mission start, None for none; when it
            comes the procedure finalizes with what it has.
        wall_clock_ns: UTC time for the records' stamps (ns).

    Raises:
        InputError: ``power_on_at`` or ``deadline`` not finite.
    """

    clock: Callable[[], float]
    power_on_at: float
    deadline: float | None = None
    wall_clock_ns: Callable[[], int] = time.time_ns

    def __post_init__(self) -> None:
        if not math.isfinite(self.power_on_at):
            raise InputError("power_on_at: must be finite")
        if self.deadline is not None and not math.isfinite(self.deadline):
            raise InputError("deadline: must be finite or None")


# -- configuration --------------------------------------------------------------------


@dataclass(frozen=True)
class PreMissionConfig:
    """Thresholds of the procedure (seconds, radians).

    Attributes:
        tolerance_roll, tolerance_pitch, tolerance_heading: largest
            |fj - wt| per axis for "approximately equal" (rad).
        warm_up_s: the attitude system's settling time after power-on.
        min_samples: samples an attempt collects before its regression.
        observe_timeout_s: an attempt that has not collected them by then fails.
        retry_delay_s: wait between a failed attempt and the next.
        max_attempts: attempts before finalizing (Eq. 15 blend).
        fj_weight: weight of the observation in Eq. 15 (the paper: 0.8).
        require_extrapolation: fail rather than accept unchecked when no
            extrapolation is available.
        expected_ks: the Ks expected for the mission, used when no attempt
            measured one (the paper: "the sea state, estimated at this time").
        source, ship_id, device_id, sea_state: copied into the records' conditions.
    """

    tolerance_roll: float
    tolerance_pitch: float
    tolerance_heading: float
    warm_up_s: float = 1800.0
    min_samples: int = 200
    observe_timeout_s: float = 1800.0
    retry_delay_s: float = 600.0
    max_attempts: int = 3
    fj_weight: float = 0.8
    require_extrapolation: bool = False
    expected_ks: float | None = None
    source: Source = "pre_mission"
    ship_id: str = ""
    device_id: str = ""
    sea_state: int | None = None

    def __post_init__(self) -> None:
        for name in ("tolerance_roll", "tolerance_pitch", "tolerance_heading"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"PreMissionConfig.{name}: must be finite and >= 0 (rad)")
        for name in ("warm_up_s", "observe_timeout_s", "retry_delay_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InputError(f"PreMissionConfig.{name}: must be finite and >= 0 (s)")
        if self.min_samples < 1:
            raise InputError(f"PreMissionConfig.min_samples: must be >= 1, got {self.min_samples}")
        if self.max_attempts < 1:
            raise InputError(
                f"PreMissionConfig.max_attempts: must be >= 1, got {self.max_attempts}"
            )
        if not 0.0 <= self.fj_weight <= 1.0:
            raise InputError(f"PreMissionConfig.fj_weight: must be in [0, 1], got {self.fj_weight}")
        if self.expected_ks is not None and not (
            math.isfinite(self.expected_ks) and self.expected_ks >= 0.0
        ):
            raise InputError("PreMissionConfig.expected_ks: must be finite and >= 0, or None")
        # The conditions fields are validated where they belong.
        Conditions(
            source=self.source,
            ship_id=self.ship_id,
            device_id=self.device_id,
            sea_state=self.sea_state,
        )


@dataclass(frozen=True)
class Transition:
    """One entry of `PreMission.history`."""

    time: float
    source: State
    event: str
    target: State
    note: str


def _new_id() -> str:
    return f"pm-{uuid.uuid4().hex[:16]}"


Handler = Callable[["PreMission[Any]", Any, float], "tuple[State, str]"]


class PreMission(Generic[B]):
    """The pre-mission procedure for one mission.

    Args:
        config: thresholds.
        work: the regression, sea state, extrapolation, store (and optional rescoring
            and term history) it orders.
        clock: its clock, the power-on time and the deadline.
        new_id: makes calibration ids (default ``pm-`` and 16 hex digits).

    Attributes:
        outcome: the final record (accepted, blended, extrapolated or
            failed); None until then, and after an abort.
        records: every record made, in order (what was given to ``store``).
        unstored: (record, reason) for each record ``store`` refused.
        failures: one line per failed attempt.
        time_offset_warnings: one line per jump of the clock offset between
            successful attempts (beyond `TIME_OFFSET_JUMP_SIGMAS` standard errors).
        motion_warnings: one line per motion term of a successful regression that
            disagrees with the stored results of the same term beyond their σ.
        message: the latest human-readable note.
        history: every event handled, as `Transition` entries.
    """

    def __init__(
        self,
        config: PreMissionConfig,
        work: PreMissionWork[B],
        clock: PreMissionClock,
        *,
        new_id: Callable[[], str] | None = None,
    ) -> None:
        self.config = config
        self._regress = work.regress
        self._sea_state = work.sea_state
        self._extrapolate = work.extrapolate
        self._store = work.store
        self._clock = clock.clock
        self._power_on_at = clock.power_on_at
        self._deadline = clock.deadline
        self._records = AttemptRecords(
            Conditions(
                source=config.source,
                ship_id=config.ship_id,
                device_id=config.device_id,
                sea_state=config.sea_state,
            ),
            new_id or _new_id,
            clock.wall_clock_ns,
        )
        self._rescore = work.rescore
        self._state = State.IDLE
        self._attempt: Attempt[B] | None = None
        self._latest_success: Attempt[B] | None = None
        self._last_ks: float | None = None
        self._wait_until = math.nan
        self.history: list[Transition] = []
        self.failures: list[str] = []
        self.time_offset_warnings: list[str] = []
        self.motion_warnings: list[str] = []
        self._term_history = work.term_history
        self.records: list[CalibrationRecord] = []
        self.unstored: list[tuple[CalibrationRecord, str]] = []
        self.outcome: CalibrationRecord | None = None
        self.message = ""

    # -- queries -------------------------------------------------------------------

    @property
    def state(self) -> State:
        """The current state."""
        return self._state

    @property
    def attempt(self) -> int:
        """The number of the current (or last) attempt, 0 before the first."""
        return self._attempt.number if self._attempt else 0

    @property
    def samples(self) -> int:
        """Samples collected by the current attempt."""
        return self._attempt.samples if self._attempt else 0

    @property
    def wants_observations(self) -> bool:
        """True when an `Observation` event is accepted now."""
        return self._state is State.OBSERVE

    @property
    def progress(self) -> float:
        """Progress of the whole procedure in [0, 1], never decreasing."""
        cfg = self.config
        if self._state.terminal:
            return 1.0
        if self._state is State.IDLE:
            return 0.0
        if self._state is State.WARM_UP:
            if cfg.warm_up_s <= 0.0:
                return WARM_UP_SHARE
            done = (self._clock() - self._power_on_at) / cfg.warm_up_s
            return WARM_UP_SHARE * min(1.0, max(0.0, done))
        stage = {
            State.OBSERVE: 0.8 * min(1.0, self.samples / cfg.min_samples),
            State.REGRESS: 0.85,
            State.CHECK: 0.95,
            State.WAIT: 1.0,
        }[self._state]
        share = (1.0 - WARM_UP_SHARE) / cfg.max_attempts
        return WARM_UP_SHARE + share * (self.attempt - 1 + stage)

    # -- events --------------------------------------------------------------------

    def handle(self, event: Event) -> State:
        """Apply one event; return the new state.

        Raises:
            TransitionError: the event is not accepted in the current state.
        """
        key = (self._state, type(event))
        handler = TRANSITIONS.get(key)
        if handler is None:
            allowed = sorted(e.__name__ for s, e in TRANSITIONS if s is self._state)
            raise TransitionError(
                f"event {type(event).__name__} is not accepted in state "
                f"{self._state.value!r} (accepted: {', '.join(allowed) or 'none'})"
            )
        now = self._clock()
        before = self._state
        target, note = handler(self, event, now)
        self._state = target
        if note:
            self.message = note
        self.history.append(
            Transition(
                time=now, source=before, event=type(event).__name__, target=target, note=note
            )
        )
        return target

    # Each handler returns (new state, note). They are listed in TRANSITIONS.

    def _on_start(self, _event: Start, now: float) -> tuple[State, str]:
        return State.WARM_UP, f"warming up: powered on {now - self._power_on_at:.0f} s ago"

    def _on_abort(self, event: Abort, _now: float) -> tuple[State, str]:
        return State.ABORTED, event.reason

    def _on_warm_up_tick(self, _event: Tick, now: float) -> tuple[State, str]:
        if self._deadline_passed(now):
            return self._finalize(now, "the mission deadline came during the warm-up")
        if now - self._power_on_at >= self.config.warm_up_s:
            return self._begin_attempt(now, 1)
        return State.WARM_UP, ""

    def _on_observation(self, event: Observation[B], now: float) -> tuple[State, str]:
        attempt = self._current()
        received = getattr(event.batch, "received", len(event.batch))
        if attempt.samples == 0 and received == 0:
            # A whole window in which nothing came: waiting the slack windows out would
            # not help; the window asked for is the answer.
            reason = (
                f"nothing received in the {now - attempt.started:.0f} s window: no "
                "theodolite measurement and no attitude (are they publishing?)"
            )
            return self._attempt_failed(now, reason, attempt)
        attempt.batches.append(event.batch)
        attempt.samples += len(event.batch)
        if attempt.samples >= self.config.min_samples:
            return State.REGRESS, f"attempt {attempt.number}: {attempt.samples} samples collected"
        return State.OBSERVE, ""

    def _on_observe_tick(self, _event: Tick, now: float) -> tuple[State, str]:
        attempt = self._current()
        if self._deadline_passed(now):
            return self._finalize(
                now, f"the mission deadline came while attempt {attempt.number} observed"
            )
        if now - attempt.started >= self.config.observe_timeout_s:
            reason = (
                f"no observation possible: {attempt.samples} of {self.config.min_samples} "
                f"samples in {now - attempt.started:.0f} s"
            )
            return self._attempt_failed(now, reason, attempt)
        return State.OBSERVE, ""

    def _on_regress_tick(self, _event: Tick, now: float) -> tuple[State, str]:
        attempt = self._current()
        attempt.power_on_s = max(0.0, now - self._power_on_at)
        try:
            attempt.sea = self._sea_state(attempt.batches)
            attempt.ks = attempt.sea.ks
            self._last_ks = attempt.ks
            if attempt.sea.note():
                attempt.ks_note = f"; {attempt.sea.note()}"
        except (EstimationError, InputError) as exc:
            attempt.ks = self.config.expected_ks
            attempt.ks_note = f"; Ks not measured ({exc})"
            if attempt.ks is not None:
                attempt.ks_note += f", expected Ks {attempt.ks:g} used"
        try:
            attempt.estimate = self._regress(attempt.batches)
        except (EstimationError, InputError) as exc:
            return self._attempt_failed(now, f"regression failed: {exc}", attempt)
        previous = self._latest_success
        self._latest_success = attempt
        self._check_terms(attempt)
        jump = _time_offset_jump(previous, attempt)
        if jump:
            self.time_offset_warnings.append(jump)
            attempt.ks_note += f"; {jump}"
            return State.CHECK, f"attempt {attempt.number}: regression done; {jump}"
        return State.CHECK, f"attempt {attempt.number}: regression done"

    def _on_check_tick(self, _event: Tick, now: float) -> tuple[State, str]:
        attempt = self._current()
        fj = attempt.estimate
        assert fj is not None  # CHECK is entered only after a successful regression
        self._evaluate_wt(attempt)
        wt = attempt.wt
        if wt is None:
            if self.config.require_extrapolation:
                return self._attempt_failed(
                    now, f"cannot check: no extrapolation ({attempt.wt_reason})", attempt
                )
            note = (
                f"accepted unchecked: no extrapolation to compare with ({attempt.wt_reason})"
                f"{attempt.ks_note}"
            )
            self._keep(self._records.record("accepted", attempt, note, fj), final=True)
            return State.ACCEPTED, note
        diffs = _differences(fj, wt)
        tolerances = (
            self.config.tolerance_roll,
            self.config.tolerance_pitch,
            self.config.tolerance_heading,
        )
        text = ", ".join(
            f"|Δ{axis}| = {d / ARCSEC:.1f}″ (tolerance {t / ARCSEC:.1f}″)"
            for axis, d, t in zip("RPH", diffs, tolerances, strict=True)
        )
        if all(d <= t for d, t in zip(diffs, tolerances, strict=True)):
            note = f"attempt {attempt.number} agrees with the extrapolation: {text}"
            record = self._records.record("accepted", attempt, note + attempt.ks_note, fj)
            self._keep(record, final=True)
            return State.ACCEPTED, note
        return self._attempt_failed(
            now, f"disagrees with the extrapolation at Ks {wt.ks:.3g}: {text}", attempt
        )

    def _on_wait_tick(self, _event: Tick, now: float) -> tuple[State, str]:
        if self._deadline_passed(now):
            return self._finalize(now, "the mission deadline came while waiting to retry")
        if now >= self._wait_until:
            return self._begin_attempt(now, self.attempt + 1)
        return State.WAIT, ""

    # -- steps ---------------------------------------------------------------------

    def _current(self) -> Attempt[B]:
        assert self._attempt is not None  # states past warm_up always have an attempt
        return self._attempt

    def _deadline_passed(self, now: float) -> bool:
        return self._deadline is not None and now >= self._deadline

    def _begin_attempt(self, now: float, number: int) -> tuple[State, str]:
        self._attempt = Attempt(number=number, started=now)
        return State.OBSERVE, f"attempt {number} of {self.config.max_attempts}: observing"

    def _check_terms(self, attempt: Attempt[B]) -> None:
        """Flag the attempt's motion terms that the stored results of the same term contradict."""
        fj = attempt.estimate
        if self._term_history is None or fj is None or fj.motion is None or attempt.ks is None:
            return
        try:
            stored = self._term_history(attempt.ks, attempt.power_on_s)
        except (DatabaseError, EstimationError, InputError) as exc:
            attempt.ks_note += f"; motion terms not checked against the stored results ({exc})"
            return
        for line in term_disagreements(fj.motion, fj.covariance, stored):
            self.motion_warnings.append(f"attempt {attempt.number}: {line}")
            attempt.ks_note += f"; {line}"

    def _evaluate_wt(self, attempt: Attempt[B]) -> None:
        if attempt.wt is not None:
            return
        if attempt.ks is None:
            attempt.wt_reason = "Ks unknown"
            return
        try:
            attempt.wt = self._extrapolate(attempt.ks, attempt.power_on_s)
        except EstimationError as exc:
            attempt.wt_reason = str(exc)

    def _attempt_failed(self, now: float, reason: str, attempt: Attempt[B]) -> tuple[State, str]:
        cfg = self.config
        note = f"attempt {attempt.number} of {cfg.max_attempts}: {reason}"
        self.failures.append(note)
        attempt.power_on_s = attempt.power_on_s or max(0.0, now - self._power_on_at)
        self._keep(
            self._records.record("failed", attempt, note + attempt.ks_note, attempt.estimate)
        )
        time_left = self._deadline is None or now + cfg.retry_delay_s < self._deadline
        if attempt.number < cfg.max_attempts and time_left:
            self._wait_until = now + cfg.retry_delay_s
            return State.WAIT, f"{note}; retrying in {cfg.retry_delay_s:.0f} s"
        why = "attempts exhausted" if attempt.number >= cfg.max_attempts else "no time to retry"
        return self._finalize(now, f"{note}; {why}")

    def _finalize(self, now: float, why: str) -> tuple[State, str]:
        cfg = self.config
        latest = self._latest_success
        if latest is not None and latest.estimate is not None:
            self._evaluate_wt(latest)
            fj, wt = latest.estimate, latest.wt
            if wt is not None:
                return self._blend(latest, fj, wt, why)
            note = (
                f"failed: {why}; the latest regression could not be checked or blended, "
                f"no extrapolation ({latest.wt_reason})"
            )
            return self._final_failure(note)
        ks = self._last_ks if self._last_ks is not None else cfg.expected_ks
        if ks is None:
            return self._final_failure(
                f"failed: {why}; no regression, and no sea state (Ks) to extrapolate the "
                "stored results to"
            )
        power_on_s = max(0.0, now - self._power_on_at)
        try:
            wt = self._extrapolate(ks, power_on_s)
        except EstimationError as exc:
            return self._final_failure(
                f"failed: {why}; no regression succeeded and no extrapolation ({exc})"
            )
        last = self._attempt
        attempt = Attempt[B](
            number=last.number if last else 0,
            started=last.started if last else now,
            samples=0,
            sea=last.sea if last and last.sea and last.sea.ks == ks else None,
            ks=ks,
            power_on_s=power_on_s,
        )
        note = f"extrapolated only (Eq. 14 at Ks {ks:.3g}): {why}"
        decided = DecidedErrors(
            wt.errors,
            se=wt.stddev.as_tuple(),
            motion=wt.motion,
        )
        record = self._records.record("extrapolated", attempt, note, None, decided)
        self._keep(record, final=True)
        return State.EXTRAPOLATED, note

    def _blend(
        self, attempt: Attempt[B], fj: RegressionEstimate, wt: ExtrapolatedErrors, why: str
    ) -> tuple[State, str]:
        """Eq. 15: ``ErrRPH = 0.8·fj + 0.2·wt`` (weights from the config)."""
        k = self.config.fj_weight
        values = AttitudeErrors(
            k * fj.errors.roll + (1.0 - k) * wt.errors.roll,
            k * fj.errors.pitch + (1.0 - k) * wt.errors.pitch,
            k * fj.errors.heading + (1.0 - k) * wt.errors.heading,
        )
        se = (
            _blend_se(k, fj.err_roll_stddev, wt.stddev.roll),
            _blend_se(k, fj.err_pitch_stddev, wt.stddev.pitch),
            _blend_se(k, fj.err_heading_stddev, wt.stddev.heading),
        )
        motion = _blend_motion(k, fj.motion, wt.motion)
        after = (math.nan, math.nan)
        if self._rescore is not None:
            after = self._rescore(attempt.batches, values, motion=motion)
        note = (
            f"blended (Eq. 15: {k:g}·attempt {attempt.number} + {1.0 - k:g}·extrapolation "
            f"at Ks {wt.ks:.3g}): {why}"
        )
        if fj.motion is not None and motion is fj.motion:
            note += "; the attempt's motion terms as they are (the extrapolation has other terms)"
        decided = DecidedErrors(
            values, se=se, rms_after=after, covariance=_blend_covariance(k, fj, wt), motion=motion
        )
        record = self._records.record("blended", attempt, note, fj, decided)
        self._keep(record, final=True)
        return State.BLENDED, note

    def _final_failure(self, note: str) -> tuple[State, str]:
        attempt = self._attempt or Attempt[B](number=0, started=self._power_on_at)
        record = self._records.record("failed", attempt, note, None)
        self._keep(record, final=True)
        return State.FAILED, note

    def _keep(self, record: CalibrationRecord, *, final: bool = False) -> None:
        self.records.append(record)
        if final:
            self.outcome = record
        try:
            self._store(record)
        except DatabaseError as exc:
            self.unstored.append((record, str(exc)))


#: A clock offset that moves by more than this many standard errors between attempts is
#: reported: the clocks changed (a resynchronisation, a drift), not the calibration.
TIME_OFFSET_JUMP_SIGMAS: Final = 3.0


def _time_offset_jump(previous: Attempt[Any] | None, attempt: Attempt[Any]) -> str:
    """A warning when the clock offset jumped between two successful attempts, else ""."""
    if previous is None or previous.estimate is None or attempt.estimate is None:
        return ""
    a, b = previous.estimate, attempt.estimate
    if not (math.isfinite(a.time_offset_stddev) and math.isfinite(b.time_offset_stddev)):
        return ""
    step = b.time_offset - a.time_offset
    sigma = math.hypot(a.time_offset_stddev, b.time_offset_stddev)
    if abs(step) <= TIME_OFFSET_JUMP_SIGMAS * sigma:
        return ""
    return (
        f"clock offset jumped from {a.time_offset * 1e3:+.3f} ms (attempt {previous.number}) to "
        f"{b.time_offset * 1e3:+.3f} ms (attempt {attempt.number}): {step * 1e3:+.3f} ms, more "
        f"than {TIME_OFFSET_JUMP_SIGMAS:g}σ ({sigma * 1e3:.3f} ms): check the time "
        "synchronisation of the attitude system and the theodolite"
    )


def _differences(fj: RegressionEstimate, wt: ExtrapolatedErrors) -> tuple[float, float, float]:
    return (
        abs(fj.errors.roll - wt.errors.roll),
        abs(fj.errors.pitch - wt.errors.pitch),
        abs(fj.errors.heading - wt.errors.heading),
    )


def _blend_motion(k: float, fj: MotionModel | None, wt: MotionModel | None) -> MotionModel | None:
    """Eq. 15 for the motion terms: coefficients and centres blended like the constants when
    the attempt and the extrapolation have the same terms, else the attempt's as they are."""
    if fj is None or wt is None or fj.terms != wt.terms:
        return fj
    return MotionModel(
        terms=fj.terms,
        coefficients=tuple(
            k * a + (1.0 - k) * b for a, b in zip(fj.coefficients, wt.coefficients, strict=True)
        ),
        centres=tuple(k * a + (1.0 - k) * b for a, b in zip(fj.centres, wt.centres, strict=True)),
        reference=fj.reference,
    )


def _blend_covariance(
    k: float, fj: RegressionEstimate, wt: ExtrapolatedErrors
) -> ParameterCovariance | None:
    """Covariance of ``k·fj + (1-k)·wt`` for independent fj, wt (wt's errors uncorrelated).

    Over the constants and fj's motion terms (whose blended part, like τ's, keeps fj's
    covariance scaled by k²: the extrapolation gives them no standard error).
    """
    wt_se = wt.stddev.as_tuple()
    if fj.covariance is None or not all(math.isfinite(v) for v in wt_se):
        return None
    names = (*ATTITUDE_PARAMETERS, *(fj.motion.terms if fj.motion is not None else ()))
    extra = np.zeros(len(names))
    extra[:3] = np.square(wt_se)
    matrix = k * k * fj.covariance.restricted(names) + (1.0 - k) ** 2 * np.diag(extra)
    return ParameterCovariance.of(names, matrix)


def _blend_se(k: float, fj_se: float | None, wt_se: float | None) -> float | None:
    """Standard error of ``k·fj + (1-k)·wt`` for independent fj, wt; None if either unknown."""
    if fj_se is None or wt_se is None or not math.isfinite(wt_se):
        return None
    return math.hypot(k * fj_se, (1.0 - k) * wt_se)


TRANSITIONS: Final[dict[tuple[State, type], Handler]] = {
    (State.IDLE, Start): PreMission._on_start,
    (State.WARM_UP, Tick): PreMission._on_warm_up_tick,
    (State.OBSERVE, Observation): PreMission._on_observation,
    (State.OBSERVE, Tick): PreMission._on_observe_tick,
    (State.REGRESS, Tick): PreMission._on_regress_tick,
    (State.CHECK, Tick): PreMission._on_check_tick,
    (State.WAIT, Tick): PreMission._on_wait_tick,
    **{(state, Abort): PreMission._on_abort for state in State if not state.terminal},
}
"""Every legal (state, event type) and its handler; anything else is a TransitionError."""
