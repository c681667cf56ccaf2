"""Benchmark of `theodolite-comp compensate` against what rosbags alone needs for the same bag.

    python bench/bench_compensate.py [--duration S] [--repeat N] [--cache DIR] [--profile]

Simulates a mission bag (default 7200 s: 50 Hz theodolite, 100 Hz attitude,
2 x 10 Hz GPS) in a temporary directory, removed at the end (``--cache DIR``
keeps the bag there and reuses it on the next run), then measures in the
same process:

* compensate: ``theodolite-comp compensate BAG --config CFG --calibration
  CAL.json --out OUT --quiet`` (in-process `cli.main`, after the imports and
  the parser set-up are done once, untimed);
* floor: rosbags alone reading and deserializing every message of the topics
  compensate reads (``/theodolite/angles``, ``/attitude``), then serializing and
  writing one ``CompensatedAngles`` per theodolite message with dummy values,
  to the same storage (MCAP).

Runs alternate (floor, compensate, floor, ...) so that load from other
processes hits both alike; prints the best wall and CPU time of each over
--repeat runs and their ratios. The target is compensate <= 1.5 x the floor,
judged on CPU time (this process's), which the machine's other load does
not inflate; the wall-time ratio is printed beside it. ``--profile`` adds a cProfile of one
compensate run (top 25 by cumulative time).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import gc
import io
import json
import math
import pstats
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from theodolite_comp import cli
from theodolite_comp.io.bag_writing import COMPENSATED_TOPIC, COMPENSATED_TYPE
from theodolite_comp.io.interfaces import typestore
from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions
from theodolite_comp.simulation.bag_output import read_truth, write_scenario_bag
from theodolite_comp.simulation.scenario import Rates, ScenarioConfig, simulate

TARGET_RATIO = 1.5
READ_TOPICS = ("/theodolite/angles", "/attitude")  # as the simulator records them
RATES = Rates(attitude=100.0, gps=10.0, theodolite=50.0)


def make_bag(directory: Path, duration_s: float) -> Path:
    """The mission bag in `directory` (reused when it is there with the same duration)."""
    bag = directory / f"mission_{int(duration_s)}s"
    if bag.exists():
        print(f"reusing {bag}")
        return bag
    print(f"simulating a {duration_s:.0f} s mission bag in {bag} ...", flush=True)
    start = time.perf_counter()
    config = ScenarioConfig(kind="mission", duration_s=duration_s, seed=7, rates=RATES)
    summary = write_scenario_bag(simulate(config), bag)
    counts = ", ".join(f"{t} {n}" for t, n in summary.counts.items())
    print(f"  {counts} ({time.perf_counter() - start:.1f} s)")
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
    path = directory / "calibration.json"
    path.write_text(json.dumps(record.to_json_dict()), encoding="utf-8")
    return path


def floor(bag: Path, out: Path) -> int:
    """rosbags alone: read + deserialize the topics compensate reads, write the output topic."""
    store = typestore()
    header_cls = store.types["std_msgs/msg/Header"]
    time_cls = store.types["builtin_interfaces/msg/Time"]
    msg_cls = store.types[COMPENSATED_TYPE]
    stamps: list[tuple[int, int, str]] = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in READ_TOPICS]
        theodolite = {c.id for c in conns if c.topic == READ_TOPICS[0]}
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            if conn.id in theodolite:
                stamp = msg.header.stamp  # type: ignore[attr-defined]
                stamps.append((stamp.sec, stamp.nanosec, msg.target_id))  # type: ignore[attr-defined]
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(COMPENSATED_TOPIC, COMPENSATED_TYPE, typestore=store)
        for sec, nanosec, target in stamps:
            msg = msg_cls(
                header=header_cls(stamp=time_cls(sec=sec, nanosec=nanosec), frame_id="station"),
                target_id=target,
                azimuth=1.0,
                elevation=0.5,
                raw_azimuth=1.0,
                raw_elevation=0.5,
                correction_azimuth=0.0,
                correction_elevation=0.0,
                calibration_id="bench-truth",
                status=0,
            )
            writer.write(
                conn, sec * 1_000_000_000 + nanosec, store.serialize_cdr(msg, COMPENSATED_TYPE)
            )
    return len(stamps)


def compensate(bag: Path, out: Path, calibration: Path) -> int:
    """The command, in this process (stdout kept out of the report)."""
    argv = [
        "compensate",
        str(bag),
        "--config",
        str(bag / "simulation" / "theodolite_comp.yaml"),
        "--calibration",
        str(calibration),
        "--out",
        str(out),
        "--quiet",
    ]
    with contextlib.redirect_stdout(io.StringIO()):
        status = cli.main(argv)
    if status != 0:
        raise SystemExit(f"compensate exited {status}")
    return status


def timed(
    works: dict[str, Callable[[Path], object]], scratch: Path, repeat: int
) -> dict[str, tuple[float, float]]:
    """Best (wall, CPU) time of `repeat` runs of each work, alternated so load hits both alike.

    Each run writes a fresh output bag, removed afterwards. CPU time (this
    process's) does not count time lost to other processes on a shared machine.
    """
    best = {name: (math.inf, math.inf) for name in works}
    for k in range(repeat):
        for name, work in works.items():
            out = scratch / f"out_{name}_{k}"
            gc.collect()
            wall, cpu = time.perf_counter(), time.process_time()
            work(out)
            wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
            shutil.rmtree(out, ignore_errors=True)
    return best


@contextlib.contextmanager
def workspace(cache: Path | None) -> Iterator[Path]:
    """The --cache directory, or a temporary one removed at the end."""
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        yield cache
        return
    directory = Path(tempfile.mkdtemp(prefix="bench_compensate_"))
    try:
        yield directory
    finally:
        shutil.rmtree(directory, ignore_errors=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=7200.0, help="mission length, s")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each, best kept")
    parser.add_argument("--cache", type=Path, default=None, help="keep and reuse the bag here")
    parser.add_argument("--profile", action="store_true", help="cProfile one compensate run")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and args.duration > 0) or args.repeat < 1:
        parser.error("--duration must be > 0 and --repeat >= 1")
    with workspace(args.cache) as directory:
        bag = make_bag(directory, args.duration)
        calibration = calibration_file(bag, directory)
        scratch = Path(tempfile.mkdtemp(prefix="runs_", dir=directory))
        try:
            for part in bag.iterdir():  # warm the page cache for both measurements alike
                if part.is_file():
                    part.read_bytes()
            with Reader(bag) as reader:
                counts = {c.topic: c.msgcount for c in reader.connections}
            messages = sum(counts.get(t, 0) for t in READ_TOPICS)
            print(
                f"bag: {args.duration:.0f} s, {counts.get(READ_TOPICS[0], 0)} theodolite, "
                f"{counts.get(READ_TOPICS[1], 0)} attitude messages read; "
                f"{counts.get(READ_TOPICS[0], 0)} written"
            )

            def run_floor(out: Path) -> None:
                floor(bag, out)

            def run_compensate(out: Path) -> None:
                compensate(bag, out, calibration)

            # Imports and parser set-up once, untimed: both sides are measured warm.
            cli.build_parser()
            typestore()
            best = timed({"floor": run_floor, "compensate": run_compensate}, scratch, args.repeat)
            (floor_wall, floor_cpu), (comp_wall, comp_cpu) = best["floor"], best["compensate"]
            ratio_wall, ratio_cpu = comp_wall / floor_wall, comp_cpu / floor_cpu
            print(f"best of {args.repeat}, alternated        wall s    CPU s")
            print(f"floor (rosbags read+deserialize,   {floor_wall:8.2f} {floor_cpu:8.2f}")
            print("       serialize+write)")
            print(f"compensate                         {comp_wall:8.2f} {comp_cpu:8.2f}")
            print(f"ratio compensate / floor           {ratio_wall:8.2f} {ratio_cpu:8.2f}")
            verdict = "within" if ratio_cpu <= TARGET_RATIO else "ABOVE"
            print(
                f"{verdict} the {TARGET_RATIO}x target (CPU-time ratio); compensate "
                f"{1e6 * comp_wall / max(messages, 1):.1f} µs wall per message read"
            )
            if args.profile:
                profiler = cProfile.Profile()
                profiler.enable()
                compensate(bag, scratch / "out_profiled", calibration)
                profiler.disable()
                pstats.Stats(profiler, stream=sys.stdout).sort_stats("cumulative").print_stats(25)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
