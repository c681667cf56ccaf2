"""The `theodolite-comp` command line (CONTRACT.md, "Command line").

Exit status: 0 success, 2 bad usage, bad input or bad configuration (one-line
reason on stderr; every ValueError, among them ConfigError, InputError and
DatabaseConfigError, and BagError), 1 anything else (docs/offline_tools.md).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from theodolite_comp import __version__
from theodolite_comp.commands import register_all
from theodolite_comp.errors import BagError, TheodoliteCompError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser: the subcommand ``argv`` names, or every subcommand."""
    parser = argparse.ArgumentParser(
        prog="theodolite-comp",
        description="Regression and compensation of ship-attitude errors for a shipboard "
        "theodolite (simulate, regress, compensate, database, nodes).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    register_all(parser.add_subparsers(dest="command", metavar="COMMAND"), argv)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(words)
    args = parser.parse_args(words)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    # "db list", "db show", ...: the subcommand named in messages too.
    name = " ".join(str(n) for n in (args.command, getattr(args, "db_command", None)) if n)
    try:
        return int(handler(args))
    except (ValueError, BagError, FileNotFoundError, FileExistsError) as exc:
        print(f"theodolite-comp {name}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except TheodoliteCompError as exc:
        print(f"theodolite-comp {name}: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    except BrokenPipeError:  # stdout closed early (`... | head`): stop quietly
        _silence_stdout()
        return EXIT_FAILURE
    except OSError as exc:  # a disk full, a permission refused: say so, without a traceback
        print(f"theodolite-comp {name}: {exc}", file=sys.stderr)
        return EXIT_FAILURE


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
