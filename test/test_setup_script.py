"""setup.sh on a machine missing a build tool stops and names the Debian package."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import REPO


def _path_without(tool: str, tmp_path: Path) -> str:
    """A PATH with every command of this machine but `tool` (and the real python3.11)."""
    bindir = tmp_path / "bin"
    bindir.mkdir()
    for directory in ("/usr/local/bin", "/usr/bin", "/bin"):
        for entry in Path(directory).iterdir():
            link = bindir / entry.name
            if entry.name != tool and not link.exists():
                link.symlink_to(entry)
    python = Path(getattr(sys, "_base_executable", sys.executable)).resolve()
    for name in ("python3.11", "python3"):
        (bindir / name).unlink(missing_ok=True)
        (bindir / name).symlink_to(python)
    return str(bindir)


@pytest.mark.parametrize(
    ("tool", "package"), [("cmake", "cmake"), ("c++", "g++"), ("make", "make")]
)
def test_missing_tool_is_named_with_its_package(tmp_path: Path, tool: str, package: str) -> None:
    venv = tmp_path / "venv"
    env = dict(os.environ, PATH=_path_without(tool, tmp_path), THEODOLITE_VENV=str(venv))
    result = subprocess.run(
        ["bash", str(REPO / "setup.sh")],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode != 0
    assert f"'{tool}' not found" in result.stderr
    assert f"apt-get install {package}" in result.stderr
    assert not venv.exists(), "setup went on after the missing tool"
