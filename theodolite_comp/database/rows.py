"""Rows of the regression database and records: the mapping both ways, and the result query.

A row is read back through the record's own validation. One that fails it
(edited by hand, written by another tool: a covariance of the wrong shape,
text in a float column, NULL estimates for an accepted result) becomes an
`UnreadableRow` naming it and why, so that the reads of many rows skip it
instead of failing on it.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final, TypedDict

from sqlalchemy import select
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session
from sqlalchemy.sql import Select

from theodolite_comp.database.exchange import StoredResult
from theodolite_comp.database.models import CampaignRow, ConditionsRow, ResultRow, RunRow
from theodolite_comp.errors import DatabaseError, InputError
from theodolite_comp.method.covariance import ParameterCovariance
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.parameters import shown
from theodolite_comp.procedure.calibration_record import (
    SEGMENTS,
    CalibrationRecord,
    Conditions,
    Decision,
    Source,
    json_text,
)

_PLAIN_FLOATS: Final[tuple[str, ...]] = (
    "err_roll",
    "err_pitch",
    "err_heading",
    "fusion_roll",
    "fusion_pitch",
    "sea_state_ks",
    "rms_azimuth_before",
    "rms_elevation_before",
    "rms_azimuth_after",
    "rms_elevation_after",
    "time_offset_stddev",
)
_OPTIONAL_FLOATS: Final[tuple[str, ...]] = (
    "err_roll_stddev",
    "err_pitch_stddev",
    "err_heading_stddev",
    "fusion_roll_stddev",
    "fusion_pitch_stddev",
    *(f"err_{segment}" for segment in SEGMENTS),
    "condition_number",
)
_INTS: Final[tuple[str, ...]] = (
    "samples",
    "stamp_ns",
    *(f"samples_{segment}" for segment in SEGMENTS),
)
_CONDITION_COLUMNS: Final[tuple[str, ...]] = (
    "ks",
    "swing_roll_deg",
    "swing_pitch_deg",
    "swing_period_s",
    "power_on_s",
    "source",
    "ship_id",
    "device_id",
    "sea_state",
    "heading_deg",
    "speed_mps",
)


def joined() -> Select[ResultRow, ConditionsRow, RunRow, CampaignRow]:
    return (
        select(ResultRow, ConditionsRow, RunRow, CampaignRow)
        .join(ConditionsRow, ResultRow.conditions_id == ConditionsRow.id)
        .join(RunRow, ResultRow.run_id == RunRow.id)
        .join(CampaignRow, RunRow.campaign_id == CampaignRow.id)
    )


def run_id(session: Session, campaign: str, run: str) -> int:
    """The id of (campaign, run), created if new; safe against concurrent creators."""
    insert = pg_insert if session.get_bind().dialect.name == "postgresql" else sqlite_insert
    now = time.time_ns()
    session.execute(
        insert(CampaignRow)
        .values(name=campaign, created_at_ns=now)
        .on_conflict_do_nothing(index_elements=["name"])
    )
    campaign_id = session.scalars(select(CampaignRow.id).where(CampaignRow.name == campaign)).one()
    session.execute(
        insert(RunRow)
        .values(campaign_id=campaign_id, name=run, created_at_ns=now)
        .on_conflict_do_nothing(index_elements=["campaign_id", "name"])
    )
    return session.scalars(
        select(RunRow.id).where(RunRow.campaign_id == campaign_id, RunRow.name == run)
    ).one()


def insert_record(session: Session, record: CalibrationRecord, run_id: int) -> None:
    cond = record.conditions
    conditions = ConditionsRow(**{name: getattr(cond, name) for name in _CONDITION_COLUMNS})
    session.add(conditions)
    session.flush()
    values: dict[str, Any] = {
        "calibration_id": record.calibration_id,
        "run_id": run_id,
        "conditions_id": conditions.id,
        "stored_at_ns": time.time_ns(),
        "decision": record.decision,
        "message": record.message,
        "heading_estimator": record.heading_estimator,
        "estimator": record.estimator,
        "time_offset": record.time_offset,
        "covariance": (
            None if record.covariance is None else json.dumps(record.covariance.to_json_dict())
        ),
        "excluded": json.dumps(record.excluded),
        "motion": None if record.motion is None else json.dumps(record.motion.to_json_dict()),
        "motion_selection": record.motion_selection,
    }
    for name in _PLAIN_FLOATS:
        value = getattr(record, name)
        values[name] = None if math.isnan(value) else value
    for name in (*_OPTIONAL_FLOATS, *_INTS):
        values[name] = getattr(record, name)
    session.add(ResultRow(**values))
    session.flush()


def _nan_if_null(column: str, value: object) -> float:
    """A plain float column's value: NULL is NaN; anything but a number names the column."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"column {column}: expected a number, got {shown(value)}")
    return float(value)


