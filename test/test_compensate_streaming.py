"""`compensate` takes a bag a chunk at a time: the whole record's bytes, in bounded memory.

The reference is the whole-series path as `compensate` ran it before it streamed,
written out here from the library's pieces: the bag read whole (`read_bag_data`),
the station track of all fixes, `compensate_measurements` over every measurement
at once, `write_compensated`. Every output record (log time and CDR bytes) of the
command must equal the reference's, on simulated pre-mission and mission bags, MCAP
and sqlite3, ShipAttitude and Imu, the in-mission estimate smoothed, causal and off,
with bad samples, and with attitude out of stamp order (which the command takes
whole). The chunks are made small so that these short bags are cut into many.

And the memory: a bag four times as long must not take more than 1.5 times the peak
of traced allocations (numpy's included) of the short one (sqlite3 bags, whose
storage holds no chunk of records).
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import tracemalloc
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pytest

from theodolite_comp.cli import EXIT_OK, main
from theodolite_comp.config import load_settings
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_reading import read_bag_data
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, write_compensated
from theodolite_comp.io.cdr_decoding import BAG_TEXT
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.procedure.compensation_options import (
    CompensationOptions,
    InMissionEstimation,
)
from theodolite_comp.procedure.in_mission import settings_stream
from theodolite_comp.procedure.observations import station_track
from theodolite_comp.procedure.stamp_range import STAMP_FAR
from theodolite_comp.procedure.stream_compensation import compensate_measurements
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

SEED = 11
SEA_STATE = 4
THEO = "/theodolite/angles"
ATT = "/attitude"
GPS1 = "/gps1/fix"
#: Records per topic per chunk read, measurements per chunk compensated, measurements per
#: piece fed to the in-mission estimate (both paths): small, so short bags make many.
CHUNK_RECORDS = 700
CHUNK_MEASUREMENTS = 500
IN_MISSION_CHUNK = 1500


@dataclass(frozen=True)
class World:
    pre: Path
    mission: Path
    mission_imu: Path
    long_mission: Path
    calibration: Path

    @property
    def config(self) -> Path:
        return self.pre / TRUTH_DIR / PARAMETERS_FILE


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    root = tmp_path_factory.mktemp("streaming")
    pre = simulate(kind="pre_mission", duration_s=240.0, sea_state=SEA_STATE, seed=SEED)
    mission = simulate(kind="mission", duration_s=90.0, sea_state=SEA_STATE, seed=SEED)
    long_mission = simulate(kind="mission", duration_s=360.0, sea_state=SEA_STATE, seed=SEED)
    write_scenario_bag(pre, root / "pre")
    write_scenario_bag(mission, root / "mission")
    write_scenario_bag(mission, root / "mission_imu", attitude=False, imu=True)
    write_scenario_bag(long_mission, root / "long_mission")
    calibration = root / "calibration.json"
    config = root / "pre" / TRUTH_DIR / PARAMETERS_FILE
    argv = ["regress", str(root / "pre"), "--config", str(config), "--no-store", "--quiet"]
    status = main([*argv, "--json", str(calibration)])
    assert status == EXIT_OK
    document = json.loads(calibration.read_text())
    # The calibration carries motion terms and a covariance: the rates enter every output.
    assert document["covariance"] and document["motion"]["terms"]
    return World(
        root / "pre", root / "mission", root / "mission_imu", root / "long_mission", calibration
    )


@pytest.fixture
def small_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks small enough to cut the test bags into many (the streaming path's names:
    without them, nothing is patched)."""
    chunked = "procedure.chunked_compensation"
    sizes = [
        ("io.bag_chunks", "CHUNK_RECORDS", CHUNK_RECORDS),
        (chunked, "CHUNK_MEASUREMENTS", CHUNK_MEASUREMENTS),
        (chunked, "IN_MISSION_CHUNK", IN_MISSION_CHUNK),
        ("procedure.stream_compensation", "IN_MISSION_CHUNK", IN_MISSION_CHUNK),
    ]
    for name, attribute, value in sizes:
        try:
            module = importlib.import_module(f"theodolite_comp.{name}")
        except ImportError:
            continue
        monkeypatch.setattr(module, attribute, value)


