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

from theodolite_comp.config import node_section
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
    own = set(document[node_section(module.NODE_NAME)]["ros__parameters"])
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
    """One process per node; SIGTERM stops them cleanly."""
    proc = _start_all(tmp_path)
    try:
        assert _wait_for(lambda: len(_node_processes(proc.pid)) == 3, 30.0), _children(proc.pid)
        nodes = _node_processes(proc.pid)
        assert sorted(nodes) == sorted(NODE_KINDS)
        children = list(nodes.values())
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output
    assert all(not Path(f"/proc/{c}").exists() for c in children), "a node outlived `node all`"


def _node_processes(pid: int) -> dict[str, int]:
    """The supervisor's children by node, once each has become its node (after exec)."""
    found: dict[str, int] = {}
    for child in _children(pid):
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if len(argv) > 2 and argv[1] == b"-m" and argv[2].startswith(b"theodolite_comp.nodes."):
            found[argv[2].decode().rsplit(".", 1)[1]] = child
    return found


@pytest.mark.parametrize("victim", NODE_KINDS)
def test_node_all_stops_when_any_node_dies(tmp_path: Path, victim: str) -> None:
    """Whichever node dies, `node all` names it, stops the others and exits non-zero."""
    proc = _start_all(tmp_path)
    try:
        assert _wait_for(lambda: len(_node_processes(proc.pid)) == 3, 30.0)
        nodes = _node_processes(proc.pid)
        time.sleep(1.0)  # past start-up: the node is running, not starting
        os.kill(nodes[victim], signal.SIGKILL)  # the node crashes
        killed = time.monotonic()
        output, _ = proc.communicate(timeout=30)
        took = time.monotonic() - killed
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, output
    assert f"{victim} exited with status -9; stopping the others" in output, output
    assert took < 10.0, f"node all took {took:.1f} s to notice and stop"
    others = [pid for name, pid in nodes.items() if name != victim]
    assert _wait_for(lambda: not any(Path(f"/proc/{c}").exists() for c in others), 10.0)


def test_the_shipped_file_applies_under_a_namespace(tmp_path: Path, rclpy_context: Any) -> None:
    """Two ships, two theodolites: each node under ``/ship2`` takes its own section."""
    from rclpy.parameter_client import AsyncParameterClient

    document = yaml.safe_load(CONFIG.read_text())
    # A value other than the default in each node's section, as a ship's file would set.
    changed = {
        "fusion_node": ("attitude_source", "imu"),
        "calibration_node": ("warm_up_s", 7.5),
        "compensation_node": ("max_wait_s", 0.25),
    }
    for name, (key, value) in changed.items():
        section = document[node_section(name)]["ros__parameters"]
        assert section[key] != value
        section[key] = value
    config = tmp_path / "ship2.yaml"
    config.write_text(yaml.safe_dump(document), encoding="utf-8")
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                f"theodolite_comp.nodes.{name}",
                "--ros-args",
                "--params-file",
                str(config),
                "-p",
                f"database_url:=sqlite:///{tmp_path / 'r.db'}",
                "-r",
                "__ns:=/ship2",
            ],
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for name in changed
    ]
    try:
        node = rclpy.create_node("namespace_probe", context=rclpy_context)
        statuses: set[str] = set()

        def on_diag(msg: DiagnosticArray) -> None:
            statuses.update(status.name for status in msg.status)

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(node)
        for name, (key, value) in changed.items():
            client = AsyncParameterClient(node, f"/ship2/{name}")
            assert client.wait_for_services(timeout_sec=30.0), f"/ship2/{name} did not come up"
            future = client.get_parameters([key])
            assert spin_until(executor, future.done, 10.0), f"/ship2/{name}: no answer"
            answer = future.result()
            assert answer is not None
            got = answer.values[0]
            assert (got.string_value if isinstance(value, str) else got.double_value) == value, (
                name,
                key,
            )
        # /diagnostics names each node with its namespace.
        wanted = {f"theodolite_comp: ship2/{name}" for name in changed}
        assert spin_until(executor, lambda: wanted <= statuses, 10.0), sorted(statuses)
        executor.shutdown()
        node.destroy_node()
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        outputs = [proc.communicate(timeout=20)[0] for proc in procs]
    for proc, output in zip(procs, outputs, strict=True):
        assert proc.returncode == 0, output


@pytest.mark.parametrize("which", ["fusion", "calibration", "compensation", "all"])
def test_help_prints_usage_and_starts_nothing(which: str) -> None:
    exe = Path(sys.executable).with_name("theodolite-comp")
    module = (
        f"theodolite_comp.nodes.{which}_node"
        if which != "all"
        else "theodolite_comp.nodes.all_nodes"
    )
    for argv in ([str(exe), "node", which, "--help"], [sys.executable, "-m", module, "-h"]):
        done = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False)
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith("usage: ros2 run theodolite_comp "), done.stdout
        assert "[INFO]" not in done.stdout + done.stderr, "the node started (it logged)"
        if which != "all":
            assert "max_wait_s" in done.stdout or which != "compensation"
            assert "database_url (string, required)" in done.stdout


def test_two_nodes_of_one_name_are_reported(tmp_path: Path, rclpy_context: Any) -> None:
    """Two compensation nodes of the same name: each says so, in its log and on /diagnostics."""
    argv = [
        sys.executable,
        "-m",
        "theodolite_comp.nodes.compensation_node",
        "--ros-args",
        "--params-file",
        str(CONFIG),
        "-p",
        f"database_url:=sqlite:///{tmp_path / 'r.db'}",
    ]
    procs = [
        subprocess.Popen(
            argv, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        for _ in range(2)
    ]
    try:
        node = rclpy.create_node("namesake_probe", context=rclpy_context)
        errors: dict[str, str] = {}  # pid → message

        def on_diag(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if (
                    status.name == "theodolite_comp: compensation_node"
                    and status.level == status.ERROR
                ):
                    pid = {kv.key: kv.value for kv in status.values}.get("pid", "?")
                    errors[pid] = status.message

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(node)
        pids = {str(p.pid) for p in procs}
        ok = spin_until(executor, lambda: pids <= set(errors), 60.0)
        executor.shutdown()
        node.destroy_node()
        assert ok, errors  # both said so on /diagnostics
        assert all("another node named /compensation_node" in m for m in errors.values())
    finally:
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        outputs = [proc.communicate(timeout=20)[0] for proc in procs]
    for output in outputs:
        assert "other node(s) named /compensation_node are running" in output, output
