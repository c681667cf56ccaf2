"""Benchmark of `compensate` and `regress` against rosbags alone, side by side in one run.

    python bench/bench_offline_tools.py [--duration S] [--repeat N]
        [--memory-durations S,S...] [--cache DIR] [--profile] [--skip-speed]

Simulates (once; ``--cache DIR`` keeps and reuses them) a mission bag of
--duration s (default 7200: 50 Hz theodolite, 100 Hz attitude, 2 x 10 Hz GPS)
for `compensate`, and a pre-mission bag of the same length and rates for
`regress` (the mission bag has no cooperative target, so regress would have
nothing to fit). Then, in this process, alternated run by run so that load
from other processes hits all alike, best of --repeat:

* raw read: rosbags' Reader yielding the raw records of the topics the tool
  reads, nothing decoded: the I/O limit of reading;
* raw I/O (compensate only): the raw read plus the package's BagWriter writing
  one record of the output's size per theodolite message: the tool's I/O limit;
* floor: the naive rosbags loop: read + deserialize every message of those
  topics; for compensate also serialize + write one CompensatedAngles per
  theodolite message;
* the tool: ``theodolite-comp compensate|regress ... --quiet`` (cli.main,
  imports and parser set-up done once, untimed).

Prints wall and CPU time (this process's) of each and the ratios tool/floor
(goal <= 0.5, judged on CPU time, which other processes' load does not
inflate) and tool/raw read. Peak memory: each tool once in a child process on
the --duration bags and on bags of each --memory-durations length (default
21600,86400: 6 h and 24 h; empty skips), peak RSS (VmHWM) beside the RSS of a
child that only imports, side by side per length, with the slope per hour
(least squares over the lengths) and the ratio of the longest to the
--duration figure, above the imports. ``--profile`` adds a cProfile of one run
of each tool (top 20, cumulative); ``--skip-speed`` measures memory only.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import gc
import io
import json
import math
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from theodolite_comp import cli
from theodolite_comp.io.bag_files import BagWriter
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, COMPENSATED_TYPE
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.simulation.bag_output import read_truth, write_scenario_bag
from theodolite_comp.simulation.scenario import Rates, ScenarioConfig, simulate

GOAL = 0.5
RATES = Rates(attitude=100.0, gps=10.0, theodolite=50.0)
THEODOLITE = "/theodolite/angles"
#: compensate reads the GPS too: the in-mission estimate needs the station's heave.
COMPENSATE_TOPICS = (THEODOLITE, "/attitude", "/gps1/fix", "/gps2/fix")
REGRESS_TOPICS = COMPENSATE_TOPICS


def make_bag(directory: Path, kind: str, duration_s: float) -> Path:
    """The simulated bag in `directory` (reused when it is there)."""
    bag = directory / f"{kind}_{int(duration_s)}s"
    if bag.exists():
        print(f"reusing {bag}")
        return bag
    print(f"simulating a {duration_s:.0f} s {kind} bag in {bag} ...", flush=True)
    start = time.perf_counter()
    config = ScenarioConfig(kind=kind, duration_s=duration_s, seed=7, rates=RATES)
    summary = write_scenario_bag(simulate(config), bag)
    counts = ", ".join(f"{t} {n}" for t, n in summary.counts.items())
    print(f"  {counts} ({time.perf_counter() - start:.1f} s)", flush=True)
    return bag


def calibration_file(bag: Path, directory: Path) -> Path:
    """A result JSON with the scenario's true mean error (what compensate applies)."""
    doc, _ = read_truth(bag)
    err = doc["truth"]["mean_error"]
    record = CalibrationRecord(
        calibration_id="bench-truth",
        decision="accepted",
        err_roll=err[0],
        err_pitch=err[1],
        err_heading=err[2],
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=math.nan,
        rms_azimuth_before=math.nan,
        rms_elevation_before=math.nan,
        rms_azimuth_after=math.nan,
        rms_elevation_after=math.nan,
        samples=0,
        message="benchmark: the injected mean error",
        stamp_ns=time.time_ns(),
        conditions=Conditions(source="mission"),
    )
    path = directory / f"calibration_{bag.name}.json"
    path.write_text(json.dumps(record.to_json_dict()), encoding="utf-8")
    return path


def raw_read(bag: Path, topics: tuple[str, ...]) -> list[tuple[int, int]]:
    """rosbags alone, reading the raw records; (stamp, size) of the theodolite ones."""
    kept: list[tuple[int, int]] = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        theodolite = {c.id for c in conns if c.topic == THEODOLITE}
        for conn, timestamp, raw in reader.messages(connections=conns):
            if conn.id in theodolite:
                kept.append((timestamp, len(raw)))
    return kept


