"""launch/: each file parses, names only executables and parameter files that exist, and
is installed where `ros2 launch theodolite_comp <file>` finds it.

launch and launch_ros are not among the PyPI wheels: where they are importable the
Python file's description is also built by launch itself; where not, that test is
skipped with the reason (pytest -rs shows it), never silently.
"""

from __future__ import annotations

import ast
import importlib.util
import os
import sys
from pathlib import Path

import pytest
import yaml
from test_ros_layout import console_scripts

from conftest import REPO

LAUNCH = REPO / "launch"
NODE_EXECUTABLES = {"fusion_node", "calibration_node", "compensation_node"}


def _python_launch_nodes() -> dict[str, str]:
    """The NODES table of the Python launch file, read without running it."""
    tree = ast.parse((LAUNCH / "theodolite_comp.launch.py").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.AnnAssign | ast.Assign):
            target = node.target if isinstance(node, ast.AnnAssign) else node.targets[0]
            if isinstance(target, ast.Name) and target.id == "NODES" and node.value is not None:
                value = ast.literal_eval(node.value)
                assert isinstance(value, dict)
                return {str(k): str(v) for k, v in value.items()}
    raise AssertionError("no NODES table in theodolite_comp.launch.py")


def test_the_python_launch_file_names_the_three_node_executables() -> None:
    nodes = _python_launch_nodes()
    assert set(nodes.values()) == NODE_EXECUTABLES
    assert set(nodes.values()) <= set(console_scripts())
    text = (LAUNCH / "theodolite_comp.launch.py").read_text(encoding="utf-8")
    for argument in ("namespace", "params_file", "nodes"):
        assert f'DeclareLaunchArgument(\n                "{argument}"' in text or (
            f'DeclareLaunchArgument("{argument}"' in text
        ), argument
    assert '"config", "theodolite_comp.yaml"' in text
    assert (REPO / "config" / "theodolite_comp.yaml").is_file()


def test_the_yaml_launch_file_starts_the_three_nodes_with_the_file() -> None:
    document = yaml.safe_load((LAUNCH / "theodolite_comp.launch.yaml").read_text("utf-8"))
    entries = document["launch"]
    args = {e["arg"]["name"]: e["arg"].get("default") for e in entries if "arg" in e}
    assert set(args) == {"namespace", "params_file"}
    assert args["params_file"] == ("$(find-pkg-share theodolite_comp)/config/theodolite_comp.yaml")
    nodes = [e["node"] for e in entries if "node" in e]
    assert {n["exec"] for n in nodes} == NODE_EXECUTABLES <= set(console_scripts())
    for node in nodes:
        assert node["pkg"] == "theodolite_comp" and node["name"] == node["exec"]
        assert node["namespace"] == "$(var namespace)"
        assert node["param"] == [{"from": "$(var params_file)"}]


def test_the_launch_files_are_installed_into_the_prefix() -> None:
    share = Path(sys.prefix) / "share" / "theodolite_comp" / "launch"
    for name in ("theodolite_comp.launch.py", "theodolite_comp.launch.yaml"):
        installed = share / name
        assert installed.is_file(), f"{installed} missing (run ./setup.sh)"
        assert installed.read_bytes() == (LAUNCH / name).read_bytes()
    data_files = (REPO / "setup.py").read_text(encoding="utf-8")
    assert 'f"share/{PACKAGE}/launch"' in data_files  # colcon and pip installs too


def test_launch_builds_the_python_description() -> None:
    if importlib.util.find_spec("launch_ros") is None:
        pytest.skip(
            "launch_ros is not importable here (not among the PyPI wheels): "
            "the Python launch file was parsed, not built by launch"
        )
    # (imported by name: this checkout's launch/ folder would shadow the package for mypy)
    sources = importlib.import_module("launch.launch_description_sources")
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    description = sources.get_launch_description_from_python_launch_file(
        str(LAUNCH / "theodolite_comp.launch.py")
    )
    names = [e.name for e in description.entities if hasattr(e, "name")]
    assert {"namespace", "params_file", "nodes"} <= set(names)
