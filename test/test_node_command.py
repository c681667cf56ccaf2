"""`theodolite-comp node all` over real DDS, /diagnostics, and the config as the nodes' manual."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from ros_replay import spin_until

from theodolite_comp.nodes import calibration_node, compensation_node, fusion_node
from theodolite_comp.nodes.ros_support import SHARED_SPECS

from conftest import REPO

CONFIG = REPO / "config" / "theodolite_comp.yaml"
NODE_KINDS = ("fusion_node", "calibration_node", "compensation_node")


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _wait_for(condition: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return bool(condition())


def _start_all(tmp_path: Path) -> subprocess.Popen[str]:
    exe = Path(sys.executable).with_name("theodolite-comp")
    return subprocess.Popen(
        [
            str(exe),
            "node",
            "all",
            "--ros-args",
            "--params-file",
            str(CONFIG),
            "-p",
            f"database_url:=sqlite:///{tmp_path / 'r.db'}",
        ],
        cwd=tmp_path,
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@pytest.mark.parametrize("module", [fusion_node, calibration_node, compensation_node])
def test_config_documents_every_parameter(module: Any) -> None:
    """config/ is the manual: each node section lists exactly that node's own parameters."""
    document = yaml.safe_load(CONFIG.read_text())
    shared = set(document["/**"]["ros__parameters"])
    own = set(document[module.NODE_NAME]["ros__parameters"])
    declared = {spec.name for spec in module.SPECS}
    assert own | shared == declared
    assert {s.name for s in SHARED_SPECS} <= shared
    # Every key carries a comment in the file (a line starting with # right above it).
    lines = CONFIG.read_text().splitlines()
    for key in own:
        index = next(i for i, line in enumerate(lines) if line.strip().startswith(f"{key}:"))
        assert lines[index - 1].strip().startswith("#"), f"{key} is not documented"


def test_node_all_runs_and_reports(tmp_path: Path, rclpy_context: Any) -> None:
    proc = _start_all(tmp_path)
    try:
        node = rclpy.create_node("diagnostics_listener", context=rclpy_context)
        seen: dict[str, Any] = {}

        def on_diag(msg: DiagnosticArray) -> None:
            for status in msg.status:
                seen[status.name] = status

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(node)
        names = {
            f"theodolite_comp: {n}"
            for n in ("fusion_node", "calibration_node", "compensation_node")
        }
        ok = spin_until(executor, lambda: names <= set(seen), 30.0)
        executor.shutdown()
        node.destroy_node()
        assert ok, f"diagnostics seen: {sorted(seen)}"
        # No sensors are running: each node says what is missing, none crashed.
        assert seen["theodolite_comp: compensation_node"].message
        assert proc.poll() is None, "the nodes exited"
    finally:
        proc.send_signal(signal.SIGINT)
        output, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0, output
    assert "Traceback" not in output, output


def test_node_all_runs_one_process_per_node_and_stops_them_all(tmp_path: Path) -> None:
    """One process per node; SIGTERM stops them cleanly; a node that dies stops the rest."""
    proc = _start_all(tmp_path)
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) == 3, 30.0), _children(proc.pid)
        children = _children(proc.pid)
        modules = {Path(f"/proc/{c}/cmdline").read_bytes().split(b"\0")[2] for c in children}
        assert modules == {f"theodolite_comp.nodes.{n}".encode() for n in NODE_KINDS}
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert all(not Path(f"/proc/{c}").exists() for c in children), "a node outlived `node all`"

    proc = _start_all(tmp_path)
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) == 3, 30.0)
        victim, *others = _children(proc.pid)
        os.kill(victim, signal.SIGKILL)  # a node crashes
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, output
    assert "exited with status -9; stopping the others" in output, output
    assert _wait_for(lambda: not any(Path(f"/proc/{c}").exists() for c in others), 10.0)


def test_node_command_starts_without_the_other_commands_imports() -> None:
    """`node ...` registers only its own command (the demo imports matplotlib and the
    simulator), and no node module imports scipy (imported where a regression runs, and
    for the fusion node's filter in the background once the node is up)."""
    script = (
        "import sys\n"
        "from theodolite_comp import cli\n"
        "cli.build_parser(['node', 'all'])\n"
        "import theodolite_comp.nodes.all_nodes\n"
        "assert 'rclpy' not in sys.modules, 'node all (the supervisor) imports rclpy'\n"
        "import theodolite_comp.nodes.calibration_node, theodolite_comp.nodes.compensation_node\n"
        "import theodolite_comp.nodes.fusion_node\n"
        "heavy = sorted(m for m in ('matplotlib', 'theodolite_comp.demo', "
        "'theodolite_comp.simulation', 'scipy.optimize', 'scipy.signal', 'scipy.stats', "
        "'filterpy') "
        "if m in sys.modules)\n"
        "print(heavy)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=False, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]", result.stdout
