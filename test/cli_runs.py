"""The command line run as a user runs it, its output captured (shared by the tests)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from theodolite_comp.cli import main
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR


def run_cli(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    """Exit status, stdout and stderr of ``theodolite-comp ARGV``."""
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def regress_bag(
    capsys: pytest.CaptureFixture[str], bag: Path, *extra: object
) -> tuple[int, dict[str, Any], str]:
    """``regress BAG`` with the simulated bag's own parameter file and ``--json -``: the exit
    status, the result and stderr."""
    status, out, err = run_cli(
        capsys,
        "regress",
        bag,
        "--config",
        bag / TRUTH_DIR / PARAMETERS_FILE,
        "--json",
        "-",
        "--quiet",
        *extra,
    )
    return status, json.loads(out) if out.strip() else {}, err
