"""Compensation node: theodolite/angles + ship state + calibration → theodolite/compensated.

Every measurement leads to exactly one CompensatedAngles, computed by
:func:`theodolite_comp.procedure.stream_compensation.compensate_measurements` — the
same function the offline `compensate` uses. The attitude of the fused ship
state is buffered and interpolated to each measurement's epoch (its stamp plus
the calibration's clock offset). A measurement whose epoch is newer than the
latest attitude waits for it at most ``max_wait_s`` (wall clock); then it is
computed with what there is (INVALID if its epoch is not covered).
Measurements are answered in the order they arrived.

With ``max_extrapolation_s`` > 0 a measurement whose epoch is at most that much
newer than the latest attitude is answered at once, with the attitude
extrapolated to its epoch (:mod:`theodolite_comp.procedure.attitude_extrapolation`);
the error that adds is estimated per measurement, included in its
``azimuth_stddev``/``elevation_stddev`` and reported on /diagnostics.

Each callback takes the whole backlog of its input queue
(:func:`batch_subscription`) and answers what is ready in one batch: at 1 kHz
rclpy's one-message-per-wait executor would otherwise fall behind.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import DatabaseError
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.nodes.messages import model_of_record, result_in_force
from theodolite_comp.nodes.qos import (
    ATTITUDE_DEPTH,
    RESULT_QOS,
    output_qos,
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
    take_waiting,
)
from theodolite_comp.nodes.serialized import compensated_records, measurement_rows
from theodolite_comp.procedure.attitude_buffer import placed_position
from theodolite_comp.procedure.attitude_buffer import station_track as _station_track
from theodolite_comp.procedure.calibration_window import Measurement, theodolite_series
from theodolite_comp.procedure.in_mission import InMissionStream
from theodolite_comp.procedure.live_compensation import LiveCompensation
from theodolite_comp.procedure.mission_record import MISSION_CAMPAIGN
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CompensatedAngles,
    ShipState,
    TheodoliteAngles,
)

# _station_track: where it was before the buffer moved to procedure (a test imports it).
__all__ = ["CompensationNode", "_station_track", "main"]

NODE_NAME = "compensation_node"

SPECS: tuple[ParameterSpec, ...] = node_specs(NODE_NAME)


class CompensationNode(Node):
    """theodolite/angles → theodolite/compensated (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = NodeParameters(self, SPECS, on_change=self._parameters_changed)
        self.settings = shared_settings(self.params)
        # The outputs' stddev under a calibration with a covariance needs the attitude
        # rates (a Savitzky-Golay fit): scipy.signal, imported now rather than in the
        # first callback under such a calibration, which would hold the outputs ~1 s.
        self._rates_import = import_in_background(RATES_MODULE)
        # The stream reads the parameters' current values at each use.
        self._live = LiveCompensation[Measurement](self.settings, self.params.values)
        self._record_due = time.monotonic() + self.params["mission_record_interval_s"]
        self._meters = {"theodolite": RateMeter(), "ship_state": RateMeter()}
        self._db_problem = ""
        self._pub = self.create_publisher(
            CompensatedAngles,
            "theodolite/compensated",
            output_qos(self.params["input_queue_depth"]),
        )
        # Inputs only once it is imported: an import running beside the stream holds the GIL
        # in turns with the callbacks (on a busy machine for seconds, and inputs were lost).
        self._rates_import.result()
        batch_subscription(
            self,
            TheodoliteAngles,
            "theodolite/angles",
            self._on_measurements,
            sensor_qos(self.params["input_queue_depth"]),
            raw=True,
        )
        # Reliable: ship_state is our own, and a lost sample is a gap in the attitude
        # (best effort loses samples in transport when this process is short of CPU).
        self._states = batch_subscription(
            self, ShipState, "ship_state", self._on_states, output_qos(ATTITUDE_DEPTH)
        )
        self.create_subscription(
            CalibrationResult, "calibration/result", self._on_result, RESULT_QOS
        )
        if self.params["load_calibration_from_database"]:
            self._load_from_database()
        self._timer = self.create_timer(0.01, self._flush_expired)
        self._diagnostics = Diagnostics(self, self._report)
        self.get_logger().info("ready")

    @property
    def calibration(self) -> AttitudeErrorModel | None:
        """The calibration in force (None: outputs UNCOMPENSATED)."""
        return self._live.calibration

    @property
    def _stream(self) -> InMissionStream | None:
        return self._live.stream

    # The stream's state under the names the tests read.
    _pending = property(lambda self: self._live.pending)
    _status = property(lambda self: self._live.status)
    _invalid = property(lambda self: self._live.invalid)
    _unknown_targets = property(lambda self: self._live.unknown_targets)
    _extrapolation = property(lambda self: self._live.extrapolation)
    _att_t = property(lambda self: self._live.attitude.stamps)
    _att_rph = property(lambda self: self._live.attitude.angles)
    _att_pos = property(lambda self: self._live.attitude.positions)
    _excluded = property(lambda self: self._live.attitude.excluded)

    def _time_offset_ns(self) -> int:
        return self._live.time_offset_ns

    # --- calibration in force ---------------------------------------------
    def _load_from_database(self) -> None:
        url = self.params["database_url"]
        try:
            with RegressionDatabase(url) as db:
                record = db.latest_in_force()
                unreadable = db.unreadable_rows
        except DatabaseError as err:
            self._db_problem = str(err)
            self.get_logger().error(
                f"database unreachable at start-up: {err}; waiting for calibration/result"
            )
            return
        for row in unreadable:  # passed over for the newest readable calibration
            self.get_logger().warning(f"skipped {row.describe()}")
        if record is not None and self.calibration is None:
            self._put_in_force(model_of_record(record), "database")
            self.get_logger().info(f"calibration {record.calibration_id} in force (database)")

    def _put_in_force(self, model: AttitudeErrorModel, source: str) -> None:
        """A new calibration: the last one's in-mission terms stored, a new estimate begun."""
        self._store_mission_record()
        self._live.put_in_force(model, source)

    def _store_mission_record(self) -> None:
        """Store what the in-mission estimate measured since the last record (if anything)."""
        self._record_due = time.monotonic() + self.params["mission_record_interval_s"]
        if not self.params["store_mission_terms"]:
            return
        taken = self._live.take_mission_record()
        if taken is None:
            return
        record, status = taken
        try:
            with RegressionDatabase(self.params["database_url"]) as db:
                db.store(record, campaign=MISSION_CAMPAIGN, run=record.calibration_id)
        except DatabaseError as err:
            self.get_logger().error(f"in-mission terms {record.calibration_id} not stored: {err}")
            return
        self.get_logger().info(f"in-mission terms stored as {record.calibration_id} ({status})")

    def _on_result(self, msg: CalibrationResult) -> None:
        model = result_in_force(msg)
        if model is None:
            self.get_logger().warning(
                f"calibration/result {msg.calibration_id!r} "
                f"({msg.decision}) is not usable; keeping "
                f"{self.calibration.calibration_id if self.calibration else 'none'}"
            )
            return
        self._put_in_force(model, "calibration/result")
        self.get_logger().info(f"calibration {model.calibration_id} in force ({msg.decision})")

    def _parameters_changed(self, names: list[str]) -> None:
        # The others are read at each use; the in-mission settings apply from the
        # next calibration in force (the running estimate keeps its own).
        if changes_settings(names):
            self.settings = self._live.settings = shared_settings(self.params)

    # --- inputs -------------------------------------------------------------
    def _on_states(self, states: list[ShipState]) -> None:
        self._meters["ship_state"].took(time.monotonic(), len(states))
        for msg in states:
            a = msg.attitude
            t = stamp_ns(a.header.stamp)
            where = placed_position(msg.antennas_in_use, msg.latitude, msg.longitude, msg.height)
            gap = self._live.take_state(t, (a.roll, a.pitch, a.heading), where, valid=msg.valid)
            if gap is not None:
                self.get_logger().warning(
                    f"ship_state: attitude gap of {gap:.3f} s "
                    f"before stamp {t * 1e-9:.3f}; measurements in it are INVALID"
                )
        self._live.trim()
        debug(self, lambda: f"ship_state: {len(states)} state(s) taken")
        self._flush()
        if self.params["mission_record_interval_s"] > 0.0 and time.monotonic() >= self._record_due:
            self._store_mission_record()

    def _on_measurements(self, records: list[bytes]) -> None:
        now = time.monotonic()
        self._meters["theodolite"].took(now, len(records))
        self._live.pending.add(now, ((m[0], m) for m in measurement_rows(records)))
        # Answered in batches: what the attitude already covers (all of it when
        # extrapolating), the rest on the next attitude sample or the 10 ms timer.
        self._flush()

    def _flush_expired(self) -> None:
        # Late is not missing: the attitude a starved process has not run to take yet
        # is taken first, so a measurement waits out max_wait_s only when none came.
        take_waiting(self._states, self._on_states, ATTITUDE_DEPTH)
        self._flush(expire_before=time.monotonic() - self.params["max_wait_s"])

    # --- outputs -----------------------------------------------------------------
    def _flush(self, expire_before: float | None = None) -> None:
        """Answer the arrival-ordered prefix of measurements that are ready or waited enough."""
        batch = self._live.take_ready(expire_before)
        if not batch:
            return
        series = theodolite_series(batch)
        compensated = self._live.compensate(series)
        for record in compensated_records(series, compensated, self.params["station_frame_id"]):
            self._pub.publish(record)
        debug(
            self,
            lambda: (
                f"answered {len(batch)} measurement(s)"
                + (" (some after waiting max_wait_s)" if expire_before is not None else "")
            ),
        )

    # --- diagnostics ---------------------------------------------------------
    def _report(self) -> tuple[bytes, str, dict[str, Any]]:
        now = time.monotonic()
        values: dict[str, Any] = {
            "calibration in force": self.calibration.calibration_id if self.calibration else "none",
            "calibration source": self._live.calibration_source,
            "pending measurements": len(self._live.pending),
        }
        values.update(input_values(self._meters, now))
        values.update(self._live.values())
        problems = list(self.params.problems)
        if self._db_problem:
            problems.append(f"database: {self._db_problem}")
        for i, p in enumerate(problems):
            values[f"problem {i + 1}"] = p
        if problems:
            return ERROR, "; ".join(problems), values
        if self.calibration is None:
            return WARN, "no calibration in force: outputs UNCOMPENSATED", values
        if self._meters["ship_state"].age(now) > 1.0:
            return WARN, "ship state stale: outputs INVALID", values
        return OK, f"compensating with {self.calibration.calibration_id}", values

    def destroy_node(self) -> None:
        """Store the in-mission terms measured since the last record, then go."""
        try:
            self._store_mission_record()
        finally:
            super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run theodolite_comp compensation_node`."""
    return run_node(CompensationNode, args, usage=node_usage(NODE_NAME, __doc__ or "", SPECS))


if __name__ == "__main__":
    sys.exit(main())