def compensated_messages() -> Callable[[int, str], object]:
    """Builder of CompensatedAngles as compensate writes them (dummy angles), classes found once.

    float64 fields of the definition not named here (e.g. standard deviations) are 0.0.
    """
    store = typestore()
    header_cls = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    msg_cls = store.types[COMPENSATED_TYPE]
    fixed: dict[str, Any] = {
        "azimuth": 1.0,
        "elevation": 0.5,
        "raw_azimuth": 1.0,
        "raw_elevation": 0.5,
        "calibration_id": "bench-truth",
        "status": 0,
    }
    for name, desc in store.get_msgdef(COMPENSATED_TYPE).fields:
        if desc[1] == ("float64", 0):
            fixed.setdefault(name, 0.0)

    def build(stamp_ns: int, target_id: str) -> object:
        sec, nanosec = divmod(stamp_ns, 1_000_000_000)
        return msg_cls(
            header=header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id="station"),
            target_id=target_id,
            **fixed,
        )

    return build


def raw_io(bag: Path, out: Path) -> None:
    """The raw read, plus one raw record per theodolite record, written by the tool's writer.

    The mission target id is "" throughout, so every record compensate writes
    has the size of this one; the same bytes object is written each time, by
    :class:`BagWriter` (whatever storage it uses: the tool's I/O limit).
    """
    record = bytes(typestore().serialize_cdr(compensated_messages()(0, ""), COMPENSATED_TYPE))
    kept = raw_read(bag, COMPENSATE_TOPICS)
    with BagWriter(out) as writer:
        writer.write_raw_many(
            COMPENSATED_TOPIC, COMPENSATED_TYPE, [t for t, _ in kept], [record] * len(kept)
        )


def floor_compensate(bag: Path, out: Path) -> None:
    """Naive rosbags loop: read + deserialize the topics compensate reads, write the output."""
    store = typestore()
    stamps: list[tuple[int, str]] = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in COMPENSATE_TOPICS]
        theodolite = {c.id for c in conns if c.topic == THEODOLITE}
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.id in theodolite:
                stamp = msg.header.stamp  # type: ignore[attr-defined]
                stamp_ns = stamp.sec * 1_000_000_000 + stamp.nanosec
                stamps.append((stamp_ns, msg.target_id))  # type: ignore[attr-defined]
    build = compensated_messages()
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(COMPENSATED_TOPIC, COMPENSATED_TYPE, typestore=store)
        for stamp_ns, target in stamps:
            msg = build(stamp_ns, target)
            writer.write(conn, stamp_ns, store.serialize_cdr(msg, COMPENSATED_TYPE))


def floor_regress(bag: Path) -> None:
    """Naive rosbags loop: read + deserialize every message of the topics regress reads."""
    store = typestore()
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in REGRESS_TOPICS]
        for conn, _, raw in reader.messages(connections=conns):
            store.deserialize_cdr(raw, conn.msgtype)


def compensate_argv(bag: Path, out: Path, calibration: Path) -> list[str]:
    config = bag / "simulation" / "theodolite_comp.yaml"
    return [
        "compensate",
        str(bag),
        "--config",
        str(config),
        "--calibration",
        str(calibration),
        "--out",
        str(out),
        "--quiet",
    ]


def regress_argv(bag: Path) -> list[str]:
    config = bag / "simulation" / "theodolite_comp.yaml"
    return ["regress", str(bag), "--config", str(config), "--no-store", "--quiet"]


def run_cli(argv: list[str]) -> None:
    """The command, in this process (its report kept out of ours)."""
    with contextlib.redirect_stdout(io.StringIO()):
        status = cli.main(argv)
    if status != 0:
        raise SystemExit(f"{argv[0]} exited {status}")


Work = Callable[[Path], object]


def timed(works: dict[str, Work], scratch: Path, repeat: int) -> dict[str, tuple[float, float]]:
    """Best (wall, CPU) of `repeat` runs of each work, alternated; outputs removed after each."""
    best = {name: (math.inf, math.inf) for name in works}
    for k in range(repeat):
        for name, work in works.items():
            out = scratch / f"out_{name.replace(' ', '_')}_{k}"
            gc.collect()
            wall, cpu = time.perf_counter(), time.process_time()
            work(out)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
            shutil.rmtree(out, ignore_errors=True)
    return best


