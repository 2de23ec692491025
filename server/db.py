"""Engine, sessions and migrations.

SQLite (the embedded default) gets WAL journaling, enforced foreign keys and a busy
timeout on every connection; PostgreSQL is used as is. Alembic is the only way the
schema is made: :func:`migrate` upgrades a database to the newest revision.
"""

from __future__ import annotations

import fcntl
import logging
import math
import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, Engine, create_engine, event, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker

from server.sqlite_writer import SQLiteWriterQueue

_log = logging.getLogger("oil.server")
MIGRATIONS_DIR = Path(__file__).resolve().parents[1] / "migrations"


def is_sqlite(url: str) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


@contextmanager
def sqlite_migration_lock(engine: Engine) -> Iterator[None]:
    """Serialise schema upgrades of one SQLite database across processes: an exclusive
    ``flock`` on ``<database>.migrate.lock``, held around the whole upgrade (Alembic reads
    the current revision outside the write lock on SQLite, so two replicas starting at once
    could both run the same migration). No-op for other back ends and in-memory databases
    (PostgreSQL takes an advisory lock in ``migrations/env.py``). Blocks like that lock; the
    kernel drops it with a dead process."""
    database = engine.url.database if engine.dialect.name == "sqlite" else None
    if not database or database == ":memory:" or database.startswith("file:"):
        yield
        return
    path = str(Path(database).expanduser().resolve()) + ".migrate.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the file releases the lock


def make_engine(
    url: str,
    *,
    busy_timeout_ms: int = 10_000,
    immediate: bool = True,
    connect_timeout: float | None = None,
    statement_timeout: float | None = None,
    pool_timeout: float | None = None,
    **kwargs: Any,
) -> Engine:
    """An engine for ``url``; SQLite connections get WAL, foreign keys and a busy timeout.

    SQLite transactions begin ``IMMEDIATE`` (take the write lock first) unless
    ``immediate=False``: a read-only engine whose deferred transactions read a WAL snapshot
    without waiting for, or blocking, a writer.

    PostgreSQL: ``connect_timeout`` (s) bounds opening a connection, ``statement_timeout``
    (s, 0: none) each statement on the server, ``pool_timeout`` (s) the wait for a pooled
    connection; a pooled connection is pinged before use.
    """
    if is_sqlite(url):
        sa_url = make_url(url)
        database = sa_url.database
        if database and database != ":memory:" and not database.startswith("file:"):
            Path(database).expanduser().resolve().parent.mkdir(parents=True, exist_ok=True)
        connect_args = kwargs.pop("connect_args", {})
        connect_args.setdefault("check_same_thread", False)
        connect_args.setdefault("timeout", busy_timeout_ms / 1000)
        engine = create_engine(url, connect_args=connect_args, **kwargs)

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:  # pragma: no cover - trivial
            # pysqlite opens transactions lazily; take control so BEGIN is explicit.
            dbapi_conn.isolation_level = None
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_ms)}")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        if not immediate:

            @event.listens_for(engine, "begin")
            def _sqlite_begin_deferred(conn: Any) -> None:  # pragma: no cover - trivial
                conn.exec_driver_sql("BEGIN")

            return engine

        # Writers queue in arrival order in this process and take a file lock against
        # other processes, then BEGIN IMMEDIATE (server/sqlite_writer.py).
        files = database if database and database != ":memory:" else None
        if files is not None and files.startswith("file:"):
            files = None
        SQLiteWriterQueue(busy_timeout_ms / 1000, lock_path_of=files).install(engine)
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    if pool_timeout is not None:
        kwargs.setdefault("pool_timeout", pool_timeout)
    connect_args = dict(kwargs.pop("connect_args", {}))
    if connect_timeout is not None and make_url(url).get_backend_name() == "postgresql":
        # libpq takes whole seconds (at least 2); psycopg applies it to the whole connect
        connect_args.setdefault("connect_timeout", max(2, math.ceil(connect_timeout)))
    if statement_timeout and make_url(url).get_backend_name() == "postgresql":
        ms = int(statement_timeout * 1000)
        connect_args.setdefault("options", f"-c statement_timeout={ms}")
    return create_engine(url, connect_args=connect_args, **kwargs)


