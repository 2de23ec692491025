"""server/db.py: the fair in-process SQLite writer lock and the writers' file lock."""

from __future__ import annotations

import pytest


def test_fair_lock_serves_waiters_in_arrival_order():
    import threading
    import time

    from server.sqlite_writer import FairLock

    lock = FairLock()
    assert lock.acquire(holder="first")
    order: list[int] = []
    threads = []
    for i in range(5):
        t = threading.Thread(
            target=lambda i=i: (lock.acquire(holder=i), order.append(i), lock.release(i))
        )
        t.start()
        threads.append(t)
        deadline = time.monotonic() + 10.0
        while lock.waiting < i + 1:  # each one queued before the next arrives
            assert time.monotonic() < deadline, f"waiter {i} never queued"
            time.sleep(0.001)
    lock.release("not-the-holder")  # a no-op
    assert order == []
    lock.release("first")
    for t in threads:
        t.join(5)
    assert order == [0, 1, 2, 3, 4]
    assert lock.waiting == 0
    assert lock.acquire(0.0, holder="a")  # free again once every waiter has released
    assert not lock.acquire(0.0, holder="b")  # held: a zero timeout fails at once
    lock.release("a")
    assert lock.acquire(0.0, holder="b")
    lock.release("b")


def test_writer_queue_past_the_busy_timeout_is_locked_operational_error(tmp_path):
    from sqlalchemy import text
    from sqlalchemy.exc import OperationalError

    from server.db import make_engine

    engine = make_engine(f"sqlite:///{tmp_path / 'q.db'}", busy_timeout_ms=50)
    try:
        assert engine.writer_lock.acquire(holder="someone")  # another writer of this process
        with (
            pytest.raises(OperationalError, match="database is locked"),
            engine.begin() as conn,
        ):
            conn.execute(text("SELECT 1"))
        engine.writer_lock.release("someone")
        with engine.begin() as conn:  # and the lock is not leaked by the failed begin
            conn.execute(text("CREATE TABLE t (x INTEGER)"))
        assert engine.writer_lock.holder is None
    finally:
        engine.dispose()


def test_writers_of_two_processes_meet_on_the_file_lock(tmp_path):
    """Two engines on one file (as two worker processes: each its own lock file handle):
    the second writer waits on the flock next to the database, not in SQLite's busy
    handler, times out as a locked OperationalError, and gets in once the first commits."""
    from sqlalchemy import text
    from sqlalchemy.exc import OperationalError

    from server.db import make_engine

    url = f"sqlite:///{tmp_path / 'w.db'}"
    a, b = make_engine(url, busy_timeout_ms=300), make_engine(url, busy_timeout_ms=300)
    try:
        with a.begin() as ca:
            ca.execute(text("CREATE TABLE t (x INTEGER)"))
        assert (tmp_path / "w.db.writers.lock").exists()
        with a.begin() as ca:
            ca.execute(text("INSERT INTO t VALUES (1)"))
            with pytest.raises(OperationalError, match="writer file lock"), b.begin() as cb:
                cb.execute(text("INSERT INTO t VALUES (2)"))
        with b.begin() as cb:  # a committed: the file lock is free again
            cb.execute(text("INSERT INTO t VALUES (2)"))
        with a.connect() as ca:
            assert ca.execute(text("SELECT count(*) FROM t")).scalar() == 2
        assert a.writer_lock.holder is None and b.writer_lock.holder is None
    finally:
        a.dispose()
        b.dispose()