def _json_column(column: str, value: object) -> Any:
    """The JSON a text column holds (its reader checks the shape), or InputError naming it."""
    if not isinstance(value, str):
        raise InputError(f"column {column}: expected JSON text, got {shown(value)}")
    return json_text(f"column {column}", value)


#: What reading a row back can raise on values no record can hold (json's ValueError for
#: text that is not JSON, TypeError for a value of another type, RecursionError for JSON
#: nested too deep).
_ROW_ERRORS: Final = (InputError, ValueError, TypeError, OverflowError, RecursionError)


@dataclass(frozen=True)
class UnreadableRow:
    """A stored row no record can be made of.

    Attributes:
        row_id: the row's primary key in ``results``.
        calibration_id: its calibration_id as stored.
        reason: what is wrong with it.
    """

    row_id: int
    calibration_id: str
    reason: str

    def describe(self) -> str:
        """``result 'cal-1' (row 7) cannot be read: ...``."""
        return f"result {self.calibration_id!r} (row {self.row_id}) cannot be read: {self.reason}"

    def to_json_dict(self) -> dict[str, object]:
        return {"row_id": self.row_id, "calibration_id": self.calibration_id, "reason": self.reason}


def record_of_row(
    result: ResultRow, cond: ConditionsRow, run: RunRow, campaign: CampaignRow
) -> StoredResult | UnreadableRow:
    """The stored result of a row, or why it cannot be one."""
    try:
        conditions = Conditions(
            ks=cond.ks,
            swing_roll_deg=cond.swing_roll_deg,
            swing_pitch_deg=cond.swing_pitch_deg,
            swing_period_s=cond.swing_period_s,
            power_on_s=cond.power_on_s,
            source=cond.source,  # type: ignore[arg-type]  # CHECK constraint keeps it a Source
            ship_id=cond.ship_id,
            device_id=cond.device_id,
            sea_state=cond.sea_state,
            heading_deg=cond.heading_deg,
            speed_mps=cond.speed_mps,
        )
        values: dict[str, Any] = {
            name: _nan_if_null(name, getattr(result, name)) for name in _PLAIN_FLOATS
        }
        values.update({name: getattr(result, name) for name in (*_OPTIONAL_FLOATS, *_INTS)})
        values["estimator"] = result.estimator
        values["time_offset"] = result.time_offset
        values["covariance"] = (
            None
            if result.covariance is None
            else ParameterCovariance.from_json_dict(_json_column("covariance", result.covariance))
        )
        values["motion"] = (
            None
            if not result.motion
            else MotionModel.from_json_dict(_json_column("motion", result.motion))
        )
        values["motion_selection"] = result.motion_selection or ""
        record = CalibrationRecord(
            calibration_id=result.calibration_id,
            decision=result.decision,  # type: ignore[arg-type]  # CHECK constraint
            message=result.message,
            heading_estimator=result.heading_estimator,  # type: ignore[arg-type]
            conditions=conditions,
            excluded=_json_column("excluded", result.excluded or "{}"),
            **values,
        )
    except _ROW_ERRORS as exc:
        reason = " ".join(str(exc).split())[:300] or type(exc).__name__
        return UnreadableRow(result.id, str(result.calibration_id), reason)
    return StoredResult(record=record, campaign=campaign.name, run=run.name)


