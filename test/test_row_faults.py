"""One bad row never blocks the others; one text rule for both backends (issue 24).

Against SQLite and the real PostgreSQL (test_database.py's ``db_url``), no mocks:
a row damaged in the database itself (by SQL, as a hand edit or another tool
would) is skipped and named by ``db list``, ``db fit``, ``db export`` and
``compensate``; text either lands on both backends and comes back equal
through CSV and JSON, or is refused when it comes in; integers the columns
cannot hold, JSON nested too deeply and an empty database file are refused in
one line.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from cli_runs import run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url
from test_database import db_url, make_record

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.errors import DatabaseError, InputError
from theodolite_comp.parameters import CALIBRATION_NODE
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

from conftest import new_pg_schema

__all__ = ["db_url"]  # the fixture of both backends, shared with test_database.py

BASE_NS = 1_700_000_000_000_000_000
#: Good results at four distinct Ks (so Eq. 14 fits over any three), oldest first.
GOOD_KS = (0.5, 1.0, 1.5, 2.0)

#: Damage to one row, as SQL on its own row: (name, SET clause, backends it can happen on,
#: a word the reason must hold). PostgreSQL's typed columns cannot hold text in a float
#: column or text that is not UTF-8; SQLite's can.
ROW_FAULTS = (
    (
        "covariance of the wrong shape",
        """covariance = '{"parameters": ["err_roll", "err_pitch"], "matrix": [[1.0, 0.0, 2.0]]}'""",
        ("sqlite", "postgresql"),
        "covariance",
    ),
    ("covariance not JSON", "covariance = '{not json'", ("sqlite", "postgresql"), "covariance"),
    (
        "NULL estimate of an accepted result",
        "err_roll = NULL",
        ("sqlite", "postgresql"),
        "err_roll",
    ),
    ("negative sample count", "samples = -5", ("sqlite", "postgresql"), "samples"),
    ("text in a float column", "err_heading = 'forty'", ("sqlite",), "err_heading"),
    ("text in an integer column", "samples = 'many'", ("sqlite",), "samples"),
    ("text that is not UTF-8", "message = CAST(X'FF41' AS TEXT)", ("sqlite",), "message"),
)


def backend(url: str) -> str:
    return "sqlite" if url.startswith("sqlite") else "postgresql"


def store_good_and_one_bad(url: str, set_clause: str) -> tuple[list[str], str]:
    """Four good results and a newer one damaged by ``set_clause``: (good ids, the bad id)."""
    good = [f"good-{i}" for i in range(len(GOOD_KS))]
    with RegressionDatabase(url) as db:
        for i, (cid, ks) in enumerate(zip(good, GOOD_KS, strict=True)):
            db.store(make_record(cid, ks=ks, stamp_ns=BASE_NS + i))
        db.store(make_record("bad-newest", ks=3.0, stamp_ns=BASE_NS + 100))
    execute(url, f"UPDATE results SET {set_clause} WHERE calibration_id = 'bad-newest'")
    return good, "bad-newest"


def execute(url: str, statement: str) -> None:
    """One SQL statement on the database itself, as a hand edit or another tool would."""
    engine = create_engine(url)
    try:
        with engine.begin() as conn:
            conn.execute(text(statement))
    finally:
        engine.dispose()


def fault_cases(url: str) -> list[tuple[str, str, str]]:
    return [
        (name, clause, word) for name, clause, kinds, word in ROW_FAULTS if backend(url) in kinds
    ]


def test_one_bad_row_is_skipped_and_named_by_list_show_fit_and_export(
    db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for number, (name, clause, word) in enumerate(fault_cases(db_url)):
        url = db_url if number == 0 else fresh_url(db_url, tmp_path, number)
        good, bad = store_good_and_one_bad(url, clause)
        status, out, err = run_cli(capsys, "db", "list", "--json", "--database-url", url)
        assert status == EXIT_OK, (name, err)
        listed = json.loads(out)
        assert [r["calibration_id"] for r in listed["results"]] == good[::-1], name
        (unreadable,) = listed["unreadable"]
        assert unreadable["calibration_id"] == bad and word in unreadable["reason"], (
            name,
            unreadable,
        )
        assert f"skipped result {bad!r}" in err and err.count("\n") == 1, (name, err)

        status, out, err = run_cli(capsys, "db", "show", good[0], "--json", "--database-url", url)
        assert status == EXIT_OK and json.loads(out)["calibration_id"] == good[0], (name, err)
        status, out, err = run_cli(capsys, "db", "show", bad, "--database-url", url)
        assert status == EXIT_FAILURE and bad in err and word in err and "Traceback" not in err
        assert err.count("\n") == 1, (name, err)

        status, out, err = run_cli(capsys, "db", "fit", "--json", "--database-url", url)
        assert status == EXIT_OK, (name, err)
        fitted = json.loads(out)
        assert sorted(fitted["calibration_ids"]) == sorted(good), name
        assert fitted["ks"] == GOOD_KS[-1]  # the newest readable result's Ks
        assert f"skipped result {bad!r}" in err

        for suffix in ("json", "csv"):
            export = tmp_path / f"backup-{number}.{suffix}"
            status, out, err = run_cli(capsys, "db", "export", export, "--database-url", url)
            assert status == EXIT_FAILURE, (name, suffix, err)  # the backup is not complete
            assert f"skipped result {bad!r}" in err and word in err
            assert "exported 4 result(s)" in out and "skipped 1 row(s)" in out
            restored = fresh_url(db_url, tmp_path, 100 + 2 * number + (suffix == "csv"))
            status, out, err = run_cli(capsys, "db", "import", export, "--database-url", restored)
            assert status == EXIT_OK, (name, suffix, err)
            with RegressionDatabase(restored) as db:
                assert [r.calibration_id for r in db.list()] == good[::-1]
                assert db.get(good[2]) == make_record(good[2], ks=GOOD_KS[2], stamp_ns=BASE_NS + 2)


def test_the_newest_good_calibration_is_in_force_when_the_newest_row_is_bad(db_url: str) -> None:
    for name, clause, word in fault_cases(db_url)[:2]:
        good, bad = store_good_and_one_bad(db_url, clause)
        with RegressionDatabase(db_url) as db:
            in_force = db.latest_in_force()
            assert in_force is not None and in_force.calibration_id == good[-1], name
            assert [r.calibration_id for r in db.list(limit=2)] == [good[-1], good[-2]]
            assert [r.calibration_id for r in db.unreadable_rows] == [bad]
            with pytest.raises(DatabaseError, match=word):
                db.get(bad)
            with pytest.raises(DatabaseError, match="no result 'nowhere'"):
                db.get("nowhere")
        execute(db_url, "DELETE FROM results")


@pytest.fixture(scope="module")
def mission_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("rows") / "mission"
    write_scenario_bag(simulate(kind="mission", duration_s=20.0, sea_state=2, seed=3), bag)
    return bag


def test_compensate_skips_a_bad_newest_row_and_uses_the_newest_good_one(
    mission_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'regression.db'}"
    good, bad = store_good_and_one_bad(url, ROW_FAULTS[0][1])
    status, out, err = run_cli(
        capsys,
        "compensate",
        mission_bag,
        "--config",
        mission_bag / TRUTH_DIR / PARAMETERS_FILE,
        "--database-url",
        url,
        "--out",
        tmp_path / "out",
        "--in-mission",
        "off",
        "--quiet",
        "--json",
        "-",
    )
    assert status == EXIT_OK, err
    assert json.loads(out)["calibration_id"] == good[-1]
    assert f"compensate: skipped result {bad!r}" in err and "covariance" in err


# -- one text rule --------------------------------------------------------------------------


_ids = itertools.count()
FMTS = ("csv", "json")

#: Any text, with what one backend or the other refuses mixed in: NUL, a lone surrogate,
#: CSV's own characters, and lengths around the 128 of the name columns.
ANY_CHARACTER = st.one_of(
    st.characters(), st.sampled_from(["\0", "\ud800", "\udfff", "\r", "\n", '"', ",", " "])
)
ANY_TEXT = st.one_of(
    st.text(ANY_CHARACTER, max_size=12),
    st.integers(120, 140).map(lambda n: "s" * n),
    st.text(ANY_CHARACTER, min_size=120, max_size=140),
)


@st.composite
def texts_of_a_record(draw: st.DrawFn) -> dict[str, str]:
    return {
        name: draw(ANY_TEXT)
        for name in ("message", "estimator", "motion_selection", "ship_id", "device_id", "key")
    }


def record_with(texts: dict[str, str]) -> CalibrationRecord:
    """A record carrying ``texts`` (raises InputError when the rule refuses one)."""
    base = make_record(f"t-{next(_ids)}")
    return dataclasses.replace(
        base,
        message=texts["message"],
        estimator=texts["estimator"],
        motion_selection=texts["motion_selection"],
        excluded={texts["key"]: 3},
        conditions=dataclasses.replace(
            base.conditions, ship_id=texts["ship_id"], device_id=texts["device_id"]
        ),
    )


def fresh_url(url: str, tmp_path: Path, number: int) -> str:
    """Another empty database of the backend of ``url``."""
    if url.startswith("sqlite"):
        return f"sqlite:///{tmp_path / f'db-{number}.db'}"
    base = make_url(url).difference_update_query(["options"]).render_as_string(hide_password=False)
    return new_pg_schema(base)


def test_text_the_rule_accepts_is_stored_by_both_backends_and_comes_back_through_csv_and_json(
    db_url: str, tmp_path: Path
) -> None:
    copies = {fmt: RegressionDatabase(fresh_url(db_url, tmp_path, n)) for n, fmt in enumerate(FMTS)}
    with RegressionDatabase(db_url) as db, copies["csv"], copies["json"]:

        @settings(
            max_examples=60,
            deadline=None,
            suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
        )
        @given(texts=texts_of_a_record())
        def round_trip(texts: dict[str, str]) -> None:
            refused = sorted(
                name
                for name, value in texts.items()
                if "\0" in value
                or any(0xD800 <= ord(c) <= 0xDFFF for c in value)
                or (name in ("estimator", "ship_id", "device_id") and len(value) > 128)
            )
            if refused:  # refused when it comes in, naming a field it holds
                with pytest.raises(InputError) as caught:
                    record_with(texts)
                named = {"key": "excluded"}
                assert any(named.get(n, n) in str(caught.value) for n in refused), caught.value
                return
            record = record_with(texts)
            campaign = f"c-{record.calibration_id}"
            db.store(record, campaign=campaign)
            assert db.get(record.calibration_id) == record
            for fmt, copy in copies.items():
                path = tmp_path / f"one.{fmt}"
                getattr(db, f"export_{fmt}")(path, campaign=campaign)
                getattr(copy, f"import_{fmt}")(path)
                assert copy.get(record.calibration_id) == record, fmt

        round_trip()


def test_a_ship_id_over_128_characters_or_a_nul_is_refused_as_input(
    db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good: dict[str, Any] = make_record("one").to_json_dict()
    cases: list[tuple[str, dict[str, Any], str]] = [
        ("ship id of 129", {"conditions": {**good["conditions"], "ship_id": "s" * 129}}, "ship_id"),
        ("NUL in the message", {"message": "ok\0then"}, "message"),
        (
            "NUL in the device id",
            {"conditions": {**good["conditions"], "device_id": "A\0"}},
            "device_id",
        ),
        ("NUL in the campaign", {"campaign": "pre\0"}, "campaign"),
    ]
    for name, change, field in cases:
        path = tmp_path / "one.json"
        path.write_text(json.dumps({**good, **change}), encoding="utf-8")
        status, _out, err = run_cli(capsys, "db", "import", path, "--database-url", db_url)
        assert status == EXIT_BAD_INPUT, (name, err)
        assert err.count("\n") == 1 and field in err and "Traceback" not in err, (name, err)
        with RegressionDatabase(db_url) as db:
            assert db.count() == 0, name
    with pytest.raises(InputError, match=r"ship_id: expected at most 128 characters, got 129"):
        Conditions(ship_id="s" * 129)


def test_regress_refuses_a_bad_ship_or_device_id_before_reading_the_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = Path(__file__).parents[1] / "config" / "theodolite_comp.yaml"
    for option, value, expected in (
        ("--ship-id", "s" * 129, "--ship-id: expected at most 128 characters, got 129"),
        ("--device-id", "theo\0A", "--device-id: expected no NUL character"),
    ):
        status, _out, err = run_cli(
            capsys, "regress", tmp_path / "no-such-bag", "--config", config, option, value
        )
        assert status == EXIT_BAD_INPUT and expected in err, err  # not "cannot read bag"
    # A configured target id reaches the messages of failed results as it is.
    text = config.read_text(encoding="utf-8")
    ids = re.search(r"^    target_ids: \[(.*)\]$", text, flags=re.M)
    assert ids is not None
    nul = tmp_path / "nul.yaml"
    nul.write_text(text.replace(ids.group(0), '    target_ids: ["M1", "M\\0", "G1"]'))
    status, _out, err = run_cli(capsys, "regress", tmp_path / "no-such-bag", "--config", nul)
    assert status == EXIT_BAD_INPUT, err
    assert "target_ids[1] must be text the database can store: expected no NUL character" in err


def test_the_calibration_node_refuses_ship_and_campaign_names_no_backend_can_store() -> None:
    entries = {entry.name: entry for entry in CALIBRATION_NODE}
    assert entries["ship_id"].problem("s" * 128) is None
    for name, value in (("ship_id", "s" * 129), ("device_id", "\0"), ("campaign", "a\0b")):
        problem = entries[name].problem(value)
        assert problem is not None and problem.startswith(f"{name} must be text"), problem
    assert entries["campaign"].problem("") is not None  # store() would refuse it


# -- numbers and nesting no column holds ------------------------------------------------------


def test_integers_the_columns_cannot_hold_and_deep_json_are_refused_in_one_line(
    db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good: dict[str, Any] = make_record("one").to_json_dict()
    documents = {
        "stamp_ns 2^63": json.dumps({**good, "stamp_ns": 2**63}),
        "samples 2^31": json.dumps({**good, "samples": 2**31}),
        "segment samples 10^30": json.dumps({**good, "samples_pitch_from_azimuth": 10**30}),
        "err_roll 10^400": json.dumps({**good, "err_roll": 10**400}),
        "nested 10^5 deep": "[" * 100_000 + "]" * 100_000,
        "a number of 5000 digits": json.dumps(good).replace(
            '"samples": 812', '"samples": ' + "9" * 5000
        ),
    }
    for name, document in documents.items():
        path = tmp_path / "x.json"
        path.write_text(document, encoding="utf-8")
        status, _out, err = run_cli(capsys, "db", "import", path, "--database-url", db_url)
        assert status == EXIT_BAD_INPUT, (name, err)
        assert err.count("\n") == 1 and len(err) < 400, (name, err)
        with RegressionDatabase(db_url) as db:
            assert db.count() == 0
    largest = {**good, "stamp_ns": 2**63 - 1, "samples": 2**31 - 1}
    (tmp_path / "x.json").write_text(json.dumps(largest), encoding="utf-8")
    status, _out, err = run_cli(
        capsys, "db", "import", tmp_path / "x.json", "--database-url", db_url
    )
    assert status == EXIT_OK, err
    with RegressionDatabase(db_url) as db:
        stored = db.get("one")
    assert (stored.stamp_ns, stored.samples) == (2**63 - 1, 2**31 - 1)
    assert math.isclose(stored.err_roll, good["err_roll"])


def test_json_nested_too_deeply_in_a_csv_cell_is_refused_in_one_line(
    db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with RegressionDatabase(f"sqlite:///{tmp_path / 'scratch.db'}") as scratch:
        scratch.store(make_record("one"))
        scratch.export_csv(tmp_path / "one.csv")
    with (tmp_path / "one.csv").open(newline="", encoding="utf-8") as handle:
        (row,) = csv.DictReader(handle)
    for column in ("covariance", "excluded", "motion"):
        path = tmp_path / f"deep-{column}.csv"
        with path.open("w", newline="", encoding="utf-8") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(row))
            writer.writeheader()
            writer.writerow({**row, column: "[" * 100_000 + "]" * 100_000})
        status, _out, err = run_cli(capsys, "db", "import", path, "--database-url", db_url)
        assert status == EXIT_BAD_INPUT, (column, err)
        assert err.endswith(f"row 1: field '{column}': JSON nested too deeply to read\n"), err
        with RegressionDatabase(db_url) as db:
            assert db.count() == 0


# -- an empty database file ----------------------------------------------------------------


def test_an_empty_database_file_is_refused_by_reading_commands_and_initialised_by_import(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "regression.db"
    empty.touch()
    url = f"sqlite:///{empty}"
    for argv in (("list",), ("show", "x"), ("fit",), ("export", tmp_path / "x.json")):
        status, _out, err = run_cli(capsys, "db", *argv, "--database-url", url)
        assert status == EXIT_BAD_INPUT, (argv, err)
        assert f"{empty} is not a theodolite_comp database (0 bytes)" in err, err
        assert empty.stat().st_size == 0 and not (tmp_path / "x.json").exists()
    source = tmp_path / "one.json"
    source.write_text(json.dumps(make_record("one").to_json_dict()), encoding="utf-8")
    status, _out, err = run_cli(capsys, "db", "import", source, "--database-url", url)
    assert status == EXIT_OK, err
    with RegressionDatabase(url) as db:
        assert db.get("one") == make_record("one")
