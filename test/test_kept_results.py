"""Nothing computed is lost, and an interrupted command leaves nothing half-done (issue 24).

`regress` prints its estimates (and writes ``--json``) before it stores them; a
result the database does not take is kept whole in the first place that takes
it (beside ``--json``, beside the SQLite file, the working directory, the
user's state directory), each place that refused it said. The faults are real:
a full file system and read-only ones (tmpfs mounts, so root is needed), a
SQLite write lock held by another connection, a PostgreSQL server that goes
away after the command opened it (a relay cut when the store begins). Ctrl-C
and SIGTERM end `compensate`/`regress` with one line, status 130/143 and no
staging directory; a full disk is exit status 1 (no fault of the input).
"""

from __future__ import annotations

import json
import re
import selectors
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from file_systems import full_disk, read_only
from sqlalchemy.engine import make_url

from theodolite_comp.cli import EXIT_FAILURE, EXIT_OK, main
from theodolite_comp.database import RegressionDatabase
from theodolite_comp.database.store_retry import KeepError, keep_unstored
from theodolite_comp.procedure.calibration_record import CalibrationRecord
from theodolite_comp.simulation.bag_output import PARAMETERS_FILE, TRUTH_DIR, write_scenario_bag
from theodolite_comp.simulation.scenario import simulate

from conftest import new_pg_schema

SCRIPT = Path(sys.executable).with_name("theodolite-comp")


@dataclass(frozen=True)
class Bags:
    pre: Path
    calibration: Path  # `regress --json` of it, not stored

    @property
    def config(self) -> Path:
        return self.pre / TRUTH_DIR / PARAMETERS_FILE


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> Bags:
    root = tmp_path_factory.mktemp("kept")
    pre = root / "pre"
    write_scenario_bag(simulate(kind="pre_mission", duration_s=200.0, sea_state=3, seed=5), pre)
    calibration = root / "good.json"
    argv = ["regress", pre, "--config", pre / TRUTH_DIR / PARAMETERS_FILE, "--no-store"]
    assert main([str(a) for a in (*argv, "--quiet", "--json", calibration)]) == EXIT_OK
    return Bags(pre, calibration)


# -- file systems that refuse ---------------------------------------------------------------


@contextmanager
def write_lock(database: Path) -> Iterator[None]:
    """Another process's view: the SQLite write lock taken and held."""
    conn = sqlite3.connect(database, isolation_level=None, timeout=0)
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield
    finally:
        conn.rollback()
        conn.close()


class CutRelay:
    """A TCP relay to a PostgreSQL server that goes away when the command starts to store.

    It relays every connection (the command opening the database, reading
    its schema) until a client sends its first ``INSERT``: that is not
    passed on, every connection is closed and nothing listens any more, as
    when the server is stopped after the command opened it.
    """

    def __init__(self, host: str, port: int) -> None:
        self._upstream = (host, port)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = int(self._listener.getsockname()[1])
        self.cut = threading.Event()
        threading.Thread(target=self._run, daemon=True).start()

    def _run(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self._listener, selectors.EVENT_READ, None)
        sockets: list[socket.socket] = [self._listener]
        clients: set[socket.socket] = set()
        while not self.cut.is_set():
            for key, _ in selector.select(timeout=0.05):
                sock: socket.socket = key.fileobj  # type: ignore[assignment]
                if sock.fileno() == -1:
                    continue  # closed with its peer in this round
                if key.data is None:
                    client, _ = sock.accept()
                    server = socket.create_connection(self._upstream)
                    selector.register(client, selectors.EVENT_READ, server)
                    selector.register(server, selectors.EVENT_READ, client)
                    sockets += [client, server]
                    clients.add(client)
                    continue
                data = sock.recv(65536)
                if sock in clients and b"INSERT" in data.upper():
                    self.cut.set()
                    break
                if not data:  # one side closed: so is the other
                    for s in (sock, key.data):
                        selector.unregister(s)
                        s.close()
                    continue
                key.data.sendall(data)
        for s in sockets:
            s.close()

    def url(self, admin_url: str) -> str:
        return make_url(admin_url).set(host="127.0.0.1", port=self.port).render_as_string(False)


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str, str]:
    capsys.readouterr()
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def printed_estimates(out: str) -> tuple[str, str]:
    """(calibration id, the ErrR/ErrP/ErrH line) of regress's human summary."""
    found = re.search(r"calibration (\S+): accepted", out)
    assert found is not None, out
    (line,) = [line for line in out.splitlines() if "ErrR" in line and "ErrH" in line][:1]
    return found.group(1), line.strip()


def without_id(document: dict[str, Any]) -> dict[str, Any]:
    """A result's JSON but its id and time (each run's own)."""
    return {k: v for k, v in document.items() if k not in ("calibration_id", "stamp_ns")}


