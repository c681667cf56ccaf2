"""The `theodolite-comp` command line (CONTRACT.md, "Command line").

Exit status: 0 success, 2 bad usage, bad input or bad configuration (one-line
reason on stderr; every ValueError, among them ConfigError, InputError and
DatabaseConfigError, and BagError), 1 anything else (docs/offline_tools.md);
128 + the signal's number when interrupted by SIGINT (130) or SIGTERM (143),
after the command's clean-up (a half-written output removed).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from types import FrameType

from theodolite_comp import __version__
from theodolite_comp.commands import register_all
from theodolite_comp.errors import BagError, TheodoliteCompError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_BAD_INPUT = 2
#: Commands that run ROS 2 nodes: rclpy handles their signals.
_ROS_COMMANDS = frozenset({"node", "calibrate"})


class Interrupted(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every clean-up runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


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
    with _terminate_as_interrupt(args.command not in _ROS_COMMANDS):
        return _status_of(handler, args, name)


def _status_of(
    handler: Callable[[argparse.Namespace], int], args: argparse.Namespace, name: str
) -> int:
    """The handler's exit status; an exception it raises said in one line, as its status."""
    try:
        return int(handler(args))
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM: cleaned up on the way here
        print(f"theodolite-comp {name}: interrupted", file=sys.stderr)
        return 128 + getattr(exc, "signum", signal.SIGINT)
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


@contextmanager
def _terminate_as_interrupt(wanted: bool) -> Iterator[None]:
    """While the command runs, SIGTERM raises `Interrupted` (its default ends the process at
    once, leaving a staging directory behind)."""
    if not wanted or threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, _frame: FrameType | None) -> None:
        signal.signal(signum, signal.SIG_IGN)  # a second one must not cut the clean-up short
        raise Interrupted(signum)

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


if __name__ == "__main__":
    sys.exit(main())
