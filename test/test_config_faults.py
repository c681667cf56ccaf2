"""A parameter file that would hang or eat memory is refused at once (issue 24, item 13).

The real console script in a child process, bounded in time and address space
so that the old behaviour (hours, gigabytes) fails the test instead of the
machine: a YAML alias bomb in ``target_ids``, in ``motion_terms`` and under an
unknown key; a recursive alias; a FIFO, a directory and ``/dev/zero`` as
``--config``.
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest

from theodolite_comp.bounded_yaml import MAX_EXPANDED_NODES, load_bounded_yaml
from theodolite_comp.cli import EXIT_BAD_INPUT
from theodolite_comp.errors import ConfigError

SCRIPT = Path(sys.executable).with_name("theodolite-comp")
CONFIG = Path(__file__).parents[1] / "config" / "theodolite_comp.yaml"
#: Far above the console script's few seconds of imports; far below the old hours.
TIME_LIMIT_S = 60.0
ADDRESS_SPACE = 3 * 1024**3


def laughs(levels: int, width: int = 9) -> list[str]:
    """``bomb0: &l0 [lol x width]``, then each level ``width`` aliases of the one before."""
    lines = [f"    bomb0: &l0 [{', '.join(['lol'] * width)}]"]
    lines += [f"    bomb{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels)]
    return lines


def config_with(tmp_path: Path, key: str, value: str, name: str) -> Path:
    """The shipped parameter file with ``key`` under '/**' set to ``value`` after the bomb."""
    text = CONFIG.read_text(encoding="utf-8")
    lines = "\n".join([*laughs(9), f"    {key}: {value}"])
    pattern = rf"^    {re.escape(key)}: .*$"
    if re.search(pattern, text, flags=re.M):
        text = re.sub(pattern, lambda _: lines, text, count=1, flags=re.M)
    else:
        text = text.replace("  ros__parameters:\n", "  ros__parameters:\n" + lines + "\n", 1)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (ADDRESS_SPACE, ADDRESS_SPACE))


def regress_with(config: Path, tmp_path: Path) -> tuple[int, str, float]:
    """``regress`` of a bag that does not exist with ``--config config``: status, stderr, s."""
    start = time.monotonic()
    done = subprocess.run(
        [str(SCRIPT), "regress", str(tmp_path / "no-bag"), "--config", str(config)],
        capture_output=True,
        text=True,
        timeout=TIME_LIMIT_S,
        preexec_fn=limited,
        check=False,
    )
    return done.returncode, done.stderr, time.monotonic() - start


@pytest.mark.parametrize(
    ("key", "value"),
    [("target_ids", "*l8"), ("motion_terms", "*l8"), ("an_unknown_key", "*l8")],
)
def test_an_alias_bomb_anywhere_in_a_config_is_refused_at_once(
    tmp_path: Path, key: str, value: str
) -> None:
    config = config_with(tmp_path, key, value, key)
    status, err, _ = regress_with(config, tmp_path)
    assert status == EXIT_BAD_INPUT, err
    assert f"expands to more than {MAX_EXPANDED_NODES:,} values" in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_the_bound_counts_aliases_at_every_use_and_allows_a_real_config(tmp_path: Path) -> None:
    # l4 (66 430 values) twice is below the bound, l6 (5.4 million) twice above: refused
    # without building them.
    below = tmp_path / "below.yaml"
    below.write_text("\n".join(["top:", *laughs(5), "    all: *l4"]).replace("    ", "  "))
    assert len(load_bounded_yaml(below, "file")["top"]["all"]) == 9
    above = tmp_path / "above.yaml"
    above.write_text("\n".join(["top:", *laughs(7), "    all: [*l6, *l6]"]).replace("    ", "  "))
    start = time.monotonic()
    with pytest.raises(ConfigError, match="expands to more than"):
        load_bounded_yaml(above, "file")
    assert time.monotonic() - start < 5.0
    document = load_bounded_yaml(CONFIG, "parameter file")
    assert document["/**"]["ros__parameters"]["target_ids"]  # the shipped file reads
    recursive = tmp_path / "recursive.yaml"
    recursive.write_text("a: &a\n  b: *a\n")
    with pytest.raises(ConfigError, match="alias refers to the value that holds it"):
        load_bounded_yaml(recursive, "file")


def test_a_config_that_is_not_a_regular_file_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)  # no writer: opening it for reading blocks forever
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    for config, kind in ((fifo, "a FIFO"), (folder, "a directory"), (Path("/dev/zero"), "device")):
        status, err, seconds = regress_with(config, tmp_path)
        assert status == EXIT_BAD_INPUT, (config, err)
        assert f"parameter file {config} is {kind}" in err or kind in err, err
        assert "not a regular file" in err and err.count("\n") == 1, err
        assert seconds < TIME_LIMIT_S
