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

import bisect
import math
import sys
import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from rclpy.node import Node

from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import DatabaseError
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.method.attitude import DEFAULT_DERIVATIVE_WINDOW_S
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.method.geodesy import Geodetic, geodetic_to_ecef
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
    WARN,
    Diagnostics,
    NodeParameters,
    ParameterSpec,
    RateMeter,
    batch_subscription,
    import_in_background,
    input_values,
    node_specs,
    run_node,
    shared_settings,
    stamp_ns,
)
from theodolite_comp.procedure import sample_validation as sample_rule
from theodolite_comp.procedure.attitude_extrapolation import ERROR_WINDOW_S
from theodolite_comp.procedure.in_mission import (
    CAUSAL,
    InMissionStream,
    in_mission_values,
    settings_stream,
)
from theodolite_comp.procedure.mission_record import (
    MISSION_CAMPAIGN,
    mission_conditions,
    mission_record,
    mission_record_id,
)
from theodolite_comp.procedure.observations import StationTrack
from theodolite_comp.procedure.sample_validation import Verdicts
from theodolite_comp.procedure.series import (
    CONFLICTING_STAMP,
    REPEATED_SAMPLE,
    AttitudeSeries,
    ExcludedSamples,
    TheodoliteSeries,
)
from theodolite_comp.procedure.stream_compensation import (
    ExtrapolationError,
    compensate_measurements,
    derivative_lead_s,
    measurement_noise,
)
from theodolite_comp_msgs.msg import (
    CalibrationResult,
    CompensatedAngles,
    ShipState,
    TheodoliteAngles,
)

NODE_NAME = "compensation_node"

#: What `attitude_derivatives` imports to compute the rates (`stream_compensation`).
RATES_MODULE = "scipy.signal"

#: A ship state without an attitude epoch (the fusion node's stale or no-attitude-yet state).
STALE_STATE = "no attitude epoch (a stale state, not a sample)"

SPECS: tuple[ParameterSpec, ...] = node_specs(NODE_NAME)


