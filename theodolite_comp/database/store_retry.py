"""A result that cannot be stored is not lost: retried within a bound, then kept in a file.

`store_or_keep` stores a record; while the database is only unavailable for
now (`DatabaseUnavailableError`: a SQLite write lock held longer than the busy
timeout, a PostgreSQL server away) it tries again until a deadline. When the
record still cannot be stored (or the database refuses it, e.g. a duplicate
id), it is written as a JSON export document (`exchange.write_json`, with its
campaign and run) to a new file, which ``theodolite-comp db import FILE``
stores later as it would have been.

Where: the first of `keep_dirs_of`'s places that takes the file (beside the
command's output, beside the SQLite file, the working directory, the user's
state directory). Each file is written whole or not at all (a temporary file
beside it, synced, then linked under its name), so a full disk leaves no
empty or partial ``.unstored.json`` that ``db import`` would refuse.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import tempfile
import time
from collections.abc import Callable, Sequence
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
#: Subdirectory of the user's state directory that takes what no other place would.
STATE_SUBDIR = "theodolite_comp"


def busy_timeout_for(store_timeout_s: float) -> float:
    """The SQLite busy timeout that gives about three attempts within ``store_timeout_s``."""
    return max(0.05, min(30.0, store_timeout_s / 3.0))


class KeepError(OSError):
    """No place took the file; the message names each place tried and why it refused.

    Attributes:
        refusals: "place: reason" per place tried.
    """

    def __init__(self, name: str, refusals: Sequence[str]) -> None:
        self.refusals = tuple(refusals)
        super().__init__(f"cannot keep {name} anywhere: {'; '.join(self.refusals)}")


@dataclass(frozen=True)
class StoreOutcome:
    """What became of a record.

    Attributes:
        stored: It is in the database.
        attempts: Attempts made.
        error: Why it is not stored ("" when it is).
        kept_in: The file holding it when it is not stored (None: stored, or no place took it).
        refusals: "place: reason" per place that did not take the file before ``kept_in``
            (or before giving up).
    """

    stored: bool
    attempts: int
    error: str = ""
    kept_in: Path | None = None
    refusals: tuple[str, ...] = ()


def store_or_keep(
    db: RegressionDatabase,
    record: CalibrationRecord,
    *,
    campaign: str,
    run: str,
    keep_dirs: Sequence[Path],
    timeout_s: float = DEFAULT_STORE_TIMEOUT_S,
    clock: Callable[[], float] = time.monotonic,
    sleep: Callable[[float], None] = time.sleep,
) -> StoreOutcome:
    """Store ``record``, retrying while the database is unavailable; else keep it in a file
    in the first of ``keep_dirs`` that takes it (never raises for a place that does not)."""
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
        try:
            kept, refusals = keep_unstored(
                record, campaign=campaign, run=run, directories=keep_dirs
            )
        except KeepError as err:
            return StoreOutcome(False, attempts, error, None, err.refusals)
        return StoreOutcome(False, attempts, error, kept, refusals)


def keep_unstored(
    record: CalibrationRecord, *, campaign: str, run: str, directories: Sequence[Path]
) -> tuple[Path, tuple[str, ...]]:
    """Write ``record`` to a new ``<calibration_id>.unstored.json`` in the first of
    ``directories`` that takes it (created if missing).

    The file is an export document: ``theodolite-comp db import FILE`` stores it.
    An existing file is never overwritten (a number is added to the name).

    Returns:
        The file, and "place: reason" for each place tried before it.

    Raises:
        KeepError: no place took it (each one's reason in the message).
    """
    text = io.StringIO()
    write_json([StoredResult(record, campaign, run)], text, SCHEMA_VERSION)
    content = text.getvalue().encode("utf-8")
    name = f"{record.calibration_id}.unstored.json"
    refusals: list[str] = []
    for directory in directories:
        try:
            directory.mkdir(parents=True, exist_ok=True)
            return write_new_file(directory, record.calibration_id, content), tuple(refusals)
        except OSError as err:
            refusals.append(f"{directory}: {err.strerror or err}")
    raise KeepError(name, refusals)


def write_new_file(
    directory: Path, stem: str, content: bytes, suffix: str = ".unstored.json"
) -> Path:
    """``content`` in a new file ``<stem>[.<n>]<suffix>`` of ``directory``, whole or not at all.

    Written to a temporary file beside it and synced first, then linked under
    the first free name (a link never replaces a file); where links are not
    supported, renamed onto a name that is free.

    Raises:
        OSError: the directory does not take it (nothing is left there).
    """
    fd, temporary = tempfile.mkstemp(prefix=f".{stem}.", suffix=".tmp", dir=directory)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(content)
            handle.flush()
            os.fsync(handle.fileno())
        for number in range(1000):
            path = directory / f"{stem}{f'.{number}' if number else ''}{suffix}"
            if _place(Path(temporary), path):
                _sync_directory(directory)
                return path
        raise FileExistsError(errno.EEXIST, f"no free name for {stem}{suffix}", str(directory))
    finally:
        Path(temporary).unlink(missing_ok=True)


def _place(temporary: Path, path: Path) -> bool:
    """Give ``temporary`` the name ``path`` unless that name is taken; whether it was."""
    try:
        os.link(temporary, path)
    except FileExistsError:
        return False
    except OSError as err:
        if err.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EMLINK):
            raise
        if path.exists() or path.is_symlink():
            return False
        os.replace(temporary, path)  # (a file system without hard links)
    return True


def _sync_directory(directory: Path) -> None:
    """The new name made durable (best effort: not every file system syncs a directory)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


def state_dir() -> Path:
    """The user's state directory for kept results: ``$XDG_STATE_HOME/theodolite_comp``,
    else ``~/.local/state/theodolite_comp`` (XDG: a relative XDG_STATE_HOME is ignored)."""
    configured = Path(os.environ.get("XDG_STATE_HOME", ""))
    base = configured if configured.is_absolute() else Path.home() / ".local" / "state"
    return base / STATE_SUBDIR


def keep_dirs_of(url: str, beside: Path | None = None) -> tuple[Path, ...]:
    """Where an unstored result may go, in the order tried: beside ``beside`` (the command's
    output) if given, beside a SQLite file, the working directory, the user's state directory."""
    places: list[Path] = []
    if beside is not None:
        places.append(beside.parent if str(beside.parent) else Path())
    try:
        parsed = parse_url(url, "")
    except DatabaseError:
        parsed = None
    database = (parsed.database or "") if parsed is not None else ""
    sqlite_file = parsed is not None and parsed.get_backend_name() == "sqlite"
    if sqlite_file and database and ":memory:" not in database:
        places.append(Path(database).expanduser().parent)
    with contextlib.suppress(OSError):  # a working directory removed takes nothing anyway
        places.append(Path.cwd())
    places.append(state_dir())
    unique: dict[Path, Path] = {}
    for place in places:
        unique.setdefault(place.absolute(), place)
    return tuple(unique.values())
