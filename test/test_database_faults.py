"""The database side of issue 12: exclusion counts kept (migration 5), credentials, locks.

Against SQLite and a real PostgreSQL, as test_database.py.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import sqlite3
import threading
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from test_database import db_url, make_record

from theodolite_comp.database import RegressionDatabase, mask_url, migrations
from theodolite_comp.database.engines import url_secrets
from theodolite_comp.database.service_connection import ServiceConnection
from theodolite_comp.database.store_retry import keep_dirs_of, keep_unstored, store_or_keep
from theodolite_comp.errors import DatabaseConfigError, DatabaseUnavailableError, InputError
from theodolite_comp.procedure.calibration_record import CalibrationRecord

__all__ = ["db_url"]  # the fixture, of both backends, shared with test_database.py

EXCLUDED = {
    "attitude: roll not finite": 3,
    "theodolite/angles: interpolated from an excluded attitude sample "
    "(attitude: roll not finite)": 2,
    "gps1/fix: latitude outside [-90, 90] deg": 1,
}


def counted(calibration_id: str) -> CalibrationRecord:
    return dataclasses.replace(make_record(calibration_id), excluded=dict(EXCLUDED))


def test_exclusion_counts_round_trip_through_the_database_and_its_files(
    db_url: str, tmp_path: Path
) -> None:
    with RegressionDatabase(db_url) as db:
        db.store(counted("c1"))
        assert db.get("c1").excluded == EXCLUDED
        db.export_json(tmp_path / "x.json")
        db.export_csv(tmp_path / "x.csv")
    document = json.loads((tmp_path / "x.json").read_text())
    assert document["results"][0]["excluded"] == EXCLUDED
    with (tmp_path / "x.csv").open(newline="") as handle:
        (row,) = csv.DictReader(handle)
    assert json.loads(row["excluded"]) == EXCLUDED
    for name in ("x.json", "x.csv"):
        with RegressionDatabase(f"sqlite:///{tmp_path / (name + '.db')}") as other:
            getattr(other, f"import_{name[2:]}")(tmp_path / name)
            assert other.get("c1") == counted("c1")


def test_a_version_2_database_is_upgraded_and_its_rows_read_with_no_counts(db_url: str) -> None:
    engine = create_engine(db_url)
    try:
        migrations.upgrade(engine, engine, "test db", target=2)
        with engine.begin() as conn:  # a result as version 2 stored it
            for statement in (
                "INSERT INTO campaigns (name, created_at_ns) VALUES ('c', 1)",
                "INSERT INTO runs (campaign_id, name, created_at_ns) "
                "SELECT id, 'r', 1 FROM campaigns",
                "INSERT INTO conditions (source, ship_id, device_id) "
                "VALUES ('pre_mission', '', '')",
                "INSERT INTO results (calibration_id, run_id, conditions_id, stamp_ns, "
                "stored_at_ns, decision, message, samples, heading_estimator, err_roll, "
                "err_pitch, err_heading, samples_pitch_from_azimuth, samples_roll_from_azimuth, "
                "samples_pitch_from_elevation, samples_roll_from_elevation) "
                "SELECT 'old', runs.id, conditions.id, 5, 5, 'accepted', 'v2', 10, 'mean', "
                "1e-4, 2e-4, 3e-4, 0, 0, 0, 0 FROM runs, conditions",
            ):
                conn.execute(text(statement))
    finally:
        engine.dispose()
    with RegressionDatabase(db_url) as db:
        assert db.schema_version == migrations.SCHEMA_VERSION
        old = db.get("old")
        assert (old.message, old.err_pitch, old.excluded) == ("v2", 2e-4, {})
        db.store(counted("new"))
        assert db.get("new").excluded == EXCLUDED


def test_older_files_without_counts_still_import(tmp_path: Path) -> None:
    record = make_record("legacy")
    document = record.to_json_dict()
    del document["excluded"]
    assert CalibrationRecord.from_json_dict(document) == record
    flat = record.to_flat_dict()
    del flat["excluded"]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=["campaign", "run", *flat])
    writer.writeheader()
    writer.writerow({"campaign": "c", "run": "r", **flat})
    (tmp_path / "old.csv").write_text(buffer.getvalue(), encoding="utf-8")
    with RegressionDatabase("sqlite://") as db:
        assert db.import_csv(tmp_path / "old.csv").imported == 1
        assert db.get("legacy").excluded == {}


@pytest.mark.parametrize(
    "bad",
    [{"x": -1}, {"x": 1.5}, {"x": True}, [1, 2], {3: 1}],
    ids=["neg", "float", "bool", "list", "key"],
)
def test_bad_counts_are_refused(bad: object) -> None:
    document = counted("b").to_json_dict()
    document["excluded"] = bad
    with pytest.raises(InputError, match="field 'excluded'"):
        CalibrationRecord.from_json_dict(document)


# -- credentials ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("url", "masked"),
    [
        ("postgresql+psycopg://u:pw@h:5/d", "postgresql+psycopg://u:***@h:5/d"),
        ("postgresql+psycopg://u@h/d?password=secretpw", "postgresql+psycopg://u@h/d?password=***"),
        (
            "postgresql+psycopg://u@h/d?sslmode=require&sslpassword=k3y&application_name=x",
            "postgresql+psycopg://u@h/d?sslmode=require&sslpassword=***&application_name=x",
        ),
        ("postgresql://u:secret@pw@host/db", "postgresql://u:***@host/db"),
        ("postgresql://u:se/cr@et@host/db", "postgresql://u:***@host/db"),
        ("not a url://u:pw@h:5432/d", "not a url://u:***@h:5432/d"),
        ("sqlite:///x@y.db", "sqlite:///x@y.db"),
        ("sqlite:////tmp/a:b@c.db", "sqlite:////tmp/a:b@c.db"),
    ],
)
def test_mask_url_hides_every_credential(url: str, masked: str) -> None:
    assert mask_url(url) == masked
    for secret in url_secrets(url):
        assert secret not in mask_url(url)


def test_malformed_and_unsupported_urls_are_configuration_errors(tmp_path: Path) -> None:
    for url, said in (
        ("postgresql+psycopg://u:secret@pw@127.0.0.1/x", "more than one '@'"),
        ("postgresql+psycopg://u@127.0.0.1:port/x", "a non-numeric port?"),
        ("mysql://u:pw@h/d", "unsupported backend 'mysql'"),
        (f"sqlite:///{tmp_path / 'missing' / 'x.db'}", "does not exist"),
    ):
        with pytest.raises(DatabaseConfigError, match=said) as caught:
            RegressionDatabase(url)
        assert isinstance(caught.value, ValueError)  # bad configuration: exit status 2
        assert "secret" not in str(caught.value) and ":pw@" not in str(caught.value)


def test_no_url_is_a_configuration_error_a_service_reports(tmp_path: Path) -> None:
    """A node started without a parameter file has database_url None: the calibration
    node's start-up connection raised AttributeError from deep in the URL masking, which
    stopped `node all`."""
    with pytest.raises(DatabaseConfigError, match=r"expected a URL, got None \(not set\)"):
        RegressionDatabase(None)
    said: list[str] = []
    service = ServiceConnection(lambda: None, said.append)  # type: ignore[arg-type, return-value]
    assert service.connect() is False
    assert "expected a URL, got None (not set)" in service.problem
    assert said == [
        "regression database unreachable: database_url: expected a URL, got None (not set)"
    ]


# -- a held write lock ----------------------------------------------------------------------


def test_a_lock_held_past_the_busy_timeout_is_unavailable_then_kept(tmp_path: Path) -> None:
    database = tmp_path / "r.db"
    url = f"sqlite:///{database}"
    with RegressionDatabase(url, busy_timeout_s=0.2) as db:
        holder = sqlite3.connect(database, isolation_level=None)
        holder.execute("BEGIN IMMEDIATE")
        try:
            with pytest.raises(DatabaseUnavailableError, match="database is locked"):
                db.store(make_record("a"))
            ticks = iter(range(100))
            outcome = store_or_keep(
                db,
                make_record("a"),
                campaign="c",
                run="r",
                keep_dirs=[tmp_path / "kept"],
                timeout_s=3.0,
                clock=lambda: float(next(ticks)),
                sleep=lambda s: None,
            )
        finally:
            holder.rollback()
            holder.close()
        assert not outcome.stored and outcome.attempts == 3  # clock 0, 1, 2 < 3 s, then kept
        assert outcome.kept_in == tmp_path / "kept" / "a.unstored.json"
        assert db.import_json(outcome.kept_in, on_conflict="error").imported == 1
        assert db.entries()[0].campaign == "c" and db.get("a") == make_record("a")


def test_a_refused_record_is_kept_at_once_and_never_overwrites(tmp_path: Path) -> None:
    with RegressionDatabase(f"sqlite:///{tmp_path / 'r.db'}") as db:
        db.store(make_record("dup"))
        first = store_or_keep(db, make_record("dup"), campaign="c", run="r", keep_dirs=[tmp_path])
        second = store_or_keep(db, make_record("dup"), campaign="c", run="r", keep_dirs=[tmp_path])
    assert first.attempts == second.attempts == 1 and "already stored" in first.error
    assert first.kept_in is not None and second.kept_in is not None
    assert [first.kept_in.name, second.kept_in.name] == ["dup.unstored.json", "dup.1.unstored.json"]


def test_where_unstored_results_go(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    state = tmp_path / "state"
    monkeypatch.setenv("XDG_STATE_HOME", str(state))
    assert keep_dirs_of(f"sqlite:///{tmp_path / 'db' / 'r.db'}") == (
        tmp_path / "db",
        Path.cwd(),
        state / "theodolite_comp",
    )
    assert keep_dirs_of("postgresql+psycopg://u@h/d") == (Path.cwd(), state / "theodolite_comp")
    assert keep_dirs_of("sqlite://", beside=tmp_path / "out" / "r.json") == (
        tmp_path / "out",
        Path.cwd(),
        state / "theodolite_comp",
    )
    monkeypatch.setenv("XDG_STATE_HOME", "relative/ignored")
    assert keep_dirs_of("sqlite://")[-1] == Path.home() / ".local" / "state" / "theodolite_comp"
    record = make_record("k")
    kept, refused = keep_unstored(record, campaign="c", run="r", directories=[tmp_path / "new"])
    assert refused == ()
    assert json.loads(kept.read_text())["results"][0]["calibration_id"] == "k"


def test_a_lock_released_in_time_stores_on_a_later_attempt(tmp_path: Path) -> None:
    database = tmp_path / "r.db"
    with RegressionDatabase(f"sqlite:///{database}", busy_timeout_s=0.3) as db:
        holder = sqlite3.connect(database, isolation_level=None, check_same_thread=False)
        holder.execute("BEGIN IMMEDIATE")

        def unlock() -> None:
            holder.rollback()
            holder.close()

        release = threading.Timer(0.6, unlock)
        release.start()
        outcome = store_or_keep(
            db, make_record("late"), campaign="c", run="r", keep_dirs=[tmp_path], timeout_s=10.0
        )
        release.join()
        assert outcome.stored and outcome.attempts >= 2
        assert db.get("late") == make_record("late")
