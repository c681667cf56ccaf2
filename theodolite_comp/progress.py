"""Progress of long work on stderr: a rewritten line on a terminal, every 10 % otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressLine:
    """Callable as ``progress(done, total)``; silent when disabled.

    Args:
        label: What is being done, e.g. "compensate: reading bag".
        enabled: False (e.g. ``--quiet``) prints nothing.
        stream: Where to print (stderr).
    """

    def __init__(self, label: str, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.label = label
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.last = 0.0
        self.last_decile = -1
        self.start = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        now = time.monotonic()
        fraction = min(done / total, 1.0)
        if self.tty:
            if now - self.last >= 0.2 or done >= total:
                end = "\n" if done >= total else ""
                print(
                    f"\r{self.label} {100 * fraction:5.1f} %", end=end, file=self.stream, flush=True
                )
                self.last = now
        elif now - self.start >= 2.0 or done >= total:
            decile = int(10 * fraction)
            if decile != self.last_decile:
                print(f"{self.label} {10 * decile} %", file=self.stream, flush=True)
                self.last_decile = decile
