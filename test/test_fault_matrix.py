"""The fault matrix: each kind of bad input built into a bag (or a database, a path), exact outcome.

A good pre-mission bag and a good mission bag are simulated once; every case
is a copy with its faults written in, then `regress` and `compensate` run on
it as a user would. The outcome expected is computed here, independently of
the tools: from the truth of the simulation and the sample rule as the docs
state it (docs/offline_tools.md, "Bad samples").

Sample faults (the run goes on, the bad samples counted by topic and reason):
theodolite azimuth past 2π, elevation past π/2, NaN, ±inf; attitude NaN and
out-of-range roll, pitch, heading; Imu orientations NaN or not of unit norm;
GPS fixes NaN or out of range; attitude samples repeated exactly (dropped),
repeated with other values (both excluded), out of stamp order (sorted).
Wrong units (most samples out of range: degrees passed as radians?) refused.
A run left with too little valid data fails and says what was excluded.

Values in range but wrong (one message each): a measurement rewritten to
89.5° or 80° elevation or its azimuth turned by 180°, an attitude sample
10° or 90° off in roll (between measurements, or at one: the measurement
that takes its roll is an outlier too). Each is left out and counted with
its reason (the outlier rule of the docs), the result accepted, and the
estimates and Ks where the good bag's run put them (within 0.3 of its σ, 3 %).

Around them: the gap edge (a measurement on the first attitude sample after a
gap is compensated like one on the last before it), credentials in URLs,
exit codes of bad configuration, `--out` checked before any work, a SQLite
write lock held beyond the busy timeout (retried, then kept in a file), and
the faults handled before: truncated MCAP and sqlite3 bags, a bag without
metadata, unknown targets, two processes writing at once, kill -9 mid-write.
"""

from __future__ import annotations

import bisect
import dataclasses
import json
import math
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from theodolite_comp.cli import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.database.store_retry import store_or_keep
from theodolite_comp.io.bag_files import BagReader, BagWriter
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC
from theodolite_comp.method.compensation import COMPENSATED, INVALID
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.simulation.bag_output import (
    PARAMETERS_FILE,
    TRUTH_DIR,
    read_truth,
    write_scenario_bag,
)
from theodolite_comp.simulation.scenario import simulate

SEED = 5
SEA_STATE = 3
PRE_MISSION_S = 200.0
MISSION_S = 60.0
THEO = "/theodolite/angles"
ATT = "/attitude"
IMU = "/imu"
GPS1 = "/gps1/fix"
SCRIPT = Path(sys.executable).with_name("theodolite-comp")
TWO_PI = 2.0 * math.pi
REPEATED = "repeated sample (same stamp and values), dropped"
CONFLICT = "same stamp as another sample, different values (all excluded)"


def interpolated_from(topic: str, reason: str) -> str:
    """How the docs name a measurement interpolated from an excluded attitude sample."""
    return f"interpolated from an excluded attitude sample ({topic}: {reason})"


@dataclass(frozen=True)
class World:
    root: Path
    pre: Path
    mission: Path
    pre_imu: Path
    mission_imu: Path
    calibration: Path  # `regress --json` of the good pre-mission bag
    good: dict[str, Any]  # that result

    @property
    def config(self) -> Path:
        return self.pre / TRUTH_DIR / PARAMETERS_FILE

    def stamps(self, bag: Path, key: str) -> list[int]:
        """Header stamps of a topic of a good bag, from the simulation's truth (bag order)."""
        return truth_stamps(bag, key)


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> World:
    root = tmp_path_factory.mktemp("faults")
    pre = simulate(kind="pre_mission", duration_s=PRE_MISSION_S, sea_state=SEA_STATE, seed=SEED)
    mission = simulate(kind="mission", duration_s=MISSION_S, sea_state=SEA_STATE, seed=SEED)
    paths = {}
    for name, scenario, imu in (
        ("pre", pre, False),
        ("mission", mission, False),
        ("pre_imu", pre, True),
        ("mission_imu", mission, True),
    ):
        paths[name] = root / name
        write_scenario_bag(scenario, paths[name], attitude=not imu, imu=imu)
    calibration = root / "good.json"
    config = paths["pre"] / TRUTH_DIR / PARAMETERS_FILE
    status = main(
        [
            "regress",
            str(paths["pre"]),
            "--config",
            str(config),
            "--no-store",
            "--quiet",
            "--json",
            str(calibration),
        ]
    )
    assert status == EXIT_OK
    good = json.loads(calibration.read_text())
    # Every measurement of the good bag is used: what a fault removes is exactly what is lost.
    assert good["samples"] == len(truth_stamps(paths["pre"], "theodolite")) and not good["excluded"]
    return World(root, calibration=calibration, good=good, **paths)


