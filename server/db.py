"""Engine, sessions and migrations.

SQLite (the embedded default) gets WAL journaling, enforced foreign keys and a busy
timeout on every connection; PostgreSQL is used as is. Alembic is the only way the
schema is made: :func:`migrate` upgrades a database to the newest revision.
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).resolve().parents[1] / "migrations"


def is_sqlite(url: str) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


class FairLock:
    """A FIFO lock with direct hand-off: threads acquire it in the order they asked for it.

    SQLite's own busy handler sleeps and retries, so under contention a writer can wait
    far past its turn (p95 ~1 s, and at worst "database is locked"). Writers of one
    process queue here instead; SQLite's busy timeout still arbitrates between processes.
    Each waiter sleeps on its own primitive lock and ``release`` wakes only the next one
    (it becomes the holder at once): no thundering herd of woken threads fighting for the
    GIL on every commit.
    """

    def __init__(self) -> None:
        self._mutex = threading.Lock()
        self._queue: deque[list[Any]] = deque()  # [wake-up lock, holder, granted]
        self.holder: object | None = None  #: what holds it (a DBAPI connection), or None

    def acquire(self, timeout: float | None = None, *, holder: object = True) -> bool:
        """Wait for our turn (at most ``timeout`` s); False on timeout."""
        with self._mutex:
            if self.holder is None and not self._queue:
                self.holder = holder
                return True
            wake = threading.Lock()
            wake.acquire()
            me = [wake, holder, False]
            self._queue.append(me)
        if timeout is None:
            wake.acquire()
        else:
            wake.acquire(timeout=max(timeout, 0.0))
        with self._mutex:
            if me[2]:  # granted (possibly just as we timed out)
                return True
            self._queue.remove(me)
            return False

    def release(self, holder: object = True) -> None:
        """Release if ``holder`` holds it (a no-op otherwise); hand it to the next waiter."""
        with self._mutex:
            if self.holder is not holder or holder is None:
                return
            if self._queue:
                nxt = self._queue.popleft()
                nxt[2] = True
                self.holder = nxt[1]
                nxt[0].release()
            else:
                self.holder = None

    @property
    def waiting(self) -> int:
        return len(self._queue)


class FileWriterLock:
    """An exclusive ``flock`` on ``<database>.writers.lock``, polled every millisecond up to
    a deadline (flock has no timeout). Reopened after a fork (a lock is per open file).
    The kernel drops it if the process dies."""

    def __init__(self, database: str) -> None:
        self.path = str(Path(database).expanduser().resolve()) + ".writers.lock"
        self._fd: int | None = None
        self._pid = 0

    def _file(self) -> int:
        if self._fd is None or self._pid != os.getpid():
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            self._pid = os.getpid()
        return self._fd

    def acquire(self, deadline: float) -> bool:
        fd = self._file()
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return True
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    return False
                time.sleep(0.001)

    def release(self) -> None:
        if self._fd is not None and self._pid == os.getpid():
            fcntl.flock(self._fd, fcntl.LOCK_UN)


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
    url: str, *, busy_timeout_ms: int = 10_000, immediate: bool = True, **kwargs: Any
) -> Engine:
    """An engine for ``url``; SQLite connections get WAL, foreign keys and a busy timeout.

    SQLite transactions begin ``IMMEDIATE`` (take the write lock first) unless
    ``immediate=False``: a read-only engine whose deferred transactions read a WAL snapshot
    without waiting for, or blocking, a writer.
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

        # Writers: a fair in-process lock held for the whole write transaction, so the
        # process's writers queue in arrival order instead of sleeping in SQLite's busy
        # handler; then BEGIN IMMEDIATE (the file lock, busy timeout against other
        # processes). A writer that waits past the busy timeout in the queue gets the same
        # "database is locked" OperationalError as SQLite's (a 503, server/problems.py).
        writer_lock = FairLock()
        engine.writer_lock = writer_lock  # type: ignore[attr-defined]
        timeout_s = busy_timeout_ms / 1000
        dialect = engine.dialect
        do_commit, do_rollback = dialect.do_commit, dialect.do_rollback
        # Between processes (uvicorn workers): an flock on a file next to the database,
        # taken by the holder of the in-process lock and polled every millisecond, so a
        # writer of another process starts within ~1 ms of the commit instead of after
        # SQLite's busy-handler back-off (sleeps of up to 100 ms).
        files = FileWriterLock(database) if database and database != ":memory:" else None
        if files is not None and database.startswith("file:"):
            files = None

        @event.listens_for(engine, "begin")
        def _sqlite_begin(conn: Any) -> None:
            dbapi_conn = conn.connection.dbapi_connection
            if writer_lock.holder is not dbapi_conn:
                deadline = time.monotonic() + timeout_s
                if not writer_lock.acquire(timeout_s, holder=dbapi_conn):
                    raise OperationalError(
                        "BEGIN IMMEDIATE",
                        None,
                        sqlite3.OperationalError("database is locked (in-process writer queue)"),
                    )
                if files is not None and not files.acquire(deadline):
                    writer_lock.release(dbapi_conn)
                    raise OperationalError(
                        "BEGIN IMMEDIATE",
                        None,
                        sqlite3.OperationalError("database is locked (writer file lock)"),
                    )
            try:
                conn.exec_driver_sql("BEGIN IMMEDIATE")
            except BaseException:
                _release(dbapi_conn)
                raise

        def _release(raw: Any) -> None:
            if writer_lock.holder is raw and raw is not None:
                if files is not None:
                    files.release()
                writer_lock.release(raw)

        # Released once COMMIT/ROLLBACK has run (also the pool's reset-on-return rollback:
        # a connection never goes back to the pool holding the lock).
        def _raw(c: Any) -> Any:  # the pool's proxy, or the DBAPI connection itself
            return getattr(c, "dbapi_connection", c)

        def _commit(dbapi_conn: Any) -> None:
            try:
                do_commit(dbapi_conn)
            finally:
                _release(_raw(dbapi_conn))

        def _rollback(dbapi_conn: Any) -> None:
            try:
                do_rollback(dbapi_conn)
            finally:
                _release(_raw(dbapi_conn))

        dialect.do_commit = _commit  # type: ignore[method-assign]
        dialect.do_rollback = _rollback  # type: ignore[method-assign]
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    return create_engine(url, **kwargs)


def make_sessionmaker(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(bind=engine, expire_on_commit=False)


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


def migrate(engine_or_url: Engine | str, revision: str = "head") -> None:
    """Upgrade the database to ``revision`` (default: the newest).

    Alembic's ``context`` is process-global, so upgrades in one process run one at a time;
    across processes the database serialises them (see ``migrations/env.py``).
    """
    from alembic import command

    engine = make_engine(engine_or_url) if isinstance(engine_or_url, str) else engine_or_url
    try:
        with _MIGRATE_LOCK:
            command.upgrade(alembic_config(engine), revision)
    finally:
        if isinstance(engine_or_url, str):
            engine.dispose()
