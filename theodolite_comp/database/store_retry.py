"""A result that cannot be stored is not lost: retried within a bound, then kept in a file.

`store_or_keep` stores a record; while the database is only unavailable for
now (`DatabaseUnavailableError`: a SQLite write lock held longer than the busy
timeout, a PostgreSQL server away) it tries again until a deadline. When the
record still cannot be stored (or the database refuses it, e.g. a duplicate
id), it is written as a JSON export document (`exchange.write_json`, with its
campaign and run) to a new file, which ``theodolite-comp db import FILE``
stores later as it would have been.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from theodolite_comp.database.core import RegressionDatabase
from theodolite_comp.database.engines import parse_url
from theodolite_comp.database.exchange import StoredResult, write_json
from theodolite_comp.database.migrations import SCHEMA_VERSION
from theodolite_comp.errors import DatabaseError, DatabaseUnavailableError
from theodolite_comp.procedure.calibration_record import CalibrationRecord

#: How long `store_or_keep` keeps trying by default, s.
DEFAULT_STORE_TIMEOUT_S = 60.0
#: Pause between two attempts, s.
RETRY_PAUSE_S = 0.5


def busy_timeout_for(store_timeout_s: float) -> float:
    """The SQLite busy timeout that gives about three attempts within ``store_timeout_s``."""
    return max(0.05, min(30.0, store_timeout_s / 3.0))


@dataclass(frozen=True)
class StoreOutcome:
    """What became of a record.

    Attributes:
        stored: It is in the database.
        attempts: Attempts made.
        error: Why it is not stored ("" when it is).
        kept_in: The file holding it when it is not stored.
    """

    stored: bool
    attempts: int
    error: str = ""
    kept_in: Path | None = None


def store_or_keep(
    db: RegressionDatabase,
    record: CalibrationRecord,
    *,
    campaign: str,
    run: str,
    keep_dir: Path,
    timeout_s: float = DEFAULT_STORE_TIMEOUT_S,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> StoreOutcome:
    """Store ``record``, retrying while the database is unavailable; else keep it in a file.

    Raises:
        OSError: the record could neither be stored nor written to ``keep_dir``.
    """
    deadline = clock() + timeout_s
    attempts = 0
    while True:
        attempts += 1
        try:
            db.store(record, campaign=campaign, run=run)
        except DatabaseUnavailableError as err:
            if clock() + RETRY_PAUSE_S < deadline:
                sleep(RETRY_PAUSE_S)
                continue
            error = str(err)
        except DatabaseError as err:
            error = str(err)
        else:
            return StoreOutcome(True, attempts)
        kept = keep_unstored(record, campaign=campaign, run=run, directory=keep_dir)
        return StoreOutcome(False, attempts, error, kept)


def keep_unstored(record: CalibrationRecord, *, campaign: str, run: str, directory: Path) -> Path:
    """Write ``record`` to a new ``<calibration_id>.unstored.json`` in ``directory``.

    The file is an export document: ``theodolite-comp db import FILE`` stores it.
    An existing file is never overwritten (a number is added to the name).

    Raises:
        OSError: the file cannot be written.
    """
    directory.mkdir(parents=True, exist_ok=True)
    for number in range(1000):
        suffix = f".{number}" if number else ""
        path = directory / f"{record.calibration_id}{suffix}.unstored.json"
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            continue
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            write_json([StoredResult(record, campaign, run)], handle, SCHEMA_VERSION)
        return path
    raise FileExistsError(f"{directory}: no free name for {record.calibration_id}.unstored.json")


def keep_dir_of(url: str, beside: Path | None = None) -> Path:
    """Where an unstored result goes: beside ``beside`` if given, else beside a SQLite file,
    else the working directory."""
    if beside is not None:
        return beside.parent if str(beside.parent) else Path()
    try:
        parsed = parse_url(url, "")
    except DatabaseError:
        return Path()
    database = parsed.database or ""
    if parsed.get_backend_name() == "sqlite" and database and ":memory:" not in database:
        return Path(database).expanduser().parent
    return Path()
