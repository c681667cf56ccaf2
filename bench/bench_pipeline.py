"""The three nodes under a ship's load over DDS, beside an rclpy echo node in the same run.

A simulated pre-mission scenario is replayed in real time — attitude at
200 Hz, theodolite at 1 kHz, two GPS at 20 Hz each (``--attitude-rate``,
``--theodolite-rate``, ``--gps-rate``) — for ``--seconds`` (default 25) into the
nodes, with a calibration in force (stored in the run's own SQLite database
beforehand) and a calibration started over ``calibration/start`` a few seconds
in (warm-up 0, a 10 s window: it observes, regresses and stores while the
stream goes on). In the same run a plain rclpy echo node (TheodoliteAngles in,
CompensatedAngles out, no computation, spun as our nodes are) answers the same
measurements on ``bench/echo``.

Printed: the inputs published and the inputs each node took (its /diagnostics
``received`` counts), so every loss is located; the outputs per status; the
latency of each output (its DDS reception at the probe minus the publication
of the input it answers) p50/p99/max; CPU per process; ``uptime`` before and
after. Exit status 1 if a requirement of issue 10 is not met (a drop, an
input without exactly one output, an INVALID output, compensation p99 more than
2 ms above the echo's, a calibration not accepted).

Deployments (``--deployment``, several allowed, each its own run beside its own echo):

  node-all         ``theodolite-comp node all`` (the shipped one-command deployment)
  separate         ``theodolite-comp node fusion|calibration|compensation``, three commands
  separate-events  the same three processes, each spun by an EventsExecutor
  multithreaded, events, threads, events-threads
                   the three nodes in one process under other executors
                   (bench/pipeline_executors.py; what `node all` was chosen from)

Usage: ``python bench/bench_pipeline.py [--seconds S] [--deployment D ...]
[--compensation-extrapolation S]``
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from theodolite_comp.dds_isolation import isolate_dds

BENCH = Path(__file__).resolve().parent
ECHO_TOPIC = "bench/echo"
DEPLOYMENTS = (
    "node-all",
    "separate",
    "separate-events",
    "multithreaded",
    "events",
    "threads",
    "events-threads",
)
THEODOLITE = "theodolite/angles"
COMPENSATED = "theodolite/compensated"
CLK_TCK = os.sysconf("SC_CLK_TCK")


# --- the echo node (its own process) ------------------------------------------------------
def echo_main(argv: list[str]) -> int:
    """An rclpy echo node spun like our nodes: TheodoliteAngles in, CompensatedAngles out."""
    from rclpy.node import Node

    from theodolite_comp.nodes.qos import output_qos, sensor_qos
    from theodolite_comp.nodes.ros_support import run_node
    from theodolite_comp_msgs.msg import CompensatedAngles, TheodoliteAngles

    class Echo(Node):
        def __init__(self) -> None:
            super().__init__("bench_echo")
            self.pub = self.create_publisher(CompensatedAngles, ECHO_TOPIC, output_qos(1000))
            self.create_subscription(TheodoliteAngles, THEODOLITE, self.on_msg, sensor_qos(1000))

        def on_msg(self, msg: Any) -> None:
            out = CompensatedAngles(
                target_id=msg.target_id, azimuth=msg.azimuth, elevation=msg.elevation
            )
            out.header = msg.header
            self.pub.publish(out)

    return run_node(Echo, argv)


# --- processes and their CPU ------------------------------------------------------------
def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        tree.setdefault(int(fields[1]), []).append(int(entry.name))
    return tree


def process_tree(pid: int) -> list[int]:
    """The process and all its descendants."""
    tree = _children()
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(tree.get(p, []))
    return out


def cpu_seconds(pid: int) -> float:
    """User + system CPU of a process (all its threads), s; NaN once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return math.nan
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def process_label(pid: int) -> str:
    """A short name of a process: ``node all``, ``node fusion``, ``pipeline_executors.py events``."""
    try:
        argv = [a.decode() for a in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0") if a]
    except OSError:
        return str(pid)
    names = [Path(a).name for a in argv]
    if "-m" in names:  # python -m theodolite_comp.nodes.fusion_node: a node of `node all`
        return names[names.index("-m") + 1].rsplit(".", 1)[-1]
    for marker in ("node", "pipeline_executors.py"):
        if marker in names:
            i = names.index(marker)
            return " ".join(names[i : i + 3]).replace(" --ros-args", "")
    return " ".join(names[:2])


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


# --- one run -------------------------------------------------------------------------------
@dataclass(frozen=True)
class Options:
    seconds: float
    attitude_rate: float
    theodolite_rate: float
    gps_rate: float
    calibrate_at: float
    observation: float
    extrapolation: float
    seed: int


def _commands(deployment: str, ros_args: list[str]) -> list[list[str]]:
    exe = str(Path(sys.executable).with_name("theodolite-comp"))
    if deployment == "node-all":
        return [[exe, "node", "all", *ros_args]]
    nodes = ("fusion", "calibration", "compensation")
    if deployment == "separate":
        return [[exe, "node", n, *ros_args] for n in nodes]
    if deployment == "separate-events":
        script = str(BENCH / "pipeline_executors.py")
        return [[sys.executable, script, "events", n, *ros_args] for n in nodes]
    return [[sys.executable, str(BENCH / "pipeline_executors.py"), deployment, *ros_args]]


def _store_in_force(url: str) -> str:
    from theodolite_comp.database import RegressionDatabase
    from theodolite_comp.method.angles import ARCSEC
    from theodolite_comp.procedure.calibration_record import CalibrationRecord, Conditions

    record = CalibrationRecord(
        calibration_id="bench-in-force",
        decision="accepted",
        err_roll=10 * ARCSEC,
        err_pitch=-6 * ARCSEC,
        err_heading=30 * ARCSEC,
        fusion_roll=0.5,
        fusion_pitch=0.5,
        sea_state_ks=0.8,
        rms_azimuth_before=30 * ARCSEC,
        rms_elevation_before=20 * ARCSEC,
        rms_azimuth_after=5 * ARCSEC,
        rms_elevation_after=3 * ARCSEC,
        samples=500,
        message="stored by bench_pipeline.py",
        stamp_ns=time.time_ns(),
        conditions=Conditions(ks=0.8),
    )
    with RegressionDatabase(url) as db:
        db.store(record)
    return record.calibration_id


def run(deployment: str, opts: Options, workdir: Path) -> dict[str, Any]:
    """One fed run of a deployment beside the echo node; the figures."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    from theodolite_comp.method.compensation import COMPENSATED as OK
    from theodolite_comp.method.compensation import INVALID, UNCOMPENSATED
    from theodolite_comp.simulation.bag_output import write_parameters
    from theodolite_comp.simulation.live import ScenarioPublisher
    from theodolite_comp.simulation.pipeline_probe import (
        NODE_NAMES,
        PipelineProbe,
        feed_and_follow,
    )
    from theodolite_comp.simulation.scenario import Rates, simulate

    statuses = {OK: "compensated", UNCOMPENSATED: "uncompensated", INVALID: "invalid"}
    scenario = simulate(
        kind="pre_mission",
        sea_state=3,
        duration_s=opts.seconds,
        rates=Rates(
            attitude=opts.attitude_rate, gps=opts.gps_rate, theodolite=opts.theodolite_rate
        ),
        dwell_s=1.5,  # every target within the calibration's window
        slew_s=0.0,  # measurements all the time: a steady 1 kHz
        seed=opts.seed,
    )
    params = workdir / f"{deployment}.yaml"
    write_parameters(scenario, params)
    database = workdir / f"{deployment}.db"
    database.unlink(missing_ok=True)  # a run of its own: only the calibration stored here
    url = f"sqlite:///{database}"
    in_force = _store_in_force(url)
    ros_args = ["--ros-args", "--params-file", str(params), "-p", f"database_url:={url}"]
    if opts.extrapolation > 0:
        ros_args += ["-p", f"compensation_node:max_extrapolation_s:={opts.extrapolation}"]
    logs = [open(workdir / f"{deployment}-{k}.log", "w") for k in range(4)]  # noqa: SIM115
    launched = time.monotonic()
    procs = [
        subprocess.Popen(cmd, stdout=logs[k], stderr=subprocess.STDOUT, cwd=workdir)
        for k, cmd in enumerate(_commands(deployment, ros_args))
    ]
    echo = subprocess.Popen(
        [sys.executable, __file__, "--serve-echo"], stdout=logs[3], stderr=subprocess.STDOUT
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    probe = PipelineProbe(context, compensated_topics=(COMPENSATED, ECHO_TOPIC))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    publisher = ScenarioPublisher(
        scenario, context=context, restamp=True, depth=1000, record_publication=True
    )
    try:
        ready = _wait_until(
            executor,
            lambda: (
                set(NODE_NAMES) <= set(probe.nodes)
                and probe.nodes["compensation_node"].values.get("calibration in force") == in_force
                and probe.service_ready()
            ),
            60.0,
        )
        if not ready:
            raise RuntimeError(f"nodes not ready in 60 s (seen: {sorted(probe.nodes)})")
        ready_s = time.monotonic() - launched
        if not publisher.wait_for_subscribers(2, 20.0):
            raise RuntimeError("the nodes' subscriptions were not matched in 20 s")
        pids = [p for proc in procs for p in process_tree(proc.pid)] + [echo.pid, os.getpid()]
        labels = {p: process_label(p) for p in pids}
        load_before = uptime()
        cpu0 = {p: cpu_seconds(p) for p in pids}
        t0 = time.monotonic()
        timeline = feed_and_follow(
            probe,
            publisher,
            executor,
            calibrate_at_s=opts.calibrate_at,
            calibration=(0.0, opts.observation, 1),
        )
        feed_s = timeline.published - timeline.started
        cpu1 = {p: cpu_seconds(p) for p in pids}
        elapsed = time.monotonic() - t0
        load_after = uptime()
        # The calibration's outcome may come after the stream: wait for it (bounded).
        session = getattr(timeline.calibration_response, "calibration_id", "")
        _wait_until(
            executor,
            lambda: any(r.calibration_id.startswith(session + "-") for r in probe.results),
            30.0,
        )
    finally:
        publisher.close()
        for proc in [*procs, echo]:
            proc.send_signal(signal.SIGINT)
        for proc in [*procs, echo]:
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        executor.shutdown()
        probe.close()
        try_shutdown(context=context)
        for log in logs:
            log.close()

    sent = {t: publisher.counts[t] for t in publisher.counts}
    sent_stamps = publisher.stamps_ns(THEODOLITE)
    published = publisher.publication_ns(THEODOLITE)
    rows = []
    for topic, label in ((COMPENSATED, "compensation_node"), (ECHO_TOPIC, "rclpy echo node")):
        log = probe.outputs[topic]
        lat = log.latencies_ms(sent_stamps, published) if len(log) else np.zeros(0)
        rows.append(
            {
                "label": label,
                "topic": topic,
                "outputs": len(log),
                "duplicates": log.duplicates(),
                "statuses": log.status_counts(statuses),
                "latency": _percentiles(lat),
            }
        )
    states = probe.ship_state
    att_lat = states.latencies_ms(
        publisher.stamps_ns("attitude"), publisher.publication_ns("attitude"), strict=False
    )
    rows.append(
        {
            "label": "fusion_node",
            "topic": "ship_state",
            "outputs": len(states),
            "duplicates": states.duplicates(),
            "statuses": states.status_counts({1: "valid", 0: "invalid"}),
            "latency": _percentiles(att_lat),
        }
    )
    inputs = []
    for node, topics in (
        ("fusion_node", (("attitude", "attitude"), ("gps1", "gps1/fix"), ("gps2", "gps2/fix"))),
        (
            "calibration_node",
            (
                ("theodolite", THEODOLITE),
                ("attitude", "attitude"),
                ("gps1", "gps1/fix"),
                ("gps2", "gps2/fix"),
            ),
        ),
        ("compensation_node", (("theodolite", THEODOLITE), ("ship_state", None))),
    ):
        for key, topic in topics:
            if topic is None:  # ship_state: what the probe got between the same two instants
                since = timeline.nodes_before["compensation_node"].stamp_ns
                until = probe.nodes["compensation_node"].stamp_ns
                expected = sum(1 for r in states.received_ns if since < r <= until)
            else:
                expected = sent[topic]
            inputs.append((node, key, expected, timeline.received(probe, node, f"{key} received")))
    cpu = []
    for p in pids:
        used = cpu1[p] - cpu0[p]
        label = "bench (feeder, probe)" if p == os.getpid() else labels[p]
        if p == echo.pid:
            label = "rclpy echo node"
        cpu.append((label, p, 100.0 * used / elapsed))
    comp = probe.outputs[COMPENSATED]
    new_ids = sorted({c for c in comp.calibration_id if c and c != in_force})
    result = next(
        (r for r in probe.results if session and r.calibration_id.startswith(session + "-")), None
    )
    return {
        "deployment": deployment,
        "ready_s": ready_s,
        "feed_s": feed_s,
        "sent": sent,
        "inputs": inputs,
        "rows": rows,
        "cpu": cpu,
        "load_before": load_before,
        "load_after": load_after,
        "in_force": in_force,
        "calibration": {
            "called_at_s": timeline.calibration_called - timeline.started,
            "accepted": bool(getattr(timeline.calibration_response, "accepted", False)),
            "result": (result.decision, result.calibration_id, result.samples) if result else None,
            "new_ids_in_outputs": new_ids,
            "first_new_output_s": _first_new_output_s(comp, in_force, sent_stamps),
            "invalid": {
                k: v
                for k, v in probe.nodes["compensation_node"].values.items()
                if k.startswith("invalid: ")
            },
            "last_state": (probe.states[-1].state, probe.states[-1].message)
            if probe.states
            else None,
        },
    }


def _first_new_output_s(comp: Any, in_force: str, sent_stamps: np.ndarray) -> float:
    ids = np.array(comp.calibration_id)
    later = np.flatnonzero((ids != in_force) & (ids != ""))
    if not later.size or not sent_stamps.size:
        return math.nan
    return (comp.stamp_ns[int(later[0])] - int(sent_stamps[0])) * 1e-9


def _percentiles(lat: np.ndarray) -> tuple[float, float, float]:
    if not lat.size:
        return (math.nan, math.nan, math.nan)
    return (
        float(np.percentile(lat, 50)),
        float(np.percentile(lat, 99)),
        float(lat.max()),
    )


def _wait_until(executor: Any, done: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return bool(done())


# --- the report ----------------------------------------------------------------------------
def report(r: dict[str, Any], opts: Options) -> list[str]:
    """Print one run; return the requirements it misses."""
    print(
        f"\n=== deployment {r['deployment']}: {opts.attitude_rate:g} Hz attitude, "
        f"{opts.theodolite_rate:g} Hz theodolite, 2 x {opts.gps_rate:g} Hz GPS for "
        f"{r['feed_s']:.1f} s (nodes ready {r['ready_s']:.1f} s after launch)"
    )
    print(f"load before: {r['load_before']}")
    print(f"load after:  {r['load_after']}")
    print(f"{'node':<19}{'input':<12}{'published':>10}{'received':>10}{'dropped':>9}")
    misses = []
    for node, key, expected, got in r["inputs"]:
        dropped = expected - got if got >= 0 else expected
        print(f"{node:<19}{key:<12}{expected:>10}{got:>10}{dropped:>9}")
        if dropped:
            misses.append(f"{node} dropped {dropped} {key} input(s)")
    print(
        f"{'output of':<19}{'topic':<24}{'outputs':>8}{'per input':>10}  {'statuses':<44}"
        f"{'p50 ms':>8}{'p99 ms':>8}{'max ms':>8}"
    )
    theo = r["sent"][THEODOLITE]
    att = r["sent"]["attitude"]
    for row in r["rows"]:
        n_in = att if row["topic"] == "ship_state" else theo
        status = ", ".join(f"{k} {v}" for k, v in row["statuses"].items())
        p50, p99, pmax = row["latency"]
        print(
            f"{row['label']:<19}{row['topic']:<24}{row['outputs']:>8}"
            f"{row['outputs'] / max(n_in, 1):>10.4f}  {status:<44}{p50:>8.2f}{p99:>8.2f}{pmax:>8.2f}"
        )
    comp, echo = r["rows"][0], r["rows"][1]
    if comp["outputs"] != theo or comp["duplicates"]:
        misses.append(
            f"compensation: {comp['outputs']} outputs ({comp['duplicates']} repeated) "
            f"for {theo} measurements"
        )
    if comp["statuses"]["invalid"]:
        reasons = "; ".join(f"{k[9:]}: {v}" for k, v in r["calibration"]["invalid"].items())
        misses.append(f"compensation: {comp['statuses']['invalid']} INVALID outputs ({reasons})")
    if comp["statuses"]["compensated"] != theo:
        misses.append(f"compensation: {comp['statuses']['compensated']} of {theo} COMPENSATED")
    gap = comp["latency"][1] - echo["latency"][1]
    print(f"compensation p99 - echo p99: {gap:+.2f} ms (requirement: at most +2 ms)")
    if not gap <= 2.0:
        misses.append(f"compensation p99 {gap:+.2f} ms from the echo's")
    print(f"{'process':<36}{'pid':>8}{'CPU %':>8}")
    for label, pid, pct in r["cpu"]:
        print(f"{label:<36}{pid:>8}{pct:>8.1f}")
    c = r["calibration"]
    outcome = "none"
    if c["result"] is not None:
        decision, calibration_id, samples = c["result"]
        outcome = f"{decision} {calibration_id} ({samples} samples)"
    print(
        f"calibration/start at {c['called_at_s']:.1f} s: "
        f"{'accepted' if c['accepted'] else 'REFUSED'}; outcome {outcome}; "
        f"outputs under a new calibration from {c['first_new_output_s']:.1f} s: "
        f"{', '.join(c['new_ids_in_outputs']) or 'none'}"
    )
    if not c["accepted"] or c["result"] is None or c["result"][0] != "accepted":
        misses.append(f"the calibration started mid-stream was not accepted: {c['last_state']}")
    return misses


def main() -> int:
    if "--serve-echo" in sys.argv:
        return echo_main([a for a in sys.argv if a != "--serve-echo"])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=25.0)
    parser.add_argument("--attitude-rate", type=float, default=200.0)
    parser.add_argument("--theodolite-rate", type=float, default=1000.0)
    parser.add_argument("--gps-rate", type=float, default=20.0)
    parser.add_argument("--calibrate-at", type=float, default=3.0, help="s into the stream")
    parser.add_argument("--observation", type=float, default=10.0, help="its window, s")
    parser.add_argument(
        "--compensation-extrapolation",
        type=float,
        default=0.0,
        metavar="S",
        help="compensation_node max_extrapolation_s (0: wait for the bracketing attitude)",
    )
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument(
        "--workdir", type=Path, help="keep the parameter files, databases and node logs here"
    )
    parser.add_argument(
        "--deployment", action="append", choices=DEPLOYMENTS, help="default: node-all"
    )
    args = parser.parse_args()
    opts = Options(
        seconds=args.seconds,
        attitude_rate=args.attitude_rate,
        theodolite_rate=args.theodolite_rate,
        gps_rate=args.gps_rate,
        calibrate_at=args.calibrate_at,
        observation=args.observation,
        extrapolation=args.compensation_extrapolation,
        seed=args.seed,
    )
    domain = isolate_dds()  # the children inherit it: every process of the run shares it
    print(
        f"ROS_DOMAIN_ID={domain}, ROS_AUTOMATIC_DISCOVERY_RANGE="
        f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}; {os.cpu_count()} CPUs"
    )
    failed = False
    with tempfile.TemporaryDirectory(prefix="bench_pipeline_") as tmp:
        workdir = args.workdir or Path(tmp)
        workdir.mkdir(parents=True, exist_ok=True)
        for deployment in args.deployment or ["node-all"]:
            misses = report(run(deployment, opts, workdir), opts)
            for m in misses:
                print(f"NOT MET: {m}")
            failed = failed or bool(misses)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
