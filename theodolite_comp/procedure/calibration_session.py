"""The pre-mission procedure behind a start/abort service: what the calibration node runs.

One calibration at a time (``pre_mission_batches.batch_pre_mission``), fed by
its window (:mod:`theodolite_comp.procedure.calibration_window`) and driven by
the caller's clock ticks. The long work — building a window's observations,
the regression, the Eq. 14 extrapolation and the database writes — runs on a
worker thread of the session's own, one event of the procedure at a time, so
that the caller keeps taking its inputs and answering meanwhile. An abort that
comes during such a step takes effect when the step ends.

What the procedure needs from outside is injected (the database's
``extrapolate``, ``store`` and ``stored_terms``, the clock), and what it says
goes to the caller's log and two callbacks: ``changed`` (state, progress or
attempt may have changed: the node publishes calibration/state) and ``ended``
(the procedure reached a terminal state: the node publishes the outcome).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Protocol

from theodolite_comp.config import Settings
from theodolite_comp.errors import EstimationError, InputError
from theodolite_comp.parameters import NODES, ParameterEntry
from theodolite_comp.procedure.calibration import new_calibration_id
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.calibration_window import (
    CalibrationWindow,
    WindowSamples,
    window_batch,
)
from theodolite_comp.procedure.pre_mission import (
    TERMINAL_STATES,
    Abort,
    Extrapolator,
    Observation,
    PreMissionClock,
    Start,
    State,
    Store,
    TermHistory,
    Tick,
)
from theodolite_comp.procedure.pre_mission_batches import (
    AttemptSchedule,
    BatchPreMission,
    ObservationBatch,
    batch_pre_mission,
    pre_mission_config,
)

#: The terminal states whose outcome is put in force.
TERMINAL_IN_FORCE = (State.ACCEPTED, State.BLENDED, State.EXTRAPOLATED)


#: The table's rules for the options a calibration/start request may give.
_REQUEST_RULES: dict[str, ParameterEntry] = {
    e.name: e
    for e in NODES["calibration_node"]
    if e.name in ("warm_up_s", "observation_s", "max_attempts")
}


class Log(Protocol):
    """Where the session says what happened (an rclpy logger)."""

    def info(self, message: str, /) -> Any: ...
    def warning(self, message: str, /) -> Any: ...
    def error(self, message: str, /) -> Any: ...


@dataclass(frozen=True)
class Answer:
    """A service's answer: done or not, the calibration it is about, and why."""

    done: bool
    calibration_id: str
    message: str


