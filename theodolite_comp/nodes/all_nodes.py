"""All three nodes from one command, one process each: fusion, calibration, compensation.

``theodolite-comp node all --ros-args ...`` (and ``ros2 run theodolite_comp
theodolite_comp_nodes``) starts ``python -m theodolite_comp.nodes.<node>`` for
each node with the same ROS arguments, as a launch file would, and supervises
them: SIGINT or SIGTERM stops every node (each shuts down cleanly);
a node that exits on its own stops the others, and the command exits with that
node's status (launch's ``on_exit=Shutdown``). The supervisor itself starts no
ROS context and imports none of the nodes' code.

Why processes and not one executor for the three nodes: measured by
``bench/bench_pipeline.py`` (docs/nodes.md, "Deployment"). In one process the
three nodes share one interpreter lock, so every callback of every node waits
for the others' (a regression of the calibration node stalls the fusion node's
ship_state by hundreds of ms and measurements become INVALID), and rclpy's
MultiThreadedExecutor spends a core on its own task bookkeeping. One process
per node uses both cores, and a node's long work delays only that node.
"""

from __future__ import annotations

import ctypes
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from types import FrameType

from theodolite_comp.nodes.node_arguments import wants_help

#: The node modules, in start order.
NODE_MODULES: tuple[str, ...] = (
    "theodolite_comp.nodes.fusion_node",
    "theodolite_comp.nodes.calibration_node",
    "theodolite_comp.nodes.compensation_node",
)

#: How long a node may take to shut down after SIGINT before it is killed, s.
STOP_TIMEOUT_S = 15.0


def _log(text: str) -> None:
    print(f"[theodolite_comp_nodes] {text}", file=sys.stderr, flush=True)


def _die_with_parent() -> None:
    """In the child, before exec: SIGTERM when the supervisor dies (Linux PR_SET_PDEATHSIG)."""
    pr_set_pdeathsig = 1
    ctypes.CDLL(None).prctl(pr_set_pdeathsig, signal.SIGTERM, 0, 0, 0)


class Supervisor:
    """Runs each node module in a child process; see the module docstring.

    The children get a process group of their own, so that a Ctrl-C at the
    terminal reaches them once, through the supervisor (rclpy's nodes shut down
    cleanly on one SIGINT or SIGTERM; a second SIGINT kills them), and they are
    sent SIGTERM if the supervisor itself is killed. The supervisor stops them
    with SIGTERM: a node still starting (before rclpy handles signals) then
    ends quietly instead of with a KeyboardInterrupt traceback.
    """

    def __init__(self, ros_args: Sequence[str], modules: Sequence[str] = NODE_MODULES) -> None:
        self.ros_args = list(ros_args)
        self.modules = list(modules)
        self.children: dict[str, subprocess.Popen[bytes]] = {}
        self._stopping = False

    def start(self) -> None:
        for module in self.modules:
            if self._stopping:  # a stop came during the start
                break
            self.children[module] = subprocess.Popen(
                [sys.executable, "-m", module, *self.ros_args],
                process_group=0,
                preexec_fn=_die_with_parent,  # noqa: PLW1509 (the supervisor has one thread)
            )

    def request_stop(self, _signum: int = signal.SIGINT, _frame: FrameType | None = None) -> None:
        """Pass a stop on to the nodes, once (also the SIGINT and SIGTERM handler)."""
        if self._stopping:
            return
        self._stopping = True
        for child in self.children.values():
            if child.poll() is None:
                child.send_signal(signal.SIGTERM)

    def wait(self) -> int:
        """Until every node has exited; the exit status of the command.

        0 after a requested stop with every node stopping cleanly (or ended by
        the stop before it was up); otherwise the status of the node that failed
        (1 if it ended on a signal or with 0).
        """
        failed: int | None = None
        while True:
            # Every child polled each round: a node that died is noticed whichever it is.
            codes = {module: child.poll() for module, child in self.children.items()}
            if all(code is not None for code in codes.values()):
                break
            if self._stopping:
                self._reap()
                break
            ended = [(module, code) for module, code in codes.items() if code is not None]
            if ended:
                module, code = ended[0]
                assert code is not None
                name = module.rsplit(".", 1)[1]
                _log(f"{name} exited with status {code}; stopping the others")
                failed = code if code > 0 else 1
                self.request_stop()
                continue
            time.sleep(0.1)
        if failed is not None:
            return failed
        statuses = [c.returncode for c in self.children.values()]
        return 0 if all(code in (0, -signal.SIGTERM) for code in statuses) else 1

    def _reap(self) -> None:
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for module, child in self.children.items():
            try:
                child.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _log(f"{module.rsplit('.', 1)[1]} did not stop in {STOP_TIMEOUT_S:g} s: killed")
                child.kill()
                child.wait()


def main(args: Sequence[str] | None = None) -> int:
    """Run the three nodes, one process each, until they stop."""
    full = list(sys.argv if args is None else args)
    argv = full[1:]
    if wants_help(full):
        sys.stdout.write(
            "usage: ros2 run theodolite_comp theodolite_comp_nodes [--ros-args ...]\n"
            "       theodolite-comp node all [--ros-args ...]\n\n" + (__doc__ or "")
        )
        return 0
    supervisor = Supervisor(argv)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, supervisor.request_stop)
    supervisor.start()
    return supervisor.wait()


if __name__ == "__main__":
    sys.exit(main())
