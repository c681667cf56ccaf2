"""`RegressionDatabase`: the store of every calibration result (METHOD.md §6).

Backends:

* SQLite (the embedded default, ``sqlite:///regression.db``): WAL journal,
  foreign keys on, a busy timeout (default 30 s) and ``BEGIN IMMEDIATE`` for
  every write transaction, so that processes writing at once queue instead
  of failing, and none loses a row. ``sqlite://`` is an in-memory database
  (one per `RegressionDatabase`).
* PostgreSQL by URL, ``postgresql+psycopg://user:password@host:port/db``
  (``postgresql://`` is read as psycopg 3). Add
  ``?options=-csearch_path%3Dmyschema`` to use a schema other than public.

Every write is one transaction: a store or an import either lands entirely
or not at all. Errors are `DatabaseError` (backend trouble, schema) or
`InputError` (bad records or files); no message carries a password (URLs
are shown masked, see `mask_url`).
"""

from __future__ import annotations

import builtins
import math
import re
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Final, Literal

from sqlalchemy import Engine, create_engine, event, func, select
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError, IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session
from sqlalchemy.pool import StaticPool
from sqlalchemy.sql import Select

from theodolite_comp.calibration_record import (
    IN_FORCE_DECISIONS,
    SEGMENTS,
    CalibrationRecord,
    Conditions,
    Decision,
    Source,
)
from theodolite_comp.database import exchange, migrations
from theodolite_comp.database.exchange import PathOrFile, StoredResult, check_name
from theodolite_comp.database.models import CampaignRow, ConditionsRow, ResultRow, RunRow
from theodolite_comp.errors import DatabaseError, InputError
from theodolite_comp.extrapolation import (
    MEASURED_DECISIONS,
    Extrapolation,
    SimilarityKernel,
    fit_extrapolation,
    usable_for_extrapolation,
)

DEFAULT_URL: Final = "sqlite:///regression.db"
DEFAULT_CAMPAIGN: Final = "default"
DEFAULT_RUN: Final = "default"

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
)
_OPTIONAL_FLOATS: Final[tuple[str, ...]] = (
    "err_roll_se",
    "err_pitch_se",
    "err_heading_se",
    "fusion_roll_se",
    "fusion_pitch_se",
    *(f"err_{segment}" for segment in SEGMENTS),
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
)

_URL_PASSWORD = re.compile(r"(?P<head>[a-zA-Z][\w+.-]*://[^:/@\s]*):(?P<secret>[^@\s]*)@")


def mask_url(url: str | URL) -> str:
    """The URL with its password replaced by ``***`` (also for unparsable URLs)."""
    if isinstance(url, URL):
        return url.render_as_string(hide_password=True)
    try:
        return make_url(url).render_as_string(hide_password=True)
    except (ArgumentError, ValueError):
        return _URL_PASSWORD.sub(r"\g<head>:***@", url)


@dataclass(frozen=True)
class WeightedRecord:
    """A stored result with its similarity weight (`SimilarityKernel`) in (0, 1]."""

    record: CalibrationRecord
    weight: float


@dataclass(frozen=True)
class ImportSummary:
    """What an import did: rows written, and rows skipped as already stored."""

    imported: int
    skipped: int