def records(bag: Path) -> list[tuple[int, bytes]]:
    """(log time, CDR bytes) of every output record, in bag order."""
    with BagReader(bag) as reader:
        return [(t, raw) for topic, _, t, raw in reader.raw_messages([COMPENSATED_TOPIC])]


def whole_record_path(
    bag: Path,
    config: Path,
    calibration: Path,
    mode: str,
    out: Path,
    storage: str = "mcap",
    rate_filter: str = "centred",
) -> dict[str, Any]:
    """The outputs as the whole-series path writes them (the module docstring)."""
    settings = load_settings(config)
    record = CalibrationRecord.from_json_dict(json.loads(calibration.read_text()))
    stream = None
    if mode != "off":
        stream = settings_stream(
            record, dataclasses.replace(settings, in_mission=True), keep_windows=True
        )
    data = read_bag_data(bag, read_gps=stream is not None)
    station = None
    if stream is not None and (len(data.gps1 or ()) or len(data.gps2 or ())):
        station = station_track(data.gps1, data.gps2, data.attitude, settings)
    options = replace(
        CompensationOptions.from_settings(settings), max_attitude_gap=0.2, rate_filter=rate_filter
    )
    batch = compensate_measurements(
        data.theodolite,
        data.attitude,
        record,
        options,
        InMissionEstimation(stream, station, mode) if stream is not None else None,
    )
    with BagWriter(out, storage=storage) as writer:  # type: ignore[arg-type]
        write_compensated(writer, data.theodolite, batch)
    return {
        "measurements": len(data.theodolite),
        "status": batch.status_counts,
        "invalid_reasons": batch.counts,
        "excluded": data.attitude.exclusion_counts(),
        "read": data.altered,
        "in_mission": stream.report("smoothed").samples_used if stream is not None else None,
    }


def compensate(
    capsys: pytest.CaptureFixture[str],
    bag: Path,
    world: World,
    out: Path,
    *extra: str,
) -> tuple[dict[str, Any], str]:
    """The command's --json summary, and its stderr."""
    capsys.readouterr()
    argv = ["compensate", str(bag), "--config", str(world.config)]
    argv += ["--calibration", str(world.calibration), "--out", str(out)]
    status = main([*argv, "--json", "-", *extra])
    output, err = capsys.readouterr()
    assert status == EXIT_OK, err
    summary: dict[str, Any] = json.loads(output)
    return summary, err


def with_bad_samples(src: Path, dst: Path, storage: str = "mcap") -> Path:
    """A copy with NaN and out-of-range samples of every topic, exact and conflicting
    attitude repeats, and an attitude gap (the samples of 1 s left out)."""
    k: dict[str, int] = {}
    with BagReader(src) as reader, BagWriter(dst, storage=storage) as writer:  # type: ignore[arg-type]
        deserialize = reader.deserializer()
        for topic, msgtype, log_time, raw in reader.raw_messages():
            i = k[topic] = k.get(topic, -1) + 1
            if topic == THEO and i % 397 == 5:
                message = deserialize(raw, msgtype)
                changed = {"azimuth": math.nan} if i % 2 else {"elevation": 2.0}
                writer.write(topic, msgtype, log_time, dataclasses.replace(message, **changed))
            elif topic == ATT and i % 1301 == 7:
                message = deserialize(raw, msgtype)
                writer.write(topic, msgtype, log_time, dataclasses.replace(message, roll=math.nan))
            elif topic == ATT and i % 1301 == 600:  # an exact repeat
                writer.write_raw(topic, msgtype, log_time, raw)
                writer.write_raw(topic, msgtype, log_time, raw)
            elif topic == ATT and i % 1301 == 900:  # a conflicting repeat
                message = deserialize(raw, msgtype)
                writer.write_raw(topic, msgtype, log_time, raw)
                other = dataclasses.replace(message, pitch=message.pitch + 0.001)
                writer.write(topic, msgtype, log_time, other)
            elif topic == ATT and 3000 <= i < 3100:
                continue  # a gap
            elif topic == GPS1 and i % 101 == 3:
                message = deserialize(raw, msgtype)
                bad = dataclasses.replace(message, latitude=math.nan)
                writer.write(topic, msgtype, log_time, bad)
            else:
                writer.write_raw(topic, msgtype, log_time, raw)
    return dst


