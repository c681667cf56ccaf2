"""Calibration node: the pre-mission procedure (METHOD.md §7) behind a service.

``calibration/start`` (StartCalibration) starts a calibration and returns at
once with its id; ``calibration/abort`` stops it. The procedure is
:class:`theodolite_comp.procedure.pre_mission.PreMission`, driven by a timer with the
node's clock; each observation window's measurements go through the same
code as the offline `regress` (:mod:`theodolite_comp.procedure.pre_mission_batches`).
Every attempt is stored in the regression database; ``calibration/state``
reports state, progress and attempt; the outcome in force is published on
``calibration/result`` (reliable, transient-local: a late joiner gets it). At
start-up the node republishes the result in force from the database.

Inputs are the raw sensors, as for the offline `regress`: ``theodolite/angles``,
``attitude`` (or ``imu``), ``gps1/fix``, ``gps2/fix``.

The long work — building a window's observations, the regression, the Eq. 14
extrapolation and the database writes — runs on a worker thread of the node's
own, one step at a time, so that its subscriptions keep taking the sensors'
messages meanwhile (none is lost at 1 kHz) and the services keep answering. An
abort that comes during such a step takes effect when the step ends.
"""

from __future__ import annotations

import functools
import itertools
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.database.store_retry import keep_dir_of, keep_unstored
from theodolite_comp.errors import DatabaseError, EstimationError, InputError
from theodolite_comp.method.attitude import quaternion_to_attitude
from theodolite_comp.method.extrapolation import ExtrapolatedErrors
from theodolite_comp.nodes.messages import record_to_result
from theodolite_comp.nodes.qos import (
    ATTITUDE_DEPTH,
    GPS_DEPTH,
    RESULT_QOS,
    THEODOLITE_DEPTH,
    sensor_qos,
)
from theodolite_comp.nodes.ros_support import (
    ERROR,
    OK,
    WARN,
    Diagnostics,
    NodeParameters,
    ParameterSpec,
    RateMeter,
    batch_subscription,
    input_values,
    node_specs,
    run_node,
    shared_settings,
    stamp_ns,
)
from theodolite_comp.procedure.calibration import new_calibration_id
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.pre_mission import (
    TERMINAL_STATES,
    Abort,
    Observation,
    Start,
    State,
    Tick,
)
from theodolite_comp.procedure.pre_mission_batches import (
    BatchPreMission,
    ObservationBatch,
    batch_pre_mission,
    observation_batch,
    pre_mission_config,
)
from theodolite_comp.procedure.regression_history import StoredTerm
from theodolite_comp.procedure.sample_validation import Verdicts, quaternion_fault
from theodolite_comp.procedure.series import (
    AttitudeSeries,
    FixSeries,
    TheodoliteSeries,
    sorted_attitude_series,
    sorted_fix_series,
)
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CalibrationState,
    ShipAttitude,
    TheodoliteAngles,
)
from theodolite_comp_msgs.srv import AbortCalibration, StartCalibration

NODE_NAME = "calibration_node"

SPECS: tuple[ParameterSpec, ...] = node_specs(NODE_NAME)

TERMINAL_IN_FORCE = (State.ACCEPTED, State.BLENDED, State.EXTRAPOLATED)


