"""Versioned schema migrations of the regression database.

Each migration is frozen: it holds its own table definitions (SQLAlchemy
Core, so that one text serves SQLite and PostgreSQL) and is never edited once
released; a change of schema is a new migration appended to `MIGRATIONS`.
`table schema_version` records every migration applied (version,
description, time); the schema version of a database is the largest one.

`upgrade` applies the missing migrations in one transaction, after taking
the database's write lock (SQLite ``BEGIN IMMEDIATE``, PostgreSQL a
transaction-level advisory lock), and re-reads the version under the lock,
so two processes opening a new database at once migrate it once. A database
of a newer version than `SCHEMA_VERSION`, or one holding other tables but no
``schema_version``, is refused with `DatabaseError` before anything is written.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

from sqlalchemy import (
    BigInteger,
    CheckConstraint,
    Column,
    Connection,
    Double,
    Engine,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    func,
    inspect,
    select,
    text,
)

from theodolite_comp.errors import DatabaseError

VERSION_TABLE: Final = "schema_version"
ADVISORY_LOCK_KEY: Final = 0x7468_656F_646F  # "theodo": serializes migrations on PostgreSQL


@dataclass(frozen=True)
class Migration:
    """One schema step: from ``version - 1`` to ``version``."""

    version: int
    description: str
    apply: Callable[[Connection], None]


def _v1_initial(conn: Connection) -> None:
    """Campaigns, runs, conditions, results, schema_version."""
    md = MetaData()
    Table(
        VERSION_TABLE,
        md,
        Column("version", Integer, primary_key=True, autoincrement=False),
        Column("description", String(200), nullable=False),
        Column("applied_at_ns", BigInteger, nullable=False),
    )
    Table(
        "campaigns",
        md,
        Column("id", Integer, primary_key=True),
        Column("name", String(128), nullable=False, unique=True),
        Column("created_at_ns", BigInteger, nullable=False),
    )
    Table(
        "runs",
        md,
        Column("id", Integer, primary_key=True),
        Column(
            "campaign_id",
            Integer,
            ForeignKey("campaigns.id", ondelete="RESTRICT"),
            nullable=False,
        ),
        Column("name", String(128), nullable=False),
        Column("created_at_ns", BigInteger, nullable=False),
        UniqueConstraint("campaign_id", "name", name="uq_runs_campaign_name"),
    )
    Table(
        "conditions",
        md,
        Column("id", Integer, primary_key=True),
        Column("ks", Double),
        Column("swing_roll_deg", Double),
        Column("swing_pitch_deg", Double),
        Column("swing_period_s", Double),
        Column("power_on_s", Double),
        Column("source", String(16), nullable=False),
        Column("ship_id", String(128), nullable=False),
        Column("device_id", String(128), nullable=False),
        Column("sea_state", Integer),
        CheckConstraint(
            "source IN ('swing_table', 'pre_mission', 'mission')", name="ck_conditions_source"
        ),
        CheckConstraint(
            "sea_state IS NULL OR (sea_state >= 1 AND sea_state <= 5)",
            name="ck_conditions_sea_state",
        ),
    )
    floats = [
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
        "err_roll_se",
        "err_pitch_se",
        "err_heading_se",
        "fusion_roll_se",
        "fusion_pitch_se",
        "err_pitch_from_azimuth",
        "err_roll_from_azimuth",
        "err_pitch_from_elevation",
        "err_roll_from_elevation",
    ]
    counts = [
        "samples_pitch_from_azimuth",
        "samples_roll_from_azimuth",
        "samples_pitch_from_elevation",
        "samples_roll_from_elevation",
    ]
    Table(
        "results",
        md,
        Column("id", Integer, primary_key=True),
        Column("calibration_id", String(128), nullable=False, unique=True),
        Column("run_id", Integer, ForeignKey("runs.id", ondelete="RESTRICT"), nullable=False),
        Column(
            "conditions_id",
            Integer,
            ForeignKey("conditions.id", ondelete="RESTRICT"),
            nullable=False,
            unique=True,
        ),
        Column("stamp_ns", BigInteger, nullable=False),
        Column("stored_at_ns", BigInteger, nullable=False),
        Column("decision", String(16), nullable=False),
        Column("message", Text, nullable=False),
        Column("samples", Integer, nullable=False),
        Column("heading_estimator", String(8), nullable=False),
        *(Column(name, Double) for name in floats),
        *(Column(name, Integer, nullable=False) for name in counts),
        CheckConstraint(
            "decision IN ('accepted', 'blended', 'extrapolated', 'failed')",
            name="ck_results_decision",
        ),
        CheckConstraint("heading_estimator IN ('mean', 'rms')", name="ck_results_heading"),
    )
    md.create_all(conn)


def _v2_lookup_indexes(conn: Connection) -> None:
    """Indexes for `latest_in_force`, `list` by time and decision, `similar` by Ks."""
    md = MetaData()
    results = Table("results", md, autoload_with=conn)
    conditions = Table("conditions", md, autoload_with=conn)
    Index("ix_results_stamp_ns", results.c.stamp_ns).create(conn)
    Index("ix_results_decision", results.c.decision).create(conn)
    Index("ix_conditions_ks", conditions.c.ks).create(conn)


def _v3_estimator_and_covariance(conn: Connection) -> None:
    """Which estimator gave each parameter, the design's condition number, the covariance.

    Rows of earlier versions were all made by the segmented regression when
    they have numbers from a regression (accepted, blended, or failed after a
    regression); the others (extrapolated, failed without numbers) get "".
    """
    conn.execute(text("ALTER TABLE results ADD COLUMN estimator VARCHAR(128) NOT NULL DEFAULT ''"))
    conn.execute(text("ALTER TABLE results ADD COLUMN condition_number DOUBLE PRECISION"))
    conn.execute(text("ALTER TABLE results ADD COLUMN covariance TEXT"))
    conn.execute(
        text(
            "UPDATE results SET estimator = 'segmented' WHERE err_roll IS NOT NULL "
            "AND decision IN ('accepted', 'blended', 'failed')"
        )
    )


def _v4_time_offset(conn: Connection) -> None:
    """The clock offset in force and its standard error (NULL: not estimated).

    Rows of earlier versions had no notion of it: their offset reads as 0, not
    estimated.
    """
    conn.execute(
        text("ALTER TABLE results ADD COLUMN time_offset DOUBLE PRECISION NOT NULL DEFAULT 0")
    )
    conn.execute(text("ALTER TABLE results ADD COLUMN time_offset_stddev DOUBLE PRECISION"))


def _v5_excluded_counts(conn: Connection) -> None:
    """results.excluded: "topic: reason" → samples not used, as JSON text ('{}' for older rows)."""
    conn.execute(text("ALTER TABLE results ADD COLUMN excluded TEXT NOT NULL DEFAULT '{}'"))


def _v6_motion_terms(conn: Connection) -> None:
    """results.motion: the motion terms of the error model (JSON, NULL: constants only) and
    results.motion_selection: the verdict on every candidate ('' for older rows)."""
    conn.execute(text("ALTER TABLE results ADD COLUMN motion TEXT"))
    conn.execute(text("ALTER TABLE results ADD COLUMN motion_selection TEXT NOT NULL DEFAULT ''"))


#: The decisions' CHECK before and after version 7.
_DECISIONS_V1 = "decision IN ('accepted', 'blended', 'extrapolated', 'failed')"
_DECISIONS_V7 = "decision IN ('accepted', 'blended', 'extrapolated', 'failed', 'in_mission')"


def _v7_in_mission_records(conn: Connection) -> None:
    """results.decision may be 'in_mission' (the motion terms a mission measured itself);
    conditions.heading_deg, conditions.speed_mps (NULL: not recorded).

    PostgreSQL replaces the CHECK constraint; SQLite, which cannot alter one, rebuilds
    the table from its own definition with the new CHECK (rows, ids and indexes kept).
    """
    conn.execute(text("ALTER TABLE conditions ADD COLUMN heading_deg DOUBLE PRECISION"))
    conn.execute(text("ALTER TABLE conditions ADD COLUMN speed_mps DOUBLE PRECISION"))
    if conn.dialect.name != "sqlite":
        conn.execute(text("ALTER TABLE results DROP CONSTRAINT ck_results_decision"))
        conn.execute(
            text(f"ALTER TABLE results ADD CONSTRAINT ck_results_decision CHECK ({_DECISIONS_V7})")
        )
        return
    sql = conn.execute(
        text("SELECT sql FROM sqlite_master WHERE type = 'table' AND name = 'results'")
    ).scalar_one()
    if _DECISIONS_V1 not in sql:
        raise DatabaseError("results: the decision CHECK of version 1 was not found; not migrated")
    indexes = [
        row[0]
        for row in conn.execute(
            text(
                "SELECT sql FROM sqlite_master WHERE type = 'index' AND tbl_name = 'results' "
                "AND sql IS NOT NULL"
            )
        )
    ]
    rebuilt = sql.replace(_DECISIONS_V1, _DECISIONS_V7).replace(
        "CREATE TABLE results", "CREATE TABLE results_v7", 1
    )
    conn.execute(text(rebuilt))
    conn.execute(text("INSERT INTO results_v7 SELECT * FROM results"))
    conn.execute(text("DROP TABLE results"))
    conn.execute(text("ALTER TABLE results_v7 RENAME TO results"))
    for index in indexes:
        conn.execute(text(index))


MIGRATIONS: Final[tuple[Migration, ...]] = (
    Migration(1, "initial schema: campaigns, runs, conditions, results", _v1_initial),
    Migration(
        2,
        "lookup indexes on results.stamp_ns, results.decision, conditions.ks",
        _v2_lookup_indexes,
    ),
    Migration(
        3,
        "results.estimator, results.condition_number, results.covariance (JSON)",
        _v3_estimator_and_covariance,
    ),
    Migration(
        4,
        "results.time_offset, results.time_offset_stddev (clock offset, s)",
        _v4_time_offset,
    ),
    Migration(
        5,
        "results.excluded: samples not used, per topic and reason (JSON)",
        _v5_excluded_counts,
    ),
    Migration(
        6,
        "results.motion, results.motion_selection: motion-correlated error terms (JSON, text)",
        _v6_motion_terms,
    ),
    Migration(
        7,
        "results.decision 'in_mission'; conditions.heading_deg, conditions.speed_mps",
        _v7_in_mission_records,
    ),
)

SCHEMA_VERSION: Final = MIGRATIONS[-1].version
"""The schema version this code writes and reads."""


def read_version(conn: Connection, where: str) -> int:
    """The schema version of the database on ``conn``: 0 for an empty database.

    Raises:
        DatabaseError: the database holds tables but no ``schema_version``
            (not a regression database), or an empty version table.
    """
    tables = set(inspect(conn).get_table_names())
    if VERSION_TABLE not in tables:
        if tables:
            shown = ", ".join(sorted(tables)[:8])
            raise DatabaseError(
                f"{where} holds tables ({shown}) but no {VERSION_TABLE} table: not a "
                "theodolite_comp regression database; refusing to touch it"
            )
        return 0
    version_column = Table(VERSION_TABLE, MetaData(), autoload_with=conn).c.version
    found = conn.execute(select(func.max(version_column))).scalar()
    if found is None:
        raise DatabaseError(f"{where}: its {VERSION_TABLE} table is empty; refusing to touch it")
    return int(found)


def refuse_newer(version: int, where: str) -> None:
    """Raise DatabaseError when ``version`` is newer than this code's schema."""
    if version > SCHEMA_VERSION:
        raise DatabaseError(
            f"{where} has schema version {version}, newer than the {SCHEMA_VERSION} this "
            "theodolite_comp knows; upgrade theodolite_comp to use it (the database was "
            "left untouched)"
        )


def upgrade(
    read_engine: Engine, write_engine: Engine, where: str, *, target: int = SCHEMA_VERSION
) -> int:
    """Bring the database to version ``target`` (default: the newest); return the version before.

    Reads the version first without writing; only when migrations are due
    does it open a write transaction, lock, re-read and migrate.

    Raises:
        DatabaseError: newer or foreign database (nothing written).
    """
    with read_engine.connect() as conn:
        before = read_version(conn, where)
    refuse_newer(before, where)
    if before >= target:
        return before
    with write_engine.begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_LOCK_KEY})
        current = read_version(conn, where)
        refuse_newer(current, where)
        for migration in MIGRATIONS:
            if not current < migration.version <= target:
                continue
            migration.apply(conn)
            conn.execute(
                text(
                    f"INSERT INTO {VERSION_TABLE} (version, description, applied_at_ns) "
                    "VALUES (:version, :description, :at)"
                ),
                {
                    "version": migration.version,
                    "description": migration.description,
                    "at": time.time_ns(),
                },
            )
    return before