def report(tool: str, best: dict[str, tuple[float, float]], messages: int) -> None:
    """The table of one tool, its ratios to the floor and to the raw read."""
    print(f"\n{tool}: {messages} messages read                 wall s    CPU s")
    for name, (wall, cpu) in best.items():
        print(f"  {name:<42} {wall:8.2f} {cpu:8.2f}")
    wall, cpu = best[tool]
    for ref in (n for n in best if n != tool):
        ref_wall, ref_cpu = best[ref]
        print(f"  ratio {tool} / {ref:<31} {wall / ref_wall:8.2f} {cpu / ref_cpu:8.2f}")
    floor_cpu = best["floor"][1]
    verdict = "within" if cpu / floor_cpu <= GOAL else "ABOVE"
    print(
        f"  {verdict} the {GOAL}x goal (CPU-time ratio to the floor); {tool} "
        f"{1e6 * wall / max(messages, 1):.2f} µs wall per message read"
    )


@dataclass(frozen=True)
class Peak:
    rss_mib: float
    wall_s: float


#: Run in the child after its work: its own peak RSS (VmHWM, reset by exec, unlike
#: ru_maxrss, which would count the pages of this process it was forked from).
_REPORT_PEAK = """
def _peak():
    with open('/proc/self/status') as status:
        for line in status:
            if line.startswith('VmHWM:'):
                print(int(line.split()[1]), file=sys.stderr)
"""


def child_peak(code: str) -> Peak:
    """Peak RSS of a child Python running `code`, and its wall time."""
    script = f"import sys\n{_REPORT_PEAK}\ntry:\n    {code}\nfinally:\n    _peak()\n"
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", script],
        check=False,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    wall = time.perf_counter() - start
    lines = done.stderr.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise SystemExit(f"child exited {done.returncode}: {done.stderr}")
    return Peak(int(lines[-1]) / 1024.0, wall)  # VmHWM is in KiB


def cli_child(argv: list[str]) -> str:
    return f"from theodolite_comp import cli; status = cli.main({argv!r}); assert status == 0"


@contextlib.contextmanager
def workspace(cache: Path | None) -> Iterator[Path]:
    """The --cache directory, or a temporary one removed at the end."""
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        yield cache
        return
    directory = Path(tempfile.mkdtemp(prefix="bench_offline_tools_"))
    try:
        yield directory
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def warm(bag: Path) -> None:
    """Read the bag's files once, so that every measurement finds them in the page cache."""
    for part in bag.iterdir():
        if part.is_file():
            part.read_bytes()


def counts(bag: Path) -> dict[str, int]:
    with Reader(bag) as reader:
        return {c.topic: c.msgcount for c in reader.connections}


def speed(directory: Path, scratch: Path, duration: float, repeat: int, profile: bool) -> None:
    """Time both tools side by side with rosbags alone on the --duration bags."""
    mission = make_bag(directory, "mission", duration)
    pre_mission = make_bag(directory, "pre_mission", duration)
    calibration = calibration_file(mission, directory)
    for bag in (mission, pre_mission):
        warm(bag)
    cli.build_parser()
    typestore()
    n_mission, n_pre = counts(mission), counts(pre_mission)
    print(
        f"mission bag: {n_mission[THEODOLITE]} theodolite, {n_mission['/attitude']} attitude; "
        f"pre-mission bag: {n_pre[THEODOLITE]} theodolite, {n_pre['/attitude']} attitude, "
        f"{n_pre['/gps1/fix']} + {n_pre['/gps2/fix']} GPS"
    )
    compensate_works: dict[str, Work] = {
        "raw read": lambda _: raw_read(mission, COMPENSATE_TOPICS),
        "raw I/O (raw read + raw write)": lambda out: raw_io(mission, out),
        "floor": lambda out: floor_compensate(mission, out),
        "compensate": lambda out: run_cli(compensate_argv(mission, out, calibration)),
    }
    regress_works: dict[str, Work] = {
        "raw read": lambda _: raw_read(pre_mission, REGRESS_TOPICS),
        "floor": lambda _: floor_regress(pre_mission),
        "regress": lambda _: run_cli(regress_argv(pre_mission)),
    }
    print(f"load before: {os.getloadavg()[0]:.2f} (1-min average, {os.cpu_count()} CPUs)")
    best_compensate = timed(compensate_works, scratch, repeat)
    best_regress = timed(regress_works, scratch, repeat)
    print(f"best of {repeat} runs each, alternated; load after: {os.getloadavg()[0]:.2f}")
    report("compensate", best_compensate, sum(n_mission[t] for t in COMPENSATE_TOPICS))
    report("regress", best_regress, sum(n_pre[t] for t in REGRESS_TOPICS))
    if profile:
        for argv in (
            compensate_argv(mission, scratch / "out_profiled", calibration),
            regress_argv(pre_mission),
        ):
            profiler = cProfile.Profile()
            profiler.enable()
            run_cli(argv)
            profiler.disable()
            print(f"\nprofile of {argv[0]}:")
            pstats.Stats(profiler, stream=sys.stdout).sort_stats("cumulative").print_stats(20)
            shutil.rmtree(scratch / "out_profiled", ignore_errors=True)


