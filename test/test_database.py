"""The regression database, the same suite against SQLite and a real PostgreSQL.

PostgreSQL: the server of ``THEODOLITE_TEST_POSTGRES_URL`` (default
``postgresql+psycopg://postgres@127.0.0.1:5432/test``), or a throwaway server
the session starts when none answers there (conftest.py, postgres_server.py),
gets a database of this session's own, dropped at the end, and every test a
schema of its own in it; parallel runs do not meet.
``THEODOLITE_TEST_POSTGRES_URL=skip`` skips them, said so loudly in the summary.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import multiprocessing
import sqlite3
import traceback
import uuid
from collections.abc import Iterator
from multiprocessing.synchronize import Barrier
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import create_engine, inspect, text
from sqlalchemy.engine import make_url

from theodolite_comp.database import (
    SCHEMA_VERSION,
    RegressionDatabase,
    StoredResult,
    mask_url,
    migrations,
)
from theodolite_comp.database.models import Base
from theodolite_comp.errors import DatabaseError, EstimationError, InputError
from theodolite_comp.method.extrapolation import SimilarityKernel
from theodolite_comp.method.motion_terms import MotionModel
from theodolite_comp.procedure.calibration_record import (
    SEGMENTS,
    CalibrationRecord,
    Conditions,
    Decision,
    Source,
)

from conftest import new_pg_schema

ARCSEC = math.radians(1.0 / 3600.0)


# -- fixtures ---------------------------------------------------------------------------


# pg_database (a PostgreSQL database of this session) and new_pg_schema are in conftest.py.


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh, empty database of each backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'regression.db'}"
        return
    base: str = request.getfixturevalue("pg_database")
    yield new_pg_schema(base)


def _another_db_url(db_url: str, tmp_path: Path) -> str:
    """A second fresh database of the same backend as ``db_url``."""
    if db_url.startswith("sqlite"):
        return f"sqlite:///{tmp_path / f'other-{uuid.uuid4().hex[:6]}.db'}"
    return new_pg_schema(
        make_url(db_url).difference_update_query(["options"]).render_as_string(hide_password=False)
    )


# -- records ----------------------------------------------------------------------------


def make_record(
    calibration_id: str,
    *,
    decision: Decision = "accepted",
    ks: float | None = 0.76,
    stamp_ns: int = 1_700_000_000_000_000_000,
    errors: tuple[float, float, float] = (10 * ARCSEC, -8 * ARCSEC, 40 * ARCSEC),
    source: Source = "pre_mission",
    ship_id: str = "ship-1",
    power_on_s: float | None = 3600.0,
) -> CalibrationRecord:
    failed = decision == "failed"
    return CalibrationRecord(
        calibration_id=calibration_id,
        decision=decision,
        err_roll=errors[0],
        err_pitch=errors[1],
        err_heading=errors[2],
        fusion_roll=0.6 if not failed else math.nan,
        fusion_pitch=0.4,
        sea_state_ks=math.nan if ks is None else ks,
        rms_azimuth_before=35 * ARCSEC,
        rms_elevation_before=25 * ARCSEC,
        rms_azimuth_after=math.nan if failed else 9 * ARCSEC,
        rms_elevation_after=4 * ARCSEC,
        samples=812,
        message="no observation possible, 3 of 200 samples" if failed else "ok, «15″» tolerance",
        stamp_ns=stamp_ns,
        conditions=Conditions(
            ks=ks,
            swing_roll_deg=None if ks is None else 0.5,
            swing_pitch_deg=None if ks is None else 0.3,
            swing_period_s=None if ks is None else 9.1,
            power_on_s=power_on_s,
            source=source,
            ship_id=ship_id,
            device_id="theo-A",
            sea_state=None if ks is None else 1,
        ),
        heading_estimator="rms" if failed else "mean",
        err_roll_stddev=0.4 * ARCSEC,
        err_pitch_stddev=None,
        err_heading_stddev=1.1 * ARCSEC,
        err_pitch_from_azimuth=-7.5 * ARCSEC,
        err_roll_from_azimuth=None,
        err_pitch_from_elevation=-8.2 * ARCSEC,
        err_roll_from_elevation=10.3 * ARCSEC,
        samples_pitch_from_azimuth=51,
        samples_roll_from_azimuth=3,
        samples_pitch_from_elevation=77,
        samples_roll_from_elevation=64,
    )


def fill(db: RegressionDatabase) -> list[CalibrationRecord]:
    """A little history: a swing-table campaign and a pre-mission run."""
    records = [
        make_record("swing-1", ks=0.5, stamp_ns=100, source="swing_table"),
        make_record("swing-2", ks=2.0, stamp_ns=200, source="swing_table"),
        make_record("swing-3", ks=4.0, stamp_ns=300, source="swing_table", ship_id="ship-2"),
        make_record("pm-1", decision="failed", ks=None, stamp_ns=400),
        make_record("pm-2", decision="blended", ks=0.8, stamp_ns=500),
        make_record("pm-3", decision="failed", ks=0.9, stamp_ns=600),
    ]
    for r in records[:3]:
        db.store(r, campaign="swing-table", run=f"run-{r.calibration_id}")
    for r in records[3:]:
        db.store(r, campaign="voyage-7", run="pre-mission")
    return records


# -- the suite on both backends ---------------------------------------------------------


def test_store_and_get_round_trip(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        assert db.schema_version == SCHEMA_VERSION
        assert db.count() == 0
        accepted = make_record("a-1")
        failed = make_record("f-1", decision="failed", ks=None)
        db.store(accepted, campaign="c", run="r")
        db.store(failed)
        assert db.get("a-1") == accepted
        assert db.get("f-1") == failed
        assert math.isnan(db.get("f-1").err_roll) is False
        assert math.isnan(db.get("f-1").fusion_roll)
        assert db.count() == 2
        with pytest.raises(DatabaseError, match="no result 'nope'"):
            db.get("nope")
    with RegressionDatabase(db_url) as db:  # and again after reopening
        assert db.get("a-1") == accepted
        entry = db.entries(calibration_id="a-1")[0]
        assert (entry.campaign, entry.run) == ("c", "r")


def test_list_filters(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        records = fill(db)
        ids = [r.calibration_id for r in db.list()]
        assert ids == ["pm-3", "pm-2", "pm-1", "swing-3", "swing-2", "swing-1"]
        assert [r.calibration_id for r in db.list(newest_first=False, limit=2)] == [
            "swing-1",
            "swing-2",
        ]
        assert {r.calibration_id for r in db.list(decision="failed")} == {"pm-1", "pm-3"}
        assert {r.calibration_id for r in db.list(decision=["failed", "blended"])} == {
            "pm-1",
            "pm-2",
            "pm-3",
        }
        assert len(db.list(source="swing_table")) == 3
        assert len(db.list(campaign="voyage-7")) == 3
        assert [r.calibration_id for r in db.list(run="run-swing-2")] == ["swing-2"]
        assert [r.calibration_id for r in db.list(ship_id="ship-2")] == ["swing-3"]
        assert {r.calibration_id for r in db.list(since_ns=300, until_ns=500)} == {
            "swing-3",
            "pm-1",
            "pm-2",
        }
        assert {r.calibration_id for r in db.list(ks_min=0.8, ks_max=2.0)} == {
            "swing-2",
            "pm-2",
            "pm-3",
        }
        assert db.list(campaign="none") == []
        assert set(db.list()) == set(records)


def test_latest_in_force_skips_failed(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        assert db.latest_in_force() is None
        fill(db)
        latest = db.latest_in_force()
        assert latest is not None
        assert latest.calibration_id == "pm-2"  # pm-3 is newer but failed
        # Swing-table results are regression history, not a calibration in force...
        assert db.latest_in_force(ship_id="ship-2") is None
        # ...unless asked for.
        only_ship_2 = db.latest_in_force(ship_id="ship-2", sources=("swing_table",))
        assert only_ship_2 is not None
        assert only_ship_2.calibration_id == "swing-3"


def test_similar_weights_by_conditions(db_url: str) -> None:
    kernel = SimilarityKernel(ks_scale=1.0, power_on_scale_s=3600.0)
    with RegressionDatabase(db_url) as db:
        fill(db)
        found = db.similar(1.0, 3600.0, kernel=kernel)
        # Measured results with a known Ks: the swing table ones and pm-3 (a
        # rejected attempt); not pm-1 (no Ks) nor pm-2 (blended).
        assert [w.record.calibration_id for w in found] == ["pm-3", "swing-1", "swing-2", "swing-3"]
        for w in found:
            ks = w.record.conditions.ks
            assert ks is not None
            assert w.weight == pytest.approx(math.exp(-0.5 * (ks - 1.0) ** 2), rel=1e-12)
        assert len(db.similar(1.0, 3600.0, kernel=kernel, min_weight=0.5)) == 3
        assert len(db.similar(1.0, kernel=kernel, limit=1)) == 1
        everything = db.similar(1.0, kernel=kernel, measured_only=False)
        assert "pm-2" in {w.record.calibration_id for w in everything}


def test_extrapolate_from_the_database(db_url: str) -> None:
    truth = (0.5 * ARCSEC, -1.0 * ARCSEC, 20.0 * ARCSEC)
    with RegressionDatabase(db_url) as db:
        for i, ks in enumerate([0.5, 1.5, 3.0, 5.0]):
            value = truth[0] * ks**2 + truth[1] * ks + truth[2]
            db.store(make_record(f"s{i}", ks=ks, errors=(value, value, value)))
        fit = db.extrapolate(0.76, 3600.0)
        assert fit.roll.coefficients == pytest.approx(truth, abs=1e-9 * ARCSEC)
        assert fit.estimate.errors.heading == pytest.approx(
            truth[0] * 0.76**2 + truth[1] * 0.76 + truth[2], abs=1e-9 * ARCSEC
        )
        with pytest.raises(EstimationError, match="distinct Ks"):
            db.extrapolate(0.76, ship_id="nobody")


def test_duplicate_id_is_refused_and_nothing_changes(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        original = make_record("dup")
        db.store(original)
        with pytest.raises(DatabaseError, match="'dup' is already stored"):
            db.store(make_record("dup", stamp_ns=5), campaign="new-campaign")
        assert db.count() == 1
        assert db.get("dup") == original
        assert db.list(campaign="new-campaign") == []


def test_bad_input_is_refused_before_writing(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        with pytest.raises(InputError, match="record"):
            db.store("not a record")  # type: ignore[arg-type]
        with pytest.raises(InputError, match="campaign"):
            db.store(make_record("x"), campaign="")
        with pytest.raises(InputError, match="run"):
            db.store(make_record("x"), run="r" * 200)
        assert db.count() == 0


def test_a_write_the_database_refuses_rolls_back_entirely(db_url: str) -> None:
    """Three results in one transaction; the third breaks a CHECK constraint."""
    with RegressionDatabase(db_url) as db:
        bad = make_record("c")
        object.__setattr__(bad, "decision", "bogus")  # slip past validation on purpose
        entries = [StoredResult(make_record(i), "camp", "run") for i in ("a", "b")]
        entries.append(StoredResult(bad, "camp", "run"))
        with pytest.raises(DatabaseError, match="refused"):
            db._write(entries, on_conflict="error")
        assert db.count() == 0
        assert db.list(campaign="camp") == []


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_export_import_round_trip(db_url: str, tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"export.{fmt}"
    with RegressionDatabase(db_url) as db:
        fill(db)
        exported = db.export_json(path) if fmt == "json" else db.export_csv(path)
        assert exported == 6
        before = db.entries()
    with RegressionDatabase(_another_db_url(db_url, tmp_path)) as other:
        summary = other.import_json(path) if fmt == "json" else other.import_csv(path)
        assert (summary.imported, summary.skipped) == (6, 0)
        assert other.entries() == before
        # Importing again: refused as a whole, or skipped row by row.
        with pytest.raises(DatabaseError, match="already stored"):
            other.import_json(path) if fmt == "json" else other.import_csv(path)
        again = (
            other.import_json(path, on_conflict="skip")
            if fmt == "json"
            else other.import_csv(path, on_conflict="skip")
        )
        assert (again.imported, again.skipped) == (0, 6)
        assert other.count() == 6


def test_json_export_is_strict_json_with_contract_names(db_url: str) -> None:
    buffer = io.StringIO()
    with RegressionDatabase(db_url) as db:
        fill(db)
        db.export_json(buffer)
    document = json.loads(buffer.getvalue(), parse_constant=pytest.fail)
    assert document["format"] == "theodolite_comp.regression_database"
    assert document["schema_version"] == SCHEMA_VERSION
    first = document["results"][0]
    for name in ("calibration_id", "decision", "err_roll", "sea_state_ks", "samples", "message"):
        assert name in first
    assert first["campaign"] == "swing-table"


def test_import_of_a_single_result_json(db_url: str, tmp_path: Path) -> None:
    path = tmp_path / "result.json"
    path.write_text(json.dumps(make_record("single").to_json_dict()))
    with RegressionDatabase(db_url) as db:
        assert db.import_json(path, campaign="cli", run="regress").imported == 1
        entry = db.entries(calibration_id="single")[0]
        assert (entry.campaign, entry.run, entry.record) == (
            "cli",
            "regress",
            make_record("single"),
        )


def test_bad_json_row_writes_nothing(db_url: str, tmp_path: Path) -> None:
    path = tmp_path / "export.json"
    with RegressionDatabase(db_url) as db:
        fill(db)
        db.export_json(path)
    document = json.loads(path.read_text())
    document["results"][3]["samples"] = "many"
    path.write_text(json.dumps(document))
    with RegressionDatabase(_another_db_url(db_url, tmp_path)) as other:
        with pytest.raises(InputError, match="row 4: field 'samples': expected an integer"):
            other.import_json(path)
        assert other.count() == 0


def test_bad_csv_row_writes_nothing(db_url: str, tmp_path: Path) -> None:
    path = tmp_path / "export.csv"
    with RegressionDatabase(db_url) as db:
        fill(db)
        db.export_csv(path)
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[5].split(",")
    cells[header.index("fusion_pitch")] = "1.7"  # out of [0, 1]
    lines[5] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with RegressionDatabase(_another_db_url(db_url, tmp_path)) as other:
        other.store(make_record("already-there"))
        with pytest.raises(InputError, match=r"row 5: field 'fusion_pitch'.*\[0, 1\]"):
            other.import_csv(path)
        assert [r.calibration_id for r in other.list()] == ["already-there"]


def test_duplicate_ids_inside_an_import_write_nothing(db_url: str, tmp_path: Path) -> None:
    path = tmp_path / "dups.json"
    rows = [make_record("same").to_json_dict(), make_record("same", stamp_ns=9).to_json_dict()]
    path.write_text(json.dumps(rows))
    with RegressionDatabase(db_url) as db:
        with pytest.raises(InputError, match="row 2: field 'calibration_id': 'same' repeats row 1"):
            db.import_json(path)
        assert db.count() == 0


def _writer(url: str, prefix: str, count: int, barrier: Barrier) -> None:
    with RegressionDatabase(url) as db:
        barrier.wait(timeout=60)
        for i in range(count):
            db.store(make_record(f"{prefix}-{i:03d}", stamp_ns=i), campaign="shared", run="both")


def test_two_processes_writing_at_once_lose_nothing(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:  # create the schema; close before forking
        assert db.count() == 0
    context = multiprocessing.get_context("fork")
    barrier = context.Barrier(2)
    workers = [
        context.Process(target=_writer, args=(db_url, name, 50, barrier)) for name in ("p", "q")
    ]
    for w in workers:
        w.start()
    for w in workers:
        w.join(timeout=120)
    assert [w.exitcode for w in workers] == [0, 0]
    with RegressionDatabase(db_url) as db:
        assert db.count() == 100
        ids = {r.calibration_id for r in db.list(campaign="shared", run="both")}
        assert ids == {f"{p}-{i:03d}" for p in ("p", "q") for i in range(50)}


def test_migrated_schema_matches_the_orm_models(db_url: str) -> None:
    with RegressionDatabase(db_url):
        pass
    engine = create_engine(db_url)
    try:
        inspector = inspect(engine)
        assert set(inspector.get_table_names()) == set(Base.metadata.tables)
        for name, table in Base.metadata.tables.items():
            reflected = {c["name"]: c for c in inspector.get_columns(name)}
            assert set(reflected) == set(table.columns.keys()), name
            for column in table.columns:
                if not column.primary_key:
                    assert reflected[column.name]["nullable"] == column.nullable, column.name
            indexes = {i["name"] for i in inspector.get_indexes(name)}
            assert {i.name for i in table.indexes} <= indexes, name
    finally:
        engine.dispose()


def test_older_schema_is_upgraded_keeping_its_rows(db_url: str) -> None:
    engine = create_engine(db_url)
    try:
        migrations.upgrade(engine, engine, "test db", target=1)
        with engine.begin() as conn:
            conn.execute(text("INSERT INTO campaigns (name, created_at_ns) VALUES ('old', 1)"))
        with engine.connect() as conn:
            assert migrations.read_version(conn, "test db") == 1
    finally:
        engine.dispose()
    with RegressionDatabase(db_url) as db:
        assert db.schema_version == SCHEMA_VERSION
        db.store(make_record("new"), campaign="old")
        assert db.list(campaign="old")[0].calibration_id == "new"
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            versions = conn.execute(text("SELECT version FROM schema_version ORDER BY 1"))
            assert [v for (v,) in versions] == [m.version for m in migrations.MIGRATIONS]
            assert conn.execute(text("SELECT count(*) FROM campaigns")).scalar() == 1
    finally:
        engine.dispose()


def _snapshot(url: str) -> dict[str, list[tuple[Any, ...]]]:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            tables = sorted(inspect(conn).get_table_names())
            return {
                t: [tuple(r) for r in conn.execute(text(f"SELECT * FROM {t} ORDER BY 1"))]
                for t in tables
            }
    finally:
        engine.dispose()


def test_newer_schema_is_refused_untouched(db_url: str) -> None:
    with RegressionDatabase(db_url) as db:
        fill(db)
    engine = create_engine(db_url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO schema_version (version, description, applied_at_ns) "
                    "VALUES (99, 'from the future', 0)"
                )
            )
    finally:
        engine.dispose()
    path = Path(make_url(db_url).database or "") if db_url.startswith("sqlite") else None
    before_bytes = path.read_bytes() if path else b""
    before_rows = _snapshot(db_url)

    with pytest.raises(DatabaseError, match=f"schema version 99, newer than the {SCHEMA_VERSION}"):
        RegressionDatabase(db_url)

    assert _snapshot(db_url) == before_rows
    if path:
        assert path.read_bytes() == before_bytes


def test_foreign_database_is_refused(db_url: str) -> None:
    engine = create_engine(db_url)
    try:
        with engine.begin() as conn:
            conn.execute(text("CREATE TABLE payroll (id INTEGER PRIMARY KEY)"))
    finally:
        engine.dispose()
    with pytest.raises(DatabaseError, match=r"holds tables \(payroll\).*not a theodolite_comp"):
        RegressionDatabase(db_url)
    assert _snapshot(db_url) == {"payroll": []}


def test_closed_database_says_so(db_url: str) -> None:
    db = RegressionDatabase(db_url)
    db.close()
    with pytest.raises(DatabaseError, match="is closed"):
        db.count()


# -- backend specifics ------------------------------------------------------------------


def test_unreachable_postgresql_hides_the_password() -> None:
    url = "postgresql+psycopg://user:secret@127.0.0.1:1/x"
    with pytest.raises(DatabaseError) as caught:
        RegressionDatabase(url, connect_timeout_s=2)
    message = str(caught.value)
    assert "cannot reach the regression database" in message
    assert "user:***@127.0.0.1:1/x" in message
    assert "secret" not in message
    assert "secret" not in "".join(traceback.format_exception(caught.value))


def test_mask_url() -> None:
    assert mask_url("postgresql+psycopg://u:pw@h:5/d") == "postgresql+psycopg://u:***@h:5/d"
    assert mask_url("sqlite:///x.db") == "sqlite:///x.db"
    assert "pw" not in mask_url("not a url://u:pw@h:5432/d")


def test_unsupported_and_unopenable_urls(tmp_path: Path) -> None:
    with pytest.raises(DatabaseError, match="unsupported backend 'mysql'"):
        RegressionDatabase("mysql://u:pw@h/d")
    with pytest.raises(DatabaseError, match="does not exist"):
        RegressionDatabase(f"sqlite:///{tmp_path / 'missing' / 'x.db'}")
    with pytest.raises(DatabaseError, match="expected a URL"):
        RegressionDatabase("")


def test_sqlite_runs_in_wal_with_foreign_keys(tmp_path: Path) -> None:
    path = tmp_path / "wal.db"
    with RegressionDatabase(f"sqlite:///{path}") as db:
        db.store(make_record("w"))
        raw = sqlite3.connect(path)
        try:
            assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
            raw.execute("PRAGMA foreign_keys = ON")
            with pytest.raises(sqlite3.IntegrityError, match="FOREIGN KEY"):
                raw.execute(
                    "INSERT INTO runs (campaign_id, name, created_at_ns) VALUES (999, 'x', 0)"
                )
        finally:
            raw.close()
        with db._engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
            assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000


def test_sqlite_in_memory() -> None:
    with RegressionDatabase("sqlite://") as db:
        db.store(make_record("m"))
        assert db.get("m") == make_record("m")


def test_record_survives_replace_and_store(tmp_path: Path) -> None:
    """dataclasses.replace keeps validation; the stored copy equals the replaced one."""
    changed = dataclasses.replace(make_record("r"), calibration_id="r2", samples=5)
    with RegressionDatabase(f"sqlite:///{tmp_path / 'r.db'}") as db:
        db.store(changed)
        assert db.get("r2") == changed


def test_rows_of_schema_2_read_as_segmented_without_a_clock_offset(db_url: str) -> None:
    """Version 3 (estimator, covariance) and 4 (time offset) keep what a version-2 row said."""
    from sqlalchemy import MetaData, Table

    engine = create_engine(db_url)
    try:
        migrations.upgrade(engine, engine, "test db", target=2)
        with engine.begin() as conn:
            md = MetaData()
            campaigns = Table("campaigns", md, autoload_with=conn)
            runs = Table("runs", md, autoload_with=conn)
            conditions = Table("conditions", md, autoload_with=conn)
            results = Table("results", md, autoload_with=conn)
            conn.execute(campaigns.insert().values(id=1, name="old", created_at_ns=1))
            conn.execute(runs.insert().values(id=1, campaign_id=1, name="r", created_at_ns=1))
            for k in (1, 2):
                conn.execute(
                    conditions.insert().values(
                        id=k, ks=0.5, source="pre_mission", ship_id="", device_id=""
                    )
                )
            common = {
                "run_id": 1,
                "stamp_ns": 5,
                "stored_at_ns": 6,
                "message": "m",
                "samples": 3,
                "heading_estimator": "mean",
                "sea_state_ks": 0.5,
                **{f"samples_{s}": 0 for s in SEGMENTS},
            }
            conn.execute(
                results.insert().values(
                    calibration_id="v2-accepted",
                    conditions_id=1,
                    decision="accepted",
                    err_roll=1e-5,
                    err_pitch=2e-5,
                    err_heading=3e-5,
                    **common,
                )
            )
            conn.execute(
                results.insert().values(
                    calibration_id="v2-failed", conditions_id=2, decision="failed", **common
                )
            )
    finally:
        engine.dispose()
    with RegressionDatabase(db_url) as db:
        assert db.schema_version == SCHEMA_VERSION
        accepted, failed = db.get("v2-accepted"), db.get("v2-failed")
    assert accepted.estimator == "segmented" and failed.estimator == ""
    for record in (accepted, failed):
        assert record.time_offset == 0.0 and math.isnan(record.time_offset_stddev)
        assert record.covariance is None and record.condition_number is None
        # Version 6: no motion terms, no selection (the constant model it was).
        assert record.motion is None and record.motion_selection == ""


MOTION = MotionModel(
    ("roll:roll_accel", "heading:roll"), (-9.5e-4, 2.5e-4), (1e-4, 0.003), (0.0175, -0.002)
)


def test_motion_terms_round_trip_through_store_export_and_import(
    db_url: str, tmp_path: Path
) -> None:
    record = dataclasses.replace(
        make_record("m-1"),
        motion=MOTION,
        motion_selection="roll:roll_accel: kept: round 1\npitch:pitch: dropped: not significant",
    )
    with RegressionDatabase(db_url) as db:
        db.store(record)
        got = db.get("m-1")
        for fmt in ("json", "csv"):
            path = tmp_path / f"m.{fmt}"
            db.export_json(path) if fmt == "json" else db.export_csv(path)
            with RegressionDatabase(f"sqlite:///{tmp_path / f'{fmt}.db'}") as other:
                other.import_json(path) if fmt == "json" else other.import_csv(path)
                assert other.get("m-1") == record
    assert got == record
    assert got.motion is not None and got.motion.terms == MOTION.terms
    assert got.motion.coefficients == MOTION.coefficients
    assert got.motion_selection.splitlines()[1].endswith("not significant")


def test_migration_6_adds_the_motion_columns(db_url: str) -> None:
    engine = create_engine(db_url)
    try:
        migrations.upgrade(engine, engine, "test db", target=5)
        with engine.begin() as conn:
            before = {c["name"] for c in inspect(conn).get_columns("results")}
        migrations.upgrade(engine, engine, "test db")
        with engine.begin() as conn:
            after = {c["name"] for c in inspect(conn).get_columns("results")}
    finally:
        engine.dispose()
    assert "motion" not in before and after - before == {"motion", "motion_selection"}