def with_gps_dropout(src: Path, dst: Path) -> Path:
    """A copy whose second antenna stops after its 200th fix (it is silent to the end)."""
    k = 0
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for topic, msgtype, log_time, raw in reader.raw_messages():
            if topic == "/gps2/fix":
                k += 1
                if k > 200:
                    continue
            writer.write_raw(topic, msgtype, log_time, raw)
    return dst


def with_far_stamps(src: Path, dst: Path) -> Path:
    """A copy whose first attitude sample and first GPS fix are stamped at 0 s (a clock not
    yet set), whose last measurement is stamped ten days late (all in stamp order, so the
    record can be streamed), and one of whose frame ids is too long (cut, counted)."""
    with BagReader(src) as reader:
        last = reader.topics()[THEO][1] - 1
    k: dict[str, int] = {}

    def stamped(message: Any, sec: int) -> Any:
        header = dataclasses.replace(message.header, stamp=dataclasses.replace(
            message.header.stamp, sec=sec, nanosec=0))  # fmt: skip
        return dataclasses.replace(message, header=header)

    with BagReader(src) as reader, BagWriter(dst) as writer:
        deserialize = reader.deserializer()
        for topic, msgtype, log_time, raw in reader.raw_messages():
            i = k[topic] = k.get(topic, -1) + 1
            message = deserialize(raw, msgtype)
            if topic in (ATT, GPS1) and i == 0:
                writer.write(topic, msgtype, log_time, stamped(message, 0))
            elif topic == THEO and i == last:
                late = message.header.stamp.sec + 10 * 86_400
                writer.write(topic, msgtype, log_time, stamped(message, late))
            elif topic == THEO and i == 300:
                header = dataclasses.replace(message.header, frame_id="F" * 1000)
                writer.write(topic, msgtype, log_time, dataclasses.replace(message, header=header))
            else:
                writer.write_raw(topic, msgtype, log_time, raw)
    return dst


def with_attitude_swapped(src: Path, dst: Path) -> Path:
    """A copy where two attitude samples trade places: stamps out of order in the bag."""
    with BagReader(src) as reader:
        messages = list(reader.raw_messages())
    at = [i for i, m in enumerate(messages) if m[0] == ATT][2000:2002]
    (ta, ma, la, ra), (tb, mb, lb, rb) = messages[at[0]], messages[at[1]]
    messages[at[0]], messages[at[1]] = (ta, ma, la, rb), (tb, mb, lb, ra)
    with BagWriter(dst) as writer:
        for topic, msgtype, log_time, raw in messages:
            writer.write_raw(topic, msgtype, log_time, raw)
    return dst


def copied(src: Path, dst: Path, storage: str) -> Path:
    with BagReader(src) as reader, BagWriter(dst, storage=storage) as writer:  # type: ignore[arg-type]
        for topic, msgtype, log_time, raw in reader.raw_messages():
            writer.write_raw(topic, msgtype, log_time, raw)
    return dst


CASES = [
    # (name, bag, --in-mission, storage of the input and output)
    ("mission smoothed", "mission", "smoothed", "mcap"),
    ("mission causal", "mission", "causal", "mcap"),
    ("mission off", "mission", "off", "mcap"),
    ("mission sqlite3", "mission", "smoothed", "sqlite3"),
    ("pre-mission", "pre", "smoothed", "mcap"),
    ("imu", "mission_imu", "smoothed", "mcap"),
    ("bad samples", "bad", "smoothed", "mcap"),
    ("bad samples causal sqlite3", "bad", "causal", "sqlite3"),
    ("gps dropout", "dropout", "smoothed", "mcap"),
    ("attitude out of order", "swapped", "smoothed", "mcap"),
    ("far stamps", "far", "smoothed", "mcap"),
    ("far stamps causal", "far", "causal", "mcap"),
]


