"""`regress` then `compensate` on simulated bags, through the database, and their bad input.

A pre-mission bag and a mission bag share the seed and the error model (the
simulator's reference attitude system). `regress` on the first must recover
the injected mean error; `compensate` of the second with that result must
leave a residual within 20 % of the floor: the RMS left when compensating
with the true mean error, computed here independently of the tool (the exact
frame transform with the measured attitude interpolated from the truth).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from motion_scenarios import RATE_TERMS
from numpy.typing import NDArray
from sqlalchemy import create_engine, text

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.method.angles import ARCSEC, wrap_pi
from theodolite_comp.method.compensation import COMPENSATED, INVALID
from theodolite_comp.method.frames import deck_to_station
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import CompensationOptions
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.bag_output import (
    PARAMETERS_FILE,
    TRUTH_DIR,
    read_truth,
    write_scenario_bag,
)
from theodolite_comp.simulation.scenario import simulate

from conftest import new_pg_schema

SEED = 5
SEA_STATE = 3
PRE_MISSION_S = 400.0  # two cycles over the eight planned targets
MISSION_S = 240.0
#: |estimate - truth mean error| allowed per axis. The estimates' standard
#: errors are about 0.1″ here; 1″ is a tenth of the paper's after-compensation level.
RECOVERY_TOLERANCE_ARCSEC = 1.0
#: The compensated RMS may exceed the true-bias floor by this fraction at most.
FLOOR_MARGIN = 0.20
# As the bags name them: fully qualified, as ros2 bag records them.
THEODOLITE = "/theodolite/angles"
ATTITUDE = "/attitude"
SCRIPT = Path(sys.executable).with_name("theodolite-comp")


@dataclass(frozen=True)
class Bags:
    pre: Path
    mission: Path

    @property
    def pre_config(self) -> Path:
        return self.pre / TRUTH_DIR / PARAMETERS_FILE

    @property
    def mission_config(self) -> Path:
        return self.mission / TRUTH_DIR / PARAMETERS_FILE


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Bags:
    root = tmp_path_factory.mktemp("offline")
    # A rosbag2 directory named *.bag must open as rosbag2.
    pre = root / "pre_mission.bag"
    mission = root / "mission"
    for kind, duration, path in (
        ("pre_mission", PRE_MISSION_S, pre),
        ("mission", MISSION_S, mission),
    ):
        scenario = simulate(kind=kind, duration_s=duration, sea_state=SEA_STATE, seed=SEED)
        write_scenario_bag(scenario, path)
    return Bags(pre, mission)


# -- helpers ----------------------------------------------------------------------------


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    """`theodolite-comp argv` in this process: (exit status, stdout, stderr)."""
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def stamp_of(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_topic(bag: Path, topic: str) -> list[tuple[int, Any]]:
    with BagReader(bag) as reader:
        return [(m.timestamp_ns, m.message) for m in reader.messages([topic])]


def rewrite_bag(
    src: Path,
    dst: Path,
    keep: Callable[[str, int], bool] = lambda topic, stamp: True,
    edit: Callable[[str, Any], Any] | None = None,
) -> None:
    """A copy of `src` with messages dropped (`keep`) or changed (`edit`).

    Topics left without messages are not declared: they are absent from the copy.
    """
    with BagReader(src) as reader, BagWriter(dst) as writer:
        if edit is None:
            for topic, msgtype, stamp, raw in reader.raw_messages():
                if keep(topic, stamp):
                    writer.write_raw(topic, msgtype, stamp, raw)
        else:
            for m in reader.messages():
                if keep(m.topic, m.timestamp_ns):
                    writer.write(m.topic, m.msgtype, m.timestamp_ns, edit(m.topic, m.message))


def write_config(source: Path, target: Path, **changes: Any) -> Path:
    """A copy of a parameter file with some `/**` parameters changed."""
    document = yaml.safe_load(source.read_text(encoding="utf-8"))
    document["/**"]["ros__parameters"].update(changes)
    target.write_text(yaml.safe_dump(document), encoding="utf-8")
    return target


def without_target(config: Path, target: Path, target_id: str) -> Path:
    """A copy of a parameter file lacking one target."""
    params = yaml.safe_load(config.read_text(encoding="utf-8"))["/**"]["ros__parameters"]
    k = params["target_ids"].index(target_id)
    columns = ("target_ids", "target_latitudes", "target_longitudes", "target_heights")
    return write_config(
        config, target, **{c: [v for i, v in enumerate(params[c]) if i != k] for c in columns}
    )


def rms_arcsec(x: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(x**2))) / ARCSEC


def true_bias_floor(mission: Path) -> tuple[float, float]:
    """RMS (A, E) in ″ left by compensating with the true mean error, independently of the tool.

    The exact transform (METHOD.md §7d) of the measured deck angles with the
    measured attitude, linearly interpolated to each measurement epoch,
    minus the true errors, against the true station angles.
    """
    doc, z = read_truth(mission)
    err = doc["truth"]["mean_error"]
    t0 = int(z["attitude.stamp_ns"][0])
    ta = (z["attitude.stamp_ns"] - t0) * 1e-9
    tt = (z["theodolite.stamp_ns"] - t0) * 1e-9
    roll = np.interp(tt, ta, z["attitude.roll"])
    pitch = np.interp(tt, ta, z["attitude.pitch"])
    heading = np.mod(np.interp(tt, ta, np.unwrap(z["attitude.heading"])), 2 * math.pi)
    a, e = deck_to_station(
        z["theodolite.azimuth"],
        z["theodolite.elevation"],
        roll - err[0],
        pitch - err[1],
        heading - err[2],
    )
    return (
        rms_arcsec(wrap_pi(a - z["theodolite.ca_true"])),
        rms_arcsec(e - z["theodolite.ce_true"]),
    )


def stored_count(url: str) -> int:
    with RegressionDatabase(url) as db:
        return db.count()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """A fresh, empty database of each backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'regression.db'}"
        return
    yield new_pg_schema(request.getfixturevalue("pg_database"))


