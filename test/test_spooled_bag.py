"""A bag read once (io/bag_chunks.SpooledBag): the later passes' chunks from the spool are
the chunks `bag_chunks` makes of the bag.

Compared field by field against `bag_chunks` reading the bag again with the same options
(the theodolite's, the attitude's and both antennas' series, every column's dtype and
values; the same cuts too, except for a sqlite3 bag's pass that leaves out topics the first
read, where `bag_chunks` counts a batch's records over the topics read: the records are
the same and the output does not depend on the cuts, test_compensate_streaming), on MCAP
and sqlite3 bags, ShipAttitude and Imu, with stamp ranges applied. And
where the spool cannot be written (its directory on a full file system), `compensate`
says so once and writes the same records as with the spool.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from file_systems import full_disk

from theodolite_comp.cli import EXIT_OK, main
from theodolite_comp.io.bag_chunks import BagChunk, SpooledBag, bag_chunks
from theodolite_comp.io.bag_files import BagReader
from theodolite_comp.io.bag_reading import chosen_topics, read_bag_data
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.procedure.stamp_range import StampCounts
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

RECORDS = 600  # records of a topic per chunk: the short bags make many


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("spooled")
    mission = simulate(kind="mission", duration_s=60.0, sea_state=3, seed=4)
    made = {
        "mcap": root / "mission",
        "sqlite3": root / "mission_db3",
        "imu": root / "mission_imu",
    }
    write_scenario_bag(mission, made["mcap"])
    write_scenario_bag(mission, made["sqlite3"], storage="sqlite3")
    write_scenario_bag(mission, made["imu"], attitude=False, imu=True)
    return made


def _flat(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """`value`'s arrays by path, into nested dataclasses and tuples."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            _flat(f"{prefix}.{f.name}", getattr(value, f.name), out)
    elif isinstance(value, tuple):
        for i, item in enumerate(value):
            _flat(f"{prefix}[{i}]", item, out)
    else:
        out[prefix] = value


def _fields(chunk: BagChunk) -> dict[str, Any]:
    """Every array of a chunk's series, by a path name."""
    out: dict[str, Any] = {}
    _flat("chunk", chunk, out)
    return out


def _joined(chunks: list[BagChunk]) -> dict[str, Any]:
    """Each array field joined over the chunks (the other fields as a set of values)."""
    parts: dict[str, list[Any]] = {}
    for chunk in chunks:
        for key, value in _fields(chunk).items():
            if value is not None:
                parts.setdefault(key, []).append(value)
    return {
        k: np.concatenate(v) if isinstance(v[0], np.ndarray) else {repr(x) for x in v}
        for k, v in parts.items()
    }


def _same(x: dict[str, Any], y: dict[str, Any], where: object) -> None:
    assert x.keys() == y.keys(), where
    for key, vx in x.items():
        vy = y[key]
        if isinstance(vx, np.ndarray):
            assert vx.dtype == vy.dtype and vx.shape == vy.shape, (where, key)
            assert vx.tobytes() == vy.tobytes(), (where, key)
        else:
            assert vx == vy, (where, key)


def _same_chunks(a: list[BagChunk], b: list[BagChunk], cut_alike: bool) -> None:
    """The same records in the same order; cut at the same places where `cut_alike`."""
    assert len(a) > 3 and len(b) > 3
    _same(_joined(a), _joined(b), "joined")
    if cut_alike:
        assert len(a) == len(b)
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(_fields(x), _fields(y), i)


