"""Configuration and options that would hang, eat memory or crash are refused in one line.

Issue 24, item 13: the real console script in a child process, bounded in
time and address space so that the old behaviour (hours, gigabytes) fails the
test instead of the machine: a YAML alias bomb in ``target_ids``, in
``motion_terms`` and under an unknown key; a recursive alias; a FIFO, a
directory and ``/dev/zero`` as ``--config``. Item 14, in part: a topic option
naming a topic of another type (a KeyError traceback), and a ``--params-file``
the node executables cannot use (an RCLError traceback); a FIFO or /dev/zero
as ``--calibration``, as an import file, or as a bag's metadata.yaml or
storage file (a hang, 17 GB, a MemoryError traceback).
"""

from __future__ import annotations

import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_runs import run_cli
from test_database import make_record

from theodolite_comp.bounded_yaml import MAX_EXPANDED_NODES, load_bounded_yaml
from theodolite_comp.cli import EXIT_BAD_INPUT
from theodolite_comp.errors import ConfigError
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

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


def bounded_run(*argv: str) -> subprocess.CompletedProcess[str]:
    """A child bounded in time and address space (TimeoutExpired past `TIME_LIMIT_S`)."""
    return subprocess.run(
        list(argv),
        capture_output=True,
        text=True,
        timeout=TIME_LIMIT_S,
        preexec_fn=limited,
        check=False,
    )


def regress_with(config: Path, tmp_path: Path) -> tuple[int, str, float]:
    """``regress`` of a bag that does not exist with ``--config config``: status, stderr, s."""
    start = time.monotonic()
    done = bounded_run(str(SCRIPT), "regress", str(tmp_path / "no-bag"), "--config", str(config))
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


# -- topic options naming a topic of another type ----------------------------------------------

ATTITUDE = "theodolite_comp_msgs/msg/ShipAttitude"
FIX = "sensor_msgs/msg/NavSatFix"


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("topics") / "pre"
    write_scenario_bag(simulate(kind="pre_mission", duration_s=20.0, sea_state=2, seed=4), path)
    return path


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        (
            ("--attitude-topic", "/gps1/fix"),
            f"topic /gps1/fix ({FIX}) is named both as the attitude topic (expected {ATTITUDE}) "
            f"and as the gps1 topic (expected {FIX})",
        ),
        (
            ("--attitude-topic", "/gps1/fix", "--gps1-topic", "/elsewhere"),
            f"topic /gps1/fix cannot be read: {FIX} has no field 'roll'",
        ),
        (
            ("--theodolite-topic", "/attitude"),
            f"topic /attitude ({ATTITUDE}) is named both as the theodolite topic (expected "
            "theodolite_comp_msgs/msg/TheodoliteAngles) and as the attitude topic",
        ),
    ],
)
def test_a_topic_of_another_type_is_refused_naming_its_type_and_the_one_expected(
    bag: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    options: tuple[str, ...],
    expected: str,
) -> None:
    config = bag / TRUTH_DIR / PARAMETERS_FILE
    calibration = tmp_path / "calibration.json"  # in force: compensate reads the GPS topics too
    calibration.write_text(json.dumps(make_record("cal").to_json_dict()), encoding="utf-8")
    for command, extra in (
        ("regress", ("--no-store",)),
        ("compensate", ("--out", str(tmp_path / "out"), "--calibration", str(calibration))),
    ):
        status, _out, err = run_cli(capsys, command, bag, "--config", config, *options, *extra)
        assert status == EXIT_BAD_INPUT, (command, err)
        assert expected in err and err.count("\n") == 1, (command, err)
        if "cannot be read" in expected:
            assert err.endswith(f"(read as the attitude topic: expected {ATTITUDE})\n"), err
        assert not (tmp_path / "out").exists()


# -- a --params-file the node executables cannot use --------------------------------------------


def node_start(*ros_args: str) -> subprocess.CompletedProcess[str]:
    return bounded_run(str(SCRIPT.with_name("fusion_node")), "--ros-args", *ros_args)


