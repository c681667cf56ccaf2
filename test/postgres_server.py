"""The PostgreSQL server the tests use: the configured one, or a throwaway one started here.

Switches (environment variables):

``THEODOLITE_TEST_POSTGRES_URL``
    Admin URL of a server (default ``postgresql+psycopg://postgres@127.0.0.1:5432/test``).
    ``skip`` skips every PostgreSQL test; the run's summary says so in a loud line.
``THEODOLITE_TEST_POSTGRES``
    ``auto`` (default): that server if it answers, else a throwaway one;
    ``existing``: that server or fail; ``throwaway``: always a throwaway one.
``THEODOLITE_TEST_POSTGRES_BIN``
    Directory holding ``initdb`` and ``pg_ctl`` (default: ``PATH``, then the newest
    ``/usr/lib/postgresql/*/bin``, where Debian's ``postgresql`` package puts them).
``THEODOLITE_TEST_POSTGRES_USER``
    When the tests run as root: the unprivileged user the throwaway server runs as
    (PostgreSQL refuses to run as root; default ``postgres``, else ``nobody``).

A throwaway server is a fresh ``initdb`` cluster in a temporary directory (trust
authentication, user ``postgres``), listening on 127.0.0.1 at a free port and on a
Unix socket in that directory, without fsync (its data live as long as the run);
it is stopped and removed at the end of the session.
"""

from __future__ import annotations

import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

URL_ENV = "THEODOLITE_TEST_POSTGRES_URL"
MODE_ENV = "THEODOLITE_TEST_POSTGRES"
BIN_ENV = "THEODOLITE_TEST_POSTGRES_BIN"
USER_ENV = "THEODOLITE_TEST_POSTGRES_USER"
DEFAULT_URL = "postgresql+psycopg://postgres@127.0.0.1:5432/test"
MODES = ("auto", "existing", "throwaway")
DEBIAN_BIN_GLOB = "/usr/lib/postgresql/*/bin"


class PostgresUnavailableError(RuntimeError):
    """No PostgreSQL server for the tests; the message says why and what to do."""


def unreachable_reason(url: str, timeout_s: int = 3) -> str | None:
    """None when `url` answers a query; else the first line of the error."""
    engine = create_engine(url, connect_args={"connect_timeout": timeout_s})
    try:
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
    except Exception as exc:  # any driver or server error means "does not answer"
        return f"{type(exc).__name__}: {str(exc).strip().splitlines()[0]}"
    finally:
        engine.dispose()
    return None


def server_binaries() -> Path | None:
    """The directory holding initdb and pg_ctl (module docstring), or None."""
    configured = os.environ.get(BIN_ENV)
    if configured:
        return Path(configured)
    initdb = shutil.which("initdb")
    if initdb is not None:
        return Path(initdb).resolve().parent
    found = sorted(
        Path("/usr/lib/postgresql").glob("*/bin/initdb"),
        key=lambda p: int(p.parts[-3]) if p.parts[-3].isdigit() else 0,
    )
    return found[-1].parent if found else None


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _server_user() -> str | None:
    """The user to run the server as: None when not root (run as ourselves)."""
    if os.geteuid() != 0:
        return None
    wanted = os.environ.get(USER_ENV)
    for name in [wanted] if wanted else ["postgres", "nobody"]:
        try:
            pwd.getpwnam(name)
        except KeyError:
            continue
        return name
    msg = f"running as root and user {wanted or 'postgres/nobody'} does not exist; set {USER_ENV}"
    raise PostgresUnavailableError(msg)