@pytest.mark.parametrize("kind", ["mcap", "sqlite3", "imu"])
def test_the_spool_gives_the_chunks_of_the_bag(bags: dict[str, Path], kind: str) -> None:
    bag = bags[kind]
    with BagReader(bag) as reader:
        chosen = chosen_topics(reader, bag, read_gps=True)
        spooled = SpooledBag(reader, chosen)
        try:
            stamps: dict[str, StampCounts] = {}
            first = list(spooled.first(stamps=stamps, records=RECORDS))
            _same_chunks(first, list(bag_chunks(reader, chosen, records=RECORDS)), True)
            kept = {t: counts.range() for t, counts in stamps.items()}
            for theodolite, gps, ranges in (
                (True, True, kept),
                (True, False, kept),
                (False, False, None),
            ):
                asked: dict[str, Any] = {"theodolite": theodolite, "gps": gps, "kept": ranges}
                again = list(spooled.chunks(records=RECORDS, **asked))
                read = list(bag_chunks(reader, chosen, records=RECORDS, **asked))
                # Cut where the first pass' batches were: the same for an indexed MCAP (by
                # its chunks); a sqlite3 bag's batches count the records of the topics read.
                _same_chunks(again, read, kind != "sqlite3" or gps)
        finally:
            spooled.close()


def _records(bag: Path) -> list[tuple[int, bytes]]:
    with BagReader(bag) as reader:
        return [(t, raw) for _, _, t, raw in reader.raw_messages([COMPENSATED_TOPIC])]


def _truth_calibration(truth: dict[str, Any]) -> CalibrationRecord:
    """An accepted result with the scenario's true mean error (as bench_offline_tools')."""
    err = truth["truth"]["mean_error"]
    nan = math.nan
    return CalibrationRecord(
        calibration_id="spool-test",
        decision="accepted",
        err_roll=err[0],
        err_pitch=err[1],
        err_heading=err[2],
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=nan,
        rms_azimuth_before=nan,
        rms_elevation_before=nan,
        rms_azimuth_after=nan,
        rms_elevation_after=nan,
        samples=0,
        message="the injected mean error",
        stamp_ns=1,
        conditions=Conditions(source="mission"),
    )


def test_a_spool_that_cannot_be_written_costs_time_not_records(
    bags: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    bag = bags["mcap"]
    config = bag / TRUTH_DIR / PARAMETERS_FILE
    truth = json.loads((bag / TRUTH_DIR / "truth.json").read_text())
    calibration = tmp_path / "calibration.json"
    calibration.write_text(json.dumps(_truth_calibration(truth).to_json_dict()))
    argv = ["compensate", str(bag), "--config", str(config), "--calibration", str(calibration)]
    assert main([*argv, "--out", str(tmp_path / "spooled"), "--quiet"]) == EXIT_OK
    assert "could not be kept on disk" not in capsys.readouterr().err
    with full_disk(tmp_path / "full") as full:
        # As TMPDIR=full would (gettempdir() passes over a directory it cannot write in).
        monkeypatch.setattr("tempfile.tempdir", str(full))
        assert main([*argv, "--out", str(tmp_path / "again"), "--quiet"]) == EXIT_OK
        said = capsys.readouterr().err
        assert os.listdir(full) == ["filler"]
    assert said.count("the decoded records could not be kept on disk") == 1, said
    assert "the bag is read again for each pass" in said
    assert _records(tmp_path / "again") == _records(tmp_path / "spooled")


@pytest.mark.parametrize("kind", ["mcap", "sqlite3", "imu"])
def test_a_lean_read_is_the_read_without_what_regress_does_not_use(
    bags: dict[str, Path], kind: str
) -> None:
    """`read_bag_data(lean=True)` (regress, issue 25): every series the same but the fixes'
    covariance (zero, taking no memory) and the measurements' frame ids (""); the same
    counts of what was bounded or left out."""
    full = read_bag_data(bags[kind], need_gps=True)
    lean = read_bag_data(bags[kind], need_gps=True, lean=True)
    assert lean.altered == full.altered
    for name in ("theodolite", "attitude", "gps1", "gps2"):
        got: dict[str, Any] = {}
        want: dict[str, Any] = {}
        _flat(name, getattr(lean, name), got)
        _flat(name, getattr(full, name), want)
        unread = {k: got.pop(k) for k in list(got) if k.endswith((".covariance", ".frame_id"))}
        for key, value in unread.items():
            other = want.pop(key)
            assert value.shape == other.shape and value.strides[0] == 0, key
            assert not value.any() if key.endswith("covariance") else set(value) == {""}
        _same(got, want, name)
