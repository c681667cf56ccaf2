"""`theodolite-comp db`: list, show, fit (Eq. 14), export and import, with their exit codes."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.method.angles import ARCSEC
from theodolite_comp.procedure.calibration_record import (
    CalibrationRecord,
    Conditions,
    Decision,
    Source,
)

from conftest import REPO, new_pg_schema

#: ErrR, ErrP, ErrH as a·Ks² + b·Ks + c (″): the simulator's reference system.
QUADRATICS = ((0.1, 1.5, 8.0), (-0.1, -1.0, -6.0), (0.3, 4.0, 30.0))
T0 = 1_750_000_000_000_000_000


def errors_at(ks: float) -> tuple[float, float, float]:
    a, b, c = np.array(QUADRATICS).T
    values = (a * ks * ks + b * ks + c) * ARCSEC
    return (float(values[0]), float(values[1]), float(values[2]))


def make_record(
    calibration_id: str,
    ks: float,
    *,
    stamp_ns: int,
    decision: Decision = "accepted",
    source: Source = "pre_mission",
    power_on_s: float | None = 3600.0,
) -> CalibrationRecord:
    failed = decision == "failed"
    err = (math.nan,) * 3 if failed else errors_at(ks)
    return CalibrationRecord(
        calibration_id=calibration_id,
        decision=decision,
        err_roll=err[0],
        err_pitch=err[1],
        err_heading=err[2],
        fusion_roll=0.5,
        fusion_pitch=0.4,
        sea_state_ks=ks,
        rms_azimuth_before=30 * ARCSEC,
        rms_elevation_before=20 * ARCSEC,
        rms_azimuth_after=math.nan if failed else 8 * ARCSEC,
        rms_elevation_after=math.nan if failed else 4 * ARCSEC,
        samples=0 if failed else 400,
        message="too few samples in segment ErrP_A" if failed else "",
        stamp_ns=stamp_ns,
        conditions=Conditions(ks=ks, source=source, power_on_s=power_on_s, ship_id="ship-1"),
        err_roll_stddev=None if failed else 0.2 * ARCSEC,
    )


def fill(url: str) -> list[CalibrationRecord]:
    """Accepted results at Ks 1-4 (oldest first), a failed attempt, and a swing-table one."""
    records = [make_record(f"pm-{k}", float(k), stamp_ns=T0 + k * 10**12) for k in (1, 2, 3, 4)]
    records.append(make_record("pm-failed", 4.5, stamp_ns=T0 + 5 * 10**12, decision="failed"))
    records.append(
        make_record("st-1", 2.5, stamp_ns=T0 + 6 * 10**12, source="swing_table", power_on_s=None)
    )
    with RegressionDatabase(url) as db:
        for r in records:
            db.store(r, campaign="trials", run="day-1")
    return records


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'regression.db'}"
        return
    yield new_pg_schema(request.getfixturevalue("pg_database"))


@pytest.fixture
def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'regression.db'}"


# -- list, show -------------------------------------------------------------------------


def test_list_human_and_json(db_url: str, capsys: pytest.CaptureFixture[str]) -> None:
    records = fill(db_url)
    status, out, err = run(capsys, "db", "list", "--database-url", db_url)
    assert status == EXIT_OK, err
    lines = out.splitlines()
    assert lines[0].startswith("6 result(s) in ") and "arcseconds" in lines[0]
    ids = [line.split()[0] for line in lines[2:]]
    assert ids == ["st-1", "pm-failed", "pm-4", "pm-3", "pm-2", "pm-1"]  # newest first
    pm2 = next(line for line in lines if line.startswith("pm-2 "))
    roll, pitch, heading = (v / ARCSEC for v in errors_at(2.0))
    for value in (roll, pitch, heading):
        assert f"{value:+.2f}" in pm2  # arcseconds for people
    assert "trials/day-1" in pm2

    status, out, err = run(capsys, "db", "list", "--json", "--database-url", db_url)
    assert status == EXIT_OK, err
    document = json.loads(out)
    assert document["count"] == 6
    by_id = {r["calibration_id"]: r for r in document["results"]}
    for record in records:
        expected = {"campaign": "trials", "run": "day-1", **record.to_json_dict()}
        assert by_id[record.calibration_id] == expected  # radians, CONTRACT names, NaN as null
    assert by_id["pm-failed"]["err_roll"] is None

    def listed(*options: str) -> list[str]:
        status, out, err = run(capsys, "db", "list", "--json", "--database-url", db_url, *options)
        assert status == EXIT_OK, err
        return [r["calibration_id"] for r in json.loads(out)["results"]]

    assert listed("--decision", "failed") == ["pm-failed"]
    assert listed("--source", "swing_table") == ["st-1"]
    assert listed("--limit", "2") == ["st-1", "pm-failed"]
    assert listed("--campaign", "other") == []


def test_show_human_and_json(db_url: str, capsys: pytest.CaptureFixture[str]) -> None:
    records = fill(db_url)
    status, out, err = run(capsys, "db", "show", "pm-3", "--database-url", db_url)
    assert status == EXIT_OK, err
    roll = errors_at(3.0)[0] / ARCSEC
    assert "calibration pm-3: accepted, 400 samples, Ks 3.000" in out
    assert f"ErrR {roll:+.2f}″ ± 0.20″" in out
    assert "campaign 'trials', run 'day-1'" in out
    assert "power-on 3600 s" in out

    status, out, err = run(capsys, "db", "show", "pm-3", "--json", "--database-url", db_url)
    assert status == EXIT_OK, err
    assert json.loads(out) == {"campaign": "trials", "run": "day-1", **records[2].to_json_dict()}

    status, out, err = run(capsys, "db", "show", "nope", "--database-url", db_url)
    assert status == EXIT_BAD_INPUT
    assert "no result 'nope'" in err and out == ""


# -- fit --------------------------------------------------------------------------------


def test_fit_recovers_the_quadratics(sqlite_url: str, capsys: pytest.CaptureFixture[str]) -> None:
    fill(sqlite_url)
    status, out, err = run(capsys, "db", "fit", "--json", "--database-url", sqlite_url)
    assert status == EXIT_OK, err
    fit = json.loads(out)
    # Default Ks: the latest result's (st-1, Ks 2.5); power-on unknown there.
    assert fit["ks"] == 2.5 and fit["power_on_s"] is None
    # The measured results only: pm-1..4 and st-1 (the failed attempt has no estimate).
    assert sorted(fit["calibration_ids"]) == ["pm-1", "pm-2", "pm-3", "pm-4", "st-1"]
    for name, coefficients in zip(
        ("err_roll", "err_pitch", "err_heading"), QUADRATICS, strict=True
    ):
        got = fit["fits"][name]
        np.testing.assert_allclose(
            [got["a"], got["b"], got["c"]], np.array(coefficients) * ARCSEC, atol=1e-6 * ARCSEC
        )
        assert got["points"] == 5 and got["distinct_ks"] == 5 and got["dof"] == 2
    expected = errors_at(2.5)
    np.testing.assert_allclose(
        [fit["err_roll"], fit["err_pitch"], fit["err_heading"]], expected, atol=1e-6 * ARCSEC
    )
    low, high = fit["fits"]["err_heading"]["band"]
    assert low <= fit["err_heading"] <= high

    status, out, err = run(
        capsys, "db", "fit", "--ks", "3.25", "--power-on", "7200", "--database-url", sqlite_url
    )
    assert status == EXIT_OK, err
    a, b, c = QUADRATICS[0]
    assert f"ErrR(Ks) = {a:+.4f}″·Ks² {b:+.4f}″·Ks {c:+.4f}″" in out
    heading = errors_at(3.25)[2] / ARCSEC
    assert "at Ks 3.250: " in out and f"ErrH {heading:+.2f}″ ± " in out
    assert "power-on 7200 s" in out


def test_fit_refuses_below_three_distinct_ks(
    sqlite_url: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with RegressionDatabase(sqlite_url) as db:
        for k, ks in enumerate((1.0, 2.0, 2.0)):
            db.store(make_record(f"r{k}", ks, stamp_ns=T0 + k))
    status, out, err = run(capsys, "db", "fit", "--database-url", sqlite_url)
    assert status == EXIT_FAILURE
    assert "Eq. 14 needs results at 3 distinct Ks at least; have 2" in err
    assert out == ""
    status, _, err = run(capsys, "db", "fit", "--ks", "-1", "--database-url", sqlite_url)
    assert status == EXIT_BAD_INPUT and "--ks" in err


# -- export, import ---------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["json", "csv"])
def test_export_import_round_trip(
    db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str
) -> None:
    fill(db_url)
    file = tmp_path / f"results.{fmt}"  # the format from the suffix
    status, out, err = run(capsys, "db", "export", file, "--database-url", db_url)
    assert status == EXIT_OK, err
    assert "exported 6 result(s)" in out and f"({fmt})" in out
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []

    other = f"sqlite:///{tmp_path / 'other.db'}"
    status, out, err = run(capsys, "db", "import", file, "--database-url", other, "--json")
    assert status == EXIT_OK, err
    assert json.loads(out)["imported"] == 6

    def everything(url: str) -> list[Any]:
        status, out, err = run(capsys, "db", "list", "--json", "--database-url", url)
        assert status == EXIT_OK, err
        return sorted(json.loads(out)["results"], key=lambda r: r["calibration_id"])

    assert everything(other) == everything(db_url)

    # Again: a conflict fails the import and writes nothing; --on-conflict skip skips.
    status, _, err = run(capsys, "db", "import", file, "--database-url", other)
    assert status == EXIT_FAILURE and "already stored" in err and "nothing was written" in err
    status, out, err = run(
        capsys, "db", "import", file, "--on-conflict", "skip", "--database-url", other
    )
    assert status == EXIT_OK, err
    assert "imported 0 result(s)" in out and "skipped 6" in out
    with RegressionDatabase(other) as db:
        assert db.count() == 6

    # An existing export file is kept unless --force.
    before = file.read_bytes()
    status, _, err = run(capsys, "db", "export", file, "--database-url", other)
    assert status == EXIT_BAD_INPUT and "exists already" in err
    assert file.read_bytes() == before
    status, _, err = run(
        capsys, "db", "export", file, "--force", "--decision", "failed", "--database-url", other
    )
    assert status == EXIT_OK, err
    assert file.read_bytes() != before


def test_export_to_stdout_and_bad_import(
    sqlite_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill(sqlite_url)
    status, out, err = run(capsys, "db", "export", "-", "--database-url", sqlite_url)
    assert status == EXIT_OK, err
    document = json.loads(out)
    assert document["format"] == "theodolite_comp.regression_database"
    assert len(document["results"]) == 6 and "exported 6" in err

    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    fresh = f"sqlite:///{tmp_path / 'fresh.db'}"
    status, _, err = run(capsys, "db", "import", bad, "--database-url", fresh)
    assert status == EXIT_BAD_INPUT and "not JSON" in err
    status, _, err = run(capsys, "db", "import", tmp_path / "none.json", "--database-url", fresh)
    assert status == EXIT_BAD_INPUT and "no such file" in err
    # A regress --json result (one object) imports as it is.
    single = tmp_path / "single.json"
    single.write_text(json.dumps(make_record("one", 1.0, stamp_ns=T0).to_json_dict()), "utf-8")
    status, out, err = run(capsys, "db", "import", single, "--database-url", fresh)
    assert status == EXIT_OK, err
    with RegressionDatabase(fresh) as db:
        assert [r.calibration_id for r in db.list()] == ["one"]


# -- where the database comes from ------------------------------------------------------


def test_database_from_config_and_option_placement(
    sqlite_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fill(sqlite_url)
    config = tmp_path / "params.yaml"
    document = yaml.safe_load((REPO / "config" / "theodolite_comp.yaml").read_text("utf-8"))
    document["/**"]["ros__parameters"]["database_url"] = sqlite_url
    config.write_text(yaml.safe_dump(document), encoding="utf-8")
    for argv in (
        ("db", "list", "--config", config),
        ("db", "--config", config, "list"),
        ("db", "--database-url", sqlite_url, "list"),
        ("db", "--config", tmp_path / "missing.yaml", "list", "--database-url", sqlite_url),
    ):
        status, out, err = run(capsys, *argv)
        assert status == EXIT_OK, (argv, err)
        assert out.startswith("6 result(s)")


def test_no_database_or_a_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = run(capsys, "db", "list")
    assert status == EXIT_BAD_INPUT and "give --database-url URL or --config CFG" in err
    missing = tmp_path / "typo.db"
    for sub in (("list",), ("show", "x"), ("fit",), ("export", tmp_path / "x.json")):
        status, _, err = run(capsys, "db", *sub, "--database-url", f"sqlite:///{missing}")
        assert status == EXIT_BAD_INPUT, (sub, err)
        assert "does not exist" in err
    assert not missing.exists(), "a reading subcommand must not create the database"
    with pytest.raises(SystemExit) as leaving:  # argparse: a subcommand is required
        main(["db"])
    assert leaving.value.code == EXIT_BAD_INPUT
