"""Readiness: is the database reachable and at this code's schema revision, answered
within a second whatever it does.

The check reads ``alembic_version`` (one row; on SQLite it reads the file, where
``SELECT 1`` would not) in a daemon thread of its own (not the request thread pool,
which a frozen database may have filled) and is awaited for at most ``timeout`` seconds.
At most one check is in flight: while one is still waiting on the database, readiness
answers "not ready" at once instead of starting another (no threads pile up on a
database that accepts connections but never answers).
"""

from __future__ import annotations

import asyncio
import threading
from concurrent.futures import Future

from sqlalchemy import Engine

from server.db import revision_problem


class ReadinessProbe:
    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._pending: Future[str | None] | None = None
        self._lock = threading.Lock()

    def _ping(self, fut: Future[str | None]) -> None:
        try:
            with self.engine.connect() as conn:
                why = revision_problem(conn)
        except BaseException as exc:  # noqa: BLE001 - reported as "not ready"
            fut.set_exception(exc)
        else:
            fut.set_result(why)

    def _start(self) -> Future[str | None] | None:
        with self._lock:
            if self._pending is not None and not self._pending.done():
                return None
            fut: Future[str | None] = Future()
            self._pending = fut
        threading.Thread(target=self._ping, args=(fut,), daemon=True, name="oil-ready").start()
        return fut

    async def check(self, timeout: float = 1.0) -> str | None:
        """None if the database answered within ``timeout`` s and is at this code's
        revision, else why not (one line)."""
        fut = self._start()
        if fut is None:
            return "the previous database check is still waiting for an answer"
        try:
            why = await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(fut)), timeout)
        except TimeoutError:
            return f"the database did not answer within {timeout:g} s"
        except Exception as exc:  # noqa: BLE001 - any failure: not ready
            first = str(exc).splitlines()[0] if str(exc) else ""
            return f"the database is unreachable: {type(exc).__name__}: {first}"[:300]
        return why
