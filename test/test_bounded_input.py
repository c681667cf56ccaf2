"""One message never sets the cost of a run (issue 24, items 5-8 and 14).

Copies of simulated bags with one message damaged: a stamp far from the
others (attitude, theodolite, GPS), a 1 MB or non-UTF-8 string, a metadata
message count of 10^12, a sqlite3 `data` that is TEXT, a storage file that
is a copy of another. Each run is compared with the clean bag's run in the
same test: values, counts, and (in a process of its own, its address space
limited) peak memory and CPU time.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import resource
import shutil
import sqlite3
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from cli_runs import run_cli
from hypothesis import example, given, settings
from hypothesis import strategies as st

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_OK
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.io.cdr_decoding import (
    BAG_TEXT,
    decode_records,
    final_nul_note,
    replaced_note,
)
from theodolite_comp.io.cdr_layout import cdr_layout
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.method.compensation import INVALID
from theodolite_comp.procedure.stamp_range import STAMP_FAR, StampCounts, far_stamps, stamp_range
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

SEED = 11
PRE_MISSION_S = 200.0
MISSION_S = 60.0
THEO = "/theodolite/angles"
ATT = "/attitude"
GPS1 = "/gps1/fix"
THEODOLITE_TYPE = "theodolite_comp_msgs/msg/TheodoliteAngles"
SCRIPT = Path(sys.executable).with_name("theodolite-comp")
#: The address space of a measured run: a clean one needs a fraction of it.
ADDRESS_SPACE = 4 << 30
#: A damaged bag's run may cost this much more than the clean one's (memory, CPU time).
COST_FACTOR = 1.5
DAY_S = 86_400
ARCSEC = np.pi / 180.0 / 3600.0


@dataclass(frozen=True)
class World:
    pre: Path
    mission: Path
    calibration: Path  # `regress --json` of the clean pre-mission bag
    good: dict[str, Any]  # that result
    root: Path

    @property
    def config(self) -> Path:
        return self.pre / TRUTH_DIR / PARAMETERS_FILE


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    root = tmp_path_factory.mktemp("bounded")
    pre, mission = root / "pre", root / "mission"
    write_scenario_bag(simulate(kind="pre_mission", duration_s=PRE_MISSION_S, seed=SEED), pre)
    write_scenario_bag(simulate(kind="mission", duration_s=MISSION_S, seed=SEED), mission)
    calibration = root / "good.json"
    config = pre / TRUTH_DIR / PARAMETERS_FILE
    argv = ["regress", pre, "--config", config, "--no-store", "--quiet", "--json", calibration]
    status = subprocess.run([SCRIPT, *map(str, argv)], check=False).returncode
    assert status == EXIT_OK
    good = json.loads(calibration.read_text())
    assert not good["excluded"]
    return World(pre, mission, calibration, good, root)


# -- helpers ----------------------------------------------------------------------------

Edit = Callable[[Any], Any]


def with_message(src: Path, dst: Path, topic: str, k: int, edit: Edit) -> Path:
    """A copy of a bag whose `topic` message number k (bag order) is edit(message);
    every other message copied byte for byte."""
    n = 0
    with BagReader(src) as reader, BagWriter(dst) as writer:
        deserialize = reader.deserializer()
        for t, msgtype, log_time, raw in reader.raw_messages():
            if t == topic and n == k:
                writer.write(t, msgtype, log_time, edit(deserialize(raw, msgtype)))
            else:
                writer.write_raw(t, msgtype, log_time, raw)
            n += t == topic
    return dst


def with_raw(src: Path, dst: Path, topic: str, k: int, old: bytes, new: bytes) -> Path:
    """A copy of a bag whose `topic` message number k has the bytes `old` replaced by `new`."""
    n = 0
    with BagReader(src) as reader, BagWriter(dst) as writer:
        for t, msgtype, log_time, raw in reader.raw_messages():
            if t == topic and n == k:
                assert raw.count(old) == 1
            writer.write_raw(t, msgtype, log_time, raw.replace(old, new) if n == k else raw)
            n += t == topic
    return dst


def stamped(seconds: int) -> Edit:
    def edit(m: Any) -> Any:
        stamp = dataclasses.replace(m.header.stamp, sec=seconds, nanosec=0)
        return dataclasses.replace(m, header=dataclasses.replace(m.header, stamp=stamp))

    return edit


def first_stamp_s(bag: Path) -> int:
    with BagReader(bag) as reader:
        for _, message in reader.topic_messages([ATT]):
            return int(message.header.stamp.sec)
    raise AssertionError


@dataclass(frozen=True)
class Cost:
    status: int
    cpu_s: float
    peak_kib: int
    stderr: str


def measured(*argv: object) -> Cost:
    """`theodolite-comp argv` in a process of its own, its address space limited to
    ADDRESS_SPACE: exit status, CPU time, peak RSS, stderr."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))

    process = subprocess.Popen(
        [str(SCRIPT), *map(str, argv)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=limit,  # noqa: PLW1509 (no threads here before the fork)
        text=True,
    )
    assert process.stderr is not None
    stderr = process.stderr.read()
    _, wait_status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(wait_status)
    return Cost(process.returncode, usage.ru_utime + usage.ru_stime, usage.ru_maxrss, stderr)


def regress_cost(world: World, bag: Path, json_file: Path) -> Cost:
    return measured(
        "regress", bag, "--config", world.config, "--no-store", "--quiet", "--json", json_file
    )


def compensate_cost(world: World, bag: Path, out: Path, json_file: Path) -> Cost:
    config = world.mission / TRUTH_DIR / PARAMETERS_FILE
    return measured(
        "compensate",
        bag,
        "--config",
        config,
        "--calibration",
        world.calibration,
        "--out",
        out,
        "--quiet",
        "--json",
        json_file,
    )


def assert_within(cost: Cost, clean: Cost) -> None:
    """Memory and CPU time within COST_FACTOR of the clean run's, no traceback."""
    assert "Traceback" not in cost.stderr, cost.stderr
    assert cost.peak_kib <= COST_FACTOR * clean.peak_kib, (cost.peak_kib, clean.peak_kib)
    assert cost.cpu_s <= COST_FACTOR * clean.cpu_s, (cost.cpu_s, clean.cpu_s)


@pytest.fixture(scope="module")
def clean_regress(world: World) -> Cost:
    cost = regress_cost(world, world.pre, world.root / "clean_regress.json")
    assert cost.status == EXIT_OK, cost.stderr
    return cost


@pytest.fixture(scope="module")
def clean_compensate(world: World) -> tuple[Cost, list[Any]]:
    out = world.root / "clean_out"
    cost = compensate_cost(world, world.mission, out, world.root / "clean_compensate.json")
    assert cost.status == EXIT_OK, cost.stderr
    return cost, outputs(out)


def outputs(bag: Path) -> list[Any]:
    """(log time, message) of every output, in bag order."""
    with BagReader(bag) as reader:
        return [(m.timestamp_ns, m.message) for m in reader.messages([COMPENSATED_TOPIC])]


def sigma_of(result: dict[str, Any], name: str) -> float:
    return float(result[f"{name}_stddev"])


# -- the rule ---------------------------------------------------------------------------


@settings(max_examples=200, deadline=None)
@given(
    start=st.integers(-(2**61), 2**61),
    step=st.integers(1_000_000, 2_000_000_000),
    n=st.integers(9, 3000),
    late=st.booleans(),
    at=st.integers(0, 2999),
)
def test_a_continuous_record_keeps_every_stamp_and_loses_only_one_far_away(
    start: int, step: int, n: int, late: bool, at: int
) -> None:
    stamps = start + step * np.arange(n, dtype=np.int64)
    assert not far_stamps(stamps).any()
    # Beyond the fences (written plainly: 3.5 spans, or 80 s, off the record's ends).
    reach = max(4 * int(stamps[-1] - stamps[0]), 80_000_000_000)
    damaged = stamps.copy()
    damaged[at % n] = stamps[-1] + reach if late else stamps[0] - reach
    expected = np.zeros(n, dtype=bool)
    expected[at % n] = True
    assert far_stamps(damaged).tolist() == expected.tolist()


@settings(max_examples=100, deadline=None)
@given(
    first=st.integers(100, 5000),
    later=st.integers(8, 2000),
    pause_s=st.integers(60, 30 * DAY_S),
    glitch=st.sampled_from([0, -(2**40), 2**62]),
)
# Resumed 60 s after a 30 s stretch: its last 0.3 s lie past the fence (3 stamps, fewer than
# a session's 8, but the tail of 101): they were excluded before (found by hypothesis).
@example(first=303, later=101, pause_s=60, glitch=0)
def test_a_resumed_recording_is_a_session_not_a_glitch(
    first: int, later: int, pause_s: int, glitch: int
) -> None:
    """A later session of at least 1 % of the stamps (and 8) stays, however long the pause;
    one glitch beside it still goes."""
    step = 100_000_000  # 10 Hz
    start = 1_704_067_200 * 1_000_000_000
    a = start + step * np.arange(first, dtype=np.int64)
    b = a[-1] + pause_s * 1_000_000_000 + step * np.arange(later, dtype=np.int64)
    stamps = np.concatenate([a, b, [glitch]])
    far = far_stamps(stamps)
    assert far[-1]
    assert not far[: a.size].any()
    if later >= max(8, math.ceil(0.01 * stamps.size)):
        assert not far[a.size : -1].any()


@settings(max_examples=200, deadline=None)
@given(
    seconds=st.lists(
        st.one_of(st.integers(0, 3600), st.integers(-(2**33), 2**33)), min_size=0, max_size=400
    ),
    jitter=st.integers(0, 9_999_999_999),
    cuts=st.lists(st.integers(0, 400), max_size=6),
)
def test_stamps_counted_in_parts_give_the_range_of_the_whole(
    seconds: list[int], jitter: int, cuts: list[int]
) -> None:
    """A first pass counts each part's stamps (a reader's chunks): the range and whether it
    leaves a stamp out are those of the whole series' stamps, however they are cut."""
    stamps = np.array(seconds, dtype=np.int64) * 1_000_000_000 + jitter
    counts = StampCounts()
    for part in np.split(stamps, sorted({min(c, stamps.size) for c in cuts})):
        counts.add(part)
    kept = stamp_range(stamps)
    assert counts.range() == kept and counts.total == stamps.size
    assert counts.any_outside(kept) == bool(kept.outside(stamps).any())


@settings(max_examples=300, deadline=None)
@given(
    offsets_ms=st.lists(
        st.one_of(st.integers(0, 45_000), st.integers(-(2**40), 2**40)), min_size=1, max_size=40
    ),
    start=st.integers(-(2**61), 2**61),
)
def test_far_stamps_of_a_short_span_skip_the_counts_and_agree(
    offsets_ms: list[int], start: int
) -> None:
    """A node's batch (a few stamps within seconds) is judged without counting its stamps:
    the answer is the counted rule's, for spans either side of the narrowest fences."""
    stamps = start + np.array(offsets_ms, dtype=np.int64) * 1_000_000
    assert far_stamps(stamps).tolist() == stamp_range(stamps).outside(stamps).tolist()


def test_a_first_pass_holds_a_count_per_10_s_not_per_message() -> None:
    """An hour at 1 kHz (3.6 M stamps, 29 MB as int64) is 360 counts of 10 s."""
    start = 1_704_067_200 * 1_000_000_000 + 123_456
    counts = StampCounts()
    for part in range(36):  # chunks of 100 s
        counts.add(start + 1_000_000 * np.arange(part * 100_000, (part + 1) * 100_000))
    held = sum(a.nbytes for a in (counts.quanta, counts.counts, counts.first_ns, counts.last_ns))
    assert counts.quanta.size in (360, 361) and held <= 4 * 8 * 361
    assert counts.total == 3_600_000
    assert not counts.any_outside(counts.range())


# -- stamps far from the others (items 5, 8) ---------------------------------------------

ATTITUDE_STAMPS = {
    "10 days late": lambda t0: t0 + 10 * DAY_S,
    "at 0": lambda t0: 0,
    "negative": lambda t0: -100,
    "2^31-1 s": lambda t0: 2**31 - 1,
}


@pytest.mark.parametrize("name", list(ATTITUDE_STAMPS))
def test_one_far_attitude_stamp_is_excluded_and_costs_nothing(
    world: World, clean_regress: Cost, name: str, tmp_path: Path
) -> None:
    seconds = ATTITUDE_STAMPS[name](first_stamp_s(world.pre))
    bag = with_message(world.pre, tmp_path / "bag", ATT, 4000, stamped(seconds))
    cost = regress_cost(world, bag, tmp_path / "r.json")
    assert cost.status == EXIT_OK, cost.stderr
    assert_within(cost, clean_regress)
    result = json.loads((tmp_path / "r.json").read_text())
    assert result["excluded"] == {f"{ATT}: {STAMP_FAR}": 1}
    assert result["samples"] == world.good["samples"]
    for name_ in ("err_roll", "err_pitch", "err_heading"):
        moved = abs(result[name_] - world.good[name_])
        assert moved <= 0.1 * sigma_of(world.good, name_), name_
    assert result["sea_state_ks"] == pytest.approx(world.good["sea_state_ks"], rel=0.01)


def test_a_far_attitude_stamp_costs_compensate_nothing(
    world: World, clean_compensate: tuple[Cost, list[Any]], tmp_path: Path
) -> None:
    clean, clean_outputs = clean_compensate
    late = first_stamp_s(world.mission) + 60 * DAY_S
    bag = with_message(world.mission, tmp_path / "bag", ATT, 1000, stamped(late))
    cost = compensate_cost(world, bag, tmp_path / "out", tmp_path / "c.json")
    assert cost.status == EXIT_OK, cost.stderr
    assert_within(cost, clean)
    assert json.loads((tmp_path / "c.json").read_text())["excluded"] == {f"{ATT}: {STAMP_FAR}": 1}
    got = outputs(tmp_path / "out")
    assert [m.status for _, m in got] == [m.status for _, m in clean_outputs]


@pytest.mark.parametrize("seconds", [-100, 0, "late"])
def test_one_far_theodolite_stamp_is_one_invalid_output(
    world: World,
    clean_compensate: tuple[Cost, list[Any]],
    capsys: pytest.CaptureFixture[str],
    seconds: int | str,
    tmp_path: Path,
) -> None:
    """MCAP log times are uint64: a negative stamp is logged at 0, its header kept."""
    _, clean_outputs = clean_compensate
    stamp_s = first_stamp_s(world.mission) + 10 * DAY_S if seconds == "late" else int(seconds)
    k = 300
    bag = with_message(world.mission, tmp_path / "bag", THEO, k, stamped(stamp_s))
    config = world.mission / TRUTH_DIR / PARAMETERS_FILE
    out = tmp_path / "out"
    status, stdout, err = run_cli(
        capsys, "compensate", bag, "--config", config, "--calibration", world.calibration,
        "--out", out, "--quiet", "--json", "-",
    )  # fmt: skip
    assert status == EXIT_OK, err
    assert json.loads(stdout)["invalid_reasons"] == {STAMP_FAR: 1}
    got = outputs(out)
    assert len(got) == len(clean_outputs)
    # The one measurement INVALID, the others as in the clean run, in the clean run's order.
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): (t, m) for t, m in got}
    assert (stamp_s, 0) in by_stamp
    log_time, message = by_stamp.pop((stamp_s, 0))
    assert message.status == INVALID and np.isnan(message.azimuth)
    assert log_time == max(stamp_s * 1_000_000_000, 0)
    expected = [m for i, (_, m) in enumerate(clean_outputs) if i != k]
    assert [m.status for _, m in sorted(by_stamp.values(), key=lambda x: x[0])] == [
        m.status for m in expected
    ]