class RegressionDatabase:
    """The regression database, SQLite or PostgreSQL, as a context manager.

    Example::

        with RegressionDatabase("sqlite:///regression.db") as db:
            db.store(record, campaign="swing-table-2024", run="ks-3")
            in_force = db.latest_in_force()

    Opening connects, checks the schema version and applies any missing
    migration (`migrations`). A database of a newer schema, or a foreign
    one, is refused untouched.

    Args:
        url: SQLAlchemy URL; default ``sqlite:///regression.db``.
        busy_timeout_s: how long a SQLite writer waits for another's lock.
        connect_timeout_s: how long to wait for a PostgreSQL server (>= 2 s).

    Raises:
        DatabaseError: unreachable or unopenable database, unsupported
            backend, newer or foreign schema.
    """

    def __init__(
        self,
        url: str = DEFAULT_URL,
        *,
        busy_timeout_s: float = 30.0,
        connect_timeout_s: float = 5.0,
    ) -> None:
        self._secret = ""
        self._masked = mask_url(url)
        self._closed = False
        self._in_memory = False
        parsed = self._parse(url)
        self._secret = parsed.password if isinstance(parsed.password, str) else ""
        self._engine, self._write_engine = self._make_engines(
            parsed, busy_timeout_s, connect_timeout_s
        )
        try:
            with self._guard("open"):
                self._open()
        except BaseException:
            self._engine.dispose()
            raise

    # -- lifecycle -----------------------------------------------------------------

    def __enter__(self) -> RegressionDatabase:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Release every connection; the object is unusable afterwards."""
        if not self._closed:
            self._closed = True
            self._engine.dispose()

    @property
    def url(self) -> str:
        """The database URL, password masked."""
        return self._masked

    @property
    def backend(self) -> str:
        """``"sqlite"`` or ``"postgresql"``."""
        return self._engine.dialect.name

    @property
    def schema_version(self) -> int:
        """The schema version of the open database."""
        with self._guard("read the schema version"), self._engine.connect() as conn:
            return migrations.read_version(conn, self._masked)

    # -- writing -------------------------------------------------------------------

    def store(
        self,
        record: CalibrationRecord,
        *,
        campaign: str = DEFAULT_CAMPAIGN,
        run: str = DEFAULT_RUN,
    ) -> None:
        """Store one result (every attempt, failed ones too) in one transaction.

        The campaign and the run are created when new.

        Raises:
            InputError: not a CalibrationRecord, or a bad campaign/run name.
            DatabaseError: the calibration_id is already stored, or the
                backend refused the write (nothing is written).
        """
        if not isinstance(record, CalibrationRecord):
            raise InputError(f"record: expected a CalibrationRecord, got {type(record).__name__}")
        entry = StoredResult(
            record=record, campaign=check_name("campaign", campaign), run=check_name("run", run)
        )
        self._write([entry], on_conflict="error")

    def import_json(
        self,
        source: PathOrFile,
        *,
        campaign: str = DEFAULT_CAMPAIGN,
        run: str = DEFAULT_RUN,
        on_conflict: Literal["error", "skip"] = "error",
    ) -> ImportSummary:
        """Import a JSON export (or a list of results, or one result).

        Every row is validated before anything is written; then all rows go
        in one transaction. ``campaign``/``run`` apply to rows without them.

        Args:
            source: file name or open text file.
            campaign: campaign for rows that name none.
            run: run for rows that name none.
            on_conflict: "error" (default): a calibration_id already stored
                fails the import; "skip": such rows are skipped.

        Raises:
            InputError: a bad row (the message names row and field).
            DatabaseError: a conflict, or the backend refused the write.
        """
        entries = exchange.read_json(source, default_campaign=campaign, default_run=run)
        return self._write(entries, on_conflict=on_conflict)

    def import_csv(
        self,
        source: PathOrFile,
        *,
        campaign: str = DEFAULT_CAMPAIGN,
        run: str = DEFAULT_RUN,
        on_conflict: Literal["error", "skip"] = "error",
    ) -> ImportSummary:
        """Import a CSV export; as `import_json`."""
        entries = exchange.read_csv(source, default_campaign=campaign, default_run=run)
        return self._write(entries, on_conflict=on_conflict)

    # -- reading -------------------------------------------------------------------

    def get(self, calibration_id: str) -> CalibrationRecord:
        """The result with this id.

        Raises:
            DatabaseError: no result has this id.
        """
        found = self.entries(calibration_id=calibration_id)
        if not found:
            raise DatabaseError(f"no result {calibration_id!r} in {self._masked}")
        return found[0].record

    def list(
        self,
        *,
        decision: Decision | Iterable[Decision] | None = None,
        source: Source | None = None,
        campaign: str | None = None,
        run: str | None = None,
        ship_id: str | None = None,
        device_id: str | None = None,
        since_ns: int | None = None,
        until_ns: int | None = None,
        ks_min: float | None = None,
        ks_max: float | None = None,
        limit: int | None = None,
        newest_first: bool = True,
    ) -> builtins.list[CalibrationRecord]:
        """Results matching every filter given, by stamp (newest first by default).

        ``since_ns``/``until_ns`` bound the stamp (inclusive); ``ks_min``/``ks_max``
        the conditions' Ks (results with unknown Ks are left out when either is set).
        """
        return [
            e.record
            for e in self.entries(
                decision=decision,
                source=source,
                campaign=campaign,
                run=run,
                ship_id=ship_id,
                device_id=device_id,
                since_ns=since_ns,
                until_ns=until_ns,
                ks_min=ks_min,
                ks_max=ks_max,
                limit=limit,
                newest_first=newest_first,
            )
        ]

    def entries(
        self,
        *,
        calibration_id: str | None = None,
        decision: Decision | Iterable[Decision] | None = None,
        source: Source | None = None,
        campaign: str | None = None,
        run: str | None = None,
        ship_id: str | None = None,
        device_id: str | None = None,
        since_ns: int | None = None,
        until_ns: int | None = None,
        ks_min: float | None = None,
        ks_max: float | None = None,
        limit: int | None = None,
        newest_first: bool = True,
    ) -> builtins.list[StoredResult]:
        """As `list`, with each result's campaign and run."""
        query = _joined()
        if calibration_id is not None:
            query = query.where(ResultRow.calibration_id == calibration_id)
        if decision is not None:
            wanted = [decision] if isinstance(decision, str) else builtins.list(decision)
            query = query.where(ResultRow.decision.in_(wanted))
        for column, value in (
            (ConditionsRow.source, source),
            (CampaignRow.name, campaign),
            (RunRow.name, run),
            (ConditionsRow.ship_id, ship_id),
            (ConditionsRow.device_id, device_id),
        ):
            if value is not None:
                query = query.where(column == value)
        if since_ns is not None:
            query = query.where(ResultRow.stamp_ns >= since_ns)
        if until_ns is not None:
            query = query.where(ResultRow.stamp_ns <= until_ns)
        if ks_min is not None:
            query = query.where(ConditionsRow.ks >= ks_min)
        if ks_max is not None:
            query = query.where(ConditionsRow.ks <= ks_max)
        if newest_first:
            query = query.order_by(ResultRow.stamp_ns.desc(), ResultRow.id.desc())
        else:
            query = query.order_by(ResultRow.stamp_ns, ResultRow.id)
        if limit is not None:
            if limit < 0:
                raise InputError(f"limit: must be >= 0, got {limit}")
            query = query.limit(limit)
        with self._guard("read results"), Session(self._engine) as session:
            return [
                _entry(result, conditions, run_row, campaign_row)
                for result, conditions, run_row, campaign_row in session.execute(query)
            ]

    def count(self) -> int:
        """Number of stored results."""
        with self._guard("count results"), Session(self._engine) as session:
            return int(session.scalar(select(func.count(ResultRow.id))) or 0)

    def latest_in_force(
        self,
        *,
        ship_id: str | None = None,
        device_id: str | None = None,
        sources: Iterable[Source] = ("pre_mission", "mission"),
    ) -> CalibrationRecord | None:
        """The newest accepted, blended or extrapolated result (None when there is none).

        Swing-table results are the regression history Eq. 14 is fitted to, not
        a calibration of the ship, so by default only pre-mission and mission
        results can be in force.
        """
        found = [
            r
            for source in sources
            for r in self.list(
                decision=IN_FORCE_DECISIONS,
                source=source,
                ship_id=ship_id,
                device_id=device_id,
                limit=1,
            )
        ]
        return max(found, key=lambda r: r.stamp_ns) if found else None

    def similar(
        self,
        ks: float,
        power_on_s: float | None = None,
        *,
        kernel: SimilarityKernel | None = None,
        measured_only: bool = True,
        min_weight: float = 0.0,
        limit: int | None = None,
        ship_id: str | None = None,
        device_id: str | None = None,
    ) -> builtins.list[WeightedRecord]:
        """Results weighted by the similarity of their conditions, most similar first.

        Args:
            ks: the Ks now (Eq. 13).
            power_on_s: the attitude system's power-on duration now (s).
            kernel: the similarity kernel (default `SimilarityKernel()`).
            measured_only: keep only results usable by Eq. 14
                (`extrapolation.usable_for_extrapolation`); else every
                result with a known Ks.
            min_weight: drop results weighing less.
            limit: at most this many.
            ship_id, device_id: restrict to one ship or device.
        """
        if not math.isfinite(ks):
            raise InputError(f"ks: must be finite, got {ks}")
        kern = kernel or SimilarityKernel()
        decisions = MEASURED_DECISIONS if measured_only else None
        weighted = []
        for record in self.list(decision=decisions, ship_id=ship_id, device_id=device_id):
            if measured_only and not usable_for_extrapolation(record):
                continue
            if record.conditions.ks is None:
                continue
            weight = kern.weight(record.conditions.ks, record.conditions.power_on_s, ks, power_on_s)
            if weight >= min_weight:
                weighted.append(WeightedRecord(record=record, weight=weight))
        weighted.sort(key=lambda w: (-w.weight, -w.record.stamp_ns))
        return weighted[:limit] if limit is not None else weighted

    def extrapolate(
        self,
        ks: float,
        power_on_s: float | None = None,
        *,
        kernel: SimilarityKernel | None = None,
        ship_id: str | None = None,
        device_id: str | None = None,
    ) -> Extrapolation:
        """Eq. 14 fitted over the stored measured results, for the conditions now.

        Raises:
            EstimationError: fewer than three distinct Ks among them.
        """
        records = self.list(decision=MEASURED_DECISIONS, ship_id=ship_id, device_id=device_id)
        return fit_extrapolation(records, ks, power_on_s, kernel=kernel)

    # -- export --------------------------------------------------------------------

    def export_json(self, target: PathOrFile, **filters: Any) -> int:
        """Write the results (filtered as `entries`) as JSON, oldest first; return how many."""
        found = self.entries(newest_first=False, **filters)
        exchange.write_json(found, target, migrations.SCHEMA_VERSION)
        return len(found)

    def export_csv(self, target: PathOrFile, **filters: Any) -> int:
        """Write the results (filtered as `entries`) as CSV, oldest first; return how many."""
        found = self.entries(newest_first=False, **filters)
        exchange.write_csv(found, target)
        return len(found)

    # -- internals -----------------------------------------------------------------

    def _parse(self, url: str) -> URL:
        if not isinstance(url, str) or not url.strip():
            raise DatabaseError(f"database_url: expected a URL, got {url!r}")
        try:
            parsed = make_url(url)
        except (ArgumentError, ValueError):
            raise DatabaseError(f"database_url: cannot parse {self._masked!r}") from None
        if parsed.drivername in ("postgresql", "postgres"):
            parsed = parsed.set(drivername="postgresql+psycopg")
        backend = parsed.get_backend_name()
        driver = parsed.get_driver_name()
        if backend == "sqlite" and driver == "pysqlite":
            return parsed
        if backend == "postgresql" and driver == "psycopg":
            return parsed
        raise DatabaseError(
            f"database_url {self._masked!r}: unsupported backend {parsed.drivername!r}; "
            "use sqlite:///FILE or postgresql+psycopg://USER@HOST:PORT/DB"
        )

    def _make_engines(
        self, url: URL, busy_timeout_s: float, connect_timeout_s: float
    ) -> tuple[Engine, Engine]:
        if url.get_backend_name() == "postgresql":
            engine = create_engine(
                url,
                connect_args={"connect_timeout": max(2, math.ceil(connect_timeout_s))},
                pool_pre_ping=True,
            )
            return engine, engine
        database = url.database or ""
        in_memory = database in ("", ":memory:") or database.startswith("file::memory:")
        if in_memory:
            engine = create_engine(
                url,
                poolclass=StaticPool,
                connect_args={"check_same_thread": False, "timeout": busy_timeout_s},
            )
        else:
            parent = Path(database).expanduser().resolve().parent
            if not parent.is_dir():
                raise DatabaseError(
                    f"cannot open {self._masked}: directory {parent} does not exist"
                )
            engine = create_engine(url, connect_args={"timeout": busy_timeout_s})
        busy_ms = int(busy_timeout_s * 1000)

        @event.listens_for(engine, "connect")
        def _on_connect(dbapi_connection: Any, _record: Any) -> None:
            # SQLAlchemy, not sqlite3, emits BEGIN (so DDL is transactional and
            # writers can take the lock up front with BEGIN IMMEDIATE).
            dbapi_connection.isolation_level = None
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA foreign_keys = ON")
            cursor.execute(f"PRAGMA busy_timeout = {busy_ms}")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _on_begin(conn: Any) -> None:
            immediate = conn.get_execution_options().get("theodolite_write", False)
            conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

        self._in_memory = in_memory
        return engine, engine.execution_options(theodolite_write=True)

    def _open(self) -> None:
        with self._engine.connect() as conn:
            before = migrations.read_version(conn, self._masked)
        migrations.refuse_newer(before, self._masked)
        if self._engine.dialect.name == "sqlite" and not self._in_memory:
            raw = self._engine.raw_connection()
            try:
                cursor = raw.cursor()
                cursor.execute("PRAGMA journal_mode = WAL")
                mode = cursor.fetchone()
                cursor.close()
            finally:
                raw.close()
            if not mode or str(mode[0]).lower() != "wal":
                raise DatabaseError(f"{self._masked}: cannot switch the journal to WAL")
        migrations.upgrade(self._engine, self._write_engine, self._masked)

    def _write(
        self, entries: Sequence[StoredResult], *, on_conflict: Literal["error", "skip"]
    ) -> ImportSummary:
        if on_conflict not in ("error", "skip"):
            raise InputError(f"on_conflict: expected 'error' or 'skip', got {on_conflict!r}")
        ids = [e.record.calibration_id for e in entries]
        with (
            self._guard("write results"),
            Session(self._write_engine) as session,
            session.begin(),
        ):
            existing: set[str] = set()
            for start in range(0, len(ids), 500):
                chunk = ids[start : start + 500]
                existing.update(
                    session.scalars(
                        select(ResultRow.calibration_id).where(ResultRow.calibration_id.in_(chunk))
                    )
                )
            if existing and on_conflict == "error":
                number = next(i for i, c in enumerate(ids, start=1) if c in existing)
                where = f"row {number}: " if len(ids) > 1 else ""
                raise DatabaseError(
                    f"{where}calibration_id {ids[number - 1]!r} is already stored "
                    f"in {self._masked}; nothing was written"
                )
            runs: dict[tuple[str, str], int] = {}
            written = 0
            for entry in entries:
                if entry.record.calibration_id in existing:
                    continue
                key = (entry.campaign, entry.run)
                if key not in runs:
                    runs[key] = _run_id(session, entry.campaign, entry.run)
                _insert(session, entry.record, runs[key])
                written += 1
        return ImportSummary(imported=written, skipped=len(entries) - written)

    @contextmanager
    def _guard(self, action: str) -> Iterator[None]:
        """Turn backend errors into DatabaseError, with no password in the message."""
        if self._closed:
            raise DatabaseError(f"cannot {action}: {self._masked} is closed")
        try:
            yield
        except IntegrityError as exc:
            raise DatabaseError(
                f"cannot {action} in {self._masked}: the database refused it "
                f"({self._reason(exc)}); nothing was written"
            ) from None
        except DBAPIError as exc:
            if exc.connection_invalidated or _is_connect_failure(exc):
                raise DatabaseError(
                    f"cannot reach the regression database {self._masked}: {self._reason(exc)}"
                ) from None
            raise DatabaseError(f"cannot {action} in {self._masked}: {self._reason(exc)}") from None
        except SQLAlchemyError as exc:
            raise DatabaseError(f"cannot {action} in {self._masked}: {self._reason(exc)}") from None

    def _reason(self, exc: BaseException) -> str:
        original = getattr(exc, "orig", None) or exc
        text = " ".join(str(original).split()) or type(original).__name__
        if self._secret:
            text = text.replace(self._secret, "***")
        return text[:300]


