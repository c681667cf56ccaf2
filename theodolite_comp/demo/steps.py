"""What the demo is doing, on stderr: one line per step, numbered, with the time so far."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Steps:
    """Prints ``demo [ k/N  12.3 s] what`` for each step; silent when disabled.

    Args:
        total: Number of steps announced.
        enabled: False prints nothing (``--quiet``).
        stream: Where to print (stderr).
    """

    def __init__(self, total: int, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.total = total
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.done = 0
        self.start = time.monotonic()

    @property
    def elapsed_s(self) -> float:
        """Seconds since the start."""
        return time.monotonic() - self.start

    def step(self, text: str) -> None:
        """Announce the next step."""
        self.done += 1
        self._print(
            f"[{self.done:>{len(str(self.total))}}/{self.total} {self.elapsed_s:6.1f} s] {text}"
        )

    def note(self, text: str) -> None:
        """A detail of the current step (indented, not counted)."""
        self._print(f"{'':>{2 * len(str(self.total)) + 12}}{text}")

    def _print(self, line: str) -> None:
        if self.enabled:
            print(f"demo {line}", file=self.stream, flush=True)