def memory(directory: Path, scratch: Path, durations: list[float]) -> None:
    """Peak RSS of each tool in a child process, per bag length, then side by side."""
    base = child_peak("from theodolite_comp import cli; cli.build_parser()")
    print(f"\npeak RSS (child processes; imports alone: {base.rss_mib:.0f} MiB)")
    print("  bag        tool         messages   peak MiB   above imports   wall s")
    above: dict[str, list[tuple[float, float]]] = {"compensate": [], "regress": []}
    for duration in durations:
        mission = make_bag(directory, "mission", duration)
        pre_mission = make_bag(directory, "pre_mission", duration)
        calibration = calibration_file(mission, directory)
        runs = {
            "compensate": (mission, compensate_argv(mission, scratch / "out_mem", calibration)),
            "regress": (pre_mission, regress_argv(pre_mission)),
        }
        for tool, (bag, argv) in runs.items():
            topics = COMPENSATE_TOPICS if tool == "compensate" else REGRESS_TOPICS
            n = sum(counts(bag).get(t, 0) for t in topics)
            peak = child_peak(cli_child(argv))
            shutil.rmtree(scratch / "out_mem", ignore_errors=True)
            above[tool].append((duration / 3600.0, peak.rss_mib - base.rss_mib))
            print(
                f"  {duration / 3600:4.0f} h     {tool:<12} {n:9d} {peak.rss_mib:10.0f} "
                f"{peak.rss_mib - base.rss_mib:15.0f} {peak.wall_s:8.1f}",
                flush=True,
            )
    print_memory_table(above)


def print_memory_table(above: dict[str, list[tuple[float, float]]]) -> None:
    """Peak RSS above the imports per bag length side by side, the slope per hour and the
    ratio of the longest bag's figure to the first's."""
    hours = [h for h, _ in next(iter(above.values()))]
    head = "".join(f"{h:>9.0f} h" for h in hours)
    print(f"\npeak RSS above the imports, MiB\n  tool        {head}   MiB per hour   last / first")
    for tool, points in above.items():
        x = [h for h, _ in points]
        y = [v for _, v in points]
        slope = _slope(x, y)
        ratio = y[-1] / y[0] if y[0] > 0 else math.nan
        cells = "".join(f"{v:11.0f}" for v in y)
        print(f"  {tool:<12}{cells} {slope:14.1f} {ratio:14.2f}")


def _slope(x: list[float], y: list[float]) -> float:
    """The least-squares slope of y on x (NaN for fewer than two distinct x)."""
    n = len(x)
    mx, my = sum(x) / n, sum(y) / n
    sxx = sum((a - mx) ** 2 for a in x)
    if sxx == 0.0:
        return math.nan
    return sum((a - mx) * (b - my) for a, b in zip(x, y, strict=True)) / sxx


def _durations(text: str) -> list[float]:
    """--memory-durations: seconds, comma-separated (empty: none)."""
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected seconds separated by commas, got {text!r}"
        ) from None
    if not all(math.isfinite(v) and v > 0 for v in values):
        msg = f"expected lengths > 0 s, got {text!r}"
        raise argparse.ArgumentTypeError(msg)
    return values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=7200.0, help="bag length, s")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each, best kept")
    parser.add_argument(
        "--memory-durations",
        type=_durations,
        default=[21600.0, 86400.0],
        metavar="S,S...",
        help="lengths of the longer bags for peak memory, s (default 21600,86400; '': only "
        "the --duration bags)",
    )
    parser.add_argument("--cache", type=Path, default=None, help="keep and reuse the bags here")
    parser.add_argument("--profile", action="store_true", help="cProfile one run of each tool")
    parser.add_argument("--skip-speed", action="store_true", help="measure the memory only")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0) or args.repeat < 1:
        parser.error("--duration must be > 0 and --repeat >= 1")
    with workspace(args.cache) as directory:
        scratch = Path(tempfile.mkdtemp(prefix="runs_", dir=directory))
        try:
            if not args.skip_speed:
                speed(directory, scratch, args.duration, args.repeat, args.profile)
            durations = sorted({args.duration, *args.memory_durations})
            memory(directory, scratch, durations)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
