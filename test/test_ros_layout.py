"""What `ros2 run` and the ament index need, checked on installed files.

The `ros2` CLI is not available here, so the tests check the files `ros2 run`
and `ros2 pkg prefix` rely on (the ament index marker, `share/<package>/` and
`<prefix>/lib/<package>/<executable>`) and resolve them through
ament_index_python as the CLI does: once in a colcon install as in a ROS
workspace, and once in the venv ./setup.sh builds, which is an ament prefix too.
"""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from conftest import REPO


def console_scripts() -> list[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "CONSOLE_SCRIPTS" for t in node.targets
        ):
            return [entry.split("=")[0].strip() for entry in ast.literal_eval(node.value)]
    raise AssertionError("setup.py has no CONSOLE_SCRIPTS list")


def test_colcon_install_layout(tmp_path: Path) -> None:
    """Both packages build with colcon as in a ROS workspace (the venv as the underlay)."""
    colcon = Path(sys.executable).with_name("colcon")
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix)
    result = subprocess.run(
        [
            str(colcon),
            "--log-base",
            str(tmp_path / "log"),
            "build",
            "--paths",
            str(REPO),
            str(REPO / "msg_defs"),
            "--build-base",
            str(tmp_path / "build"),
            "--install-base",
            str(tmp_path / "install"),
            "--cmake-args",
            f"-DPython3_EXECUTABLE={sys.executable}",
            "-DBUILD_TESTING=OFF",
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    pyver = f"python{sys.version_info.major}.{sys.version_info.minor}"
    msgs = tmp_path / "install" / "theodolite_comp_msgs"
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "import theodolite_comp_msgs.msg as m; from rclpy.serialization import "
            "serialize_message as s; print(m.__file__); print(len(s(m.CompensatedAngles())))",
        ],
        env=dict(
            os.environ,
            PYTHONPATH=str(msgs / "lib" / pyver / "site-packages"),
            LD_LIBRARY_PATH=f"{msgs / 'lib'}:{os.environ.get('LD_LIBRARY_PATH', '')}",
        ),
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.splitlines()[0].startswith(str(msgs)), "imported another build"
    prefix = tmp_path / "install" / "theodolite_comp"
    assert (prefix / "share/ament_index/resource_index/packages/theodolite_comp").is_file()
    assert (prefix / "share/theodolite_comp/package.xml").read_text() == (
        REPO / "package.xml"
    ).read_text()
    for config in (REPO / "config").glob("*.yaml"):
        assert (prefix / "share/theodolite_comp/config" / config.name).is_file()

    scripts = console_scripts()
    assert "theodolite-comp" in scripts
    libexec = prefix / "lib" / "theodolite_comp"
    for script in scripts:
        path = libexec / script
        assert path.is_file() and os.access(path, os.X_OK), f"{path} missing or not executable"

    # The ament index resolves the package the way `ros2 run` does, and the
    # installed executable runs from there.
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "from ament_index_python.packages import get_package_prefix as g;"
            "print(g('theodolite_comp'))",
        ],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
    )
    assert Path(probe.stdout.strip()) == prefix
    site = (
        prefix
        / "lib"
        / f"python{sys.version_info.major}.{sys.version_info.minor}"
        / "site-packages"
    )
    run = subprocess.run(
        [sys.executable, str(libexec / "theodolite-comp"), "--version"],
        env=dict(env, PYTHONPATH=str(site)),
        capture_output=True,
        text=True,
        check=False,
        cwd=tmp_path,
    )
    assert run.returncode == 0 and run.stdout.startswith("theodolite-comp "), run.stderr


def test_interface_package_is_indexed() -> None:
    """theodolite_comp_msgs as installed by ./setup.sh: found through the ament index."""
    share = Path(sys.prefix) / "share"
    index = share / "ament_index" / "resource_index"
    assert (index / "packages" / "theodolite_comp_msgs").is_file()
    listed = (index / "rosidl_interfaces" / "theodolite_comp_msgs").read_text().split()
    assert {
        "msg/TheodoliteAngles.msg",
        "msg/ShipAttitude.msg",
        "msg/CompensatedAngles.msg",
        "msg/CalibrationResult.msg",
        "srv/StartCalibration.srv",
    } <= set(listed)
    for msg in (REPO / "msg_defs" / "msg").glob("*.msg"):
        assert (share / "theodolite_comp_msgs" / "msg" / msg.name).read_text() == msg.read_text()


