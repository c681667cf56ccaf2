"""Subcommands of `theodolite-comp`, one module each.

A command module defines ``register(subparsers) -> None``, which adds its
parser and sets ``handler=<function(args) -> int>`` as a default. Handlers
raise :class:`theodolite_comp.errors.InputError` (or another ValueError) for
bad input (exit 2) and other :class:`TheodoliteCompError` for failures (exit 1).
"""

from __future__ import annotations

import argparse
import importlib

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


def register_all(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Register every command module's parser."""
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").register(subparsers)