@pytest.mark.usefixtures("small_chunks")
@pytest.mark.parametrize(("name", "which", "mode", "storage"), CASES, ids=[c[0] for c in CASES])
def test_outputs_are_the_whole_record_paths_bytes(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    which: str,
    mode: str,
    storage: str,
) -> None:
    bags = {"mission": world.mission, "pre": world.pre, "mission_imu": world.mission_imu}
    if which == "bad":
        bag = with_bad_samples(world.mission, tmp_path / "bad", storage)
    elif which == "swapped":
        bag = with_attitude_swapped(world.mission, tmp_path / "swapped")
    elif which == "dropout":
        bag = with_gps_dropout(world.mission, tmp_path / "dropout")
    elif which == "far":
        bag = with_far_stamps(world.mission, tmp_path / "far")
    elif storage == "sqlite3":
        bag = copied(bags[which], tmp_path / "copy", storage)
    else:
        bag = bags[which]
    expected = whole_record_path(
        bag, world.config, world.calibration, mode, tmp_path / "whole", storage
    )
    summary, err = compensate(
        capsys, bag, world, tmp_path / "out", "--in-mission", mode, "--storage", storage
    )
    # Only attitude out of stamp order makes the command read the bag whole.
    assert ("the bag is read whole" in err) == (which == "swapped"), err
    want, got = records(tmp_path / "whole"), records(tmp_path / "out")
    assert len(got) == len(want) == expected["measurements"]
    differing = [i for i, (w, g) in enumerate(zip(want, got, strict=True)) if w != g]
    assert not differing, f"{len(differing)} records differ, the first at {differing[0]}"
    assert summary["measurements"] == summary["written"] == expected["measurements"]
    assert summary["status"] == expected["status"]
    assert summary["invalid_reasons"] == expected["invalid_reasons"]
    assert summary["excluded"] == expected["excluded"]
    assert summary["read"] == expected["read"]
    if mode != "off":
        assert summary["in_mission"]["samples_used"] == expected["in_mission"] > 0
    if which == "bad":
        assert summary["status"]["invalid"] > 0 and len(summary["excluded"]) >= 3
    if which == "far":
        assert summary["excluded"][f"{ATT}: {STAMP_FAR}"] == 1
        assert summary["invalid_reasons"][STAMP_FAR] == 1
        assert summary["read"] == {f"{THEO}: {BAG_TEXT.cut_note('header.frame_id')}": 1}


def test_the_causal_rate_filter_is_read_whole_with_its_own_answers(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    expected = whole_record_path(
        world.mission, world.config, world.calibration, "smoothed", tmp_path / "whole",
        rate_filter="causal",
    )  # fmt: skip
    whole_record_path(
        world.mission, world.config, world.calibration, "smoothed", tmp_path / "centred"
    )
    summary, err = compensate(
        capsys, world.mission, world, tmp_path / "out", "--rate-filter", "causal"
    )
    assert "--rate-filter causal is not taken in parts" in err
    assert "the bag is read whole" in err
    assert summary["rate_filter"] == "causal"
    want, got = records(tmp_path / "whole"), records(tmp_path / "out")
    assert len(got) == len(want) == expected["measurements"]
    assert got == want
    # The filters' answers differ: the reference is the causal one's, not the centred.
    assert records(tmp_path / "centred") != want


def _traced_peak(capsys: pytest.CaptureFixture[str], bag: Path, world: World, out: Path) -> int:
    tracemalloc.start()
    try:
        compensate(capsys, bag, world, out, "--storage", "sqlite3", "--quiet")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak


@pytest.mark.usefixtures("small_chunks")
def test_memory_does_not_grow_with_the_bag(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # sqlite3 in and out: no MCAP chunk (of 1 MiB or more) is held whole on these short bags.
    mission = copied(world.mission, tmp_path / "mission", "sqlite3")
    long_mission = copied(world.long_mission, tmp_path / "long_mission", "sqlite3")
    compensate(capsys, mission, world, tmp_path / "warm", "--storage", "sqlite3", "--quiet")
    short = _traced_peak(capsys, mission, world, tmp_path / "short")
    long = _traced_peak(capsys, long_mission, world, tmp_path / "long")
    assert long <= 1.5 * short, f"peak {long / 2**20:.1f} MiB vs {short / 2**20:.1f} MiB"
