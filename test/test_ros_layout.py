"""What `ros2 run` and the ament index need, checked on installed files.

The `ros2` CLI is not available here, so the test installs the package the way
colcon does in a ROS workspace and checks the files `ros2 run` relies on:
the ament index marker and `<prefix>/lib/<package>/<executable>`.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

from conftest import REPO


def _console_scripts() -> list[str]:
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

    scripts = _console_scripts()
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