def truth_stamps(bag: Path, key: str) -> list[int]:
    _, z = read_truth(bag)
    return [int(s) for s in z[f"{key}.stamp_ns"]]


# -- helpers ----------------------------------------------------------------------------


def run(capsys: pytest.CaptureFixture[str], *argv: str | Path) -> tuple[int, str, str]:
    """`theodolite-comp argv` in this process: (exit status, stdout, stderr)."""
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


Edit = Callable[[Any], list[Any]]


def with_faults(
    src: Path, dst: Path, topic: str, edits: dict[int, Edit], *, storage: str = "mcap"
) -> Path:
    """A copy of a bag whose `topic` messages number k (bag order) are replaced by edits[k](msg).

    An edit returns the messages written in place of the one it got (one
    changed, two for a repeat); every other message is copied byte for byte.
    """
    k = 0
    with BagReader(src) as reader, BagWriter(dst, storage=storage) as writer:  # type: ignore[arg-type]
        deserialize = reader.deserializer()
        for t, msgtype, log_time, raw in reader.raw_messages():
            if t == topic and k in edits:
                for message in edits[k](deserialize(raw, msgtype)):
                    writer.write(t, msgtype, log_time, message)
            else:
                writer.write_raw(t, msgtype, log_time, raw)
            k += t == topic
    return dst


def swapped(src: Path, dst: Path, topic: str, firsts: Sequence[int]) -> Path:
    """A copy where the `topic` messages k and k + 1 trade places (each k in `firsts`).

    Log times stay in order, so the header stamps are out of order in the bag.
    """
    with BagReader(src) as reader:
        messages = list(reader.raw_messages())
    positions = [i for i, m in enumerate(messages) if m[0] == topic]
    for k in firsts:
        a, b = positions[k], positions[k + 1]
        (ta, ma, la, ra), (tb, mb, lb, rb) = messages[a], messages[b]
        messages[a], messages[b] = (ta, ma, la, rb), (tb, mb, lb, ra)
    with BagWriter(dst) as writer:
        for t, msgtype, log_time, raw in messages:
            writer.write_raw(t, msgtype, log_time, raw)
    return dst


def replace(**changes: float) -> Edit:
    return lambda m: [dataclasses.replace(m, **changes)]


def depends_on(samples: Sequence[int], epoch: int) -> set[int]:
    """The attitude stamps an epoch is interpolated from (the docs' rule, written plainly)."""
    i = bisect.bisect_left(samples, epoch)
    if i < len(samples) and samples[i] == epoch:
        return {epoch}
    if i == 0 or i == len(samples):
        return set()  # outside the record
    return {samples[i - 1], samples[i]}


def affected(samples: Sequence[int], bad: set[int], epochs: Sequence[int]) -> list[bool]:
    """Which epochs are interpolated from a bad attitude sample."""
    ordered = sorted(samples)
    return [bool(depends_on(ordered, t) & bad) for t in epochs]


def on_measurements(world: World, bag: Path, count: int, key: str = "attitude") -> list[int]:
    """Indices of `count` attitude samples stamped exactly at a measurement, spread out."""
    att = world.stamps(bag, key)
    measured = set(world.stamps(bag, "theodolite"))
    hits = [i for i, s in enumerate(att) if s in measured]
    return [hits[j] for j in np.linspace(0, len(hits) - 1, count + 2).astype(int)[1:-1]]


def regress_json(
    capsys: pytest.CaptureFixture[str], bag: Path, world: World, *extra: str | Path
) -> tuple[int, dict[str, Any], str]:
    status, out, err = run(
        capsys,
        "regress",
        bag,
        "--config",
        world.config,
        "--no-store",
        "--quiet",
        "--json",
        "-",
        *extra,
    )
    return status, (json.loads(out) if out.strip() else {}), err


def compensate_json(
    capsys: pytest.CaptureFixture[str], bag: Path, world: World, out_bag: Path
) -> tuple[int, dict[str, Any], str]:
    status, out, err = run(
        capsys,
        "compensate",
        bag,
        "--config",
        world.config,
        "--calibration",
        world.calibration,
        "--out",
        out_bag,
        "--quiet",
        "--json",
        "-",
    )
    return status, (json.loads(out) if out.strip() else {}), err


def output_statuses(out_bag: Path) -> list[int]:
    with BagReader(out_bag) as reader:
        return [m.message.status for m in reader.messages([COMPENSATED_TOPIC])]


def stored(url: str) -> int:
    with RegressionDatabase(url) as db:
        return db.count()


