"""The demo's output directory: assembled aside, renamed into place at the very end.

Nothing half-written is ever left under the requested name: everything is
written into a hidden staging directory beside it (same filesystem, so the
final ``rename`` is atomic) and the staging directory is removed on any
failure or Ctrl-C. An existing target is refused, unless it is empty, or it
is an earlier demo output (it holds `MARKER`) and ``force`` is given: then it
is replaced, again only once the new output is complete.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from theodolite_comp.errors import InputError

#: File that marks a directory as a demo output (what ``--force`` may replace).
MARKER = ".theodolite-comp-demo"


def check_target(out: Path, *, force: bool) -> None:
    """Refuse an output path the demo must not write (see the module docstring).

    Raises:
        InputError: the parent is missing, the path is a file, or a non-empty
            directory that ``force`` may not (or was not asked to) replace.
    """
    parent = out.absolute().parent
    if not parent.is_dir():
        raise InputError(f"--out {out}: the directory {parent} does not exist")
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir() or out.is_symlink():
        raise InputError(f"--out {out}: exists and is not a directory; choose a new output path")
    if not any(out.iterdir()):
        return
    if not force:
        raise InputError(
            f"--out {out}: exists and is not empty; choose a new output path "
            "(or --force to replace an earlier demo output)"
        )
    if not (out / MARKER).is_file():
        raise InputError(
            f"--out {out}: exists and is not an earlier demo output (no {MARKER}); "
            "--force replaces only those: choose a new output path"
        )


@contextmanager
def staged_output(out: Path, *, force: bool) -> Iterator[Path]:
    """Yield a fresh directory to fill; on success it becomes ``out``.

    Raises:
        InputError: see :func:`check_target` (checked before and again at the end).
    """
    check_target(out, force=force)
    parent = out.absolute().parent
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.demo-", dir=parent))
    try:
        staged = staging / out.name
        staged.mkdir()
        (staged / MARKER).write_text("theodolite-comp demo output\n", encoding="utf-8")
        yield staged
        check_target(out, force=force)
        if out.exists():
            # Empty, or an earlier demo output with --force: move it into the staging area
            # (removed below), then put the new output in its place.
            os.rename(out, staging / f"{out.name}.old")
        os.rename(staged, out)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