class ResultFilters(TypedDict, total=False):
    """The filters of `results_query` (and of `RegressionDatabase.list`)."""

    calibration_id: str | None
    decision: Decision | Iterable[Decision] | None
    source: Source | None
    campaign: str | None
    run: str | None
    ship_id: str | None
    device_id: str | None
    since_ns: int | None
    until_ns: int | None
    ks_min: float | None
    ks_max: float | None
    limit: int | None
    newest_first: bool


def results_query(filters: ResultFilters) -> Select[ResultRow, ConditionsRow, RunRow, CampaignRow]:
    """The query of the results matching every filter given (see `RegressionDatabase.list`).

    Raises:
        InputError: a negative limit.
    """
    query = joined()
    if (calibration_id := filters.get("calibration_id")) is not None:
        query = query.where(ResultRow.calibration_id == calibration_id)
    if (decision := filters.get("decision")) is not None:
        wanted = [decision] if isinstance(decision, str) else list(decision)
        query = query.where(ResultRow.decision.in_(wanted))
    for column, key in (
        (ConditionsRow.source, "source"),
        (CampaignRow.name, "campaign"),
        (RunRow.name, "run"),
        (ConditionsRow.ship_id, "ship_id"),
        (ConditionsRow.device_id, "device_id"),
    ):
        if (value := filters.get(key)) is not None:
            query = query.where(column == value)
    for bounded, key, at_least in (
        (ResultRow.stamp_ns, "since_ns", True),
        (ResultRow.stamp_ns, "until_ns", False),
        (ConditionsRow.ks, "ks_min", True),
        (ConditionsRow.ks, "ks_max", False),
    ):
        if (bound := filters.get(key)) is not None:
            query = query.where(bounded >= bound if at_least else bounded <= bound)
    if filters.get("newest_first", True):
        query = query.order_by(ResultRow.stamp_ns.desc(), ResultRow.id.desc())
    else:
        query = query.order_by(ResultRow.stamp_ns, ResultRow.id)
    if (limit := filters.get("limit")) is not None:
        if limit < 0:
            raise InputError(f"limit: must be >= 0, got {limit}")
        query = query.limit(limit)
    return query


def write_entries(
    session: Session, entries: Sequence[StoredResult], *, skip_stored: bool, database: str
) -> int:
    """Insert results (campaigns and runs created when new) in the session's transaction.

    Args:
        session: A session inside a write transaction.
        entries: The results, with their campaign and run.
        skip_stored: Skip results whose calibration_id is stored already; else
            refuse the whole write.
        database: The database's (masked) URL, for the message.

    Returns:
        The number of results written.

    Raises:
        DatabaseError: a calibration_id is already stored (and ``skip_stored`` is False).
    """
    ids = [e.record.calibration_id for e in entries]
    existing: set[str] = set()
    for start in range(0, len(ids), 500):
        chunk = ids[start : start + 500]
        existing.update(
            session.scalars(
                select(ResultRow.calibration_id).where(ResultRow.calibration_id.in_(chunk))
            )
        )
    if existing and not skip_stored:
        number = next(i for i, c in enumerate(ids, start=1) if c in existing)
        where = f"row {number}: " if len(ids) > 1 else ""
        raise DatabaseError(
            f"{where}calibration_id {ids[number - 1]!r} is already stored "
            f"in {database}; nothing was written"
        )
    runs: dict[tuple[str, str], int] = {}
    written = 0
    for entry in entries:
        if entry.record.calibration_id in existing:
            continue
        key = (entry.campaign, entry.run)
        if key not in runs:
            runs[key] = run_id(session, entry.campaign, entry.run)
        insert_record(session, entry.record, runs[key])
        written += 1
    return written