def _regress(
    capsys: pytest.CaptureFixture[str], world: World, bag: Path
) -> tuple[int, dict[str, Any], str]:
    status, out, err = run_cli(
        capsys, "regress", bag, "--config", world.config, "--no-store", "--quiet", "--json", "-"
    )
    return status, json.loads(out) if out.strip() else {}, err


@pytest.mark.parametrize(("topic", "k"), [(THEO, 700), (GPS1, 300)])
def test_a_far_theodolite_or_gps_stamp_is_counted_by_regress(
    world: World, capsys: pytest.CaptureFixture[str], topic: str, k: int, tmp_path: Path
) -> None:
    late = first_stamp_s(world.pre) + 10 * DAY_S
    bag = with_message(world.pre, tmp_path / "bag", topic, k, stamped(late))
    status, result, err = _regress(capsys, world, bag)
    assert status == EXIT_OK, err
    assert result["excluded"] == {f"{topic}: {STAMP_FAR}": 1}
    expected_samples = world.good["samples"] - (topic == THEO)
    assert result["samples"] == expected_samples


# -- strings (items 6, 7) -----------------------------------------------------------------


def _cdr_string(text: bytes, pos: int) -> tuple[bytes, int]:
    """A CDR string at body offset `pos` (aligned to 4): padding, length, bytes, NUL."""
    pad = (-pos) % 4
    out = b"\x00" * pad + struct.pack("<I", len(text) + 1) + text + b"\x00"
    return out, pos + len(out)