# -- theodolite samples -----------------------------------------------------------------

THEODOLITE_FAULTS = [
    ("encoder wrap", {"azimuth": TWO_PI + 0.001}, "azimuth outside [-2π, 2π] rad"),
    ("past the zenith", {"elevation": math.pi / 2 + 0.001}, "elevation outside [-π/2, π/2] rad"),
    ("NaN", {"azimuth": math.nan}, "azimuth not finite"),
    ("infinite", {"elevation": -math.inf}, "elevation not finite"),
]


@pytest.mark.parametrize(("name", "values", "reason"), THEODOLITE_FAULTS)
def test_bad_theodolite_samples_are_excluded_and_counted(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    values: dict[str, float],
    reason: str,
) -> None:
    bad = [17, 800, 1500]
    bag = with_faults(world.pre, tmp_path / "bag", THEO, dict.fromkeys(bad, replace(**values)))
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert result["decision"] == "accepted"
    assert result["samples"] == world.good["samples"] - 3
    assert result["excluded"] == {f"{THEO}: {reason}": 3}
    assert f"regress: 3 measurement(s) not used: {reason}" in err

    out_bag = tmp_path / "out"
    status, summary, err = compensate_json(capsys, bag, world, out_bag)
    assert status == EXIT_OK, err
    n = len(world.stamps(world.pre, "theodolite"))
    assert summary["written"] == summary["measurements"] == n
    assert summary["invalid_reasons"] == {reason: 3}
    expected = [INVALID if k in bad else COMPENSATED for k in range(n)]
    assert output_statuses(out_bag) == expected


