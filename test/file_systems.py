"""File systems that refuse writes, for the tests of what a full or read-only disk does.

Both are tmpfs mounts, so root is needed; elsewhere the test is skipped with the reason.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest


def _mount(target: Path, *options: str) -> None:
    target.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", ",".join(("size=256k", *options)), "tmpfs", str(target)],
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode != 0:
        pytest.skip(f"a tmpfs cannot be mounted here ({done.stderr.strip()}): needs root")


@contextmanager
def full_disk(target: Path) -> Iterator[Path]:
    """A file system with no space left (a tmpfs filled up)."""
    _mount(target)
    try:
        handle = (target / "filler").open("wb", buffering=0)
        try:
            while True:
                handle.write(b"\0" * 4096)
        except OSError:
            pass
        finally:
            handle.close()
        yield target
    finally:
        subprocess.run(["umount", "-l", str(target)], check=False)


@contextmanager
def read_only(target: Path) -> Iterator[Path]:
    """A read-only file system (root's writes through mode bits do not pass either)."""
    _mount(target, "ro")
    try:
        yield target
    finally:
        subprocess.run(["umount", "-l", str(target)], check=False)
