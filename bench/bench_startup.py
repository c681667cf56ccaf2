"""Start-up time of the nodes: from the command to the node ready, on the ROS graph, reporting.

Each command is started ``--repeat`` times (default 3) while a probe already on
the same machine-local DDS domain watches: the time until every node has
logged "ready" (set up: parameters, database, calibration in force, its
subscriptions and services made; the log's own timestamp), until its name is
on the ROS graph as another process sees it (DDS discovery added: when several
participants start at once, the probe often learns of one only at the next
periodic announcement, seconds later), and until its first /diagnostics status
arrives (sent 1 s after start-up). In the same run, for scale: ``python -c
pass`` and ``python -c "import rclpy"`` (what any rclpy node pays), and
``theodolite-comp --help`` (every command's parser, the demo's imports included).

Usage: ``python bench/bench_startup.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from theodolite_comp.dds_isolation import isolate_dds

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "theodolite_comp.yaml"
EXE = str(Path(sys.executable).with_name("theodolite-comp"))
NODES = {
    "fusion": ("fusion_node",),
    "calibration": ("calibration_node",),
    "compensation": ("compensation_node",),
    "all": ("fusion_node", "calibration_node", "compensation_node"),
}


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def _run_s(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return time.perf_counter() - start


_READY = re.compile(r"^\[INFO\] \[(?P<t>\d+\.\d+)\] \[(?P<node>\w+)\]: ready$")


def _node_start(which: str, probe: Any, executor: Any, workdir: Path) -> tuple[float, float, float]:
    """s from launch until every node of `node WHICH` is ready, on the graph, reporting."""
    names = NODES[which]
    seen: dict[str, float] = {}
    probe.diag_callback = lambda name: seen.setdefault(name, time.perf_counter())
    url = f"sqlite:///{workdir / 'startup.db'}"
    log = workdir / f"{which}.log"
    launched_wall = time.time()
    start = time.perf_counter()
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [
                EXE,
                "node",
                which,
                "--ros-args",
                "--params-file",
                str(CONFIG),
                "-p",
                f"database_url:={url}",
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            cwd=workdir,
        )
        graph: float | None = None
        try:
            deadline = start + 60.0
            while time.perf_counter() < deadline:
                executor.spin_once(timeout_sec=0.005)
                if graph is None and set(names) <= set(probe.node.get_node_names()):
                    graph = time.perf_counter() - start
                if set(names) <= set(seen) and graph is not None:
                    break
        finally:
            proc.send_signal(signal.SIGINT)
            proc.wait(30)
    ready = {}
    for line in log.read_text(errors="replace").splitlines():
        m = _READY.match(line.strip())
        if m:
            ready[m["node"]] = float(m["t"]) - launched_wall
    return (
        max(ready.get(n, math.nan) for n in names),
        math.nan if graph is None else graph,
        max(seen.get(n, math.nan) for n in names) - start,
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    domain = isolate_dds()

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.utilities import try_shutdown

    rclpy.init()
    node = rclpy.create_node("startup_probe")

    class Probe:
        def __init__(self) -> None:
            self.node = node
            self.diag_callback: Any = lambda name: None

    probe = Probe()

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            probe.diag_callback(status.name.removeprefix("theodolite_comp: "))

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print(f"ROS_DOMAIN_ID={domain}, {os.cpu_count()} CPUs; {args.repeat} starts each")
    print(f"load before: {_uptime()}")
    rows: list[tuple[str, list[float], list[float], list[float]]] = []
    for label, cmd in (
        ("python -c pass", [sys.executable, "-c", "pass"]),
        ("python -c 'import rclpy'", [sys.executable, "-c", "import rclpy"]),
        ("theodolite-comp --help", [EXE, "--help"]),
        ("theodolite-comp node --help", [EXE, "node", "--help"]),
    ):
        rows.append((label, [_run_s(cmd) for _ in range(args.repeat)], [], []))
    with tempfile.TemporaryDirectory() as tmp:
        for which in NODES:
            ready, graph, status = [], [], []
            for _ in range(args.repeat):
                r, g, d = _node_start(which, probe, executor, Path(tmp))
                ready.append(r)
                graph.append(g)
                status.append(d)
            rows.append((f"theodolite-comp node {which}", ready, graph, status))
    print(f"load after:  {_uptime()}")
    print(f"{'command':<34}{'done / ready (s)':>18}{'on graph (s)':>18}{'first status (s)':>18}")
    for label, *columns in rows:
        cells = [f"{statistics.median(c):.2f} (max {max(c):.2f})" if c else "" for c in columns]
        print(f"{label:<34}" + "".join(f"{c:>18}" for c in cells))
    print(
        "(median of the starts; ready = the node's own 'ready' log line; on graph = seen "
        "by another process; the first status comes 1 s after ready)"
    )
    executor.shutdown()
    node.destroy_node()
    try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
