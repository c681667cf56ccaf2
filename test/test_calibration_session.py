"""CalibrationSession: the calibration node's procedure and worker, without DDS."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from theodolite_comp.config import load_settings
from theodolite_comp.errors import EstimationError
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.procedure.calibration_session import CalibrationSession, calibration_values
from theodolite_comp.procedure.pre_mission_batches import BatchPreMission
from theodolite_comp.simulation.load_run import calibration_in_force

PARAMS = Path(__file__).resolve().parents[1] / "config" / "theodolite_comp.yaml"
OPTIONS = {
    "observation_s": 10.0,
    "warm_up_s": 1800.0,
    "min_samples": 200,
    "retry_delay_s": 600.0,
    "max_attempts": 3,
    "require_extrapolation": False,
    "ship_id": "",
    "device_id": "",
    "power_on_stamp": 0.0,
    "mission_start_stamp": 0.0,
}


def _state(machine: BatchPreMission | None) -> str:
    """The procedure's state now (a call: it changes under the session's methods)."""
    assert machine is not None
    return machine.state.value


def _opened(session: CalibrationSession) -> float | None:
    return session.window.started_at


def _collecting(session: CalibrationSession) -> bool:
    return session.collecting


class _Log:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def info(self, message: str) -> None:
        self.lines.append(message)

    warning = error = info


class _Harness:
    """A session on a clock of its own, with what it says recorded."""

    def __init__(self, **options: Any) -> None:
        self.now = 1000.0
        self.log = _Log()
        self.changes = 0
        self.ended: list[BatchPreMission] = []
        self.session = CalibrationSession(
            {**OPTIONS, **options},
            clock=lambda: self.now,
            extrapolate=self._no_extrapolation,
            store=lambda record: None,
            term_history=lambda ks, power_on_s: {},
            log=self.log,
            changed=self._changed,
            ended=self.ended.append,
        )

    @staticmethod
    def _no_extrapolation(ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        raise EstimationError("no extrapolation here")

    def _changed(self) -> None:
        self.changes += 1

    def tick_and_wait(self) -> None:
        self.session.tick("attitude")
        deadline = time.monotonic() + 10.0
        while not self.session.collect_step():
            assert time.monotonic() < deadline, "the step did not end"
            time.sleep(0.01)


def test_start_takes_the_request_or_the_options_and_refuses_a_second() -> None:
    settings = load_settings(PARAMS)
    h = _Harness()
    s = h.session
    assert not s.start(None, ["no targets"], observation_s=0, warm_up_s=0, max_attempts=0).done
    defaults = s.start(settings, [], observation_s=0, warm_up_s=-1.0, max_attempts=0)
    assert defaults.done and s.machine is not None
    assert s.machine.config.warm_up_s == 1800.0 and s.machine.config.max_attempts == 3
    assert s.window.observation_s == 10.0 and _state(s.machine) == "warm_up"
    again = s.start(settings, [], observation_s=5.0, warm_up_s=0.0, max_attempts=2)
    assert not again.done and again.calibration_id == s.session_id
    assert again.message.endswith("is already running (warm_up)")
    assert h.changes == 1  # the start only


@pytest.mark.parametrize(
    ("options", "said"),
    [
        ({"warm_up_s": 1e300}, "warm_up_s must be in [0, 86400], got 1e+300"),
        (
            {"max_attempts": 4294967295},
            "max_attempts must be an integer in [1, 100], got 4294967295",
        ),
        ({"observation_s": 0.5}, "observation_s must be in [1, 86400], got 0.5"),
        ({"warm_up_s": math.inf}, "warm_up_s must be finite"),
    ],
)
def test_a_request_beyond_the_parameters_bounds_is_refused(
    options: dict[str, Any], said: str
) -> None:
    h = _Harness()
    asked = {"observation_s": 0.0, "warm_up_s": -1.0, "max_attempts": 0, **options}
    answer = h.session.start(load_settings(PARAMS), [], **asked)
    assert not answer.done and answer.message.startswith("invalid options: "), answer
    assert said in answer.message, answer.message
    assert h.session.machine is None and h.changes == 0  # nothing started


def test_a_window_is_observed_then_the_operator_aborts() -> None:
    settings = load_settings(PARAMS)
    h = _Harness()
    s = h.session
    started = s.start(settings, [], observation_s=10.0, warm_up_s=0.0, max_attempts=1)
    assert started.done and _collecting(s)
    h.tick_and_wait()  # warm-up of 0 s: observe
    assert s.machine is not None and _state(s.machine) == "observe"
    h.tick_and_wait()  # the window opens now
    assert _opened(s) == 1000.0
    s.window.theodolite.append((1, "M1", 1.0, 0.1, "deck"))
    h.now += 10.0
    h.tick_and_wait()  # closed: an Observation with the one (unusable) measurement
    assert _opened(s) is None and s.window.theodolite == []
    assert _state(s.machine) == "observe" and s.machine.samples == 0
    assert s.exclusions  # the measurement had no attitude: the report says why
    assert not s.abort("pm-other").done
    answer = s.abort("")
    assert answer.done and answer.message == f"calibration {s.session_id} aborted"
    assert _state(s.machine) == "aborted" and h.ended == [s.machine]
    assert not _collecting(s) and not s.abort("").done


def test_an_abort_during_a_step_takes_effect_when_it_ends() -> None:
    settings = load_settings(PARAMS)
    h = _Harness()
    s = h.session
    s.start(settings, [], observation_s=10.0, warm_up_s=0.0, max_attempts=1)
    machine = s.machine
    assert machine is not None
    release = threading.Event()
    s._run_step(machine, release.wait)  # a long step (a regression)
    answer = s.abort("")
    assert answer.done and "aborting when its running step (warm_up) ends" in answer.message
    assert _state(machine) == "warm_up" and not s.collect_step()
    release.set()
    deadline = time.monotonic() + 10.0
    while not s.collect_step():
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert _state(machine) == "aborted" and h.ended == [machine]
    s.shutdown()


def test_the_report_values_of_the_result_in_force() -> None:
    assert calibration_values(None, None, 0.0) == {"state": "idle", "result in force": "none"}
    record = replace(calibration_in_force("cal-1"), stamp_ns=100 * 10**9, time_offset=0.002)
    values = calibration_values(None, record, 160.0)
    assert values["result in force"] == "cal-1" and values["calibration age (s)"] == 60.0
    assert math.isclose(values["time offset (ms)"], 2.0) and values["motion terms"] == "none"


def test_a_window_in_which_nothing_came_fails_the_attempt_at_its_end() -> None:
    """No data flowing: the 10 s window asked for is the answer, not 30 s of slack."""
    h = _Harness()
    s = h.session
    started = s.start(load_settings(PARAMS), [], observation_s=10.0, warm_up_s=0.0, max_attempts=1)
    assert started.done
    h.tick_and_wait()  # warm-up of 0 s: observe
    h.tick_and_wait()  # the window opens now
    h.now += 10.0
    h.tick_and_wait()  # closed, nothing in it
    assert s.machine is not None and _state(s.machine) == "failed"
    assert "nothing received in the 10 s window" in s.machine.message, s.machine.message
    assert any("nothing received" in line for line in h.log.lines)
