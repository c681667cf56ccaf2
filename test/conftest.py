"""Shared fixtures. DDS stays on this machine, on a domain id of this run's own."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from theodolite_comp.dds_isolation import isolate_dds

# Before anything can initialise rclpy: every test, whatever it imports.
DOMAIN_ID = isolate_dds()

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def shared_data(name: str) -> Path:
    """A recording in ../shared/data (see its PROVENANCE.md)."""
    path = SHARED / "data" / name
    if not path.exists():
        pytest.fail(f"shared recording {path} is missing: the tests need ../shared beside the repo")
    return path


@pytest.fixture
def rclpy_context() -> Iterator[object]:
    """An initialised rclpy context of its own, shut down after the test."""
    import rclpy
    from rclpy.context import Context
    from rclpy.utilities import try_shutdown

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        try_shutdown(context=context)
