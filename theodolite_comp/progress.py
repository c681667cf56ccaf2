"""Progress of long work on stderr, drawn by rich.

On a terminal, a live bar (what, how far, time spent and left); lines printed
meanwhile appear above it. Elsewhere (a pipe, a log file, CI) no bar is
redrawn: step lines are printed as they come and each bar once, in its final
state, when it closes, without colour codes. ``--quiet`` (``enabled=False``)
prints nothing at all. Both classes are context managers, so a bar is closed
(and the terminal's cursor given back) when the work fails half-way too.
"""

from __future__ import annotations

import time
from types import TracebackType
from typing import TextIO

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TaskID,
    TaskProgressColumn,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)


def _console(stream: TextIO | None) -> Console:
    """stderr (or `stream`); plain text: no markup, highlighting or emoji in our messages."""
    if stream is None:
        return Console(stderr=True, highlight=False, emoji=False)
    return Console(file=stream, highlight=False, emoji=False)


class _Bar:
    """One rich Progress with one task, started on first use, stopped on close."""

    def __init__(self, label: str, enabled: bool, stream: TextIO | None) -> None:
        self.label = label
        self.enabled = enabled
        self.stream = stream
        self._progress: Progress | None = None
        self._task: TaskID | None = None

    def _columns(self) -> tuple[ProgressColumn, ...]:
        raise NotImplementedError

    def _open(self, total: int) -> tuple[Progress, TaskID]:
        if self._progress is None or self._task is None:
            self._progress = Progress(*self._columns(), console=_console(self.stream))
            self._task = self._progress.add_task(self.label, total=total)
            self._progress.start()
        return self._progress, self._task

    def close(self) -> None:
        """Stop the bar (prints its final state where there is no terminal)."""
        if self._progress is not None:
            self._progress.stop()
            self._progress = None

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class ProgressLine(_Bar):
    """Callable as ``progress(done, total)``; silent when disabled; closes itself at the end.

    Args:
        label: What is being done, e.g. "compensate: reading bag".
        enabled: False (e.g. ``--quiet``) prints nothing.
        stream: Where to print (stderr).
    """

    def __init__(self, label: str, enabled: bool = True, stream: TextIO | None = None) -> None:
        super().__init__(label, enabled, stream)

    def _columns(self) -> tuple[ProgressColumn, ...]:
        return (
            TextColumn("{task.description}", markup=False),
            BarColumn(),
            TaskProgressColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
        )

    def __enter__(self) -> ProgressLine:
        return self

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        progress, task = self._open(total)
        progress.update(task, completed=min(done, total), total=total)
        if done >= total:
            self.close()


class Steps(_Bar):
    """Numbered steps: prints ``demo [ k/N  12.3 s] what`` for each, with a bar of steps done.

    Args:
        total: Number of steps announced.
        enabled: False prints nothing (``--quiet``).
        stream: Where to print (stderr).
        label: The bar's and each line's prefix.
    """

    def __init__(
        self, total: int, enabled: bool = True, stream: TextIO | None = None, label: str = "demo"
    ) -> None:
        super().__init__(label, enabled, stream)
        self.total = total
        self.done = 0
        self.start = time.monotonic()

    def _columns(self) -> tuple[ProgressColumn, ...]:
        return (
            TextColumn("{task.description}", markup=False),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
        )

    def __enter__(self) -> Steps:
        return self

    @property
    def elapsed_s(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self.start

    def step(self, text: str) -> None:
        """Announce the next step (the previous one is done)."""
        if self.done and self._task is not None and self._progress is not None:
            self._progress.update(self._task, completed=self.done)
        self.done += 1
        width = len(str(self.total))
        self._print(f"[{self.done:>{width}}/{self.total} {self.elapsed_s:6.1f} s] {text}")

    def note(self, text: str) -> None:
        """A detail of the current step (indented, not counted)."""
        self._print(f"{'':>{2 * len(str(self.total)) + 12}}{text}")

    def finish(self) -> None:
        """Every step done: fill the bar and close it."""
        if self._progress is not None and self._task is not None:
            self._progress.update(self._task, completed=self.total)
        self.close()

    def _print(self, line: str) -> None:
        if not self.enabled:
            return
        progress, _ = self._open(self.total)
        progress.console.print(f"{self.label} {line}", markup=False, soft_wrap=True)