class CompensationNode(Node):
    """theodolite/angles → theodolite/compensated (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = NodeParameters(self, SPECS)
        self.settings = shared_settings(self.params)
        self._noise = measurement_noise(self.settings) if self.settings else None
        # The outputs' stddev under a calibration with a covariance needs the attitude
        # rates (a Savitzky-Golay fit): scipy.signal, imported now rather than in the
        # first callback under such a calibration, which would hold the outputs ~1 s.
        self._rates_import = import_in_background(RATES_MODULE)
        self.calibration: AttitudeErrorModel | None = None
        self.calibration_source = "none"
        # Attitude history as parallel lists (sorted by stamp): a batch slices out
        # only the samples around its epochs, so kHz input stays cheap. The station's
        # position rides along (NaN without an antenna): the in-mission estimate needs it.
        self._att_t: list[int] = []
        self._att_rph: list[tuple[float, float, float]] = []
        self._att_pos: list[tuple[float, float, float]] = []
        self._stream: InMissionStream | None = None
        self._station: StationTrack | None = None
        self._record_due = time.monotonic() + self.params["mission_record_interval_s"]
        # Ship states whose attitude fails the sample rule: the epochs around them are INVALID.
        self._bad_t: deque[tuple[int, str]] = deque()
        self._excluded = Counter[str]()
        self._pending: deque[tuple[float, TheodoliteAngles]] = deque()
        self._meters = {"theodolite": RateMeter(), "ship_state": RateMeter()}
        self._status = Counter[str]()
        self._invalid = Counter[str]()
        self._unknown_targets = Counter[str]()
        self._extrapolation = _ExtrapolationStats()
        self._attitude_samples = 0  # ship states whose attitude entered the buffer
        self._attitude_gaps = 0  # longer than max_attitude_gap
        self._db_problem = ""
        self._pub = self.create_publisher(
            CompensatedAngles,
            "theodolite/compensated",
            output_qos(self.params["input_queue_depth"]),
        )
        batch_subscription(
            self,
            TheodoliteAngles,
            "theodolite/angles",
            self._on_measurements,
            sensor_qos(self.params["input_queue_depth"]),
        )
        # Reliable: ship_state is our own, and a lost sample is a gap in the attitude
        # (best effort loses samples in transport when this process is short of CPU).
        batch_subscription(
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

    # --- calibration in force ---------------------------------------------
    def _load_from_database(self) -> None:
        url = self.params["database_url"]
        try:
            with RegressionDatabase(url) as db:
                record = db.latest_in_force()
        except DatabaseError as err:
            self._db_problem = str(err)
            self.get_logger().error(
                f"database unreachable at start-up: {err}; waiting for calibration/result"
            )
            return
        if record is not None and self.calibration is None:
            self._put_in_force(model_of_record(record), "database")
            self.get_logger().info(f"calibration {record.calibration_id} in force (database)")

    def _put_in_force(self, model: AttitudeErrorModel, source: str) -> None:
        """A new calibration: the last one's in-mission terms stored, a new estimate begun."""
        self._store_mission_record()
        self.calibration = model
        self.calibration_source = source
        self._stream = (
            settings_stream(model, self.settings, keep_windows=False) if self.settings else None
        )

    def _store_mission_record(self) -> None:
        """Store what the in-mission estimate measured since the last record (if anything)."""
        stream, calibration = self._stream, self.calibration
        self._record_due = time.monotonic() + self.params["mission_record_interval_s"]
        if stream is None or calibration is None or not self.params["store_mission_terms"]:
            return
        report, first_ns, last_ns = stream.take_total()
        if not report.windows_used:
            return
        record = mission_record(
            report,
            calibration,
            mission_conditions(stream.log),
            calibration_id=mission_record_id(
                calibration.calibration_id, first_ns, last_ns, report.samples_used
            ),
            stamp_ns=last_ns,
        )
        try:
            with RegressionDatabase(self.params["database_url"]) as db:
                db.store(record, campaign=MISSION_CAMPAIGN, run=record.calibration_id)
        except DatabaseError as err:
            self.get_logger().error(f"in-mission terms {record.calibration_id} not stored: {err}")
            return
        self.get_logger().info(
            f"in-mission terms stored as {record.calibration_id} ({report.estimate.status})"
        )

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

    # --- inputs -------------------------------------------------------------
    def _on_states(self, states: list[ShipState]) -> None:
        self._meters["ship_state"].took(time.monotonic(), len(states))
        for msg in states:
            self._take_state(msg)
        if self._att_t:
            keep = self._att_t[-1] - int(self.params["attitude_buffer_s"] * 1e9)
            old = bisect.bisect_left(self._att_t, keep)
            if old > 256:  # trim in chunks, not per message
                del self._att_t[:old]
                del self._att_rph[:old]
                del self._att_pos[:old]
        self._flush()
        if self.params["mission_record_interval_s"] > 0.0 and time.monotonic() >= self._record_due:
            self._store_mission_record()

    def _take_state(self, msg: ShipState) -> None:
        """One ship state into the attitude buffer, or its attitude excluded (the sample rule)."""
        a = msg.attitude
        t = stamp_ns(a.header.stamp)
        if t == 0 and not msg.valid:
            # The fusion node's "attitude stale" state: stamped by its own clock, with no
            # attitude epoch. Not a sample; the gap it reports is in the attitude record.
            self._excluded[f"ship_state: {STALE_STATE}"] += 1
            return
        values = (a.roll, a.pitch, a.heading)
        reason = sample_rule.fault(sample_rule.ATTITUDE, values)
        if not reason and self._att_t and t == self._att_t[-1]:
            if values == self._att_rph[-1]:
                self._excluded[f"ship_state: {REPEATED_SAMPLE}"] += 1
                return
            # A conflict, as offline: both excluded (from now on: earlier answers stand).
            self._att_t.pop()
            self._att_rph.pop()
            self._att_pos.pop()
            self._exclude(t, CONFLICTING_STAMP)
            reason = CONFLICTING_STAMP
        elif not reason and self._bad_t and self._bad_t[-1] == (t, CONFLICTING_STAMP):
            reason = CONFLICTING_STAMP  # a third sample of a conflicting stamp
        if reason:  # no attitude (an invalid state), or a glitch: the epochs around it INVALID
            self._exclude(t, reason)
            return
        if self._att_t and t < self._att_t[-1]:
            # Late: the buffer must stay increasing (counted, dropped).
            self._excluded["ship_state: stamped before its predecessor (dropped)"] += 1
            return
        if self._att_t and t - self._att_t[-1] > self.params["max_attitude_gap"] * 1e9:
            self._attitude_gaps += 1
            self.get_logger().warning(
                f"ship_state: attitude gap of {(t - self._att_t[-1]) * 1e-9:.3f} s "
                f"before stamp {t * 1e-9:.3f}; measurements in it are INVALID"
            )
        self._att_t.append(t)
        self._att_rph.append(values)
        nan = math.nan
        placed = msg.antennas_in_use > 0 and all(
            math.isfinite(v) for v in (msg.latitude, msg.longitude, msg.height)
        )
        self._att_pos.append(
            (msg.latitude, msg.longitude, msg.height) if placed else (nan, nan, nan)
        )
        self._attitude_samples += 1

    def _exclude(self, t: int, reason: str) -> None:
        """Keep an excluded attitude sample (bounded), counted by reason."""
        self._excluded[f"ship_state: {reason}"] += 1
        self._bad_t.append((t, reason))
        while len(self._bad_t) > 1000 or (self._bad_t and self._bad_t[0][0] < self._oldest()):
            self._bad_t.popleft()

    def _oldest(self) -> int:
        """Stamp of the oldest attitude kept (ns)."""
        return self._att_t[0] if self._att_t else -(2**62)

    def _on_measurements(self, measurements: list[TheodoliteAngles]) -> None:
        now = time.monotonic()
        self._meters["theodolite"].took(now, len(measurements))
        self._pending.extend((now, m) for m in measurements)
        # Answered in batches: what the attitude already covers (all of it when
        # extrapolating), the rest on the next attitude sample or the 10 ms timer.
        self._flush()

    def _flush_expired(self) -> None:
        self._flush(expire_before=time.monotonic() - self.params["max_wait_s"])

    # --- compensation ------------------------------------------------------------
    def _time_offset_ns(self) -> int:
        """The calibration's clock offset: measurements need the attitude stamped this later."""
        return round(self.calibration.time_offset * 1e9) if self.calibration else 0

    def _attitude_series(self, first_ns: int, last_ns: int) -> AttitudeSeries:
        """The buffered attitude around [first_ns, last_ns] (epochs + clock offset), with the
        margin the rates' local fit needs beyond each end.

        When extrapolating, also the recent samples whose motion sets the error
        estimate, and the excluded samples newer than the latest usable one.
        """
        # A whole window each side: the local fit then has the length it has on a recording.
        margin = round(DEFAULT_DERIVATIVE_WINDOW_S * 1e9)
        tau = self._time_offset_ns()
        first_ns, last_ns = first_ns + tau - margin, last_ns + tau + margin
        extrapolating = self.params["max_extrapolation_s"] > 0.0
        if extrapolating and self._att_t:
            first_ns = min(first_ns, self._att_t[-1] - int(ERROR_WINDOW_S * 1e9))
        lo = max(bisect.bisect_left(self._att_t, first_ns) - 1, 0)
        hi = min(bisect.bisect_right(self._att_t, last_ns) + 1, len(self._att_t))
        # Stamps stay integer ns: float64 holds epoch nanoseconds only to ~0.2 µs.
        stamps = np.array(self._att_t[lo:hi], dtype=np.int64)
        angles = np.array(self._att_rph[lo:hi], dtype=np.float64).reshape(-1, 3)
        series = AttitudeSeries(stamps, angles[:, 0], angles[:, 1], angles[:, 2], "ship_state")
        self._station = None
        if self._stream is not None and stamps.size:
            self._station = _station_track(
                stamps, np.array(self._att_pos[lo:hi], dtype=np.float64).reshape(-1, 3)
            )
        if not self._bad_t or not stamps.size:
            return series
        # Beyond the newest usable sample only when extrapolating past it (stream_compensation).
        end = last_ns if extrapolating and hi == len(self._att_t) else int(stamps[-1])
        bad = sorted((t, r) for t, r in self._bad_t if stamps[0] <= t <= end)
        if not bad:
            return series
        reasons = tuple(dict.fromkeys(r for _, r in bad))
        excluded = ExcludedSamples(
            np.array([t for t, _ in bad], dtype=np.int64),
            Verdicts(np.array([reasons.index(r) + 1 for _, r in bad], np.uint16), reasons),
        )
        return replace(series, excluded=excluded)

    def _flush(self, expire_before: float | None = None) -> None:
        """Answer the arrival-ordered prefix of measurements that are ready or waited enough."""
        if not self._pending:
            return
        latest = self._att_t[-1] if self._att_t else -1
        # Extrapolation needs three samples (two for the slope, one more for its error).
        horizon = int(self.params["max_extrapolation_s"] * 1e9) if len(self._att_t) >= 3 else 0
        batch: list[TheodoliteAngles] = []
        tau = self._time_offset_ns()
        # Motion terms in rates wait for the attitude the rates' fit needs after the epoch
        # (not when extrapolating: then the answer comes at once, from the fit's edge).
        lead = 0 if horizon > 0 else round(derivative_lead_s(self.calibration, self._stream) * 1e9)
        while self._pending:
            arrived, msg = self._pending[0]
            stamp = stamp_ns(msg.header.stamp) + tau + lead
            # Interpolation needs a sample on each side (or two, at the last one);
            # extrapolation answers up to the horizon past the latest sample.
            ready = (
                stamp < latest
                or (stamp == latest and len(self._att_t) >= 2)
                or (horizon > 0 and stamp <= latest + horizon)
            )
            if lead and ready:
                # At the record's start, the rates' fit also needs its whole window in the buffer.
                ready = latest - self._att_t[0] >= 2 * lead
            expired = expire_before is not None and arrived <= expire_before
            if not (ready or expired):
                break
            self._pending.popleft()
            batch.append(msg)
        if batch:
            self._publish(batch)

    def _publish(self, batch: Sequence[TheodoliteAngles]) -> None:
        n = len(batch)
        series = TheodoliteSeries(
            stamp_ns=np.fromiter((stamp_ns(m.header.stamp) for m in batch), np.int64, n),
            target_id=np.array([m.target_id for m in batch], dtype=np.str_),
            azimuth=np.fromiter((m.azimuth for m in batch), np.float64, n),
            elevation=np.fromiter((m.elevation for m in batch), np.float64, n),
            frame_id=np.array([m.header.frame_id for m in batch], dtype=np.str_),
        )
        attitude = self._attitude_series(int(series.stamp_ns.min()), int(series.stamp_ns.max()))

        result = compensate_measurements(
            series,
            attitude,
            self.calibration,
            method=self.params["method"],
            max_attitude_gap=self.params["max_attitude_gap"],
            deck_frame_id=self.params["deck_frame_id"],
            noise=self._noise,
            max_extrapolation_s=self.params["max_extrapolation_s"],
            in_mission=self._stream,
            station=self._station,
            in_mission_mode=CAUSAL,
        )
        r = result.result
        frame = self.params["station_frame_id"]
        known = set(self.settings.target_ids) if self.settings else set()
        for i, m in enumerate(batch):
            out = CompensatedAngles(
                target_id=m.target_id, calibration_id=r.calibration_id, status=int(r.status[i])
            )
            out.header.stamp = m.header.stamp
            out.header.frame_id = frame
            out.azimuth = float(r.azimuth[i])
            out.elevation = float(r.elevation[i])
            out.raw_azimuth = float(r.raw_azimuth[i])
            out.raw_elevation = float(r.raw_elevation[i])
            out.correction_azimuth = float(r.correction_azimuth[i])
            out.correction_elevation = float(r.correction_elevation[i])
            out.azimuth_stddev = float(r.azimuth_stddev[i])
            out.elevation_stddev = float(r.elevation_stddev[i])
            self._pub.publish(out)
            if m.target_id and m.target_id not in known:
                self._unknown_targets[m.target_id] += 1
        self._status.update(result.status_counts)
        self._invalid.update(result.counts)
        if result.extrapolation is not None:
            self._extrapolation.add(result.extrapolation)

    # --- diagnostics ---------------------------------------------------------
    def _report(self) -> tuple[bytes, str, dict[str, Any]]:
        now = time.monotonic()
        values: dict[str, Any] = {
            "calibration in force": self.calibration.calibration_id if self.calibration else "none",
            "calibration source": self.calibration_source,
            "pending measurements": len(self._pending),
        }
        values.update(input_values(self._meters, now))
        values["ship_state attitude samples"] = self._attitude_samples
        values["ship_state attitude gaps"] = self._attitude_gaps
        values.update({f"outputs {k}": v for k, v in self._status.items()})
        values.update({f"invalid: {k}": v for k, v in self._invalid.items()})
        values.update({f"not used: {k}": v for k, v in self._excluded.items()})
        values.update(self._extrapolation.report())
        if self._stream is not None:
            values.update(in_mission_values(self._stream.report(CAUSAL)))
        values.update({f"unknown target {k!r}": v for k, v in self._unknown_targets.items()})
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