# -- the path that works ----------------------------------------------------------------


def test_one_pass_reader_returns_exactly_what_was_simulated(bags: Bags) -> None:
    data = read_bag_data(bags.pre, need_gps=True)
    _, z = read_truth(bags.pre)
    th, att = data.theodolite, data.attitude
    np.testing.assert_array_equal(th.stamp_ns, z["theodolite.stamp_ns"])
    np.testing.assert_array_equal(th.target_id, z["theodolite.target_id"])
    np.testing.assert_array_equal(th.azimuth, z["theodolite.azimuth"])
    np.testing.assert_array_equal(th.elevation, z["theodolite.elevation"])
    assert set(th.frame_id.tolist()) == {"deck"}
    for name in ("stamp_ns", "roll", "pitch", "heading"):
        np.testing.assert_array_equal(getattr(att, name), z[f"attitude.{name}"])
    for antenna, fixes in (("gps1", data.gps1), ("gps2", data.gps2)):
        assert fixes is not None
        np.testing.assert_array_equal(fixes.stamp_ns, z[f"{antenna}.stamp_ns"])
        np.testing.assert_array_equal(fixes.latitude, z[f"{antenna}.latitude_deg"])
        np.testing.assert_array_equal(fixes.altitude, z[f"{antenna}.altitude_m"])
        covariance = np.broadcast_to(
            np.asarray(z[f"{antenna}.covariance"]).reshape(-1, 9), (len(fixes), 9)
        )
        np.testing.assert_array_equal(fixes.covariance, covariance)  # one published for all
        assert fixes.status.dtype == np.int8 and np.all(fixes.status >= 0)