def test_a_params_file_the_nodes_cannot_use_is_refused_in_one_line(tmp_path: Path) -> None:
    broken = tmp_path / "broken.yaml"
    broken.write_text("/**:\n  ros__parameters:\n    lever_arm_gps1: [1.0, 2.0\n")
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    cases = (
        (broken, f"{broken} is not valid YAML: while parsing a flow sequence; expected ','"),
        (tmp_path / "none.yaml", f"cannot read parameter file {tmp_path / 'none.yaml'}: No such"),
        (fifo, f"parameter file {fifo} is a FIFO, not a regular file"),
    )
    for path, expected in cases:
        done = node_start("--params-file", str(path))
        assert done.returncode == EXIT_BAD_INPUT, done.stderr
        assert done.stderr == f"fusion_node: cannot start: {done.stderr.split(': ', 2)[2]}"
        assert expected in done.stderr and done.stderr.count("\n") == 1, done.stderr
    # What only rcl refuses (a remap rule it cannot parse): its own log line, then ours.
    done = node_start("-r", "not a rule")
    assert done.returncode == EXIT_BAD_INPUT and "Traceback" not in done.stderr, done.stderr
    assert "fusion_node: cannot start: failed to initialize rcl: Couldn't parse remap rule" in (
        done.stderr
    )
    assert ", at /" not in done.stderr  # rcl's C source locations left out


# -- input files that would block or never end ---------------------------------------------------


def _bag_with(bag: Path, target: Path, name: str, make: str) -> Path:
    """A copy of `bag` whose file `name` is a FIFO (make 'fifo') or a link to /dev/zero."""
    target.mkdir()
    for f in bag.iterdir():
        if f.is_file():
            (target / f.name).write_bytes(f.read_bytes())
    (target / name).unlink()
    if make == "fifo":
        os.mkfifo(target / name)
    else:
        (target / name).symlink_to("/dev/zero")
    return target


def test_input_files_that_are_not_regular_files_are_refused_at_once(
    bag: Path, tmp_path: Path
) -> None:
    """A FIFO as `--calibration`, an import file or a bag's file blocked the command; one linked
    to /dev/zero grew until it was killed (17 GB for `--calibration`) or raised MemoryError
    (a bag's metadata.yaml): each is refused in one line (issue 24, items 13 and 14)."""
    config = bag / TRUTH_DIR / PARAMETERS_FILE
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)  # no writer: opening it for reading blocks forever
    storage = next(f.name for f in bag.iterdir() if f.suffix == ".mcap")
    bags = {
        f"{name} {make}": _bag_with(bag, tmp_path / f"{make}-{name}", name, make)
        for name, make in (("metadata.yaml", "fifo"), ("metadata.yaml", "zero"), (storage, "fifo"))
    }
    url = f"sqlite:///{tmp_path / 'r.db'}"
    out = str(tmp_path / "out")
    calibration = tmp_path / "calibration.json"
    calibration.write_text(json.dumps(make_record("cal").to_json_dict()), encoding="utf-8")
    cases: list[tuple[tuple[str, ...], str]] = []
    for path, kind in ((fifo, "a FIFO"), (Path("/dev/zero"), "a character device")):
        compensate = ("compensate", str(bag), "--config", str(config), "--out", out)
        cases.append(((*compensate, "--calibration", str(path)), f"--calibration {path} is {kind}"))
        cases.append((("db", "import", str(path), "--database-url", url), f"file {path} is {kind}"))
    for what, damaged in bags.items():
        name = what.split()[0]
        kind = "a FIFO" if what.endswith("fifo") else "a character device"
        expected = f"bag {damaged}: {damaged / name} is {kind}, not a regular file"
        with_config = (str(damaged), "--config", str(config))
        cases.append((("regress", *with_config, "--no-store"), expected))
        given = ("--calibration", str(calibration))
        cases.append((("compensate", *with_config, "--out", out, *given), expected))
        cases.append((("provenance", str(damaged)), expected))
    for argv, expected in cases:
        start = time.monotonic()
        quiet = ("--quiet",) if argv[0] in ("regress", "compensate") else ()
        done = bounded_run(str(SCRIPT), *argv, *quiet)
        assert done.returncode == EXIT_BAD_INPUT, (argv, done.stderr)
        assert expected in done.stderr and done.stderr.count("\n") == 1, (argv, done.stderr)
        assert "not a regular file" in done.stderr, done.stderr
        assert time.monotonic() - start < TIME_LIMIT_S
        assert not Path(out).exists()