def test_azimuths_in_degrees_are_refused_as_a_wrong_unit(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    n = len(world.stamps(world.pre, "theodolite"))
    edits = {
        k: (lambda m: [dataclasses.replace(m, azimuth=math.degrees(m.azimuth))]) for k in range(n)
    }
    bag = with_faults(world.pre, tmp_path / "bag", THEO, edits)
    url = f"sqlite:///{tmp_path / 'r.db'}"
    status, _, err = run(
        capsys, "regress", bag, "--config", world.config, "--database-url", url, "--quiet"
    )
    assert status == EXIT_BAD_INPUT
    assert f"{THEO}: " in err and "azimuth outside [-2π, 2π] rad" in err
    assert "a wrong unit, not glitches - degrees passed as radians?" in err
    assert len(err.strip().splitlines()) == 1
    assert stored(url) == 0
    status, _, err = run(
        capsys,
        "compensate",
        bag,
        "--config",
        world.config,
        "--calibration",
        world.calibration,
        "--out",
        tmp_path / "out",
        "--quiet",
    )
    assert status == EXIT_BAD_INPUT and "degrees passed as radians?" in err
    assert not (tmp_path / "out").exists()


def test_too_little_valid_data_fails_and_says_what_was_excluded(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    n = len(world.stamps(world.pre, "theodolite"))
    # Two good measurements of one target: no Eq. 8 segment, and one direction cannot
    # separate roll, pitch and heading (the joint fit is rank-deficient).
    keep = {0, 1}
    bag = with_faults(
        world.pre,
        tmp_path / "bag",
        THEO,
        {k: replace(azimuth=math.nan) for k in range(n) if k not in keep},
    )
    url = f"sqlite:///{tmp_path / 'r.db'}"
    status, out, err = run(
        capsys,
        "regress",
        bag,
        "--config",
        world.config,
        "--database-url",
        url,
        "--quiet",
        "--json",
        "-",
    )
    assert status == EXIT_FAILURE
    result = json.loads(out)
    assert result["decision"] == "failed" and result["samples"] == len(keep)
    excluded = {f"{THEO}: azimuth not finite": n - len(keep)}
    assert result["excluded"] == excluded
    assert f"{n - len(keep)} × {THEO}: azimuth not finite" in result["message"]
    assert f"{n - len(keep)} × {THEO}: azimuth not finite" in err
    with RegressionDatabase(url) as db:  # the failed attempt is stored, with the counts
        (record,) = db.list()
    assert record.decision == "failed" and record.excluded == excluded
    status, out, _ = run(capsys, "db", "show", record.calibration_id, "--database-url", url)
    assert status == EXIT_OK
    assert f"  not used: {n - len(keep)} × {THEO}: azimuth not finite" in out.splitlines()


# -- attitude and Imu samples ------------------------------------------------------------

ATTITUDE_FAULTS = [
    ("NaN roll", {"roll": math.nan}, "roll not finite"),
    ("heading past 2π", {"heading": TWO_PI + 0.001}, "heading outside [-2π, 2π] rad"),
    ("pitch past π/2", {"pitch": -math.pi / 2 - 0.001}, "pitch outside [-π/2, π/2] rad"),
    ("infinite heading", {"heading": math.inf}, "heading not finite"),
]


def _attitude_case(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    *,
    topic: str,
    pre: Path,
    mission: Path,
    edit: Edit,
    reason: str,
    copies: int = 1,
) -> None:
    """Three bad attitude samples at measurement epochs, and one beside a measurement epoch."""
    key = "attitude"
    picks = {
        name: [*on_measurements(world, bag, 3, key), on_measurements(world, bag, 4, key)[1] + 1]
        for name, bag in (("pre", pre), ("mission", mission))
    }
    samples = {
        name: [world.stamps(bag, key)[i] for i in picks[name]]
        for name, bag in (("pre", pre), ("mission", mission))
    }
    # Regress: the bad samples and the measurements interpolated from them are not used.
    bag = with_faults(pre, tmp_path / "pre", topic, dict.fromkeys(picks["pre"], edit))
    hit = affected(world.stamps(pre, key), set(samples["pre"]), world.stamps(pre, "theodolite"))
    assert sum(hit) == 3  # the sample beside a measurement epoch touches none
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert result["samples"] == world.good["samples"] - sum(hit)
    assert result["excluded"] == {
        f"{THEO}: {interpolated_from(topic, reason)}": sum(hit),
        f"{topic}: {reason}": 4 * copies,
    }
    assert f"regress: {4 * copies} {topic} sample(s) not used: {reason}" in err

    # Compensate: exactly those measurements INVALID, with the reason; one output each.
    bag = with_faults(mission, tmp_path / "mission", topic, dict.fromkeys(picks["mission"], edit))
    epochs = world.stamps(mission, "theodolite")
    hit = affected(world.stamps(mission, key), set(samples["mission"]), epochs)
    out_bag = tmp_path / "out"
    status, summary, err = compensate_json(capsys, bag, world, out_bag)
    assert status == EXIT_OK, err
    assert summary["written"] == summary["measurements"] == len(epochs)
    assert summary["invalid_reasons"] == {interpolated_from(topic, reason): sum(hit)}
    assert summary["excluded"] == {f"{topic}: {reason}": 4 * copies}
    assert output_statuses(out_bag) == [INVALID if h else COMPENSATED for h in hit]


@pytest.mark.parametrize(("name", "values", "reason"), ATTITUDE_FAULTS)
def test_bad_attitude_samples_cost_only_the_measurements_interpolated_from_them(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    values: dict[str, float],
    reason: str,
) -> None:
    _attitude_case(
        world,
        tmp_path,
        capsys,
        topic=ATT,
        pre=world.pre,
        mission=world.mission,
        edit=replace(**values),
        reason=reason,
    )


def _orientation(scale: float) -> Edit:
    def edit(m: Any) -> list[Any]:
        o = m.orientation
        q = dataclasses.replace(o, x=o.x * scale, y=o.y * scale, z=o.z * scale, w=o.w * scale)
        return [dataclasses.replace(m, orientation=q)]

    return edit


@pytest.mark.parametrize(
    ("scale", "reason"),
    [
        (math.nan, "orientation not finite"),
        (1.01, "orientation not a unit quaternion (norm off 1 by more than 0.001)"),
    ],
)
def test_bad_imu_orientations_are_excluded_like_attitude_samples(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str], scale: float, reason: str
) -> None:
    _attitude_case(
        world,
        tmp_path,
        capsys,
        topic=IMU,
        pre=world.pre_imu,
        mission=world.mission_imu,
        edit=_orientation(scale),
        reason=reason,
    )


def test_conflicting_attitude_repeats_are_both_excluded(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    def conflict(m: Any) -> list[Any]:
        return [m, dataclasses.replace(m, roll=m.roll + 1e-4)]

    _attitude_case(
        world,
        tmp_path,
        capsys,
        topic=ATT,
        pre=world.pre,
        mission=world.mission,
        edit=conflict,
        reason=CONFLICT,
        copies=2,
    )


def test_exact_attitude_repeats_are_dropped_and_counted(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    repeats = [5, 500, 5000, 7777, 10000]
    bag = with_faults(world.pre, tmp_path / "bag", ATT, dict.fromkeys(repeats, lambda m: [m, m]))
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert result["excluded"] == {f"{ATT}: {REPEATED}": 5}
    assert f"regress: 5 {ATT} sample(s) not used: {REPEATED}" in err
    for key in ("samples", "err_roll", "err_pitch", "err_heading"):
        assert result[key] == world.good[key], key


def test_reordered_attitude_is_sorted_and_said_so(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = swapped(world.pre, tmp_path / "bag", ATT, [10, 2000, 6000, 9998])
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert f"regress: 4 {ATT} sample(s) stamped before their predecessor (sorted by stamp)" in err
    assert result["excluded"] == {}
    for key in ("samples", "err_roll", "err_pitch", "err_heading"):
        assert result[key] == world.good[key], key


def test_headings_in_degrees_are_refused_naming_the_attitude_topic(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    n = len(world.stamps(world.mission, "attitude"))
    to_degrees = {
        k: (lambda m: [dataclasses.replace(m, heading=math.degrees(m.heading))]) for k in range(n)
    }
    bag = with_faults(world.mission, tmp_path / "bag", ATT, to_degrees)
    for argv in (
        ("regress", bag, "--config", world.config, "--no-store"),
        (
            "compensate",
            bag,
            "--config",
            world.config,
            "--calibration",
            world.calibration,
            "--out",
            tmp_path / "out",
        ),
    ):
        status, _, err = run(capsys, *argv, "--quiet")
        assert status == EXIT_BAD_INPUT, err
        assert f"{ATT}: " in err and "heading outside [-2π, 2π] rad" in err
        assert "degrees passed as radians?" in err
    assert not (tmp_path / "out").exists()


# -- values in range but wrong: one outlier ----------------------------------------------

#: The docs' bounds ("Bad samples"): one outlier moves no estimate by more than 0.3 of the
#: clean run's σ, nor Ks by more than 3 %.
MAX_SHIFT_SIGMA = 0.3
MAX_KS_CHANGE = 0.03
OUTLIER = "residual beyond 10 σ of its target's after a robust fit (outlier)"
SPIKE = "out of line with its neighbours (spike), not used for Ks"


def _assert_as_clean(result: dict[str, Any], good: dict[str, Any], case: str) -> None:
    """Accepted, the estimates and Ks where the clean bag's run put them."""
    assert result["decision"] == "accepted", f"{case}: {result['message']}"
    for axis in ("roll", "pitch", "heading"):
        value, clean, sigma = (
            result[f"err_{axis}"],
            good[f"err_{axis}"],
            good[f"err_{axis}_stddev"],
        )
        assert value is not None, f"{case}: err_{axis} not estimated"
        shift = abs(value - clean) / sigma
        assert shift <= MAX_SHIFT_SIGMA, f"{case}: err_{axis} moved by {shift:.2f} σ"
    assert result["sea_state_ks"] == pytest.approx(good["sea_state_ks"], rel=MAX_KS_CHANGE), case


def _middle_cooperative(bag: Path) -> int:
    """The bag-order index of the middle measurement of a cooperative target."""
    _, z = read_truth(bag)
    known = [k for k, i in enumerate(z["theodolite.target_id"].tolist()) if i]
    return known[len(known) // 2]


def _turned_half_way(m: Any) -> list[Any]:
    return [dataclasses.replace(m, azimuth=(m.azimuth + math.pi) % TWO_PI)]


@pytest.mark.parametrize(
    ("case", "edit"),
    [
        ("89.5° elevation", replace(elevation=math.radians(89.5))),
        ("80° elevation", replace(elevation=math.radians(80.0))),
        ("azimuth turned by 180°", _turned_half_way),
    ],
    ids=["elevation_89.5", "elevation_80", "azimuth_180"],
)
def test_one_wrong_measurement_in_range_is_left_out_and_moves_nothing(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str], case: str, edit: Edit
) -> None:
    bag = with_faults(world.pre, tmp_path / "bag", THEO, {_middle_cooperative(world.pre): edit})
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    _assert_as_clean(result, world.good, case)
    assert result["samples"] == world.good["samples"] - 1, case
    assert result["excluded"] == {f"{THEO}: {OUTLIER}": 1}, case
    assert f"1 measurement(s) not used: {OUTLIER}" in result["message"], case


def _between_measurements(world: World, bag: Path) -> int:
    """An attitude sample in the middle of the record no measurement is interpolated from."""
    samples = world.stamps(bag, "attitude")
    epochs = world.stamps(bag, "theodolite")
    for i in range(len(samples) // 2, len(samples)):
        if not any(affected(samples, {samples[i]}, epochs)):
            return i
    raise AssertionError("every attitude sample is used by a measurement")


@pytest.mark.parametrize("roll_deg", [10.0, 90.0])
@pytest.mark.parametrize("at_a_measurement", [False, True], ids=["between", "at_a_measurement"])
def test_one_roll_glitch_is_left_out_of_ks_and_moves_nothing(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    roll_deg: float,
    at_a_measurement: bool,
) -> None:
    glitch = (
        on_measurements(world, world.pre, 1)[0]
        if at_a_measurement
        else _between_measurements(world, world.pre)
    )
    bag = with_faults(
        world.pre,
        tmp_path / "bag",
        ATT,
        {glitch: lambda m: [dataclasses.replace(m, roll=m.roll + math.radians(roll_deg))]},
    )
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    case = f"{roll_deg:g}° roll {'at' if at_a_measurement else 'between'} measurements"
    _assert_as_clean(result, world.good, case)
    spike = {f"{ATT}: roll {SPIKE}": 1}
    assert f"Ks without 1 roll sample(s): {SPIKE}" in result["message"], case
    if not at_a_measurement:
        assert result["excluded"] == spike, case
        assert result["samples"] == world.good["samples"], case  # no measurement uses it
        return
    # The measurement stamped at the sample takes its roll: degrees off, an outlier by the
    # residual rule (a neighbour whose motion terms the glitch reaches may be one too).
    lost = world.good["samples"] - result["samples"]
    assert result["excluded"] == {**spike, f"{THEO}: {OUTLIER}": lost}, case
    assert lost >= 1, case


# -- GPS fixes ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("values", "reason"),
    [
        ({"latitude": math.nan}, "latitude not finite"),
        ({"latitude": 91.0}, "latitude outside [-90, 90] deg"),
        ({"altitude": math.inf}, "altitude not finite"),
    ],
)
def test_bad_gps_fixes_are_dropped_and_counted(
    world: World,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    values: dict[str, float],
    reason: str,
) -> None:
    bag = with_faults(
        world.pre, tmp_path / "bag", GPS1, dict.fromkeys([3, 400, 900], replace(**values))
    )
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert result["excluded"] == {f"{GPS1}: {reason}": 3}
    assert f"regress: 3 {GPS1} sample(s) not used: {reason}" in err
    assert result["samples"] == world.good["samples"]  # T interpolated across the 3 fixes
    for key in ("err_roll", "err_pitch", "err_heading"):
        assert abs(result[key] - world.good[key]) < 0.05 * 4.85e-6, key  # < 0.05″ (σ 0.12″)


# -- the gap edge ------------------------------------------------------------------------


def test_measurements_on_the_samples_beside_a_gap_are_compensated_alike(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    epochs = world.stamps(world.mission, "theodolite")
    before, after = epochs[200], epochs[205]  # 0.5 s apart: attitude between them removed
    gap = tmp_path / "gap"
    with BagReader(world.mission) as reader, BagWriter(gap) as writer:
        for t, msgtype, log_time, raw in reader.raw_messages():
            if t != ATT or not before < log_time < after:  # log time = header stamp here
                writer.write_raw(t, msgtype, log_time, raw)
    out_bag = tmp_path / "out"
    status, summary, err = compensate_json(capsys, gap, world, out_bag)
    assert status == EXIT_OK, err
    expected = [INVALID if before < t < after else COMPENSATED for t in epochs]
    assert expected.count(INVALID) == 4
    assert summary["invalid_reasons"] == {
        "no attitude at the epoch (gap, stale, or outside the record)": 4
    }
    assert output_statuses(out_bag) == expected  # 200 and 205 both compensated


# -- credentials, configuration, --out ---------------------------------------------------


@pytest.mark.parametrize(
    ("url", "status", "secrets", "shown"),
    [
        (
            "postgresql+psycopg://u@127.0.0.1:1/x?password=secretpw",
            EXIT_FAILURE,
            ["secretpw"],
            "postgresql+psycopg://u@127.0.0.1:1/x?password=***",
        ),
        (
            "postgresql+psycopg://u:secret@pw@127.0.0.1:1/x",
            EXIT_BAD_INPUT,
            ["secret", "pw@"],
            "postgresql+psycopg://u:***@127.0.0.1:1/x",
        ),
        (
            "postgresql+psycopg://u:s3cr/et@127.0.0.1:1/x",
            EXIT_FAILURE,
            ["s3cr", "/et"],
            "postgresql+psycopg://u:***@127.0.0.1:1/x",
        ),
    ],
)
def test_passwords_are_never_printed(
    capsys: pytest.CaptureFixture[str], url: str, status: int, secrets: list[str], shown: str
) -> None:
    got, out, err = run(capsys, "db", "list", "--database-url", url)
    assert got == status, err
    assert shown in err and len(err.strip().splitlines()) == 1
    assert all(s not in out + err for s in secrets)


def _config_with(world: World, target: Path, url: str) -> Path:
    document = yaml.safe_load(world.config.read_text(encoding="utf-8"))
    document["/**"]["ros__parameters"]["database_url"] = url
    target.write_text(yaml.safe_dump(document), encoding="utf-8")
    return target


@pytest.mark.parametrize(
    ("url", "said"),
    [
        ("mysql://u:pw@localhost/db", "unsupported backend 'mysql'"),
        ("postgresql+psycopg://u:pw@localhost:port/db", "a non-numeric port?"),
        ("sqlite:////nonexistent-dir-4711/r.db", "does not exist"),
    ],
)
def test_a_bad_database_url_in_a_config_exits_2(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str], url: str, said: str
) -> None:
    config = _config_with(world, tmp_path / "bad.yaml", url)
    for argv in (
        ("regress", world.pre, "--config", config, "--quiet"),
        ("compensate", world.mission, "--config", config, "--out", tmp_path / "out", "--quiet"),
        ("db", "list", "--config", config),
    ):
        status, _, err = run(capsys, *argv)
        assert status == EXIT_BAD_INPUT, (argv[0], err)
        assert said in err and len(err.strip().splitlines()) == 1
        assert ":pw@" not in err
    assert not (tmp_path / "out").exists()


def test_out_is_checked_before_any_work(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "nowhere" / "bag")
    a_file = tmp_path / "file"
    a_file.write_text("mine", encoding="utf-8")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    unwritable = locked if os.geteuid() != 0 else Path("/sys")  # root writes through mode bits
    missing_bag = tmp_path / "no-such-bag"
    for out, said in (
        (link, "is a dangling symbolic link"),
        (a_file / "bag", "is not a directory"),
        (unwritable / "bag", "cannot write in"),
    ):
        # The bag does not exist either: the --out check must come first.
        status, _, err = run(
            capsys,
            "compensate",
            missing_bag,
            "--config",
            world.config,
            "--calibration",
            world.calibration,
            "--out",
            out,
        )
        assert status == EXIT_BAD_INPUT, err
        assert f"--out {out}" in err and said in err, err
    assert link.is_symlink() and not link.exists()
    assert a_file.read_text(encoding="utf-8") == "mine"
    assert list(locked.iterdir()) == []
    locked.chmod(0o755)


# -- a result that cannot be stored ------------------------------------------------------


@contextmanager
def write_lock(database: Path) -> Iterator[sqlite3.Connection]:
    """Another process's view: the SQLite write lock taken and held."""
    conn = sqlite3.connect(database, isolation_level=None, timeout=0)
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
    finally:
        conn.rollback()
        conn.close()


def test_a_result_blocked_by_a_held_write_lock_is_kept_in_a_file(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    database = tmp_path / "r.db"
    url = f"sqlite:///{database}"
    RegressionDatabase(url).close()
    result_file = tmp_path / "results" / "cal.json"
    result_file.parent.mkdir()
    with write_lock(database):
        status, _, err = run(
            capsys,
            "regress",
            world.pre,
            "--config",
            world.config,
            "--database-url",
            url,
            "--store-timeout",
            "1.5",
            "--json",
            result_file,
            "--quiet",
        )
        assert stored(url) == 0
    assert status == EXIT_FAILURE
    result = json.loads(result_file.read_text())
    kept = result_file.parent / f"{result['calibration_id']}.unstored.json"
    assert f"the result is kept in {kept}" in err and "database is locked" in err
    attempts = int(err.split(" attempt(s)")[0].rsplit(" ", 1)[-1])
    assert attempts >= 2  # retried within the bound
    # Nothing lost: the kept file stores it later, as it would have been.
    status, _, err = run(capsys, "db", "import", kept, "--database-url", url)
    assert status == EXIT_OK, err
    with RegressionDatabase(url) as db:
        (entry,) = db.entries()
    assert entry.record.to_json_dict() == result
    assert (entry.campaign, entry.run) == ("default", "default")


def test_a_write_lock_released_within_the_bound_is_waited_for(world: World, tmp_path: Path) -> None:
    database = tmp_path / "r.db"
    url = f"sqlite:///{database}"
    record = CalibrationRecord.from_json_dict(world.good)
    locked, release = threading.Event(), threading.Event()

    def hold() -> None:
        with write_lock(database):
            locked.set()
            release.wait(30)

    with RegressionDatabase(url, busy_timeout_s=0.5) as db:
        holder = threading.Thread(target=hold)
        holder.start()
        assert locked.wait(10)
        timer = threading.Timer(1.2, release.set)  # after two attempts have met the lock
        timer.start()
        try:
            outcome = store_or_keep(
                db, record, campaign="c", run="r", keep_dirs=[tmp_path], timeout_s=20.0
            )
        finally:
            release.set()
            holder.join()
        assert outcome.stored and outcome.kept_in is None
        assert outcome.attempts >= 2
        assert db.get(record.calibration_id) == record
    assert not list(tmp_path.glob("*.unstored.json"))


# -- the faults handled before -----------------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_truncated_bags_are_refused_and_nothing_is_written(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str], storage: str
) -> None:
    bag = with_faults(world.pre, tmp_path / "bag", THEO, {}, storage=storage)
    (data,) = [p for p in bag.iterdir() if p.suffix in (".mcap", ".db3")]
    data.write_bytes(data.read_bytes()[: int(data.stat().st_size * 0.6)])
    url = f"sqlite:///{tmp_path / 'r.db'}"
    status, _, err = run(
        capsys, "regress", bag, "--config", world.config, "--database-url", url, "--quiet"
    )
    assert status == EXIT_BAD_INPUT
    assert f"bag {bag}" in err and ("corrupt or truncated" in err or "cannot read bag" in err)
    assert len(err.strip().splitlines()) == 1 and stored(url) == 0
    out = tmp_path / "out"
    status, _, err = run(
        capsys,
        "compensate",
        bag,
        "--config",
        world.config,
        "--calibration",
        world.calibration,
        "--out",
        out,
        "--quiet",
    )
    assert status == EXIT_BAD_INPUT and not out.exists()
    assert [p.name for p in tmp_path.iterdir() if not p.name.startswith("r.db")] == ["bag"]


def test_a_bag_without_metadata_is_refused(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = with_faults(world.pre, tmp_path / "bag", THEO, {})
    (bag / "metadata.yaml").unlink()
    status, _, err = run(capsys, "regress", bag, "--config", world.config, "--no-store")
    assert status == EXIT_BAD_INPUT
    assert f"cannot read bag {bag}" in err and len(err.strip().splitlines()) == 1


def test_an_unknown_target_is_counted_by_name(
    world: World, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, z = read_truth(world.pre)
    ids = z["theodolite.target_id"].tolist()
    renamed = [k for k, i in enumerate(ids) if i == "G2"]
    bag = with_faults(
        world.pre,
        tmp_path / "bag",
        THEO,
        dict.fromkeys(renamed, lambda m: [dataclasses.replace(m, target_id="BUOY-7")]),
    )
    status, result, err = regress_json(capsys, bag, world)
    assert status == EXIT_OK, err
    assert result["samples"] == len(ids) - len(renamed)
    assert result["excluded"] == {f"{THEO}: unknown target id 'BUOY-7'": len(renamed)}


def test_two_processes_storing_at_once_both_land(world: World, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'r.db'}"
    RegressionDatabase(url).close()
    argv = [
        str(SCRIPT),
        "regress",
        str(world.pre),
        "--config",
        str(world.config),
        "--database-url",
        url,
        "--quiet",
    ]
    workers = [
        subprocess.Popen([*argv, "--run", name], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        for name in ("a", "b")
    ]
    outcomes = [w.communicate(timeout=300) for w in workers]
    assert [w.returncode for w in workers] == [EXIT_OK, EXIT_OK], outcomes
    with RegressionDatabase(url) as db:
        assert sorted(e.run for e in db.entries()) == ["a", "b"]


def test_kill_9_mid_write_leaves_nothing_under_out(world: World, tmp_path: Path) -> None:
    out = tmp_path / "out"
    argv = [
        str(SCRIPT),
        "compensate",
        str(world.pre),
        "--config",
        str(world.config),
        "--calibration",
        str(world.calibration),
        "--out",
        str(out),
        "--quiet",
    ]
    for _ in range(5):  # the writing lasts about a second; retried if the kill came too late
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        staging: list[Path] = []
        while proc.poll() is None and not staging:
            staging = [p for p in tmp_path.glob(".out.*") if ".probe-" not in p.name]
            time.sleep(0.001)
        if not staging:
            shutil.rmtree(out, ignore_errors=True)
            continue
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        if out.exists():  # renamed just before the kill: try again
            shutil.rmtree(out)
            continue
        assert proc.returncode == -signal.SIGKILL
        break
    else:
        pytest.fail("compensate was never killed while writing")
    assert not out.exists(), "a killed run must leave nothing under --out"
    # The next run is not hindered by what the killed one left beside --out.
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == EXIT_OK, done.stderr
    assert len(output_statuses(out)) == len(world.stamps(world.pre, "theodolite"))