def _ros2_run_executables(prefix: Path, package: str) -> set[str]:
    """What `ros2 run PACKAGE <TAB>` offers: ros2pkg's get_executable_paths, restated."""
    libexec = prefix / "lib" / package
    return {p.name for p in libexec.iterdir() if p.is_file() and os.access(p, os.X_OK)}


def test_venv_is_an_ament_prefix(tmp_path: Path, rclpy_context: Any) -> None:
    """./setup.sh lays the venv out as an ament prefix that points into the checkout."""
    prefix = Path(sys.prefix)
    assert (prefix / "share/ament_index/resource_index/packages/theodolite_comp").is_file()
    # package.xml and the config are the checkout's own files (editable: no copies).
    share = prefix / "share" / "theodolite_comp"
    assert (share / "package.xml").resolve() == (REPO / "package.xml").resolve()
    configs = sorted(p.name for p in (REPO / "config").glob("*.yaml"))
    assert configs and sorted(p.name for p in (share / "config").iterdir()) == configs
    for name in configs:
        assert (share / "config" / name).resolve() == (REPO / "config" / name).resolve()
    scripts = set(console_scripts())
    assert _ros2_run_executables(prefix, "theodolite_comp") == scripts
    libexec = prefix / "lib" / "theodolite_comp"

    # Activating the venv (twice) puts it on AMENT_PREFIX_PATH once, in front.
    activated = subprocess.run(
        [
            "bash",
            "-c",
            f". {prefix}/bin/activate && . {prefix}/bin/activate && echo $AMENT_PREFIX_PATH",
        ],
        env=dict(os.environ, AMENT_PREFIX_PATH="/opt/ros/jazzy"),
        capture_output=True,
        text=True,
        check=True,
    )
    assert activated.stdout.strip() == f"{prefix}:/opt/ros/jazzy"

    # The ament index (what `ros2 pkg prefix` and `ros2 run` ask) resolves the venv,
    # and the code that runs from there is the checkout's (editable install).
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    probe = subprocess.run(
        [
            sys.executable,
            "-c",
            "from ament_index_python.packages import get_package_prefix as g, "
            "get_package_share_directory as s; import theodolite_comp as t;"
            "print(g('theodolite_comp')); print(s('theodolite_comp')); print(t.__file__)",
        ],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    found_prefix, found_share, module = probe.stdout.split()
    assert Path(found_prefix) == prefix and Path(found_share) == share
    assert Path(module).resolve().is_relative_to(REPO / "theodolite_comp")
    version = subprocess.run(
        [str(libexec / "theodolite-comp"), "--version"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=False,
    )
    assert version.returncode == 0 and version.stdout.startswith("theodolite-comp "), version

    # Each node executable, started as `ros2 run` starts it, comes up on DDS and
    # stops cleanly on Ctrl-C, with the parameter file installed in share/.
    params = str(share / "config" / "theodolite_comp.yaml")
    nodes = ("fusion_node", "calibration_node", "compensation_node")
    procs = {
        name: subprocess.Popen(
            [str(libexec / name), "--ros-args", "--params-file", params],
            env=env,
            cwd=tmp_path,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for name in nodes
    }
    try:
        import rclpy

        probe_node = rclpy.create_node("layout_probe", context=rclpy_context)
        deadline = time.monotonic() + 30.0
        seen: set[str] = set()
        while time.monotonic() < deadline and not set(nodes) <= seen:
            seen = {n for n, _ in probe_node.get_node_names_and_namespaces()}
            time.sleep(0.2)
        probe_node.destroy_node()
        assert set(nodes) <= seen, f"nodes on the graph: {sorted(seen)}"
    finally:
        for proc in procs.values():
            proc.send_signal(signal.SIGINT)
        outputs = {name: proc.communicate(timeout=20)[0] for name, proc in procs.items()}
    for name, proc in procs.items():
        assert proc.returncode == 0 and "Traceback" not in outputs[name], outputs[name]
