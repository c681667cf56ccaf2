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
import sys
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import Imu, NavSatFix

from theodolite_comp.database.service_connection import ServiceConnection
from theodolite_comp.database.store_retry import keep_dirs_of, keep_unstored
from theodolite_comp.nodes.messages import calibration_state, record_to_result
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
    RATES_MODULE,
    WARN,
    Diagnostics,
    NodeParameters,
    ParameterSpec,
    RateMeter,
    batch_subscription,
    changes_settings,
    debug,
    import_in_background,
    input_values,
    node_specs,
    node_usage,
    run_node,
    shared_settings,
    stamp_ns,
)
from theodolite_comp.nodes.serialized import measurement_rows
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.calibration_session import (
    CalibrationSession,
    calibration_values,
    outcome_in_force,
)
from theodolite_comp.procedure.calibration_window import attitude_series as _attitude_series
from theodolite_comp.procedure.pre_mission_batches import BatchPreMission
from theodolite_comp.procedure.series import orientation_angles
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CalibrationState,
    ShipAttitude,
    TheodoliteAngles,
)
from theodolite_comp_msgs.srv import AbortCalibration, StartCalibration

# _attitude_series: where it was before the window moved to procedure (a test imports it).
__all__ = ["CalibrationNode", "_attitude_series", "main"]

NODE_NAME = "calibration_node"

SPECS: tuple[ParameterSpec, ...] = node_specs(NODE_NAME)