def imported(kept: Path, tmp_path: Path) -> CalibrationRecord:
    """The one record of a kept file, stored by `db import` into a new database."""
    url = f"sqlite:///{tmp_path / f'import-{uuid.uuid4().hex[:6]}.db'}"
    status = main(["db", "import", str(kept), "--database-url", url])
    assert status == EXIT_OK
    with RegressionDatabase(url) as db:
        (entry,) = db.entries()
    return entry.record


# -- nothing computed is lost ----------------------------------------------------------------


def test_a_full_disk_keeps_the_result_whole_in_the_next_place(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    database = tmp_path / "db" / "r.db"
    database.parent.mkdir()
    url = f"sqlite:///{database}"
    RegressionDatabase(url).close()
    with full_disk(tmp_path / "full") as full, write_lock(database):
        status, out, err = run(
            capsys,
            "regress",
            bags.pre,
            "--config",
            bags.config,
            "--database-url",
            url,
            "--store-timeout",
            "0.5",
            "--json",
            full / "result.json",
            "--quiet",
        )
        left_in_full = sorted(p.name for p in full.iterdir())
    assert status == EXIT_FAILURE, err
    assert "Traceback" not in err
    # The estimates were printed, whatever became of the files.
    calibration_id, estimates = printed_estimates(out)
    good = json.loads(bags.calibration.read_text())
    # No empty or partial file on the full disk (db import refused the 0-byte one).
    assert left_in_full == ["filler"], left_in_full
    assert f"--json {full / 'result.json'} not written" in err
    assert f"not kept in {full}: No space left on device" in err
    kept = database.parent / f"{calibration_id}.unstored.json"
    assert f"the result is kept in {kept}" in err
    record = imported(kept, tmp_path)
    assert record.calibration_id == calibration_id
    assert without_id(record.to_json_dict()) == without_id(good)
    assert f"{record.err_heading / 4.84813681109536e-06:+.2f}″" in estimates


def _regress_through(pg_url: str, bags: Bags, capsys: pytest.CaptureFixture[str]) -> Any:
    """``regress --json -`` through a relay to ``pg_url`` cut when the store begins."""
    RegressionDatabase(pg_url).close()  # the schema made: opening is then brief
    address = make_url(pg_url)
    relay = CutRelay(address.host or "127.0.0.1", address.port or 5432)
    outcome = run(
        capsys,
        "regress",
        bags.pre,
        "--config",
        bags.config,
        "--database-url",
        relay.url(pg_url),
        "--store-timeout",
        "1",
        "--json",
        "-",
        "--quiet",
    )
    assert relay.cut.is_set(), outcome
    return outcome


def test_a_server_gone_mid_run_keeps_the_result_in_the_state_directory(
    bags: Bags,
    tmp_path: Path,
    pg_database: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    pg_url = new_pg_schema(pg_database)  # a schema of its own
    state = tmp_path / "state"
    monkeypatch.setenv("XDG_STATE_HOME", str(state))
    with read_only(tmp_path / "cwd") as cwd:
        monkeypatch.chdir(cwd)
        status, out, err = _regress_through(pg_url, bags, capsys)
        monkeypatch.chdir(tmp_path)
    assert status == EXIT_FAILURE, err
    assert "Traceback" not in err and "cannot reach the regression database" in err
    result = json.loads(out)  # --json -: the result on stdout before the store was tried
    kept = state / "theodolite_comp" / f"{result['calibration_id']}.unstored.json"
    assert f"not kept in {cwd}: Read-only file system" in err
    assert f"the result is kept in {kept}" in err
    assert imported(kept, tmp_path).to_json_dict() == result
    # Stored later where it was meant to go, as it would have been.
    assert main(["db", "import", str(kept), "--database-url", pg_url]) == EXIT_OK
    with RegressionDatabase(pg_url) as db:
        assert db.get(result["calibration_id"]).to_json_dict() == result


def test_a_result_no_place_takes_is_still_printed(
    bags: Bags,
    tmp_path: Path,
    pg_database: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    pg_url = new_pg_schema(pg_database)  # a schema of its own
    with read_only(tmp_path / "cwd") as cwd, read_only(tmp_path / "state") as state:
        monkeypatch.setenv("XDG_STATE_HOME", str(state))
        monkeypatch.chdir(cwd)
        status, out, err = _regress_through(pg_url, bags, capsys)
        monkeypatch.chdir(tmp_path)
    assert status == EXIT_FAILURE, err
    assert "Traceback" not in err
    result = json.loads(out)
    assert without_id(result) == without_id(json.loads(bags.calibration.read_text()))
    assert "nor kept in a file (no place took it)" in err
    assert "the estimates printed above are all that is left of it" in err
    assert f"not kept in {state / 'theodolite_comp'}: Read-only file system" in err
    # The human summary went to stderr (--json -), before the store.
    assert err.index("ErrR") < err.index("not stored in")


def test_a_kept_file_is_whole_or_absent(bags: Bags, tmp_path: Path) -> None:
    record = CalibrationRecord.from_json_dict(json.loads(bags.calibration.read_text()))
    with full_disk(tmp_path / "full") as full:
        with pytest.raises(KeepError) as caught:
            keep_unstored(record, campaign="c", run="r", directories=[full])
        assert sorted(p.name for p in full.iterdir()) == ["filler"]
        assert f"{full}: No space left on device" in str(caught.value)
        kept, refusals = keep_unstored(
            record, campaign="c", run="r", directories=[full, tmp_path / "next"]
        )
    assert refusals == (f"{full}: No space left on device",)
    assert kept == tmp_path / "next" / f"{record.calibration_id}.unstored.json"
    assert imported(kept, tmp_path) == record
    assert sorted(p.name for p in kept.parent.iterdir()) == [kept.name]  # no temporary left


# -- a full disk, Ctrl-C, SIGTERM -------------------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_compensate_on_a_full_disk_exits_1_and_leaves_nothing(
    bags: Bags, tmp_path: Path, capsys: pytest.CaptureFixture[str], storage: str
) -> None:
    with full_disk(tmp_path / "full") as full:
        status, _, err = run(
            capsys,
            "compensate",
            bags.pre,
            "--config",
            bags.config,
            "--calibration",
            bags.calibration,
            "--out",
            full / "out",
            "--storage",
            storage,
            "--quiet",
        )
        left = sorted(p.name for p in full.iterdir())
    assert status == EXIT_FAILURE, err
    assert left == ["filler"]
    (line,) = err.strip().splitlines()
    assert "disk" in line or "No space left on device" in line, line


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_simulate_on_a_full_disk_exits_1_and_leaves_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], storage: str
) -> None:
    with full_disk(tmp_path / "full") as full:
        status, _, err = run(
            capsys, "simulate", full / "sim", "--duration", "30", "--storage", storage, "--quiet"
        )
        left = sorted(p.name for p in full.iterdir())
    assert status == EXIT_FAILURE, err
    assert left == ["filler"]
    (line,) = err.strip().splitlines()
    assert line.startswith(f"theodolite-comp simulate: could not write {full / 'sim'}: "), line
    assert ".simulate-" not in line  # the bag named, not its staging directory