class CalibrationNode(Node):
    """The pre-mission calibration service (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = NodeParameters(self, SPECS)
        self.settings = shared_settings(self.params)
        self.started_at = self._now()
        self.machine: BatchPreMission | None = None
        self.session_id = ""
        self.in_force: CalibrationRecord | None = None
        self._db: RegressionDatabase | None = None
        self._db_problem = ""
        self._window_start: float | None = None
        self._theodolite: list[tuple[int, str, float, float, str]] = []
        # (stamp, roll, pitch, heading, reason an Imu orientation is unusable or "")
        self._attitude: list[tuple[int, float, float, float, str]] = []
        self._exclusions: dict[str, int] = {}
        self._fixes: dict[int, list[tuple[int, float, float, float, int]]] = {1: [], 2: []}
        self._meters = {k: RateMeter() for k in ("theodolite", "attitude", "gps1", "gps2")}
        # One step of the procedure at a time, off the executor's thread.
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="calibration")
        self._step: Future[None] | None = None
        self._abort_requested = ""
        self._result_pub = self.create_publisher(
            CalibrationResult, "calibration/result", RESULT_QOS
        )
        self._state_pub = self.create_publisher(CalibrationState, "calibration/state", 10)
        batch_subscription(
            self,
            TheodoliteAngles,
            "theodolite/angles",
            self._on_theodolite,
            sensor_qos(THEODOLITE_DEPTH),
        )
        if self.params["attitude_source"] == "imu":
            self.create_subscription(Imu, "imu", self._on_imu, sensor_qos(ATTITUDE_DEPTH))
        else:
            batch_subscription(
                self,
                ShipAttitude,
                "attitude",
                self._on_attitudes,
                sensor_qos(ATTITUDE_DEPTH),
            )
        for antenna in (1, 2):
            self.create_subscription(
                NavSatFix,
                f"gps{antenna}/fix",
                functools.partial(self._on_fix, antenna),
                sensor_qos(GPS_DEPTH),
            )
        self.create_service(StartCalibration, "calibration/start", self._start)
        self.create_service(AbortCalibration, "calibration/abort", self._abort)
        self._connect_database()
        self._republish_in_force()
        self._timer = self.create_timer(self.params["tick_period_s"], self._tick)
        self._diagnostics = Diagnostics(self, self._report)
        self.get_logger().info("ready")

    # --- database -----------------------------------------------------------
    def _connect_database(self) -> bool:
        if self._db is not None:
            return True
        try:
            self._db = RegressionDatabase(self.params["database_url"]).__enter__()
        except DatabaseError as err:
            self._db_problem = str(err)
            self.get_logger().error(f"regression database unreachable: {err}")
            return False
        self._db_problem = ""
        return True

    def _republish_in_force(self) -> None:
        if self._db is None:
            return
        try:
            record = self._db.latest_in_force()
        except DatabaseError as err:
            self._db_problem = str(err)
            return
        if record is not None:
            self.in_force = record
            self._result_pub.publish(record_to_result(record))
            self.get_logger().info(f"republished the result in force: {record.calibration_id}")

    def _store(self, record: CalibrationRecord) -> None:
        if not self._connect_database():
            raise DatabaseError(f"database unreachable: {self._db_problem}")
        assert self._db is not None
        self._db.store(
            record, campaign=self.params["campaign"], run=self.params["run"] or self.session_id
        )

    def _extrapolate(self, ks: float, power_on_s: float | None) -> ExtrapolatedErrors:
        if not self._connect_database():
            raise EstimationError(f"no extrapolation: database unreachable: {self._db_problem}")
        assert self._db is not None
        return self._db.extrapolate(ks, power_on_s).at(ks)

    def _stored_terms(self, ks: float, power_on_s: float | None) -> Mapping[str, StoredTerm]:
        if not self._connect_database():
            raise EstimationError(f"database unreachable: {self._db_problem}")
        assert self._db is not None
        return self._db.stored_terms(ks, power_on_s)

    # --- inputs ----------------------------------------------------------------
    def _collecting(self) -> bool:
        return self.machine is not None and not self.machine.state.terminal

    def _on_theodolite(self, measurements: list[TheodoliteAngles]) -> None:
        self._meters["theodolite"].took(self._now(), len(measurements))
        collecting = self._collecting()
        for m in measurements:
            if collecting and m.target_id:
                self._theodolite.append(
                    (
                        stamp_ns(m.header.stamp),
                        m.target_id,
                        m.azimuth,
                        m.elevation,
                        m.header.frame_id,
                    )
                )

    def _on_attitudes(self, batch: list[ShipAttitude]) -> None:
        self._meters["attitude"].note_batch(len(batch))
        for msg in batch:
            self._on_attitude(msg)

    def _on_attitude(self, msg: ShipAttitude, fault: str = "") -> None:
        self._meters["attitude"].tick(self._now())
        if self._collecting():
            t = stamp_ns(msg.header.stamp)
            self._attitude.append((t, msg.roll, msg.pitch, msg.heading, fault))

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        fault = quaternion_fault(o.x, o.y, o.z, o.w)
        if fault:  # kept as an excluded sample: the epochs around it are not used
            nan = math.nan
            unusable = ShipAttitude(header=msg.header, roll=nan, pitch=nan, heading=nan)
            self._on_attitude(unusable, fault)
            return
        att = quaternion_to_attitude(np.array([o.x, o.y, o.z, o.w]))
        self._on_attitude(
            ShipAttitude(
                header=msg.header,
                roll=float(att.roll),
                pitch=float(att.pitch),
                heading=float(att.heading),
            )
        )

    def _on_fix(self, antenna: int, msg: NavSatFix) -> None:
        self._meters[f"gps{antenna}"].tick(self._now())
        if self._collecting():
            self._fixes[antenna].append(
                (
                    stamp_ns(msg.header.stamp),
                    msg.latitude,
                    msg.longitude,
                    msg.altitude,
                    msg.status.status,
                )
            )

    # --- services ----------------------------------------------------------------
    def _start(self, request: Any, response: Any) -> Any:
        self._collect_step()
        if self._collecting() or self._step is not None:
            assert self.machine is not None
            response.accepted = False
            response.calibration_id = self.session_id
            response.message = (
                f"calibration {self.session_id} is already running ({self.machine.state.value})"
            )
            return response
        if self.settings is None:
            response.accepted = False
            response.message = "not configured: " + "; ".join(self.params.problems)
            return response
        observation_s = (
            request.observation_s if request.observation_s > 0 else self.params["observation_s"]
        )
        # NaN or negative: the node's default; 0 is a real value (no warm-up).
        wanted_warm_up = request.warm_up_s
        default_warm_up = math.isnan(wanted_warm_up) or wanted_warm_up < 0
        try:
            config = pre_mission_config(
                self.settings,
                warm_up_s=self.params["warm_up_s"] if default_warm_up else wanted_warm_up,
                min_samples=self.params["min_samples"],
                window_s=observation_s,
                retry_delay_s=self.params["retry_delay_s"],
                max_attempts=request.max_attempts or self.params["max_attempts"],
                require_extrapolation=self.params["require_extrapolation"],
                ship_id=self.params["ship_id"],
                device_id=self.params["device_id"],
            )
        except InputError as err:
            response.accepted = False
            response.message = f"invalid options: {err}"
            return response
        self.session_id = new_calibration_id("pm")
        counter = itertools.count(1)
        power_on = self.params["power_on_stamp"] or self.started_at
        deadline = self.params["mission_start_stamp"] or None
        self._observation_s = observation_s
        self._clear_buffers()
        self.machine = batch_pre_mission(
            self.settings,
            config,
            extrapolate=self._extrapolate,
            store=self._store,
            clock=self._now,
            power_on_at=power_on,
            deadline=deadline,
            new_id=lambda: f"{self.session_id}-{next(counter)}",
            term_history=self._stored_terms,
        )
        self.machine.handle(Start())
        self.get_logger().info(f"calibration {self.session_id} started ({self.machine.message})")
        self._publish_state()
        response.accepted = True
        response.calibration_id = self.session_id
        response.message = self.machine.message
        return response

    def _abort(self, request: Any, response: Any) -> Any:
        wanted = request.calibration_id
        if not self._collecting() or (wanted and wanted != self.session_id):
            response.aborted = False
            response.message = (
                f"no calibration {wanted!r} running" if wanted else "no calibration running"
            )
            return response
        assert self.machine is not None
        response.aborted = True
        if self._step is not None and not self._step.done():
            self._abort_requested = "aborted by the operator"
            response.message = (
                f"calibration {self.session_id}: aborting when its running step "
                f"({self.machine.state.value}) ends; calibration/state says when"
            )
            return response
        self._collect_step()
        if self.machine.state.terminal:  # the step that just ended finished it
            response.aborted = False
            response.message = (
                f"calibration {self.session_id} already ended: {self.machine.message}"
            )
            return response
        self.machine.handle(Abort("aborted by the operator"))
        self._finish(self.machine)
        self._publish_state()
        response.message = f"calibration {self.session_id} aborted"
        return response

    # --- the procedure's clock ---------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _clear_buffers(self) -> None:
        self._theodolite.clear()
        self._attitude.clear()
        for fixes in self._fixes.values():
            fixes.clear()
        self._window_start = None

    def _tick(self) -> None:
        if not self._collect_step():
            self._publish_state()  # a step is still running: its state, progress
            return
        machine = self.machine
        if machine is None or machine.state.terminal:
            self._publish_state()
            return
        if machine.wants_observations:
            now = self._now()
            if self._window_start is None:
                self._window_start = now
                self._theodolite.clear()  # this window's measurements only
            if now - self._window_start >= self._observation_s:
                window = self._take_window()
                self._window_start = None
                self._run_step(machine, lambda: machine.handle(Observation(self._batch(*window))))
                return
        self._run_step(machine, lambda: machine.handle(Tick()))

    def _run_step(self, machine: BatchPreMission, step: Callable[[], object]) -> None:
        """Run one event of the procedure on the worker thread (the regression may take seconds)."""

        def run() -> None:
            try:
                step()
            except (InputError, EstimationError) as err:
                self.get_logger().error(f"calibration {self.session_id}: {err}")

        self._step = self._worker.submit(run)
        self._publish_state()

    def _collect_step(self) -> bool:
        """Finish after the worker's last step, if it has ended; False while it runs."""
        step = self._step
        if step is None:
            return True
        if not step.done():
            return False
        self._step = None
        step.result()  # an unexpected error of the step is the node's own: raise it here
        machine = self.machine
        assert machine is not None
        if self._abort_requested and not machine.state.terminal:
            machine.handle(Abort(self._abort_requested))
        elif self._abort_requested:
            self.get_logger().warning(
                f"calibration {self.session_id}: the abort came after its outcome "
                f"({machine.state.value})"
            )
        self._abort_requested = ""
        if machine.state in TERMINAL_STATES:  # (the step may have ended it)
            self._finish(machine)
        self._publish_state()
        return True

    def _take_window(self) -> tuple[list[Any], list[Any], dict[int, list[Any]], str]:
        """This window's measurements and the attitude and GPS so far; collecting goes on."""
        theodolite, self._theodolite = self._theodolite, []
        fixes = {a: list(f) for a, f in self._fixes.items()}
        return theodolite, list(self._attitude), fixes, self.params["attitude_source"]

    def _batch(
        self,
        theodolite: list[tuple[int, str, float, float, str]],
        attitude: list[tuple[int, float, float, float, str]],
        fixes: dict[int, list[tuple[int, float, float, float, int]]],
        topic: str,
    ) -> ObservationBatch:
        """A window's measurements, with the attitude (from ``topic``) and GPS around them."""
        assert self.settings is not None
        theo = TheodoliteSeries(
            stamp_ns=np.array([m[0] for m in theodolite], dtype=np.int64),
            target_id=np.array([m[1] for m in theodolite], dtype=np.str_),
            azimuth=np.array([m[2] for m in theodolite], dtype=np.float64),
            elevation=np.array([m[3] for m in theodolite], dtype=np.float64),
            frame_id=np.array([m[4] for m in theodolite], dtype=np.str_),
        )
        att = _attitude_series(attitude, topic)
        gps = [_fix_series(fixes[a], f"gps{a}/fix") for a in (1, 2)]
        batch = observation_batch(theo, att, gps[0], gps[1], self.settings)
        for reason, count in batch.observations.excluded.items():
            self.get_logger().warning(f"{count} measurement(s) not used: {reason}")
        for key, count in batch.observations.samples_excluded.items():
            self.get_logger().warning(f"{count} sample(s) not used: {key}")
        for problem in att.wrong_unit:
            self.get_logger().error(problem)
        self._exclusions = batch.observations.exclusions()  # (one assignment: the report reads it)
        return batch

    def _finish(self, machine: BatchPreMission) -> None:
        outcome = machine.outcome
        self.get_logger().info(
            f"calibration {self.session_id}: {machine.state.value}: {machine.message}"
        )
        if outcome is not None and machine.state in TERMINAL_IN_FORCE:
            self.in_force = outcome
            self._result_pub.publish(record_to_result(outcome))
        for record, reason in machine.unstored:
            self.get_logger().error(f"record {record.calibration_id} not stored: {reason}")
            self._keep(record)
        self._clear_buffers()

    def _keep(self, record: CalibrationRecord) -> None:
        """An unstored record goes to a file beside the database (`db import` stores it later)."""
        url = self.params["database_url"]
        try:
            path = keep_unstored(
                record,
                campaign=self.params["campaign"],
                run=self.params["run"] or self.session_id,
                directory=keep_dir_of(url),
            )
        except OSError as err:
            self.get_logger().error(f"record {record.calibration_id} lost: cannot keep it: {err}")
            return
        self.get_logger().warning(
            f"record {record.calibration_id} kept in {path}: "
            f"theodolite-comp db import {path} --database-url URL stores it"
        )

    def _publish_state(self) -> None:
        msg = CalibrationState()
        msg.header.stamp = self.get_clock().now().to_msg()
        machine = self.machine
        if machine is None:
            msg.state, msg.message = "idle", "no calibration started"
        else:
            msg.calibration_id = self.session_id
            msg.state = machine.state.value
            msg.progress = float(machine.progress)
            msg.attempt = machine.attempt
            msg.max_attempts = machine.config.max_attempts
            msg.samples = machine.samples
            msg.message = machine.message
            if machine.outcome is not None:
                msg.message = f"{machine.message} [result {machine.outcome.calibration_id}]"
        self._state_pub.publish(msg)

    def _report(self) -> tuple[bytes, str, dict[str, Any]]:
        now = self._now()
        values: dict[str, Any] = input_values(self._meters, now)
        values["state"] = self.machine.state.value if self.machine else "idle"
        values["result in force"] = self.in_force.calibration_id if self.in_force else "none"
        if self.in_force is not None:
            values["calibration age (s)"] = now - self.in_force.stamp_ns * 1e-9
        if self.in_force is not None:
            values["time offset (ms)"] = self.in_force.time_offset * 1e3
            values["time offset stddev (ms)"] = self.in_force.time_offset_stddev * 1e3
            motion = self.in_force.motion
            values["motion terms"] = motion.describe() if motion is not None else "none"
        values.update({f"not used (last window): {k}": v for k, v in self._exclusions.items()})
        problems = list(self.params.problems)
        if self._db_problem:
            problems.append(f"database: {self._db_problem}")
        for i, p in enumerate(problems):
            values[f"problem {i + 1}"] = p
        if problems:
            return ERROR, "; ".join(problems), values
        jumps = self.machine.time_offset_warnings if self.machine else []
        for i, jump in enumerate(jumps):
            values[f"clock offset jump {i + 1}"] = jump
        terms = self.machine.motion_warnings if self.machine else []
        for i, line in enumerate(terms):
            values[f"motion term disagreement {i + 1}"] = line
        if jumps or terms:
            return WARN, (jumps or terms)[-1], values
        if self.in_force is None:
            return WARN, "no calibration in force", values
        return OK, f"result in force: {self.in_force.calibration_id}", values

    def destroy_node(self) -> None:
        self._worker.shutdown(wait=True, cancel_futures=True)
        if self._db is not None:
            self._db.close()
            self._db = None
        super().destroy_node()