def _theodolite_record(frame_id: bytes, target_id: bytes, azimuth: float) -> bytes:
    """TheodoliteAngles in CDR little endian, written from the CDR rules, not the package."""
    body = struct.pack("<iI", 7, 9)
    frame, pos = _cdr_string(frame_id, len(body))
    target, _ = _cdr_string(target_id, pos)
    body += frame + target
    body += b"\x00" * ((-len(body)) % 8) + struct.pack("<dd", azimuth, 0.5)
    return b"\x00\x01\x00\x00" + body


def _expected(raw: bytes) -> tuple[str, bool, bool, bool]:
    """(text, cut, undecodable bytes replaced, final NULs replaced) of the bag readers' rule."""
    text = raw.decode("utf-8", errors="replace")
    try:
        raw.decode("utf-8")
        replaced = False
    except UnicodeDecodeError:
        replaced = True
    kept = text[:256]
    bare = kept.rstrip("\x00")
    return bare + "\ufffd" * (len(kept) - len(bare)), len(text) > 256, replaced, bare != kept


@settings(max_examples=150, deadline=None)
@given(
    texts=st.lists(
        st.tuples(
            st.binary(max_size=700),
            st.text(max_size=400).map(str.encode),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_strings_are_cut_and_undecodable_bytes_replaced_and_counted(
    texts: list[tuple[bytes, bytes]],
) -> None:
    store = typestore()
    layout = cdr_layout(store, THEODOLITE_TYPE)
    records = [_theodolite_record(f, t, 0.25 * i) for i, (t, f) in enumerate(texts)]
    paths = ["header.frame_id", "target_id", "azimuth"]

    def rosbags(raw: Any) -> Any:
        return store.deserialize_cdr(bytes(raw), THEODOLITE_TYPE)

    decoded = decode_records(records, layout, paths, rosbags, BAG_TEXT)
    expected_counts: dict[str, int] = {}
    for path, column in (("target_id", 0), ("header.frame_id", 1)):
        got = decoded.columns[path].tolist()
        want = [_expected(pair[column]) for pair in texts]
        assert got == [w[0] for w in want]
        cut = sum(w[1] for w in want)
        replaced = sum(w[2] for w in want)
        nul = sum(w[3] for w in want)
        if cut:
            expected_counts[BAG_TEXT.cut_note(path)] = cut
        if replaced:
            expected_counts[replaced_note(path)] = replaced
        if nul:  # "M1\0" would be "M1" in a str_ column: refused, it cost the whole bag
            expected_counts[final_nul_note(path)] = nul
    assert decoded.altered == expected_counts
    assert decoded.columns["azimuth"].tolist() == [0.25 * i for i in range(len(texts))]


def test_a_megabyte_target_id_and_frame_id_are_cut_and_cost_nothing(
    world: World, clean_regress: Cost, tmp_path: Path
) -> None:
    huge = "X" * 1_000_000
    one = with_message(
        world.pre, tmp_path / "one", THEO, 100, lambda m: dataclasses.replace(m, target_id=huge)
    )

    def frame(m: Any) -> Any:
        return dataclasses.replace(m, header=dataclasses.replace(m.header, frame_id=huge))

    bag = with_message(one, tmp_path / "bag", THEO, 200, frame)
    cost = regress_cost(world, bag, tmp_path / "r.json")
    assert cost.status == EXIT_OK, cost.stderr
    assert_within(cost, clean_regress)
    assert f"1 {THEO} message(s): {BAG_TEXT.cut_note('target_id')}" in cost.stderr
    assert f"1 {THEO} message(s): {BAG_TEXT.cut_note('header.frame_id')}" in cost.stderr
    result = json.loads((tmp_path / "r.json").read_text())
    # regress reads no frame_id; the target id, cut, is no configured target.
    assert result["samples"] == world.good["samples"] - 1
    assert result["excluded"] == {f"{THEO}: unknown target id '{'X' * 256}'": 1}


def test_a_target_id_that_is_not_utf8_is_replaced_not_a_rejected_bag(
    world: World, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    with BagReader(world.pre) as reader:
        ids = [m.target_id for _, m in reader.topic_messages([THEO])]
    k = next(i for i, t in enumerate(ids) if len(t) >= 2)
    name = ids[k].encode()
    # Same length: only the bytes of the string change, its CDR length stays right.
    garbled = b"\xff" + name[1:]
    bag = with_raw(world.pre, tmp_path / "bag", THEO, k, name + b"\x00", garbled + b"\x00")
    out = tmp_path / "out"
    status, stdout, err = run_cli(
        capsys, "compensate", bag, "--config", world.config, "--calibration", world.calibration,
        "--out", out, "--quiet", "--json", "-",
    )  # fmt: skip
    assert status == EXIT_OK, err
    assert json.loads(stdout)["read"] == {f"{THEO}: {replaced_note('target_id')}": 1}
    got = [m.target_id for _, m in outputs(out)]
    assert got[k] == garbled.decode(errors="replace") == "\ufffd" + ids[k][1:]
    assert got[:k] + got[k + 1 :] == ids[:k] + ids[k + 1 :]


def test_a_target_id_ending_in_nul_is_replaced_not_a_rejected_bag(
    world: World, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    """A target id "M1\\0" rejected the whole bag (exit 2): its final NUL becomes U+FFFD."""
    with BagReader(world.pre) as reader:
        ids = [m.target_id for _, m in reader.topic_messages([THEO])]
    k = next(i for i, t in enumerate(ids) if t)
    edit = lambda m: dataclasses.replace(m, target_id=m.target_id + "\x00")  # noqa: E731
    bag = with_message(world.pre, tmp_path / "bag", THEO, k, edit)
    status, result, err = _regress(capsys, world, bag)
    assert status == EXIT_OK, err
    assert f"1 {THEO} message(s): {final_nul_note('target_id')}" in err
    assert "Traceback" not in err
    # Not the target it would be without the NUL: one unknown target, the rest as before.
    assert result["excluded"] == {f"{THEO}: unknown target id '{ids[k]}\ufffd'": 1}
    assert result["samples"] == world.good["samples"] - 1


# -- counts, storage, copies (item 14) ----------------------------------------------------


def _metadata(bag: Path) -> tuple[Path, dict[str, Any]]:
    path = bag / "metadata.yaml"
    return path, yaml.safe_load(path.read_text())


def test_a_metadata_count_of_10_to_the_12_is_refused_in_one_line(
    world: World, tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(world.pre, bag)
    path, document = _metadata(bag)
    for topic in document["rosbag2_bagfile_information"]["topics_with_message_count"]:
        if topic["topic_metadata"]["name"] == ATT:
            topic["message_count"] = 10**12
    path.write_text(yaml.safe_dump(document))
    cost = regress_cost(world, bag, tmp_path / "r.json")
    assert cost.status == EXIT_BAD_INPUT, cost.stderr
    lines = cost.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cost.stderr
    assert f"read only {ATT} (" in lines[0] and "of 1000000000000 messages" in lines[0]


def test_text_in_a_sqlite3_data_column_is_one_message_left_out(
    world: World, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    with BagReader(world.pre) as reader, BagWriter(bag, storage="sqlite3") as writer:
        for t, msgtype, log_time, raw in reader.raw_messages():
            writer.write_raw(t, msgtype, log_time, raw)
    (db3,) = bag.glob("*.db3")
    with sqlite3.connect(db3) as db:
        (topic_id,) = db.execute("SELECT id FROM topics WHERE name = ?", (THEO,)).fetchone()
        (row,) = db.execute(
            "SELECT id FROM messages WHERE topic_id = ? ORDER BY timestamp LIMIT 1 OFFSET 50",
            (topic_id,),
        ).fetchone()
        db.execute("UPDATE messages SET data = 'not a message' WHERE id = ?", (row,))
    status, result, err = _regress(capsys, world, bag)
    assert status == EXIT_OK, err
    assert "Traceback" not in err
    assert f"1 {THEO} message(s): left out: data not bytes" in err
    assert result["samples"] == world.good["samples"] - 1


def test_a_storage_file_copied_twice_counts_each_message_once(
    world: World, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(world.pre, bag)
    (first,) = bag.glob("*.mcap")
    shutil.copy(first, bag / "copy_1.mcap")
    path, document = _metadata(bag)
    info = document["rosbag2_bagfile_information"]
    info["relative_file_paths"].append("copy_1.mcap")
    info["files"].append({**info["files"][0], "path": "copy_1.mcap"})
    path.write_text(yaml.safe_dump(document))
    status, result, err = _regress(capsys, world, bag)
    assert status == EXIT_OK, err
    with BagReader(world.pre) as reader:
        counts = {t: n for t, (_, n) in reader.topics().items()}
    for topic in (THEO, ATT, GPS1):
        assert f"{counts[topic]} {topic} message(s): left out: copies of messages" in err
    assert result["samples"] == world.good["samples"]
    for name in ("err_roll", "err_pitch", "err_heading", "sea_state_ks"):
        assert result[name] == pytest.approx(world.good[name], rel=1e-9, abs=1e-6 * ARCSEC)
