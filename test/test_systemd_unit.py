"""config/systemd/theodolite-comp.service: what docs/nodes.md ("On a ship") promises, and
`systemd-analyze verify` accepts it once its paths point at this machine's install."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO

UNIT = REPO / "config" / "systemd" / "theodolite-comp.service"


def _settings() -> dict[str, list[str]]:
    settings: dict[str, list[str]] = {}
    for line in UNIT.read_text(encoding="utf-8").splitlines():
        if "=" in line and not line.startswith("#"):
            key, _, value = line.partition("=")
            settings.setdefault(key.strip(), []).append(value.strip())
    return settings


def test_the_unit_restarts_the_nodes_on_failure_with_the_dds_settings() -> None:
    settings = _settings()
    assert settings["Restart"] == ["on-failure"]
    assert int(settings["Nice"][0]) < 0
    environment = dict(e.split("=", 1) for e in settings["Environment"])
    assert environment["ROS_AUTOMATIC_DISCOVERY_RANGE"] in ("SUBNET", "LOCALHOST", "SYSTEM_DEFAULT")
    assert 0 <= int(environment["ROS_DOMAIN_ID"]) <= 101
    (command,) = settings["ExecStart"]
    assert command.split()[1:4] == ["node", "all", "--ros-args"]
    assert command.endswith("--params-file /etc/theodolite_comp/theodolite_comp.yaml")
    # `node all` gives every node 15 s after SIGTERM: systemd must wait longer.
    assert int(settings["TimeoutStopSec"][0]) > 15


def test_systemd_analyze_verifies_the_unit(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze is not installed here: the unit was not verified")
    text = UNIT.read_text(encoding="utf-8")
    text = text.replace("/opt/theodolite_comp/.venv", sys.prefix)
    text = text.replace(
        "/etc/theodolite_comp/theodolite_comp.yaml", str(REPO / "config" / "theodolite_comp.yaml")
    )
    unit = tmp_path / UNIT.name
    unit.write_text(text, encoding="utf-8")
    done = subprocess.run(
        [analyze, "verify", str(unit)], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "theodolite-comp.service" not in done.stdout + done.stderr, done.stdout + done.stderr
