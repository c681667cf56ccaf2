"""`theodolite-comp node all` over real DDS, /diagnostics, and the config as the nodes' manual."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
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
    exe = Path(sys.executable).with_name("theodolite-comp")
    proc = subprocess.Popen(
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