@dataclass
class ThrowawayServer:
    """A PostgreSQL cluster of this test session's own (module docstring)."""

    bindir: Path
    directory: Path
    port: int
    user: str | None

    @classmethod
    def start(cls, bindir: Path) -> ThrowawayServer:
        """initdb into a new temporary directory, start the server (PostgresUnavailableError)."""
        user = _server_user()
        directory = Path(tempfile.mkdtemp(prefix="theodolite-pg-"))
        server = cls(bindir, directory, _free_port(), user)
        try:
            if user is not None:
                entry = pwd.getpwnam(user)
                os.chown(directory, entry.pw_uid, entry.pw_gid)
            server._run(
                "initdb",
                "-D",
                str(server.data),
                "-U",
                "postgres",
                "--auth=trust",
                "--encoding=UTF8",
                "--locale=C",
                "--no-sync",
            )
            options = " ".join(
                (
                    "-c listen_addresses=127.0.0.1",
                    f"-c port={server.port}",
                    f"-c unix_socket_directories={directory}",
                    "-c fsync=off",
                    "-c synchronous_commit=off",
                    "-c full_page_writes=off",
                )
            )
            server._run(
                "pg_ctl", "-D", str(server.data), "-l", str(server.log), "-w", "-t", "60",
                "-o", options, "start",
            )  # fmt: skip
        except BaseException:
            server.remove()
            raise
        return server

    @property
    def data(self) -> Path:
        return self.directory / "data"

    @property
    def log(self) -> Path:
        return self.directory / "server.log"

    @property
    def url(self) -> str:
        """Admin URL (superuser postgres, database postgres)."""
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/postgres"

    def describe(self) -> str:
        who = f" as user {self.user}" if self.user else ""
        return f"a throwaway server ({self.bindir}) on 127.0.0.1:{self.port}{who}"

    def stop(self) -> None:
        """Stop the server (fast shutdown) and remove its directory."""
        try:
            if (self.data / "postmaster.pid").exists():
                self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "stop")
        finally:
            self.remove()

    def remove(self) -> None:
        shutil.rmtree(self.directory, ignore_errors=True)

    def _run(self, tool: str, *args: str) -> None:
        argv = [str(self.bindir / tool), *args]
        if self.user is not None:
            argv = ["runuser", "-u", self.user, "--", *argv]
        # A plain environment: the ROS wheels' LD_LIBRARY_PATH is no business of the server's.
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LC_ALL": "C", "LANG": "C"}
        done = subprocess.run(
            argv,
            cwd=self.directory,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        if done.returncode != 0:
            log = self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""
            msg = (
                f"{tool} failed (exit {done.returncode}): "
                f"{(done.stderr or done.stdout).strip()[-2000:]}\n{log}"
            )
            raise PostgresUnavailableError(msg)


@dataclass
class PostgresChoice:
    """What the session uses: an admin URL, and a throwaway server to stop (or None)."""

    admin_url: str
    description: str
    server: ThrowawayServer | None = None


def choose_server() -> PostgresChoice:
    """The configured server or a throwaway one (module docstring).

    Raises:
        PostgresUnavailableError: neither can be had; the message says what to do.
    """
    url = os.environ.get(URL_ENV, DEFAULT_URL)
    mode = os.environ.get(MODE_ENV, "auto")
    if mode not in MODES:
        msg = f"{MODE_ENV}={mode!r}: expected one of {', '.join(MODES)}"
        raise PostgresUnavailableError(msg)
    shown = make_url(url).render_as_string(hide_password=True)
    if mode != "throwaway":
        reason = unreachable_reason(url)
        if reason is None:
            return PostgresChoice(url, f"the server at {shown} ({URL_ENV})")
        if mode == "existing":
            msg = (
                f"PostgreSQL at {shown} does not answer ({reason}); start it, point {URL_ENV} "
                f"at another server, or unset {MODE_ENV} to let the tests start one"
            )
            raise PostgresUnavailableError(msg)
    bindir = server_binaries()
    if bindir is None or not (bindir / "initdb").exists():
        msg = (
            f"no PostgreSQL answers at {shown} and no server binaries to start one "
            f"(initdb not on PATH, in {DEBIAN_BIN_GLOB} or in {BIN_ENV}): install them "
            f"(apt-get install postgresql), point {URL_ENV} at a server, or set {URL_ENV}=skip"
        )
        raise PostgresUnavailableError(msg)
    server = ThrowawayServer.start(bindir)
    why = "" if mode == "throwaway" else f", since none answers at {shown}"
    return PostgresChoice(server.url, server.describe() + why, server)
