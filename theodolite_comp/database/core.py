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
or not at all. A stored row that cannot be read back as a record (edited by
hand or by another tool) never blocks the others: every read of many rows
skips it and keeps it in `RegressionDatabase.unreadable_rows` for the caller
to report; `get` of its id says what is wrong with it. Errors are
`DatabaseError` (backend trouble, schema) or `InputError` (bad records or
files); no message carries a password (URLs are shown masked, see `mask_url`).
"""

from __future__ import annotations

import builtins
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from types import TracebackType
from typing import Any, Final, Literal, Unpack

from sqlalchemy import func, select
from sqlalchemy.exc import DBAPIError, IntegrityError, SQLAlchemyError
from sqlalchemy.orm import Session
from sqlalchemy.sql import Select

from theodolite_comp.database import exchange, migrations
from theodolite_comp.database.engines import (
    is_connect_failure,
    is_lock_timeout,
    make_engines,
    mask_url,
    parse_url,
    url_secrets,
)
from theodolite_comp.database.exchange import PathOrFile, StoredResult, check_name
from theodolite_comp.database.models import CampaignRow, ConditionsRow, ResultRow, RunRow
from theodolite_comp.database.rows import (
    ResultFilters,
    UnreadableRow,
    record_of_row,
    results_query,
    write_entries,
)
from theodolite_comp.errors import (
    DatabaseConfigError,
    DatabaseError,
    DatabaseUnavailableError,
    InputError,
)
from theodolite_comp.method.extrapolation import Extrapolation, SimilarityKernel
from theodolite_comp.procedure.calibration_record import (
    IN_FORCE_DECISIONS,
    CalibrationRecord,
    Source,
)
from theodolite_comp.procedure.regression_history import (
    MEASURED_DECISIONS,
    MOTION_DECISIONS,
    StoredTerm,
    WeightedRecord,
    fit_extrapolation,
    stored_terms,
    weigh_by_similarity,
)

DEFAULT_URL: Final = "sqlite:///regression.db"
DEFAULT_CAMPAIGN: Final = "default"
DEFAULT_RUN: Final = "default"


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
        DatabaseConfigError: a bad URL (unparsable, malformed, unsupported
            backend, a SQLite file in a directory that does not exist).
        DatabaseUnavailableError: unreachable database, or locked for longer
            than the busy timeout.
        DatabaseError: newer or foreign schema.
    """

    def __init__(
        self,
        url: str | None = DEFAULT_URL,
        *,
        busy_timeout_s: float = 30.0,
        connect_timeout_s: float = 5.0,
    ) -> None:
        if url is None:  # a node's database_url never set (no parameter file)
            msg = "database_url: expected a URL, got None (not set)"
            raise DatabaseConfigError(msg)
        self._masked = mask_url(url)
        self._closed = False
        self._unreadable: dict[int, UnreadableRow] = {}
        parsed = parse_url(url, self._masked)
        self._secrets = url_secrets(url)
        if isinstance(parsed.password, str) and parsed.password not in self._secrets:
            self._secrets.append(parsed.password)
        self._engine, self._write_engine, self._in_memory = make_engines(
            parsed, self._masked, busy_timeout_s, connect_timeout_s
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
    def unreadable_rows(self) -> tuple[UnreadableRow, ...]:
        """The rows the reads so far skipped because no record can be made of them, by row."""
        return tuple(self._unreadable[key] for key in sorted(self._unreadable))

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
            DatabaseError: no result has this id, or its row cannot be read.
        """
        found = self.entry(calibration_id)
        if found is None:
            raise DatabaseError(f"no result {calibration_id!r} in {self._masked}")
        return found.record

    def entry(self, calibration_id: str) -> StoredResult | None:
        """The result with this id with its campaign and run (None when there is none).

        Raises:
            DatabaseError: its row cannot be read back as a record (saying why).
        """
        found = self.entries(calibration_id=calibration_id)
        if found:
            return found[0]
        bad = next(
            (r for r in self._unreadable.values() if r.calibration_id == calibration_id), None
        )
        if bad is not None:
            raise DatabaseError(f"{self._masked}: {bad.describe()}")
        return None

    def list(self, **filters: Unpack[ResultFilters]) -> builtins.list[CalibrationRecord]:
        """Results matching every filter given, by stamp (newest first by default).

        ``since_ns``/``until_ns`` bound the stamp (inclusive); ``ks_min``/``ks_max``
        the conditions' Ks (results with unknown Ks are left out when either is set).
        """
        return [e.record for e in self.entries(**filters)]

    def entries(self, **filters: Unpack[ResultFilters]) -> builtins.list[StoredResult]:
        """As `list`, with each result's campaign and run.

        A row no record can be made of is skipped (kept in `unreadable_rows`);
        ``limit`` counts the results returned, so a bad newest row never hides
        the next one.
        """
        limit = filters.get("limit")
        query = results_query({**filters, "limit": None})
        if limit is not None and limit < 0:
            raise InputError(f"limit: must be >= 0, got {limit}")
        found: builtins.list[StoredResult] = []
        with self._guard("read results"), Session(self._engine) as session:
            if limit is None:
                self._keep_readable(self._fetch(session, query), found)
                return found
            offset = 0
            while len(found) < limit:
                wanted = limit - len(found)
                rows = self._fetch(session, query.limit(wanted).offset(offset))
                self._keep_readable(rows, found)
                offset += len(rows)
                if len(rows) < wanted:
                    break
        return found

    def _fetch(
        self, session: Session, query: Select[ResultRow, ConditionsRow, RunRow, CampaignRow]
    ) -> builtins.list[Any]:
        """The rows of ``query``; when the driver cannot fetch them all (SQLite text that
        is not UTF-8), one at a time, each it cannot fetch an `UnreadableRow`."""
        try:
            return builtins.list(session.execute(query).all())
        except DBAPIError as exc:
            if exc.connection_invalidated or is_connect_failure(exc) or is_lock_timeout(exc):
                raise
            session.rollback()
        rows: builtins.list[Any] = []
        for (key,) in session.execute(query.with_only_columns(ResultRow.id)).all():
            try:
                one = query.limit(None).offset(None).where(ResultRow.id == key)
                rows.append(session.execute(one).one())
            except DBAPIError as exc:
                session.rollback()
                rows.append(UnreadableRow(key, self._stored_id(session, key), self._reason(exc)))
        return rows

    def _stored_id(self, session: Session, key: int) -> str:
        try:
            found = session.scalar(select(ResultRow.calibration_id).where(ResultRow.id == key))
        except DBAPIError:
            session.rollback()
            return f"<row {key}>"
        return str(found)

    def _keep_readable(self, rows: Sequence[Any], found: builtins.list[StoredResult]) -> None:
        """Append the results of ``rows`` to ``found``; remember the rows that are none."""
        for row in rows:
            decoded = row if isinstance(row, UnreadableRow) else record_of_row(*row)
            if isinstance(decoded, UnreadableRow):
                self._unreadable[decoded.row_id] = decoded
            else:
                found.append(decoded)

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
                (`regression_history.usable_for_extrapolation`); else every
                result with a known Ks.
            min_weight: drop results weighing less.
            limit: at most this many.
            ship_id, device_id: restrict to one ship or device.
        """
        decisions = MEASURED_DECISIONS if measured_only else None
        records = self.list(decision=decisions, ship_id=ship_id, device_id=device_id)
        return weigh_by_similarity(
            records,
            ks,
            power_on_s,
            kernel=kernel,
            measured_only=measured_only,
            min_weight=min_weight,
            limit=limit,
        )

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
        records = self.list(decision=MOTION_DECISIONS, ship_id=ship_id, device_id=device_id)
        return fit_extrapolation(records, ks, power_on_s, kernel=kernel)

    def stored_terms(
        self,
        ks: float,
        power_on_s: float | None = None,
        *,
        kernel: SimilarityKernel | None = None,
        ship_id: str | None = None,
        device_id: str | None = None,
    ) -> dict[str, StoredTerm]:
        """Every motion term of the stored calibrations and missions, weighted for the
        conditions now (`regression_history.stored_terms`)."""
        records = self.list(decision=MOTION_DECISIONS, ship_id=ship_id, device_id=device_id)
        return stored_terms(records, ks, power_on_s, kernel=kernel)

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
        with (
            self._guard("write results"),
            Session(self._write_engine) as session,
            session.begin(),
        ):
            written = write_entries(
                session, entries, skip_stored=on_conflict == "skip", database=self._masked
            )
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
            if exc.connection_invalidated or is_connect_failure(exc):
                raise DatabaseUnavailableError(
                    f"cannot reach the regression database {self._masked}: {self._reason(exc)}"
                ) from None
            if is_lock_timeout(exc):
                raise DatabaseUnavailableError(
                    f"cannot {action} in {self._masked}: {self._reason(exc)} (another process "
                    "held the write lock longer than the busy timeout)"
                ) from None
            raise DatabaseError(f"cannot {action} in {self._masked}: {self._reason(exc)}") from None
        except SQLAlchemyError as exc:
            raise DatabaseError(f"cannot {action} in {self._masked}: {self._reason(exc)}") from None

    def _reason(self, exc: BaseException) -> str:
        original = getattr(exc, "orig", None) or exc
        text = " ".join(str(original).split()) or type(original).__name__
        for secret in self._secrets:
            text = text.replace(secret, "***")
        return text[:300]