def _interrupted(argv: list[str], tmp_path: Path, signum: int, ready: Callable[[], bool]) -> Any:
    """Run ``argv``, send ``signum`` once ``ready()``; (exit status, stderr). Retried when
    the command was done before the signal came."""
    for _ in range(8):
        # SIGINT as a terminal gives it: a shell's background job (a CI runner's) starts
        # with SIGINT ignored, which the children inherit; a handler is reset at exec.
        previous = signal.signal(signal.SIGINT, signal.default_int_handler)
        try:
            proc = subprocess.Popen(
                argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
            )
        finally:
            signal.signal(signal.SIGINT, previous)
        deadline = time.monotonic() + 120
        while proc.poll() is None and not ready() and time.monotonic() < deadline:
            time.sleep(0.001)
        if proc.poll() is None:
            proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
        if proc.returncode != EXIT_OK:
            return proc.returncode, err
        for p in tmp_path.iterdir():  # done just before the signal: again
            subprocess.run(["rm", "-rf", str(p)], check=True)
    pytest.fail("never interrupted while running")


def _staging(tmp_path: Path) -> bool:
    return any(".probe-" not in p.name for p in tmp_path.glob(".out.*"))


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_compensate_interrupted_while_writing_cleans_up(
    bags: Bags, tmp_path: Path, signum: int, status: int
) -> None:
    argv = [
        str(SCRIPT),
        "compensate",
        str(bags.pre),
        "--config",
        str(bags.config),
        "--calibration",
        str(bags.calibration),
        "--out",
        str(tmp_path / "out"),
        "--quiet",
    ]
    got, err = _interrupted(argv, tmp_path, signum, lambda: _staging(tmp_path))
    assert got == status, err
    assert err.strip().splitlines() == ["theodolite-comp compensate: interrupted"]
    assert [p.name for p in tmp_path.iterdir()] == [], "no output, no staging directory"


@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_regress_interrupted_says_so_in_one_line(
    bags: Bags, tmp_path: Path, signum: int, status: int
) -> None:
    database = tmp_path / "r.db"
    argv = [
        str(SCRIPT),
        "regress",
        str(bags.pre),
        "--config",
        str(bags.config),
        "--database-url",
        f"sqlite:///{database}",
        "--quiet",
    ]
    # Once the database is open the command is running (past Python's start).
    got, err = _interrupted(argv, tmp_path, signum, database.exists)
    assert got == status, err
    assert err.strip().splitlines() == ["theodolite-comp regress: interrupted"]
    with RegressionDatabase(f"sqlite:///{database}") as db:
        assert db.entries() == []
    assert {p.name for p in tmp_path.iterdir()} <= {"r.db", "r.db-wal", "r.db-shm"}
