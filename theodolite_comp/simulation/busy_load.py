"""A busy machine on demand, and a harness that keeps its own share of it.

A ship's computer runs other programs beside the nodes; the live tests and
bench_pipeline put the nodes beside ``n`` busy processes (each a loop that never
sleeps, at the default priority: as greedy as any other program). What they
measure must then be the nodes' shortfall, not the harness's: the feeder and
probe raise their own priority (every thread of the process, since Linux keeps a
nice value per thread) once the nodes are started, so the nodes keep the
default priority they were started with.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: What one busy process runs: a loop that never sleeps.
BUSY_LOOP = "while True: pass"


@contextmanager
def busy_processes(count: int) -> Iterator[list[subprocess.Popen[bytes]]]:
    """``count`` processes that each keep a core busy, stopped (killed) on the way out."""
    procs = [
        subprocess.Popen([sys.executable, "-S", "-c", BUSY_LOOP], stdin=subprocess.DEVNULL)
        for _ in range(count)
    ]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


def _threads() -> list[int]:
    return [int(t.name) for t in Path("/proc/self/task").iterdir() if t.name.isdigit()]


def _set_niceness(value: int) -> bool:
    """Every thread of this process at nice ``value``; whether all of them could be set."""
    done = True
    for tid in _threads():
        try:
            os.setpriority(os.PRIO_PROCESS, tid, value)
        except PermissionError:
            done = False
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
    return done


@contextmanager
def raised_priority(by: int) -> Iterator[bool]:
    """This process's threads ``by`` nice levels above where they are, restored after.

    Yields whether it could (lowering the nice value needs CAP_SYS_NICE, e.g. root):
    without it the harness competes at the nodes' priority, and a caller says so.
    """
    before = os.getpriority(os.PRIO_PROCESS, 0)
    raised = by > 0 and _set_niceness(before - by)
    try:
        yield raised
    finally:
        if raised:
            _set_niceness(before)
