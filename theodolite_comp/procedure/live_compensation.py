"""The compensation of a live stream: what the compensation node computes, without ROS.

Ship states' attitude goes into an ``AttitudeBuffer`` (:mod:`.attitude_buffer`);
measurements wait in arrival order until the attitude covers their epoch
(:mod:`theodolite_comp.procedure.measurement_readiness`); each ready batch is
computed by :func:`~theodolite_comp.procedure.stream_compensation.compensate_measurements`,
the offline `compensate`'s function, under the calibration in force and its
in-mission estimate. The outputs are counted by status, the INVALID ones by
reason, the unknown target ids by id.

The options are read, at each use, from a mapping the caller keeps current
(the node's parameter values): ``method``, ``max_attitude_gap``,
``deck_frame_id``, ``max_extrapolation_s``, ``rate_filter``, ``attitude_buffer_s``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from typing import Any, Generic, TypeVar

from theodolite_comp.config import Settings
from theodolite_comp.method.attitude_error import AttitudeErrorModel
from theodolite_comp.procedure.attitude_buffer import Angles, AttitudeBuffer
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
    measurement_noise,
)
from theodolite_comp.procedure.extrapolation_summary import ExtrapolationSummary
from theodolite_comp.procedure.in_mission import (
    CAUSAL,
    InMissionStream,
    in_mission_values,
    settings_stream,
)
from theodolite_comp.procedure.measurement_readiness import PendingMeasurements, readiness
from theodolite_comp.procedure.mission_record import (
    mission_conditions,
    mission_record,
    mission_record_id,
)
from theodolite_comp.procedure.series import TheodoliteSeries
from theodolite_comp.procedure.stream_compensation import (
    CompensatedBatch,
    compensate_measurements,
    derivative_lead_s,
    derivative_span_s,
)

Item = TypeVar("Item")


class LiveCompensation(Generic[Item]):
    """Attitude buffer, waiting measurements and calibration in force of one stream.

    Attributes:
        attitude: The ship states' attitude.
        pending: Measurements (the caller's items) waiting for their answer.
        calibration: The calibration in force (None: outputs UNCOMPENSATED).
        calibration_source: Where it came from ("none" before any).
        stream: Its in-mission estimate (None without settings).
        status: Outputs by status; invalid: INVALID outputs by reason;
        unknown_targets: outputs by target id not in the settings.
    """

    def __init__(self, settings: Settings | None, options: Mapping[str, Any]) -> None:
        self.settings = settings
        self.options = options
        self.noise = measurement_noise(settings) if settings else None
        self.attitude = AttitudeBuffer("ship_state")
        self.pending = PendingMeasurements[Item]()
        self.calibration: AttitudeErrorModel | None = None
        self.calibration_source = "none"
        self.stream: InMissionStream | None = None
        self.status = Counter[str]()
        self.invalid = Counter[str]()
        self.unknown_targets = Counter[str]()
        self.extrapolation = ExtrapolationSummary()
        self._known = frozenset(settings.target_ids) if settings else frozenset()

    # --- calibration in force ---------------------------------------------
    def put_in_force(self, model: AttitudeErrorModel, source: str) -> None:
        """A new calibration, and a new in-mission estimate under it (store the last
        one's `take_mission_record` first)."""
        self.calibration = model
        self.calibration_source = source
        self.stream = (
            settings_stream(model, self.settings, keep_windows=False) if self.settings else None
        )

    def take_mission_record(self) -> tuple[CalibrationRecord, str] | None:
        """The in-mission terms measured since the last record, as a record, with the
        estimate's status (None if nothing was measured)."""
        stream, calibration = self.stream, self.calibration
        if stream is None or calibration is None:
            return None
        report, first_ns, last_ns = stream.take_total()
        if not report.windows_used:
            return None
        record = mission_record(
            report,
            calibration,
            mission_conditions(stream.log),
            calibration_id=mission_record_id(
                calibration.calibration_id, first_ns, last_ns, report.samples_used
            ),
            stamp_ns=last_ns,
        )
        return record, report.estimate.status

    @property
    def time_offset_ns(self) -> int:
        """The calibration's clock offset: measurements need the attitude stamped this later."""
        return round(self.calibration.time_offset * 1e9) if self.calibration else 0

    # --- inputs -------------------------------------------------------------
    def take_state(self, t: int, angles: Angles, position: Angles, *, valid: bool) -> float | None:
        """One ship state's attitude (`AttitudeBuffer.take`): the gap before it, if too long."""
        max_gap = self.options["max_attitude_gap"]
        return self.attitude.take(t, angles, position, valid=valid, max_gap_s=max_gap)

    def trim(self) -> None:
        """Forget the attitude older than the history kept."""
        self.attitude.trim(self.options["attitude_buffer_s"])

    def take_ready(self, expire_before: float | None = None) -> list[Item]:
        """The waiting measurements to answer now, in arrival order."""
        if not self.pending:
            return []
        rule = readiness(
            self.attitude,
            offset_s=self.calibration.time_offset if self.calibration else 0.0,
            max_extrapolation_s=self.options["max_extrapolation_s"],
            lead_s=derivative_lead_s(self.calibration, self.stream, self.options["rate_filter"]),
            span_s=derivative_span_s(self.calibration, self.stream),
        )
        return self.pending.take_ready(rule, expire_before)

    # --- compensation ------------------------------------------------------------
    def compensate(self, series: TheodoliteSeries) -> CompensatedBatch:
        """One batch of measurements compensated with the attitude around it (counted)."""
        tau = self.time_offset_ns
        max_extrapolation_s = self.options["max_extrapolation_s"]
        attitude, rows = self.attitude.around(
            int(series.stamp_ns.min()) + tau,
            int(series.stamp_ns.max()) + tau,
            extrapolating=max_extrapolation_s > 0.0,
        )
        options = CompensationOptions(
            method=self.options["method"],
            max_attitude_gap=self.options["max_attitude_gap"],
            deck_frame_id=self.options["deck_frame_id"],
            noise=self.noise,
            max_extrapolation_s=max_extrapolation_s,
            rate_filter=self.options["rate_filter"],
        )
        in_mission = None
        if self.stream is not None:
            station = self.attitude.station_track(rows) if len(attitude) > 0 else None
            in_mission = InMissionEstimation(self.stream, station, CAUSAL)
        result = compensate_measurements(series, attitude, self.calibration, options, in_mission)
        self.unknown_targets.update(
            t for t in series.target_id.tolist() if t and t not in self._known
        )
        self.status.update(result.status_counts)
        self.invalid.update(result.counts)
        if result.extrapolation is not None:
            self.extrapolation.add(result.extrapolation)
        return result

    def values(self) -> dict[str, Any]:
        """The stream's /diagnostics values (the extrapolation maxima start again)."""
        buffer = self.attitude
        values: dict[str, Any] = {
            "ship_state attitude samples": buffer.samples,
            "ship_state attitude gaps": buffer.gaps,
            "outputs after waiting max_wait_s": self.pending.waited_out,
        }
        values.update({f"outputs {k}": v for k, v in self.status.items()})
        values.update({f"invalid: {k}": v for k, v in self.invalid.items()})
        values.update({f"not used: {k}": v for k, v in buffer.excluded.items()})
        values.update(self.extrapolation.report())
        if self.stream is not None:
            values.update(in_mission_values(self.stream.report(CAUSAL)))
        values.update({f"unknown target {k!r}": v for k, v in self.unknown_targets.items()})
        return values
