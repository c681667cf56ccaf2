"""Progress on stderr (rich): plain lines off a terminal, a live bar on one, nothing when quiet."""

from __future__ import annotations

import io
import os
import pty
import re
import select

import pytest

from theodolite_comp.progress import ProgressLine, Steps

ANSI = re.compile(r"\x1b\[")


def test_progress_line_off_a_terminal_prints_its_final_state_once() -> None:
    stream = io.StringIO()
    progress = ProgressLine("compensate: reading bag", stream=stream)
    for done in range(0, 100_001, 20_000):
        progress(done, 100_000)
    lines = stream.getvalue().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("compensate: reading bag") and "100%" in lines[0]
    assert not ANSI.search(stream.getvalue()), "colour codes in a log"


def test_quiet_prints_nothing() -> None:
    stream = io.StringIO()
    with ProgressLine("regress: reading bag", enabled=False, stream=stream) as progress:
        progress(5, 10)
        progress(10, 10)
    with Steps(3, enabled=False, stream=stream) as steps:
        steps.step("one")
        steps.note("detail")
        steps.finish()
    assert stream.getvalue() == ""


def test_a_failure_half_way_closes_the_bar_where_it_stopped() -> None:
    stream = io.StringIO()
    with pytest.raises(RuntimeError), ProgressLine("simulate: writing bag", stream=stream) as p:
        p(40, 100)
        raise RuntimeError("disk full")
    (line,) = stream.getvalue().splitlines()
    assert " 40%" in line


def test_steps_number_each_step_and_indent_notes() -> None:
    stream = io.StringIO()
    with Steps(12, stream=stream) as steps:
        steps.step("swing table, sea state 1 [default rates]")  # brackets are not markup
        steps.note("Ks 0.760: accepted")
        steps.step("report")
        steps.finish()
    lines = stream.getvalue().splitlines()
    assert re.fullmatch(
        r"demo \[ 1/12 +\d+\.\d s\] swing table, sea state 1 \[default rates\]", lines[0]
    )
    assert lines[1] == "demo " + " " * (2 * 2 + 12) + "Ks 0.760: accepted"
    assert re.fullmatch(r"demo \[ 2/12 +\d+\.\d s\] report", lines[2])
    assert lines[3].startswith("demo") and "12/12" in lines[3]  # the closed bar: all done
    assert len(lines) == 4
    assert steps.elapsed_s >= 0.0


def _drain(fd: int) -> str:
    """Everything written to a pty so far (read until it stays quiet)."""
    chunks = []
    while select.select([fd], [], [], 0.5)[0]:
        chunks.append(os.read(fd, 65536))
    return b"".join(chunks).decode()


def test_on_a_terminal_the_bar_is_live_and_gives_the_cursor_back() -> None:
    leader, follower = pty.openpty()
    try:
        with os.fdopen(follower, "w", closefd=False) as tty:
            assert tty.isatty()
            with pytest.raises(KeyboardInterrupt), ProgressLine("read", stream=tty) as p:
                p(1, 4)
                raise KeyboardInterrupt
            tty.flush()
        output = _drain(leader)
    finally:
        os.close(leader)
        os.close(follower)
    assert "\x1b[?25l" in output, "no live bar (cursor not hidden)"
    assert output.rindex("\x1b[?25h") > output.rindex("\x1b[?25l"), "cursor left hidden"
    assert "25%" in output
