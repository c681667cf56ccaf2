"""Database URLs and engines: which backends, how SQLite is set up (masking: credentials.py)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError
from sqlalchemy.pool import StaticPool

from theodolite_comp.credentials import MASK, has_masked_password, mask_url, url_secrets
from theodolite_comp.errors import DatabaseConfigError

__all__ = [
    "is_connect_failure",
    "is_lock_timeout",
    "make_engines",
    "mask_url",
    "parse_url",
    "url_secrets",
]


def parse_url(url: str, masked: str) -> URL:
    """The SQLAlchemy URL of a supported backend (SQLite, PostgreSQL with psycopg 3).

    Raises:
        DatabaseConfigError: not a URL, a malformed one (a non-numeric port, an
            unencoded ``@`` in the user information), or an unsupported backend
            (``masked`` names it).
    """
    if not isinstance(url, str) or not url.strip():
        raise DatabaseConfigError(f"database_url: expected a URL, got {url!r}")
    if has_masked_password(url):
        raise DatabaseConfigError(
            f"database_url {masked or mask_url(url)!r}: the password is masked ({MASK}), as "
            "theodolite-comp writes a URL into its outputs; give the real one with "
            "--database-url URL (or in the parameter file)"
        )
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError) as err:
        detail = "a non-numeric port? " if "int()" in str(err) else ""
        raise DatabaseConfigError(
            f"database_url: cannot parse {masked!r} ({detail}expected "
            "sqlite:///FILE or postgresql+psycopg://USER:PASSWORD@HOST:PORT/DB)"
        ) from None
    if parsed.host and "@" in parsed.host:
        raise DatabaseConfigError(
            f"database_url {masked!r}: more than one '@' before the host; write an '@' "
            "of the user name or password as %40"
        )
    if parsed.drivername in ("postgresql", "postgres"):
        parsed = parsed.set(drivername="postgresql+psycopg")
    backend = parsed.get_backend_name()
    driver = parsed.get_driver_name()
    if backend == "sqlite" and driver == "pysqlite":
        return parsed
    if backend == "postgresql" and driver == "psycopg":
        return parsed
    raise DatabaseConfigError(
        f"database_url {masked!r}: unsupported backend {parsed.drivername!r}; "
        "use sqlite:///FILE or postgresql+psycopg://USER@HOST:PORT/DB"
    )


def make_engines(
    url: URL, masked: str, busy_timeout_s: float, connect_timeout_s: float
) -> tuple[Engine, Engine, bool]:
    """The read engine, the write engine (SQLite: ``BEGIN IMMEDIATE``), and whether in memory.

    Raises:
        DatabaseConfigError: the SQLite file's directory does not exist.
    """
    if url.get_backend_name() == "postgresql":
        engine = create_engine(
            url,
            connect_args={"connect_timeout": max(2, math.ceil(connect_timeout_s))},
            pool_pre_ping=True,
        )
        return engine, engine, False
    database = url.database or ""
    in_memory = database in ("", ":memory:") or database.startswith("file::memory:")
    if in_memory:
        engine = create_engine(
            url,
            poolclass=StaticPool,
            connect_args={"check_same_thread": False, "timeout": busy_timeout_s},
        )
    else:
        parent = Path(database).expanduser().resolve().parent
        if not parent.is_dir():
            raise DatabaseConfigError(f"cannot open {masked}: directory {parent} does not exist")
        engine = create_engine(url, connect_args={"timeout": busy_timeout_s})
    busy_ms = int(busy_timeout_s * 1000)

    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        # SQLAlchemy, not sqlite3, emits BEGIN (so DDL is transactional and
        # writers can take the lock up front with BEGIN IMMEDIATE).
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA foreign_keys = ON")
        cursor.execute(f"PRAGMA busy_timeout = {busy_ms}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn: Any) -> None:
        immediate = conn.get_execution_options().get("theodolite_write", False)
        conn.exec_driver_sql("BEGIN IMMEDIATE" if immediate else "BEGIN")

    return engine, engine.execution_options(theodolite_write=True), in_memory


def is_lock_timeout(exc: DBAPIError) -> bool:
    """True when SQLite gave up waiting for another writer's lock (the busy timeout ran out)."""
    text = str(exc.orig).lower()
    return "database is locked" in text or "database is busy" in text


def is_connect_failure(exc: DBAPIError) -> bool:
    """True when the driver's error says the server or file could not be reached."""
    text = str(exc.orig).lower()
    return any(
        token in text
        for token in (
            "connection refused",
            "connection failed",
            "could not connect",
            "unable to open database",
            "timeout expired",
            "could not translate host name",
            "no such host",
        )
    )