class CalibrationSession:
    """The running calibration, its window and its worker (see the module docstring).

    Options are read from ``options`` (the node's parameter values) when a
    calibration starts: ``observation_s``, ``warm_up_s``, ``min_samples``,
    ``retry_delay_s``, ``max_attempts``, ``require_extrapolation``, ``ship_id``,
    ``device_id``, ``power_on_stamp`` (0: ``started_at``), ``mission_start_stamp``
    (0: no deadline).
    """

    def __init__(
        self,
        options: Mapping[str, Any],
        *,
        clock: Callable[[], float],
        extrapolate: Extrapolator,
        store: Store,
        term_history: TermHistory,
        log: Log,
        changed: Callable[[], None],
        ended: Callable[[BatchPreMission], None],
    ) -> None:
        self.options = options
        self._clock = clock
        self._extrapolate, self._store, self._term_history = extrapolate, store, term_history
        self._log = log
        self._changed, self._ended = changed, ended
        self.started_at = clock()
        self.machine: BatchPreMission | None = None
        self._settings: Settings | None = None  # the running calibration's
        self.session_id = ""
        self.window = CalibrationWindow()
        #: "reason" → inputs the last window did not use.
        self.exclusions: dict[str, int] = {}
        # One step of the procedure at a time, off the caller's thread.
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="calibration")
        self._step: Future[None] | None = None
        self._abort_requested = ""

    @property
    def collecting(self) -> bool:
        """Whether a calibration runs (its inputs are kept)."""
        return self.machine is not None and not self.machine.state.terminal

    # --- services ----------------------------------------------------------------
    def start(
        self,
        settings: Settings | None,
        problems: Sequence[str],
        *,
        observation_s: float,
        warm_up_s: float,
        max_attempts: int,
    ) -> Answer:
        """Start a calibration; a request's 0 (NaN or negative for ``warm_up_s``) is the
        option's value (a ``warm_up_s`` of 0 is a real one: observe at once)."""
        self.collect_step()
        if self.collecting or self._step is not None:
            assert self.machine is not None
            state = self.machine.state.value
            running = f"calibration {self.session_id} is already running ({state})"
            return Answer(False, self.session_id, running)
        if settings is None:
            return Answer(False, "", "not configured: " + "; ".join(problems))
        o = self.options
        window_s = observation_s if observation_s > 0 else o["observation_s"]
        default_warm_up = math.isnan(warm_up_s) or warm_up_s < 0
        asked: dict[str, Any] = {
            "warm_up_s": o["warm_up_s"] if default_warm_up else warm_up_s,
            "observation_s": window_s,
            "max_attempts": max_attempts or o["max_attempts"],
        }
        # A request's options are bounded as the parameters of the same names are.
        refused = [p for name, v in asked.items() if (p := _REQUEST_RULES[name].problem(v))]
        if refused:
            return Answer(False, "", f"invalid options: {'; '.join(refused)}")
        try:
            schedule = AttemptSchedule(
                warm_up_s=asked["warm_up_s"],
                window_s=window_s,
                min_samples=o["min_samples"],
                retry_delay_s=o["retry_delay_s"],
                max_attempts=asked["max_attempts"],
            )
            config = pre_mission_config(
                settings,
                schedule,
                require_extrapolation=o["require_extrapolation"],
                ship_id=o["ship_id"],
                device_id=o["device_id"],
            )
        except InputError as err:
            return Answer(False, "", f"invalid options: {err}")
        self._settings = settings
        self.session_id = session_id = new_calibration_id("pm")
        counter = itertools.count(1)
        self.window = CalibrationWindow(window_s)
        self.machine = batch_pre_mission(
            settings,
            config,
            PreMissionClock(
                self._clock,
                power_on_at=o["power_on_stamp"] or self.started_at,
                deadline=o["mission_start_stamp"] or None,
            ),
            extrapolate=self._extrapolate,
            store=self._store,
            new_id=lambda: f"{session_id}-{next(counter)}",
            term_history=self._term_history,
        )
        self.machine.handle(Start())
        self._log.info(f"calibration {session_id} started ({self.machine.message})")
        self._changed()
        return Answer(True, session_id, self.machine.message)

    def abort(self, wanted: str) -> Answer:
        """Abort the running calibration (``wanted``: its id, or "" for any)."""
        if not self.collecting or (wanted and wanted != self.session_id):
            none = f"no calibration {wanted!r} running" if wanted else "no calibration running"
            return Answer(False, wanted, none)
        machine = self.machine
        assert machine is not None
        if self._step is not None and not self._step.done():
            self._abort_requested = "aborted by the operator"
            return Answer(
                True,
                self.session_id,
                f"calibration {self.session_id}: aborting when its running step "
                f"({machine.state.value}) ends; calibration/state says when",
            )
        self.collect_step()
        if machine.state.terminal:  # the step that just ended finished it
            ended = f"calibration {self.session_id} already ended: {machine.message}"
            return Answer(False, self.session_id, ended)
        machine.handle(Abort("aborted by the operator"))
        self._finish(machine)
        self._changed()
        return Answer(True, self.session_id, f"calibration {self.session_id} aborted")

    # --- the procedure's clock ---------------------------------------------------
    def tick(self, attitude_topic: str) -> None:
        """One clock tick: the window closed when due, or a Tick for the procedure."""
        if not self.collect_step():
            self._changed()  # a step is still running: its state, progress
            return
        machine = self.machine
        if machine is None or machine.state.terminal:
            self._changed()
            return
        if machine.wants_observations:
            samples = self.window.close_if_due(self._clock(), attitude_topic)
            if samples is not None:
                # The batch is made on the worker too: at 1 kHz a window is 600 000 samples.
                observe = lambda: machine.handle(Observation(self._batch(samples)))  # noqa: E731
                self._run_step(machine, observe)
                return
        self._run_step(machine, lambda: machine.handle(Tick()))

    def _batch(self, samples: WindowSamples) -> ObservationBatch:
        """A window's observation batch, its exclusions said (run on the worker)."""
        assert self._settings is not None
        batch = window_batch(samples, self._settings)
        for reason, count in batch.observations.excluded.items():
            self._log.warning(f"{count} measurement(s) not used: {reason}")
        for key, count in batch.observations.samples_excluded.items():
            self._log.warning(f"{count} sample(s) not used: {key}")
        for problem in batch.attitude.wrong_unit:
            self._log.error(problem)
        self.exclusions = batch.observations.exclusions()  # (one assignment: a report reads it)
        return batch

    def _run_step(self, machine: BatchPreMission, step: Callable[[], object]) -> None:
        """Run one event of the procedure on the worker thread (the regression may take seconds)."""

        def run() -> None:
            try:
                step()
            except (InputError, EstimationError) as err:
                self._log.error(f"calibration {self.session_id}: {err}")

        self._step = self._worker.submit(run)
        self._changed()

    def collect_step(self) -> bool:
        """Finish after the worker's last step, if it has ended; False while it runs."""
        step = self._step
        if step is None:
            return True
        if not step.done():
            return False
        self._step = None
        step.result()  # an unexpected error of the step is the caller's own: raise it here
        machine = self.machine
        assert machine is not None
        if self._abort_requested and not machine.state.terminal:
            machine.handle(Abort(self._abort_requested))
        elif self._abort_requested:
            self._log.warning(
                f"calibration {self.session_id}: the abort came after its outcome "
                f"({machine.state.value})"
            )
        self._abort_requested = ""
        if machine.state in TERMINAL_STATES:  # (the step may have ended it)
            self._finish(machine)
        self._changed()
        return True

    def _finish(self, machine: BatchPreMission) -> None:
        state, message = machine.state.value, machine.message
        # One sentence, at the level of the outcome; the message names its state already
        # when it starts with it ("failed: ...").
        text = message if message.startswith(f"{state}:") else f"{state}: {message}"
        line = f"calibration {self.session_id} {text}"
        # One call site per severity: rclpy's loggers refuse a call site whose severity changes.
        if state == "accepted":
            self._log.info(line)
        elif state == "failed":
            self._log.error(line)
        else:
            self._log.warning(line)
        self._ended(machine)
        self.window.clear()

    def shutdown(self) -> None:
        """Wait for the running step; no other starts."""
        self._worker.shutdown(wait=True, cancel_futures=True)


def outcome_in_force(machine: BatchPreMission) -> CalibrationRecord | None:
    """The procedure's outcome when it is one to put in force (accepted, blended, extrapolated)."""
    outcome = machine.outcome
    return outcome if outcome is not None and machine.state in TERMINAL_IN_FORCE else None


def calibration_values(
    machine: BatchPreMission | None, in_force: CalibrationRecord | None, now: float
) -> dict[str, Any]:
    """/diagnostics values of the procedure and of the result in force (``now``: s)."""
    values: dict[str, Any] = {"state": machine.state.value if machine else "idle"}
    values["result in force"] = in_force.calibration_id if in_force else "none"
    if in_force is not None:
        values["calibration age (s)"] = now - in_force.stamp_ns * 1e-9
        values["time offset (ms)"] = in_force.time_offset * 1e3
        values["time offset stddev (ms)"] = in_force.time_offset_stddev * 1e3
        motion = in_force.motion
        values["motion terms"] = motion.describe() if motion is not None else "none"
    return values
