"""The three nodes in one process, under the executor arrangements `node all` was chosen from.

For bench/bench_pipeline.py only (``--deployment``); `theodolite-comp node all`
runs the arrangement chosen by that benchmark. Usage:

    python bench/pipeline_executors.py KIND [NODE] --ros-args --params-file CFG ...

With NODE (fusion, calibration or compensation) only that node runs: one
process per node, as ``separate-events`` deploys them.

KIND:
  multithreaded   one MultiThreadedExecutor(2 threads) for the three nodes (before 0.2.0)
  events          one rclpy.experimental.EventsExecutor for the three nodes
  threads         a SingleThreadedExecutor per node, each spinning in its own thread
  events-threads  an EventsExecutor per node, each spinning in its own thread

The EventsExecutor of rclpy 7.1.5 (Jazzy's wheels here) runs no timer under
spin(), in the main thread or another (checked: 0 callbacks of a 10 Hz timer
in 3 s), while spin_once() does; it is spun here by a spin_once() loop. It
also refuses subscription callbacks that take the message info (SystemError).
"""

from __future__ import annotations

import contextlib
import sys
import threading
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import (
    Executor,
    ExternalShutdownException,
    MultiThreadedExecutor,
    SingleThreadedExecutor,
)
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.utilities import ok, try_shutdown

from theodolite_comp.nodes.calibration_node import CalibrationNode
from theodolite_comp.nodes.compensation_node import CompensationNode
from theodolite_comp.nodes.fusion_node import FusionNode

KINDS: dict[str, tuple[Callable[[], Executor], bool]] = {
    # kind: (executor factory, one executor per node in its own thread)
    "multithreaded": (lambda: MultiThreadedExecutor(num_threads=2), False),
    "events": (EventsExecutor, False),
    "threads": (SingleThreadedExecutor, True),
    "events-threads": (EventsExecutor, True),
}


def _spin(executor: Any, events: bool) -> None:
    with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
        if not events:
            executor.spin()
            return
        while ok():
            executor.spin_once(timeout_sec=0.1)


NODES: dict[str, Callable[[], Node]] = {
    "fusion": FusionNode,
    "calibration": CalibrationNode,
    "compensation": CompensationNode,
}


def main(argv: list[str]) -> int:
    kind = argv[1]
    only = argv[2] if len(argv) > 2 and argv[2] in NODES else None
    factory, per_node = KINDS[kind]
    rclpy.init(args=argv)
    nodes: list[Node] = []
    try:
        nodes = [NODES[only]()] if only else [make() for make in NODES.values()]
        groups = [[n] for n in nodes] if per_node else [nodes]
        executors = []
        for group in groups:
            executor = factory()
            for node in group:
                executor.add_node(node)
            executors.append(executor)
        events = factory is EventsExecutor
        threads = [threading.Thread(target=_spin, args=(e, events), daemon=True) for e in executors]
        for t in threads:
            t.start()
        while any(t.is_alive() for t in threads):
            for t in threads:
                t.join(0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