def _is_connect_failure(exc: DBAPIError) -> bool:
    text = str(exc.orig).lower()
    return any(
        token in text
        for token in (
            "connection refused",
            "connection failed",
            "could not connect",
            "unable to open database",
            "timeout expired",
            "could not translate host name",
            "no such host",
        )
    )


def _joined() -> Select[ResultRow, ConditionsRow, RunRow, CampaignRow]:
    return (
        select(ResultRow, ConditionsRow, RunRow, CampaignRow)
        .join(ConditionsRow, ResultRow.conditions_id == ConditionsRow.id)
        .join(RunRow, ResultRow.run_id == RunRow.id)
        .join(CampaignRow, RunRow.campaign_id == CampaignRow.id)
    )


def _run_id(session: Session, campaign: str, run: str) -> int:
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


def _insert(session: Session, record: CalibrationRecord, run_id: int) -> None:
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
    }
    for name in _PLAIN_FLOATS:
        value = getattr(record, name)
        values[name] = None if math.isnan(value) else value
    for name in (*_OPTIONAL_FLOATS, *_INTS):
        values[name] = getattr(record, name)
    session.add(ResultRow(**values))
    session.flush()


def _nan_if_null(value: float | None) -> float:
    return math.nan if value is None else float(value)


def _entry(
    result: ResultRow, cond: ConditionsRow, run: RunRow, campaign: CampaignRow
) -> StoredResult:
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
        )
        values: dict[str, Any] = {
            name: _nan_if_null(getattr(result, name)) for name in _PLAIN_FLOATS
        }
        values.update({name: getattr(result, name) for name in (*_OPTIONAL_FLOATS, *_INTS)})
        record = CalibrationRecord(
            calibration_id=result.calibration_id,
            decision=result.decision,  # type: ignore[arg-type]  # CHECK constraint
            message=result.message,
            heading_estimator=result.heading_estimator,  # type: ignore[arg-type]
            conditions=conditions,
            **values,
        )
    except InputError as exc:
        raise DatabaseError(
            f"stored result {result.calibration_id!r} is inconsistent: {exc}"
        ) from None
    return StoredResult(record=record, campaign=campaign.name, run=run.name)
