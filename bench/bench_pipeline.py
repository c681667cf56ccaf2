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
of the input it answers) p50/p99/max; CPU per process from the first message
until every output is in, as % of a core and as µs per input message (the
theodolite, attitude and GPS messages the process takes; the echo's: per
measurement), the three nodes' sum against the budget of half a core; ``uptime``
before and after. ``--load N ...``: a run each beside N busy processes
(:mod:`theodolite_comp.simulation.busy_load`), the feeder and probe raised 5
nice levels above the nodes (when the user may: root or CAP_SYS_NICE) so that
what is short is the nodes'. Exit status 1 if a requirement of issues 10 and 23
is not met (a drop, an
input without exactly one output, an INVALID output, compensation p99 more than
2 ms above the echo's in the answering mode (``max_extrapolation_s`` > 0; the
waiting mode waits for the attitude sample after each measurement, and under a
calibration with motion terms in rates for the rates' window: its latency is
printed, per calibration in force), a calibration not accepted, the three
nodes over half a core, a node's CPU per input message above the echo's).

Deployments (``--deployment``, several allowed, each its own run beside its own echo):

  node-all         ``theodolite-comp node all`` (the shipped one-command deployment)
  separate         ``theodolite-comp node fusion|calibration|compensation``, three commands
  separate-events  the same three processes, each spun by an EventsExecutor
  multithreaded, events, threads, events-threads
                   the three nodes in one process under other executors
                   (bench/pipeline_executors.py; what `node all` was chosen from)

Usage: ``python bench/bench_pipeline.py [--seconds S] [--deployment D ...]
[--compensation-extrapolation S ...] [--load N ...]``
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from theodolite_comp.dds_isolation import isolate_dds
from theodolite_comp.simulation.busy_load import busy_processes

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
    """A short name of a process: ``node all``, ``fusion_node``, ``pipeline_executors.py ...``."""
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
    load: int = 0


def _commands(deployment: str) -> Any:
    from theodolite_comp.simulation.load_run import node_commands

    if deployment in ("node-all", "separate"):
        return node_commands(deployment)
    script = str(BENCH / "pipeline_executors.py")
    if deployment == "separate-events":
        nodes = ("fusion", "calibration", "compensation")
        return lambda ros_args: [[sys.executable, script, "events", n, *ros_args] for n in nodes]
    return lambda ros_args: [[sys.executable, script, deployment, *ros_args]]


