"""Shared fixtures. DDS stays on this machine, on a domain id of this run's own.

PostgreSQL (`pg_database`, `new_pg_schema`): the server of
``THEODOLITE_TEST_POSTGRES_URL`` (default
``postgresql+psycopg://postgres@127.0.0.1:5432/test``) gets a database of this
session's own, dropped at the end, and each user a schema of its own in it;
parallel runs do not meet. An unreachable server fails the tests that need it;
``THEODOLITE_TEST_POSTGRES_URL=skip`` skips them, said so in the summary.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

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


PG_ENV = "THEODOLITE_TEST_POSTGRES_URL"
PG_DEFAULT = "postgresql+psycopg://postgres@127.0.0.1:5432/test"


@pytest.fixture(scope="session")
def pg_database() -> Iterator[str]:
    """URL of a PostgreSQL database of this session's own."""
    admin_url = os.environ.get(PG_ENV, PG_DEFAULT)
    if admin_url == "skip":
        pytest.skip(f"PostgreSQL tests skipped: {PG_ENV}=skip")
    name = f"theodolite_test_{os.getpid()}_{uuid.uuid4().hex[:8]}"
    admin = create_engine(
        admin_url, isolation_level="AUTOCOMMIT", connect_args={"connect_timeout": 5}
    )
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
    except Exception as exc:
        admin.dispose()
        pytest.fail(
            f"PostgreSQL at {mask_url(admin_url)} is unusable ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0]}); start it, point {PG_ENV} at another server, "
            f"or set {PG_ENV}=skip",
            pytrace=False,
        )
    try:
        yield make_url(admin_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


def new_pg_schema(base: str) -> str:
    """A new, empty schema in the database of `base`; its URL (search_path set)."""
    schema = f"t_{uuid.uuid4().hex[:12]}"
    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    engine.dispose()
    url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    return url.render_as_string(hide_password=False)
