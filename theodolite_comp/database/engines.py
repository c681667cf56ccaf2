"""Database URLs and engines: which backends, how passwords are masked, how SQLite is set up."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import unquote

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError, DBAPIError
from sqlalchemy.pool import StaticPool

from theodolite_comp.errors import DatabaseConfigError

#: Query parameters whose value is a credential (libpq: password, sslpassword; and the like).
_SECRET_QUERY_KEY = re.compile(r"pass|pwd|secret|token|key", re.IGNORECASE)


@dataclass(frozen=True)
class _UrlParts:
    """A URL cut where credentials can hide, without trusting it to be well formed.

    ``scheme`` ends with ``://`` (empty when there is none); ``userinfo`` is
    everything before the last ``@`` of the part before ``?`` (None without an
    ``@``, or without an authority: ``sqlite:///path``), so that an unencoded
    ``@`` or ``/`` in a password stays inside it.
    """

    scheme: str
    userinfo: str | None
    rest: str
    query: str | None

    @classmethod
    def of(cls, url: str) -> _UrlParts:
        scheme, sep, tail = url.partition("://")
        if not sep:
            scheme, tail = "", url
        else:
            scheme += sep
        base, qmark, query = tail.partition("?")
        userinfo = None
        at = base.rfind("@")
        if at >= 0 and not base.startswith("/"):
            userinfo, base = base[:at], base[at:]
        return cls(scheme, userinfo, base, query if qmark else None)

    @property
    def password(self) -> str | None:
        if self.userinfo is None or ":" not in self.userinfo:
            return None
        return self.userinfo.partition(":")[2]

    def query_secrets(self) -> list[str]:
        pairs = (item.partition("=") for item in (self.query or "").split("&"))
        return [value for key, _, value in pairs if value and _SECRET_QUERY_KEY.search(key)]

    def masked(self) -> str:
        text = self.scheme
        if self.userinfo is not None:
            user, colon, _ = self.userinfo.partition(":")
            text += f"{user}:***" if colon else user
        text += self.rest
        if self.query is not None:
            items = []
            for item in self.query.split("&"):
                key, eq, value = item.partition("=")
                secret = eq and value and _SECRET_QUERY_KEY.search(key)
                items.append(f"{key}=***" if secret else item)
            text += "?" + "&".join(items)
        return text


def mask_url(url: str | URL) -> str:
    """The URL with every credential replaced by ``***``, also for malformed URLs.

    The password of the user information (even one holding an unencoded
    ``@`` or ``/``) and the value of any query parameter named like a
    credential (``?password=...``, ``sslpassword``, ``token`` ...) are masked.
    """
    text = url.render_as_string(hide_password=False) if isinstance(url, URL) else str(url)
    return _UrlParts.of(text).masked()


def url_secrets(url: str) -> list[str]:
    """Every credential in a URL, as written and percent-decoded, longest first.

    For scrubbing the drivers' messages, which may quote them.
    """
    parts = _UrlParts.of(str(url))
    found = [*parts.query_secrets(), *([parts.password] if parts.password else [])]
    secrets = {s for value in found for s in (value, unquote(value)) if s}
    return sorted(secrets, key=len, reverse=True)


def parse_url(url: str, masked: str) -> URL:
    """The SQLAlchemy URL of a supported backend (SQLite, PostgreSQL with psycopg 3).

    Raises:
        DatabaseConfigError: not a URL, a malformed one (a non-numeric port, an
            unencoded ``@`` in the user information), or an unsupported backend
            (``masked`` names it).
    """
    if not isinstance(url, str) or not url.strip():
        raise DatabaseConfigError(f"database_url: expected a URL, got {url!r}")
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
