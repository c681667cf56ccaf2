"""Shared fixtures. DDS stays on this machine, on a domain id of this run's own.

PostgreSQL (`pg_database`, `new_pg_schema`): the server of
``THEODOLITE_TEST_POSTGRES_URL`` (default
``postgresql+psycopg://postgres@127.0.0.1:5432/test``) if it answers, else a
throwaway server this session starts itself (initdb into a temporary
directory, Debian's ``/usr/lib/postgresql/*/bin`` or ``initdb`` on PATH; as the
``postgres`` user when the tests run as root) and stops at the end. The session
gets a database of its own, dropped at the end, and each user a schema of its
own in it; parallel runs do not meet. ``THEODOLITE_TEST_POSTGRES=existing``
insists on the configured server, ``=throwaway`` always starts one;
``THEODOLITE_TEST_POSTGRES_URL=skip`` skips the PostgreSQL tests. The report's
header and its summary say which server was used, or why none was, in a loud
line (test/postgres_server.py has every switch).
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import postgres_server
import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from theodolite_comp.database import mask_url
from theodolite_comp.dds_isolation import isolate_dds

# Before anything can initialise rclpy: every test, whatever it imports.
DOMAIN_ID = isolate_dds()

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "test" / "data"


def data_path(name: str) -> Path:
    """A recording in test/data (see its PROVENANCE.md and test/data/README.md)."""
    path = DATA / name
    if not path.exists():
        pytest.fail(f"test data {path} is missing from the checkout (test/data/README.md)")
    return path


@pytest.fixture
def rclpy_context() -> Iterator[object]:
    """An initialised rclpy context of its own, shut down after the test."""
    import rclpy
    from rclpy.context import Context
    from rclpy.utilities import try_shutdown

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        try_shutdown(context=context)


#: What the session's PostgreSQL fixture chose, for the report's summary.
PG_STATUS: dict[str, str] = {}
PG_SKIP_PREFIX = "PostgreSQL tests skipped"


@pytest.fixture(scope="session")
def pg_admin_url() -> Iterator[str]:
    """Admin URL of the session's PostgreSQL server: the configured one or a throwaway one."""
    if os.environ.get(postgres_server.URL_ENV) == "skip":
        PG_STATUS["skipped"] = f"{postgres_server.URL_ENV}=skip"
        pytest.skip(f"{PG_SKIP_PREFIX}: {postgres_server.URL_ENV}=skip")
    try:
        choice = postgres_server.choose_server()
    except postgres_server.PostgresUnavailableError as err:
        PG_STATUS["failed"] = str(err).splitlines()[0]
        pytest.fail(str(err), pytrace=False)
    PG_STATUS["used"] = choice.description
    try:
        yield choice.admin_url
    finally:
        if choice.server is not None:
            choice.server.stop()


@pytest.fixture(scope="session")
def pg_database(pg_admin_url: str) -> Iterator[str]:
    """URL of a PostgreSQL database of this session's own."""
    name = f"theodolite_test_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    admin = create_engine(
        pg_admin_url, isolation_level="AUTOCOMMIT", connect_args={"connect_timeout": 5}
    )
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:
        admin.dispose()
        pytest.fail(
            f"PostgreSQL at {mask_url(pg_admin_url)} is unusable ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0]})",
            pytrace=False,
        )
    try:
        yield make_url(pg_admin_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def pytest_report_header(config: pytest.Config) -> list[str]:
    url = os.environ.get(postgres_server.URL_ENV, postgres_server.DEFAULT_URL)
    shown = url if url == "skip" else mask_url(url)
    mode = os.environ.get(postgres_server.MODE_ENV, "auto")
    return [f"PostgreSQL: {postgres_server.URL_ENV}={shown}, {postgres_server.MODE_ENV}={mode}"]


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    """Say which PostgreSQL server the tests used; a skip or failure of them, loudly."""
    skipped = [
        r
        for r in terminalreporter.stats.get("skipped", [])
        if isinstance(r.longrepr, tuple) and PG_SKIP_PREFIX in str(r.longrepr[-1])
    ]
    if skipped:
        terminalreporter.write_sep(
            "!",
            f"{len(skipped)} PostgreSQL tests SKIPPED ({PG_STATUS.get('skipped', 'see above')}):"
            " the database code was NOT tested on PostgreSQL",
            red=True,
            bold=True,
        )
    elif "failed" in PG_STATUS:
        terminalreporter.write_sep(
            "!", f"PostgreSQL unavailable: {PG_STATUS['failed']}", red=True, bold=True
        )
    elif "used" in PG_STATUS:
        terminalreporter.write_line(f"PostgreSQL tests ran on {PG_STATUS['used']}")


def new_pg_schema(base: str) -> str:
    """A new, empty schema in the database of `base`; its URL (search_path set)."""
    schema = f"t_{uuid.uuid4().hex[:12]}"
    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    engine.dispose()
    url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    return url.render_as_string(hide_password=False)
