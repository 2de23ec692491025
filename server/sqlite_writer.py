"""The SQLite writer queue: one writer at a time, in arrival order, across processes.

SQLite's own busy handler sleeps and retries, so under contention a writer can wait far
past its turn. :class:`SQLiteWriterQueue` installs on an engine (``IMMEDIATE``
transactions) a fair in-process lock (:class:`FairLock`) held for the whole write
transaction, then an ``flock`` shared by the processes of one database
(:class:`FileWriterLock`), then ``BEGIN IMMEDIATE``; both are released once COMMIT or
ROLLBACK has run (the dialect's ``do_commit``/``do_rollback`` are wrapped). A writer that
waits past the busy timeout gets the same "database is locked" ``OperationalError`` as
SQLite's (a 503, :mod:`server.problems`).
"""

from __future__ import annotations

import fcntl
import os
import sqlite3
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, event
from sqlalchemy.exc import OperationalError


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


def _locked(why: str) -> OperationalError:
    return OperationalError(
        "BEGIN IMMEDIATE", None, sqlite3.OperationalError(f"database is locked ({why})")
    )


def _raw(conn: Any) -> Any:
    """The DBAPI connection behind the pool's proxy (or the connection itself)."""
    return getattr(conn, "dbapi_connection", conn)


class SQLiteWriterQueue:
    """The writer lock of one SQLite engine: in-process FIFO, then the file lock.

    ``timeout_s``: the busy timeout, also the longest wait in the queue;
    ``lock_path_of``: the database file whose ``<file>.writers.lock`` serialises the
    processes (None: in-memory database, this process alone).
    """

    def __init__(self, timeout_s: float, *, lock_path_of: str | None) -> None:
        self.timeout_s = timeout_s
        self.lock = FairLock()
        self.files = FileWriterLock(lock_path_of) if lock_path_of else None

    def acquire(self, dbapi_conn: Any) -> None:
        """Take both locks for ``dbapi_conn`` (a no-op if it holds them already)."""
        if self.lock.holder is dbapi_conn:
            return
        deadline = time.monotonic() + self.timeout_s
        if not self.lock.acquire(self.timeout_s, holder=dbapi_conn):
            raise _locked("in-process writer queue")
        if self.files is not None and not self.files.acquire(deadline):
            self.lock.release(dbapi_conn)
            raise _locked("writer file lock")

    def release(self, dbapi_conn: Any) -> None:
        """Release both locks if ``dbapi_conn`` holds them (the next writer starts)."""
        if self.lock.holder is dbapi_conn and dbapi_conn is not None:
            if self.files is not None:
                self.files.release()
            self.lock.release(dbapi_conn)

    def install(self, engine: Engine) -> None:
        """Queue ``engine``'s transactions: locks at BEGIN, released after COMMIT or
        ROLLBACK (also the pool's reset-on-return rollback: a connection never goes back
        to the pool holding the lock). ``engine.writer_lock`` is the in-process lock."""
        engine.writer_lock = self.lock  # type: ignore[attr-defined]
        dialect = engine.dialect
        do_commit, do_rollback = dialect.do_commit, dialect.do_rollback

        @event.listens_for(engine, "begin")
        def _begin(conn: Any) -> None:
            dbapi_conn = conn.connection.dbapi_connection
            self.acquire(dbapi_conn)
            try:
                conn.exec_driver_sql("BEGIN IMMEDIATE")
            except BaseException:
                self.release(dbapi_conn)
                raise

        def _commit(dbapi_conn: Any) -> None:
            try:
                do_commit(dbapi_conn)
            finally:
                self.release(_raw(dbapi_conn))

        def _rollback(dbapi_conn: Any) -> None:
            try:
                do_rollback(dbapi_conn)
            finally:
                self.release(_raw(dbapi_conn))

        dialect.do_commit = _commit  # type: ignore[method-assign, assignment]
        dialect.do_rollback = _rollback  # type: ignore[method-assign, assignment]
