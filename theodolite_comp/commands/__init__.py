"""Subcommands of `theodolite-comp`, one module each.

A command module defines ``register(subparsers) -> None``, which adds its
parser and sets ``handler=<function(args) -> int>`` as a default. Handlers
raise :class:`theodolite_comp.errors.InputError` (or another ValueError) for
bad input (exit 2) and other :class:`TheodoliteCompError` for failures (exit 1).
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

#: Command modules, in the order `--help` lists them. Add a module here to add a command.
COMMAND_MODULES: tuple[str, ...] = (
    "demo",
    "simulate",
    "plan",
    "regress",
    "compensate",
    "provenance",
    "db",
    "node",
    "calibrate",
)


def register_all(
    subparsers: argparse._SubParsersAction[argparse.ArgumentParser],
    argv: Sequence[str] | None = None,
) -> None:
    """Register the command modules' parsers: only the command ``argv`` names, if it names one.

    A command module imports what its command needs (the demo: matplotlib and
    the simulator), so a command line that names its command registers only
    that one: ``theodolite-comp node ...`` starts without importing the others.
    With no command, ``--help`` before it, or an unknown one, all are registered
    (the help lists them, the error names them).
    """
    chosen = command_named(argv) if argv is not None else None
    for name in (chosen,) if chosen else COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(subparsers)


def command_named(argv: Sequence[str]) -> str | None:
    """The command a command line names (its first word), or None (none, --help, unknown)."""
    for arg in argv:
        if arg.startswith("-"):
            return None  # --help, --version: before any command
        return arg if arg in COMMAND_MODULES else None
    return None