def _station_track(stamps: np.ndarray, geodetic: np.ndarray) -> StationTrack:
    """The ship states' station positions (deg, deg, m) as a track the compensation reads."""
    ok = np.all(np.isfinite(geodetic), axis=1)
    ecef = np.full((stamps.size, 3), np.nan)
    if ok.any():
        g = geodetic[ok]
        ecef[ok] = geodetic_to_ecef(Geodetic(np.radians(g[:, 0]), np.radians(g[:, 1]), g[:, 2]))
    origin = int(stamps[0])
    t = (stamps[ok] - origin) * 1e-9
    empty = np.zeros(0)
    return StationTrack(origin, (t, empty), (ecef[ok], empty.reshape(0, 3)))


class _ExtrapolationStats:
    """Extrapolated outputs: a count since start-up, the largest horizon and σ per report."""

    def __init__(self) -> None:
        self.count = 0
        self._horizon = self._sigma_a = self._sigma_e = 0.0

    def add(self, ext: ExtrapolationError) -> None:
        used = ext.extrapolated
        if not bool(used.any()):
            return
        self.count += int(np.count_nonzero(used))
        self._horizon = max(self._horizon, float(ext.horizon_s[used].max()))
        self._sigma_a = max(self._sigma_a, float(ext.azimuth_stddev[used].max()))
        self._sigma_e = max(self._sigma_e, float(ext.elevation_stddev[used].max()))

    def report(self) -> dict[str, Any]:
        """The /diagnostics values; the maxima start again after each report."""
        values = {
            "outputs extrapolated": self.count,
            "extrapolation horizon max (ms)": 1e3 * self._horizon,
            "extrapolation azimuth stddev max (arcsec)": self._sigma_a / ARCSEC,
            "extrapolation elevation stddev max (arcsec)": self._sigma_e / ARCSEC,
        }
        self._horizon = self._sigma_a = self._sigma_e = 0.0
        return values


def main(args: Sequence[str] | None = None) -> int:
    """`ros2 run theodolite_comp compensation_node`."""
    return run_node(CompensationNode, args)


if __name__ == "__main__":
    sys.exit(main())