class CalibrationNode(Node):
    """The pre-mission calibration service (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = NodeParameters(self, SPECS, on_change=self._parameters_changed)
        self.settings = shared_settings(self.params)
        self._rates_import = import_in_background(RATES_MODULE)
        # The session reads the parameters' current values when a calibration starts.
        self._db = ServiceConnection(lambda: self.params["database_url"], self.get_logger().error)
        self.session = CalibrationSession(
            self.params.values,
            clock=self._now,
            extrapolate=self._db.extrapolate,
            store=self._store,
            term_history=self._db.stored_terms,
            log=self.get_logger(),
            changed=self._publish_state,
            ended=self._finish,
        )
        self.in_force: CalibrationRecord | None = None
        self._meters = {k: RateMeter() for k in ("theodolite", "attitude", "gps1", "gps2")}
        self._result_pub = self.create_publisher(
            CalibrationResult, "calibration/result", RESULT_QOS
        )
        self._state_pub = self.create_publisher(CalibrationState, "calibration/state", 10)
        # Inputs only once it is imported (the compensation node's reason).
        self._rates_import.result()
        batch_subscription(
            self,
            TheodoliteAngles,
            "theodolite/angles",
            self._on_theodolite,
            sensor_qos(THEODOLITE_DEPTH),
            raw=True,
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
        self._db.connect()
        self._republish_in_force()
        self._timer = self.create_timer(self.params["tick_period_s"], self._tick)
        self._diagnostics = Diagnostics(self, self._report)
        self.get_logger().info("ready")

    @property
    def machine(self) -> BatchPreMission | None:
        """The procedure of the calibration started last (None before any)."""
        return self.session.machine

    def _parameters_changed(self, names: list[str]) -> None:
        # The session reads its options when a calibration starts; a running one keeps
        # the settings it started with.
        # (database_url: the connection follows it at its next use.)
        if changes_settings(names):
            self.settings = shared_settings(self.params)

    # --- database -----------------------------------------------------------
    def _republish_in_force(self) -> None:
        record = self._db.latest_in_force()
        if record is not None:
            self.in_force = record
            self._result_pub.publish(record_to_result(record))
            self.get_logger().info(f"republished the result in force: {record.calibration_id}")

    def _store(self, record: CalibrationRecord) -> None:
        self._db.store(record, campaign=self.params["campaign"], run=self._run())

    def _run(self) -> str:
        """The database run of the records: the parameter, or the calibration id."""
        return str(self.params["run"] or self.session.session_id)

    # --- inputs ----------------------------------------------------------------
    def _on_theodolite(self, records: list[bytes]) -> None:
        self._meters["theodolite"].took(self._now(), len(records))
        debug(
            self,
            lambda: (
                f"theodolite: {len(records)} measurement(s) taken"
                + (" into the window" if self.session.collecting else " (no calibration running)")
            ),
        )
        if not self.session.collecting:
            return
        self.session.window.theodolite.extend(m for m in measurement_rows(records) if m[1])

    def _on_attitudes(self, batch: list[ShipAttitude]) -> None:
        self._meters["attitude"].note_batch(len(batch))
        for msg in batch:
            self._on_attitude(msg.header.stamp, (msg.roll, msg.pitch, msg.heading))
        debug(self, lambda: f"attitude: {len(batch)} sample(s) taken")

    def _on_attitude(self, stamp: Any, angles: tuple[float, float, float], fault: str = "") -> None:
        self._meters["attitude"].tick(self._now())
        if self.session.collecting:
            self.session.window.attitude.append((stamp_ns(stamp), *angles, fault))

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        # An unusable orientation is kept as an excluded sample: the epochs around it are not used.
        angles, fault = orientation_angles(o.x, o.y, o.z, o.w)
        self._on_attitude(msg.header.stamp, angles, fault)

    def _on_fix(self, antenna: int, msg: NavSatFix) -> None:
        self._meters[f"gps{antenna}"].tick(self._now())
        if self.session.collecting:
            fix = (msg.latitude, msg.longitude, msg.altitude, msg.status.status)
            self.session.window.fixes[antenna].append((stamp_ns(msg.header.stamp), *fix))

    # --- services ----------------------------------------------------------------
    def _start(self, request: Any, response: Any) -> Any:
        answer = self.session.start(
            self.settings,
            self.params.problems,
            observation_s=request.observation_s,
            warm_up_s=request.warm_up_s,
            max_attempts=request.max_attempts,
        )
        response.accepted = answer.done
        response.calibration_id = answer.calibration_id
        response.message = answer.message
        return response

    def _abort(self, request: Any, response: Any) -> Any:
        answer = self.session.abort(request.calibration_id)
        response.aborted = answer.done
        response.message = answer.message
        return response

    # --- the procedure's clock ---------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _tick(self) -> None:
        self.session.tick(self.params["attitude_source"])

    def _finish(self, machine: BatchPreMission) -> None:
        """The procedure ended: its outcome in force published, its unstored records kept."""
        outcome = outcome_in_force(machine)
        if outcome is not None:
            self.in_force = outcome
            self._result_pub.publish(record_to_result(outcome))
        for record, reason in machine.unstored:
            self.get_logger().error(f"record {record.calibration_id} not stored: {reason}")
            self._keep(record)

    def _keep(self, record: CalibrationRecord) -> None:
        """An unstored record goes to a file (beside the database, else the working or the user's
        state directory: `db import` stores it later)."""
        url = self.params["database_url"]
        try:
            path, refusals = keep_unstored(
                record,
                campaign=self.params["campaign"],
                run=self._run(),
                directories=keep_dirs_of(url),
            )
        except OSError as err:
            self.get_logger().error(f"record {record.calibration_id} lost: {err}")
            return
        for refusal in refusals:
            self.get_logger().warning(f"record {record.calibration_id} not kept in {refusal}")
        self.get_logger().warning(
            f"record {record.calibration_id} kept in {path}: "
            f"theodolite-comp db import {path} --database-url URL stores it"
        )

    def _publish_state(self) -> None:
        msg = calibration_state(self.session.machine, self.session.session_id)
        msg.header.stamp = self.get_clock().now().to_msg()
        self._state_pub.publish(msg)

    def _report(self) -> tuple[bytes, str, dict[str, Any]]:
        now = self._now()
        values: dict[str, Any] = input_values(self._meters, now)
        values.update(calibration_values(self.machine, self.in_force, now))
        exclusions = self.session.exclusions
        values.update({f"not used (last window): {k}": v for k, v in exclusions.items()})
        problems = list(self.params.problems)
        if self._db.problem:
            problems.append(f"database: {self._db.problem}")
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
        self.session.shutdown()
        self._db.close()
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run theodolite_comp calibration_node`."""
    return run_node(CalibrationNode, args, usage=node_usage(NODE_NAME, __doc__ or "", SPECS))


if __name__ == "__main__":
    sys.exit(main())