def _attitude_series(
    samples: list[tuple[int, float, float, float, str]], topic: str
) -> AttitudeSeries:
    """The buffered samples as a series: the sample rule applied as offline."""
    stamps = np.array([s[0] for s in samples], dtype=np.int64)
    angles = np.array([s[1:4] for s in samples], dtype=np.float64).reshape(-1, 3)
    faults = [s[4] for s in samples]
    reasons = tuple(dict.fromkeys(f for f in faults if f))
    found = None
    if reasons:
        codes = np.array([reasons.index(f) + 1 if f else 0 for f in faults], dtype=np.uint16)
        found = Verdicts(codes, reasons)
    return sorted_attitude_series(
        stamps, angles[:, 0], angles[:, 1], angles[:, 2], topic, found=found
    )


def _fix_series(fixes: list[tuple[int, float, float, float, int]], topic: str) -> FixSeries | None:
    if not fixes:
        return None
    a = np.array([f[1:] for f in fixes], dtype=np.float64)
    return sorted_fix_series(
        np.array([f[0] for f in fixes], dtype=np.int64),
        a[:, 0],
        a[:, 1],
        a[:, 2],
        np.zeros((len(fixes), 9)),
        a[:, 3].astype(np.int8),
        topic,
    )


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run theodolite_comp calibration_node`."""
    return run_node(CalibrationNode, args)


if __name__ == "__main__":
    sys.exit(main())