def engine_from_settings(settings: Any, *, immediate: bool = True) -> Engine:
    """:func:`make_engine` with the timeouts of ``settings`` (a :class:`Settings`)."""
    return make_engine(
        settings.database_url,
        busy_timeout_ms=settings.sqlite_busy_timeout_ms,
        immediate=immediate,
        connect_timeout=settings.db_connect_timeout,
        statement_timeout=settings.db_statement_timeout,
        pool_timeout=settings.db_pool_timeout,
    )


class OilSession(Session):
    """A session whose :meth:`close` survives a connection the database dropped.

    Closing rolls back what is open; when the database ended the connection meanwhile (a
    restart, ``pg_terminate_backend``) that ROLLBACK fails, after the work it closes was
    done: a read's answer was made, a write committed or raised before. The server side of
    the transaction is gone with the connection, the pool discards it, and the failure is
    logged as a warning rather than turning a 200 into a 503 (or, after the response
    started, into an "unhandled error")."""

    def close(self) -> None:
        from sqlalchemy.exc import SQLAlchemyError

        from server.problems import database_unavailable

        try:
            super().close()
        except SQLAlchemyError as exc:
            if not database_unavailable(exc):
                raise
            first = (str(exc).splitlines() or [type(exc).__name__])[0]
            _log.warning("database connection lost while closing a session: %s", first)


def make_sessionmaker(engine: Engine) -> sessionmaker[OilSession]:
    return sessionmaker(bind=engine, class_=OilSession, expire_on_commit=False)


@contextmanager
def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A session in one transaction: commit on success, roll back on any error."""
    with factory() as session:
        try:
            yield session
            session.commit()
        except BaseException:
            session.rollback()
            raise


def alembic_config(engine: Engine | None = None) -> Any:
    """An Alembic config that works from an installed package (no alembic.ini needed)."""
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    if engine is not None:
        cfg.attributes["engine"] = engine
    return cfg


_MIGRATE_LOCK = threading.Lock()


class SchemaRevisionError(RuntimeError):
    """The database's schema is at a revision this code cannot migrate from (a newer
    OIL's, or one unknown): one line naming it, for ``oil serve`` and the app's start."""


@lru_cache(maxsize=1)
def head_revision() -> str:
    """The newest revision of ``migrations/`` (what this code serves)."""
    from alembic.script import ScriptDirectory

    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "migrations/ has no revision"
    return head


def revision_problem(conn: Connection) -> str | None:
    """None if the database is at :func:`head_revision`, else why not (one line): not
    migrated, behind (``OIL_MIGRATE_ON_START=false`` and nobody migrated it) or ahead
    (a newer OIL migrated it). Database errors that are not about the schema propagate."""
    from sqlalchemy.exc import DBAPIError

    from server.problems import database_unavailable

    try:
        found = sorted(conn.execute(text("SELECT version_num FROM alembic_version")).scalars())
    except DBAPIError as exc:
        if database_unavailable(exc):
            raise
        return f"the database has no OIL schema (not migrated; this server needs {head_revision()})"
    if found == [head_revision()]:
        return None
    at = ", ".join(found) or "none"
    return (
        f"the database is at revision {at}; this server needs {head_revision()} "
        "(`oil serve` migrates at start; a newer OIL's database needs that OIL)"
    )


def migrate(engine_or_url: Engine | str, revision: str = "head") -> None:
    """Upgrade the database to ``revision`` (default: the newest).

    Alembic's ``context`` is process-global, so upgrades in one process run one at a time;
    across processes the database serialises them (see ``migrations/env.py``). A database
    at a revision ``migrations/`` does not know (a newer OIL's) is a
    :class:`SchemaRevisionError` naming it, not Alembic's traceback.
    """
    from alembic import command
    from alembic.util import CommandError

    engine = make_engine(engine_or_url) if isinstance(engine_or_url, str) else engine_or_url
    try:
        with _MIGRATE_LOCK:
            command.upgrade(alembic_config(engine), revision)
    except CommandError as exc:
        raise SchemaRevisionError(
            f"{exc}: the database was migrated by a newer OIL (run that version, or "
            "restore a backup made before it)"
        ) from exc
    finally:
        if isinstance(engine_or_url, str):
            engine.dispose()