def run(deployment: str, opts: Options, workdir: Path) -> dict[str, Any]:
    """One fed run of a deployment beside the echo node; the figures."""
    from theodolite_comp.method.compensation import COMPENSATED as OK
    from theodolite_comp.method.compensation import INVALID, UNCOMPENSATED
    from theodolite_comp.simulation.load_run import LoadRun, load_scenario
    from theodolite_comp.simulation.scenario import Rates

    statuses = {OK: "compensated", UNCOMPENSATED: "uncompensated", INVALID: "invalid"}
    scenario = load_scenario(
        opts.seconds,
        rates=Rates(
            attitude=opts.attitude_rate, gps=opts.gps_rate, theodolite=opts.theodolite_rate
        ),
        seed=opts.seed,
    )
    parameters = []
    if opts.extrapolation > 0:
        parameters.append(f"compensation_node:max_extrapolation_s:={opts.extrapolation}")
    rundir = workdir / f"{deployment}-x{opts.extrapolation:g}-load{opts.load}"
    rundir.mkdir(parents=True, exist_ok=True)
    cpu0: dict[int, float] = {}
    labels: dict[int, str] = {}
    with (
        busy_processes(opts.load),
        LoadRun(
            scenario,
            rundir,
            _commands(deployment),
            parameters=parameters,
            extra_commands=[[sys.executable, __file__, "--serve-echo"]],
            compensated_topics=(COMPENSATED, ECHO_TOPIC),
            in_force_id="bench-in-force",
        ) as load,
    ):
        echo_pid = load.processes[-1].pid
        pids = [p for proc in load.processes for p in process_tree(proc.pid)] + [os.getpid()]
        labels = {p: process_label(p) for p in pids}
        labels[echo_pid] = "rclpy echo node"
        labels[os.getpid()] = "bench (feeder, probe)"
        load_before = uptime()

        def sample_cpu() -> None:
            cpu0.update({p: cpu_seconds(p) for p in pids})
            cpu0[0] = time.monotonic()

        timeline = load.feed(
            calibrate_at_s=opts.calibrate_at,
            calibration=(0.0, opts.observation, 1),
            on_start=sample_cpu,
        )
        # Until every output is in (the feed's settling): a node's backlog costs it too.
        elapsed = time.monotonic() - cpu0[0]
        cpu = [(labels[p], p, cpu_seconds(p) - cpu0[p]) for p in pids]
        load_after = uptime()
        result = load.calibration_result(30.0)
        inputs = load.inputs()
        probe, publisher = load.probe, load.publisher
        backlogs = {
            (node, key): n for node, keys in probe.backlog_max.items() for key, n in keys.items()
        }
        exit_codes = load.stop()

    sent = dict(publisher.counts)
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
    comp = probe.outputs[COMPENSATED]
    comp_status = probe.nodes["compensation_node"].values
    # The compensation latency per calibration: the one in force from the start (constants)
    # and the one made mid-stream (with whatever motion terms it kept).
    comp_lat = comp.latencies_ms(sent_stamps, published) if len(comp) else np.zeros(0)
    ids = np.array(comp.calibration_id)
    by_calibration = {
        "in force at the start": _percentiles(comp_lat[ids == load.in_force_id]),
        "made mid-stream": _percentiles(comp_lat[(ids != load.in_force_id) & (ids != "")]),
    }
    return {
        "deployment": deployment,
        "ready_s": load.ready_s,
        "feed_s": timeline.published - timeline.started,
        "sent": sent,
        "inputs": [
            (c.node, c.input, c.published, c.received, backlogs.get((c.node, c.input), "?"))
            for c in inputs
        ],
        "rows": rows,
        "cpu": cpu,
        "exit_codes": exit_codes,
        "workdir": rundir,
        "extrapolated": comp_status.get("outputs extrapolated", "0"),
        "load_before": load_before,
        "load_after": load_after,
        "cpu_elapsed_s": elapsed,
        "harness_raised": load.harness_raised,
        "in_force": load.in_force_id,
        "latency_by_calibration": by_calibration,
        "calibration": {
            "called_at_s": timeline.calibration_called - timeline.started,
            "accepted": bool(getattr(timeline.calibration_response, "accepted", False)),
            "result": (result.decision, result.calibration_id, result.samples) if result else None,
            "motion_terms": list(getattr(result, "motion_terms", [])) if result else [],
            "new_ids_in_outputs": sorted(
                {c for c in comp.calibration_id if c and c != load.in_force_id}
            ),
            "first_new_output_s": _first_new_output_s(comp, load.in_force_id, sent_stamps),
            "invalid": {k: v for k, v in comp_status.items() if k.startswith("invalid: ")},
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
    return float(comp.stamp_ns[int(later[0])] - int(sent_stamps[0])) * 1e-9


def _percentiles(lat: np.ndarray) -> tuple[float, float, float]:
    if not lat.size:
        return (math.nan, math.nan, math.nan)
    return (
        float(np.percentile(lat, 50)),
        float(np.percentile(lat, 99)),
        float(lat.max()),
    )


# --- the report ----------------------------------------------------------------------------
def report(r: dict[str, Any], opts: Options) -> list[str]:
    """Print one run; return the requirements it misses."""
    print(
        f"\n=== deployment {r['deployment']}, max_extrapolation_s {opts.extrapolation:g}: "
        f"{opts.attitude_rate:g} Hz attitude, "
        f"{opts.theodolite_rate:g} Hz theodolite, 2 x {opts.gps_rate:g} Hz GPS for "
        f"{r['feed_s']:.1f} s (nodes ready {r['ready_s']:.1f} s after launch)"
    )
    print(f"busy processes beside the nodes: {opts.load}")
    print(f"load before: {r['load_before']}")
    print(f"load after:  {r['load_after']}")
    print(
        f"{'node':<19}{'input':<12}{'published':>10}{'received':>10}{'dropped':>9}"
        f"{'backlog max':>13}"
    )
    misses = []
    for node, key, expected, got, backlog in r["inputs"]:
        dropped = expected - got if got >= 0 else expected
        print(f"{node:<19}{key:<12}{expected:>10}{got:>10}{dropped:>9}{backlog:>13}")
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
        per_input = row["outputs"] / max(n_in, 1)
        print(
            f"{row['label']:<19}{row['topic']:<24}{row['outputs']:>8}{per_input:>10.4f}  "
            f"{status:<44}{p50:>8.2f}{p99:>8.2f}{pmax:>8.2f}"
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
    misses += _latency(r, opts, comp["latency"][1] - echo["latency"][1])
    print(f"compensation outputs with the attitude extrapolated: {r['extrapolated']}")
    misses += _cpu(r)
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
    misses += _exit_codes(r)
    if not c["accepted"] or c["result"] is None or c["result"][0] != "accepted":
        misses.append(f"the calibration started mid-stream was not accepted: {c['last_state']}")
    return misses


def _latency(r: dict[str, Any], opts: Options, gap: float) -> list[str]:
    """Print the latency per calibration in force and against the echo; the requirement's miss."""
    for name, (p50, p99, pmax) in r["latency_by_calibration"].items():
        print(f"  compensation under the calibration {name}: p50/p99/max ", end="")
        print(f"{p50:.2f}/{p99:.2f}/{pmax:.2f} ms")
    terms = r["calibration"]["motion_terms"]
    print(f"  the calibration made mid-stream kept motion terms: {', '.join(terms) or 'none'}")
    if opts.extrapolation > 0.0:
        print(f"compensation p99 - echo p99: {gap:+.2f} ms (requirement: at most +2 ms)")
        return [] if gap <= 2.0 else [f"compensation p99 {gap:+.2f} ms from the echo's"]
    # Waiting for the attitude after each measurement is this mode's choice (and, with terms
    # in rates, a quarter of a second more): the 2 ms requirement is the answering mode's.
    print(
        f"compensation p99 - echo p99: {gap:+.2f} ms (waiting for the attitude sample after "
        "each measurement; the 2 ms requirement applies with max_extrapolation_s > 0)"
    )
    return []


#: The inputs each process takes (theodolite, attitude, GPS): its CPU per message divides by them.
NODE_INPUT_TOPICS = {
    "fusion_node": ("attitude", "gps1/fix", "gps2/fix"),
    "calibration_node": (THEODOLITE, "attitude", "gps1/fix", "gps2/fix"),
    "compensation_node": (THEODOLITE, "attitude"),  # ship_state: one per attitude sample
    "rclpy echo node": (THEODOLITE,),
}
#: The issue's CPU budget for the three nodes together at a ship's rates, % of a core.
NODES_CPU_BUDGET = 50.0


def _node_of(label: str) -> str:
    for node in NODE_INPUT_TOPICS:
        if node.split("_")[0] in label:
            return node
    return label


def _cpu(r: dict[str, Any]) -> list[str]:
    """Print CPU per process (% of a core, µs per input message); the budget's misses."""
    sent, elapsed = r["sent"], r["cpu_elapsed_s"]
    print(
        f"{'process':<36}{'pid':>8}{'CPU %':>8}{'inputs':>9}{'µs/input':>10}"
        f"   (CPU from the first message until every output was in, {elapsed:.1f} s)"
    )
    per_message: dict[str, float] = {}
    nodes_total = 0.0
    for label, pid, seconds in r["cpu"]:
        node = _node_of(label)
        topics = NODE_INPUT_TOPICS.get(node, ())
        inputs = sum(sent.get(t, 0) for t in topics)
        us = 1e6 * seconds / inputs if inputs else math.nan
        if inputs:
            per_message[node] = us
        if node in NODE_INPUT_TOPICS and node != "rclpy echo node":
            nodes_total += seconds
        shown = f"{inputs:>9}{us:>10.1f}" if inputs else f"{'':>9}{'':>10}"
        print(f"{label:<36}{pid:>8}{100.0 * seconds / elapsed:>8.1f}{shown}")
    total_pct = 100.0 * nodes_total / elapsed
    print(f"the three nodes together: {total_pct:.1f} % of a core (budget {NODES_CPU_BUDGET:g} %)")
    misses = []
    if total_pct > NODES_CPU_BUDGET:
        misses.append(f"the three nodes take {total_pct:.1f} % of a core (> {NODES_CPU_BUDGET:g})")
    echo = per_message.get("rclpy echo node", math.nan)
    for node, us in per_message.items():
        if node != "rclpy echo node" and us > echo:
            misses.append(f"{node}: {us:.1f} µs per input message, the echo's {echo:.1f}")
    if not r["harness_raised"]:
        print("(the feeder and probe could not rise above the nodes' priority: no CAP_SYS_NICE)")
    return misses


def _exit_codes(r: dict[str, Any]) -> list[str]:
    """Every process must stop cleanly on SIGINT; the end of the log of any that did not."""
    if all(code == 0 for code in r["exit_codes"]):
        return []
    for k, code in enumerate(r["exit_codes"]):
        if code != 0:
            log = r["workdir"] / f"process-{k}.log"
            tail = log.read_text(errors="replace").splitlines()[-25:]
            print(f"--- the end of {log.name} (exit {code}):", *tail, sep="\n")
    return [f"processes exited with {r['exit_codes']} on SIGINT (expected 0)"]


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
        nargs="+",
        default=[0.0],
        metavar="S",
        help="compensation_node max_extrapolation_s, one run each "
        "(0: wait for the bracketing attitude)",
    )
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument(
        "--load",
        type=int,
        nargs="+",
        default=[0],
        metavar="N",
        help="busy processes beside the nodes, one run each (the feeder and probe rise "
        "above the nodes' priority)",
    )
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
        extrapolation=0.0,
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
        runs = [
            (deployment, extrapolation, load)
            for load in args.load
            for deployment in args.deployment or ["node-all"]
            for extrapolation in args.compensation_extrapolation
        ]
        for deployment, extrapolation, load in runs:
            these = dataclasses.replace(opts, extrapolation=extrapolation, load=load)
            misses = report(run(deployment, these, workdir), these)
            for m in misses:
                print(f"NOT MET: {m}")
            failed = failed or bool(misses)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