def test_regress_db_compensate_recovers_errors_and_reaches_the_floor(
    bags: Bags, db_url: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The database comes from --config for SQLite and from --database-url for PostgreSQL.
    if db_url.startswith("sqlite"):
        pre_cfg = write_config(bags.pre_config, tmp_path / "pre.yaml", database_url=db_url)
        mission_cfg = write_config(bags.mission_config, tmp_path / "mis.yaml", database_url=db_url)
        db_args: tuple[str, ...] = ()
    else:
        pre_cfg, mission_cfg, db_args = (
            bags.pre_config,
            bags.mission_config,
            ("--database-url", db_url),
        )

    status, out, err = run(
        capsys, "regress", bags.pre, "--config", pre_cfg, *db_args, "--json", "-", "--quiet"
    )
    assert status == EXIT_OK, err
    result = json.loads(out)  # --json -: stdout holds the JSON document alone
    assert result["decision"] == "accepted"
    assert "stored in" in err and "ErrR" in err  # the human summary went to stderr

    truth_pre, _ = read_truth(bags.pre)
    injected = truth_pre["truth"]["mean_error_arcsec"]
    estimate = [result[k] / ARCSEC for k in ("err_roll", "err_pitch", "err_heading")]
    np.testing.assert_allclose(estimate, injected, atol=RECOVERY_TOLERANCE_ARCSEC)

    # The database holds it: db list / db show.
    status, out, err = run(capsys, "db", "list", "--json", *db_args, "--config", pre_cfg)
    assert status == EXIT_OK, err
    listed = json.loads(out)["results"]
    assert [r["calibration_id"] for r in listed] == [result["calibration_id"]]
    assert listed[0]["conditions"]["source"] == "pre_mission"
    status, out, err = run(
        capsys, "db", "show", result["calibration_id"], "--json", *db_args, "--config", pre_cfg
    )
    assert status == EXIT_OK, err
    shown = json.loads(out)
    assert {k: shown[k] for k in result} == result

    # compensate takes the result in force from the database.
    out_bag = tmp_path / "compensated"
    status, out, err = run(
        capsys,
        "compensate",
        bags.mission,
        "--config",
        mission_cfg,
        *db_args,
        "--out",
        out_bag,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    summary = json.loads(out)
    measurements = read_topic(bags.mission, THEODOLITE)
    n = len(measurements)
    assert summary["calibration_id"] == result["calibration_id"]
    assert summary["measurements"] == summary["written"] == n
    assert summary["status"] == {"compensated": n, "uncompensated": 0, "invalid": 0}

    # Exactly one output per input: same stamps (log time and header), target ids, order.
    output = read_topic(out_bag, COMPENSATED_TOPIC)
    assert len(output) == n
    assert [t for t, _ in output] == [t for t, _ in measurements]
    assert [stamp_of(m) for _, m in output] == [stamp_of(m) for _, m in measurements]
    assert [m.target_id for _, m in output] == [m.target_id for _, m in measurements]
    assert {m.status for _, m in output} == {COMPENSATED}
    assert {m.calibration_id for _, m in output} == {result["calibration_id"]}

    # Accuracy against the truth: within 20 % of the true-bias floor, far below the raw error.
    _, z = read_truth(bags.mission)
    np.testing.assert_array_equal([stamp_of(m) for _, m in output], z["theodolite.stamp_ns"])
    az = np.array([m.azimuth for _, m in output])
    el = np.array([m.elevation for _, m in output])
    raw_az = np.array([m.raw_azimuth for _, m in output])
    got = (
        rms_arcsec(wrap_pi(az - z["theodolite.ca_true"])),
        rms_arcsec(el - z["theodolite.ce_true"]),
    )
    floor = true_bias_floor(bags.mission)
    raw = rms_arcsec(wrap_pi(raw_az - z["theodolite.ca_true"]))
    assert raw > 5 * floor[0], "the scenario must have an error worth compensating"
    for axis, g, f in zip("AE", got, floor, strict=True):
        assert g <= (1 + FLOOR_MARGIN) * f, f"{axis}: RMS {g:.2f}″ vs floor {f:.2f}″"


def test_the_message_says_each_note_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A calm sea, where the fusion weights fall back: the fallback was said twice."""
    bag = tmp_path / "calm"
    write_scenario_bag(simulate(kind="pre_mission", duration_s=600.0, sea_state=2, seed=1), bag)
    config = bag / TRUTH_DIR / PARAMETERS_FILE
    status, out, err = run(capsys, "regress", bag, "--config", config, "--no-store", "--json", "-")
    assert status == EXIT_OK, err
    message = json.loads(out)["message"]
    assert message.count("fusion weights fell back to 0.5") == 1, message
    assert message.count("no motion term kept") == 1, message


def test_compensate_keeps_target_ids_and_order_of_a_pre_mission_bag(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Many target ids, and a calibration given as a file (no database needed).
    result = tmp_path / "result.json"
    status, _, err = run(
        capsys, "regress", bags.pre, "--config", bags.pre_config, "--no-store", "--json", result
    )
    assert status == EXIT_OK, err
    out_bag = tmp_path / "out"
    status, _, err = run(
        capsys,
        "compensate",
        bags.pre,
        "--config",
        bags.pre_config,
        "--calibration",
        result,
        "--out",
        out_bag,
        "--quiet",
    )
    assert status == EXIT_OK, err
    measurements = read_topic(bags.pre, THEODOLITE)
    output = read_topic(out_bag, COMPENSATED_TOPIC)
    assert [(t, m.target_id) for t, m in output] == [(t, m.target_id) for t, m in measurements]
    assert len({m.target_id for _, m in output}) == 8


def test_compensate_without_a_calibration_in_force_passes_raw_angles(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url = f"sqlite:///{tmp_path / 'empty.db'}"
    out_bag = tmp_path / "out"
    status, out, err = run(
        capsys,
        "compensate",
        bags.mission,
        "--config",
        bags.mission_config,
        "--database-url",
        url,
        "--out",
        out_bag,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    assert "no calibration in force" in err and "UNCOMPENSATED" in err
    summary = json.loads(out)
    n = summary["measurements"]
    assert summary["status"] == {"compensated": 0, "uncompensated": n, "invalid": 0}
    assert summary["calibration_id"] == ""
    output = read_topic(out_bag, COMPENSATED_TOPIC)
    assert len(output) == n
    assert all(m.azimuth == m.raw_azimuth and m.correction_azimuth == 0.0 for _, m in output)


# -- bad input --------------------------------------------------------------------------


def test_bag_without_the_needed_topics_is_named(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gps_only = tmp_path / "gps_only"
    rewrite_bag(bags.pre, gps_only, keep=lambda topic, _: topic.startswith("/gps"))
    url = f"sqlite:///{tmp_path / 'r.db'}"
    status, _, err = run(
        capsys, "regress", gps_only, "--config", bags.pre_config, "--database-url", url
    )
    assert status == EXIT_BAD_INPUT
    assert "lacks topic(s) theodolite/angles, attitude (or imu)" in err
    assert "it has: /gps1/fix, /gps2/fix" in err
    assert len(err.strip().splitlines()) == 1
    assert stored_count(url) == 0

    no_gps = tmp_path / "no_gps"
    rewrite_bag(bags.pre, no_gps, keep=lambda topic, _: not topic.startswith("/gps"))
    status, _, err = run(capsys, "regress", no_gps, "--config", bags.pre_config, "--no-store")
    assert status == EXIT_BAD_INPUT
    assert "lacks topic(s) gps1/fix or gps2/fix" in err

    out_bag = tmp_path / "out"
    status, _, err = run(
        capsys,
        "compensate",
        gps_only,
        "--config",
        bags.pre_config,
        "--database-url",
        url,
        "--out",
        out_bag,
    )
    assert status == EXIT_BAD_INPUT
    assert "lacks topic(s) theodolite/angles, attitude (or imu)" in err
    assert not out_bag.exists()

    # Topics declared without a single message are missing too, and said so.
    empty = tmp_path / "empty_topics"
    with BagReader(gps_only) as reader, BagWriter(empty) as writer:
        writer.add_topic(THEODOLITE, "theodolite_comp_msgs/msg/TheodoliteAngles")
        writer.add_topic(ATTITUDE, "theodolite_comp_msgs/msg/ShipAttitude")
        for topic, msgtype, stamp, raw in reader.raw_messages():
            writer.write_raw(topic, msgtype, stamp, raw)
    status, _, err = run(
        capsys,
        "compensate",
        empty,
        "--config",
        bags.pre_config,
        "--database-url",
        url,
        "--out",
        out_bag,
    )
    assert status == EXIT_BAD_INPUT
    assert "lacks topic(s) theodolite/angles, attitude (or imu)" in err
    assert "(and, without messages: /attitude, /theodolite/angles)" in err
    assert not out_bag.exists()


def test_unknown_target_ids_are_counted_named_and_excluded(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # One target renamed in the bag, another missing from the config.
    renamed = tmp_path / "renamed"

    def rename(topic: str, msg: Any) -> Any:
        if topic == THEODOLITE and msg.target_id == "G2":
            return dataclasses.replace(msg, target_id="BUOY-7")
        return msg

    rewrite_bag(bags.pre, renamed, edit=rename)
    config = without_target(bags.pre_config, tmp_path / "no_m1.yaml", "M1")
    _, z = read_truth(bags.pre)
    ids = z["theodolite.target_id"].tolist()
    n_m1, n_g2 = ids.count("M1"), ids.count("G2")
    assert n_m1 > 0 and n_g2 > 0

    status, out, err = run(
        capsys, "regress", renamed, "--config", config, "--no-store", "--json", "-", "--quiet"
    )
    assert status == EXIT_OK, err
    assert f"regress: {n_m1} measurement(s) not used: unknown target id 'M1'" in err
    assert f"regress: {n_g2} measurement(s) not used: unknown target id 'BUOY-7'" in err
    result = json.loads(out)
    assert result["samples"] == len(ids) - n_m1 - n_g2


def test_attitude_gap_makes_those_epochs_invalid(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    measurements = read_topic(bags.mission, THEODOLITE)
    stamps = np.array([t for t, _ in measurements])
    attitude = np.array([t for t, _ in read_topic(bags.mission, ATTITUDE)])
    # Two seconds of attitude missing, in the middle of a tracking segment.
    middle = int(stamps[len(stamps) // 2])
    gap = (middle - 1_000_000_000, middle + 1_000_000_000)
    gappy = tmp_path / "gappy"
    rewrite_bag(
        bags.mission, gappy, keep=lambda topic, t: topic != ATTITUDE or not gap[0] <= t <= gap[1]
    )
    kept = attitude[(attitude < gap[0]) | (attitude > gap[1])]
    before = kept[kept < gap[0]].max()
    after = kept[kept > gap[1]].min()
    expected = (stamps > before) & (stamps < after)  # no attitude within 0.2 s on both sides
    assert 10 < expected.sum() < len(stamps)

    result = tmp_path / "result.json"
    assert (
        run(
            capsys,
            "regress",
            bags.pre,
            "--config",
            bags.pre_config,
            "--no-store",
            "--json",
            result,
            "--quiet",
        )[0]
        == EXIT_OK
    )
    out_bag = tmp_path / "out"
    status, out, err = run(
        capsys,
        "compensate",
        gappy,
        "--config",
        bags.mission_config,
        "--calibration",
        result,
        "--out",
        out_bag,
        "--json",
        "-",
        "--quiet",
    )
    assert status == EXIT_OK, err
    summary = json.loads(out)
    assert summary["status"]["invalid"] == int(expected.sum())
    assert summary["status"]["compensated"] == len(stamps) - int(expected.sum())
    assert summary["invalid_reasons"] == {
        "no attitude at the epoch (gap, stale, or outside the record)": int(expected.sum())
    }
    assert f"{int(expected.sum())} invalid" in err  # the human summary counts them too
    output = read_topic(out_bag, COMPENSATED_TOPIC)
    status_of = np.array([m.status for _, m in output])
    np.testing.assert_array_equal(status_of == INVALID, expected)
    invalid_az = np.array([m.azimuth for _, m in output])[expected]
    assert np.all(np.isnan(invalid_az))
    assert [t for t, _ in output] == stamps.tolist()


def test_rate_filter_option_takes_the_fit_asked_for(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`--rate-filter`: centred by default, causal on request (the node's), each the one path's
    answers with that filter; a filter there is none of is refused before any work."""
    result = tmp_path / "result.json"
    regress = ("regress", bags.pre, "--config", bags.pre_config, "--no-store", "--quiet")
    assert run(capsys, *regress, "--json", result)[0] == EXIT_OK
    record = CalibrationRecord.from_json_dict(json.loads(result.read_text(encoding="utf-8")))
    record = dataclasses.replace(record, motion=RATE_TERMS)  # terms in rates and accelerations
    calibration = tmp_path / "terms.json"
    calibration.write_text(json.dumps(record.to_json_dict()), encoding="utf-8")
    base: tuple[str | Path, ...] = ("compensate", bags.mission, "--config", bags.mission_config)
    base = (*base, "--calibration", calibration, "--in-mission", "off", "--json", "-", "--quiet")

    data = read_bag_data(bags.mission)
    answers: dict[str, NDArray[np.float64]] = {}
    for chosen in (None, "causal"):
        out_bag = tmp_path / f"out-{chosen}"
        extra = ("--rate-filter", chosen) if chosen else ()
        status, out, err = run(capsys, *base, "--out", out_bag, *extra)
        assert status == EXIT_OK, err
        name = chosen or "centred"
        assert json.loads(out)["rate_filter"] == name
        azimuth = np.array([m.azimuth for _, m in read_topic(out_bag, COMPENSATED_TOPIC)])
        expected = compensate_measurements(
            data.theodolite,
            data.attitude,
            record,
            CompensationOptions(deck_frame_id="deck", rate_filter=name),
        ).result.azimuth
        ok = np.isfinite(expected)
        assert ok.mean() > 0.9
        np.testing.assert_allclose(azimuth[ok], expected[ok], rtol=0, atol=1e-12)
        answers[name] = azimuth[ok]
    assert np.max(np.abs(answers["causal"] - answers["centred"])) > 1e-3 * ARCSEC

    refused = tmp_path / "refused"
    with pytest.raises(SystemExit) as exited:  # argparse's usage error: one line, status 2
        run(capsys, *base, "--out", refused, "--rate-filter", "backward")
    assert exited.value.code == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "argument --rate-filter: invalid choice: 'backward'" in err
    assert "'causal', 'centred'" in err
    assert not refused.exists()


def _damage(bag: Path, how: str) -> None:
    data = next(bag.glob("*.mcap"))
    raw = bytearray(data.read_bytes())
    if how == "truncated":
        data.write_bytes(bytes(raw[: int(len(raw) * 0.6)]))
    else:  # bytes overwritten in the middle of the first chunk: record lengths garbled
        with data.open("rb") as handle:
            summary = make_reader(handle).get_summary()
        assert summary is not None
        first = min(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        start = first.chunk_start_offset + first.chunk_length // 2
        raw[start : start + 256] = b"\xab" * 256
        data.write_bytes(bytes(raw))


@pytest.mark.parametrize("how", ["truncated", "corrupt"])
def test_damaged_bag_is_refused_and_nothing_is_written(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str], how: str
) -> None:
    damaged = tmp_path / "damaged"
    rewrite_bag(bags.pre, damaged)
    _damage(damaged, how)
    url = f"sqlite:///{tmp_path / 'r.db'}"

    status, _, err = run(
        capsys, "regress", damaged, "--config", bags.pre_config, "--database-url", url, "--quiet"
    )
    assert status == EXIT_BAD_INPUT
    assert "bag" in err and ("corrupt or truncated" in err or "cannot read bag" in err)
    assert len(err.strip().splitlines()) == 1
    assert stored_count(url) == 0

    out_dir = tmp_path / "outputs"
    out_dir.mkdir()
    status, _, err = run(
        capsys,
        "compensate",
        damaged,
        "--config",
        bags.pre_config,
        "--database-url",
        url,
        "--out",
        out_dir / "out",
        "--quiet",
    )
    assert status == EXIT_BAD_INPUT
    assert "corrupt or truncated" in err or "cannot read bag" in err
    assert list(out_dir.iterdir()) == [], "nothing may be left under --out's directory"


def test_database_of_a_newer_schema_is_refused_untouched(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "future.db"
    url = f"sqlite:///{path}"
    RegressionDatabase(url).close()
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(
            text(
                "INSERT INTO schema_version (version, description, applied_at_ns) "
                "VALUES (99, 'from the future', 0)"
            )
        )
    engine.dispose()
    before = path.read_bytes()
    for argv in (
        ("regress", bags.pre, "--config", bags.pre_config, "--database-url", url, "--quiet"),
        (
            "compensate",
            bags.mission,
            "--config",
            bags.mission_config,
            "--database-url",
            url,
            "--out",
            tmp_path / "out",
            "--quiet",
        ),
        ("db", "list", "--database-url", url),
    ):
        status, _, err = run(capsys, *argv)
        assert status == EXIT_FAILURE, (argv[0], err)
        assert "schema version 99, newer than" in err
    assert path.read_bytes() == before
    assert not (tmp_path / "out").exists()


def test_unreachable_database_exits_1_without_credentials(bags: Bags, tmp_path: Path) -> None:
    # The real console script, for its exit status.
    url = "postgresql+psycopg://surveyor:s3cr3t-pw@127.0.0.1:1/regression"
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for argv in (
        ["regress", str(bags.pre), "--config", str(bags.pre_config), "--database-url", url],
        [
            "compensate",
            str(bags.mission),
            "--config",
            str(bags.mission_config),
            "--database-url",
            url,
            "--out",
            str(tmp_path / "out"),
        ],
        ["db", "list", "--database-url", url],
    ):
        done = subprocess.run(
            [str(SCRIPT), *argv], capture_output=True, text=True, timeout=120, env=env, check=False
        )
        assert done.returncode == EXIT_FAILURE, (argv[0], done.stderr)
        assert "s3cr3t" not in done.stdout + done.stderr
        assert "cannot reach the regression database" in done.stderr
        assert "surveyor:***@127.0.0.1:1" in done.stderr
        assert "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("option", ["--run", "--campaign"])
def test_a_bad_run_or_campaign_name_is_refused_before_the_work(
    bags: Bags, tmp_path: Path, option: str
) -> None:
    """`regress ... --run ""` read and fitted the whole bag, then exited 2 with nothing kept."""
    url = f"sqlite:///{tmp_path / 'r.db'}"
    argv = ["regress", str(bags.pre), "--config", str(bags.pre_config), "--database-url", url]
    started = time.monotonic()
    done = subprocess.run(
        [str(SCRIPT), *argv, option, ""], capture_output=True, text=True, timeout=120, check=False
    )
    assert done.returncode == EXIT_BAD_INPUT, done.stderr
    assert f"{option}: expected a name of 1-" in done.stderr, done.stderr
    assert "reading bag" not in done.stderr, done.stderr  # refused before reading
    assert time.monotonic() - started < 60.0
    assert not (tmp_path / "r.db").exists()  # nor was the database opened


def test_existing_out_is_refused(bags: Bags, tmp_path: Path) -> None:
    out_bag = tmp_path / "out"
    out_bag.mkdir()
    (out_bag / "keep.txt").write_text("mine", encoding="utf-8")
    done = subprocess.run(
        [
            str(SCRIPT),
            "compensate",
            str(bags.mission),
            "--config",
            str(bags.mission_config),
            "--database-url",
            f"sqlite:///{tmp_path / 'r.db'}",
            "--out",
            str(out_bag),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == EXIT_BAD_INPUT, done.stderr
    assert "exists already" in done.stderr
    assert sorted(p.name for p in out_bag.iterdir()) == ["keep.txt"]
    assert (out_bag / "keep.txt").read_text(encoding="utf-8") == "mine"


def test_topic_options_read_a_namespaced_bag(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A ship's bag with its own topic names: --*-topic finds them, the result is the same."""
    from theodolite_comp.io.bag_reading import TopicNames

    scenario = simulate(
        kind="pre_mission", duration_s=PRE_MISSION_S, sea_state=SEA_STATE, seed=SEED
    )
    names = TopicNames(
        theodolite="/ship/theo/angles",
        attitude="/ship/ins/attitude",
        gps1="/ship/gps_fore/fix",
        gps2="/ship/gps_aft/fix",
    )
    plain, spaced = tmp_path / "plain", tmp_path / "spaced"
    write_scenario_bag(scenario, plain)
    write_scenario_bag(scenario, spaced, names=names)
    config = plain / TRUTH_DIR / PARAMETERS_FILE
    db = f"sqlite:///{tmp_path / 'r.db'}"
    status, _, err = run(capsys, "regress", spaced, "--config", config, "--database-url", db)
    assert status == 2 and "theodolite/angles" in err  # the CONTRACT names are not there
    results = []
    for bag, extra in (
        (plain, []),
        (
            spaced,
            [
                "--theodolite-topic",
                "ship/theo/angles",
                "--attitude-topic",
                "/ship/ins/attitude",
                "--gps1-topic",
                "/ship/gps_fore/fix",
                "--gps2-topic",
                "/ship/gps_aft/fix",
            ],
        ),
    ):
        out_json = tmp_path / f"{bag.name}.json"
        status, _, err = run(
            capsys,
            "regress",
            bag,
            "--config",
            config,
            "--database-url",
            db,
            "--json",
            out_json,
            *extra,
        )
        assert status == 0, err
        results.append(json.loads(out_json.read_text()))
    for key in ("err_roll", "err_pitch", "err_heading", "samples"):
        assert results[0][key] == results[1][key], key
