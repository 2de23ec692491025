"""Cell fingerprint builds in a child process (``OIL_CELLS_PROCESS``, on by default).

The builder thread (:mod:`server.services.cell_builds`) shares its process's GIL with the
threads that answer requests: while a build runs Python code — reading a floor's 10^5
readings rows, placing its scans — every request waits a little each time it needs the
GIL back. Here the build runs in a child process, on its own interpreter: the builder
thread claims the floor and stores the result as before, and between the two only waits
for the child's answer (without the GIL). The child reads the floor's surveys from the same
database in its own session (opened per build, after the parent read the floor's counter,
and closed after it), builds both documents and compresses them; what it sends back is
what is stored (1.8 MB for a mall floor).

One child per app process, spawned at its first build (``spawn``: it copies none of
the parent's threads, locks or connections) and kept for later builds, and its memo of the
floors' cells with it; it runs ``OIL_CELLS_PROCESS_NICE`` (10) nicer than the app, as
background work (on a busy machine the requests get the CPU first); a child that died is
replaced at the next build (the failed build backs off as any failed build). An in-memory
SQLite database is not shared with another process: its builds run in the builder's
thread.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from sqlalchemy.engine import make_url

from server.db import engine_from_settings, make_sessionmaker
from server.models import BuildingRow, FloorRow
from server.services.cell_builds import build_values
from server.settings import Settings

_POOL: ProcessPoolExecutor | None = None
_LOCK = threading.Lock()


def shared(database_url: str) -> bool:
    """Whether another process can open the database (not an in-memory SQLite one)."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite":
        return True
    db = url.database or ""
    return bool(db) and db != ":memory:" and not db.startswith("file:")


def _child_init(nice: int, parent: int) -> None:
    """In the child: lower its priority, and end it when its parent is gone (a parent that
    ends by ``os._exit`` — ``oil serve`` after a stuck shutdown — never tells its pool)."""
    os.nice(nice)

    def _watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=_watch, daemon=True, name="oil-cells-parent").start()


def _pool(nice: int) -> ProcessPoolExecutor:
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ProcessPoolExecutor(
                max_workers=1,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_child_init,
                initargs=(nice, os.getpid()),
            )
        return _POOL


def shutdown(timeout: float = 5.0) -> None:
    """End the child process, if any: asked to, then terminated after ``timeout`` s (a
    build in progress is abandoned; its floor stays dirty and is built again)."""
    global _POOL
    with _LOCK:
        pool, _POOL = _POOL, None
    if pool is None:
        return
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    end = time.monotonic() + timeout
    for proc in procs:
        proc.join(max(0.0, end - time.monotonic()))
        if proc.is_alive():
            proc.terminate()
            proc.join(1.0)


def _drop(pool: ProcessPoolExecutor) -> None:
    global _POOL
    with _LOCK:
        if _POOL is pool:
            _POOL = None
    pool.shutdown(wait=False, cancel_futures=True)


def _child_build(settings: Settings, building_id: int, floor_id: int, version: int) -> Any:
    engine = engine_from_settings(settings, immediate=False)
    try:
        with make_sessionmaker(engine)() as rs:
            building, floor = rs.get(BuildingRow, building_id), rs.get(FloorRow, floor_id)
            if building is None or floor is None:
                raise LookupError(f"floor {floor_id} is gone")
            return build_values(
                rs, building=building, floor=floor, cells=settings.cells, version=version
            )
    finally:
        engine.dispose()


class ProcessRunner:
    """Runs :func:`server.services.cell_builds.build_values` of a floor in the child
    process, on the database of ``settings`` (a ``runner`` of
    :func:`~server.services.cell_builds.build_floor`).

    Parameters
    ----------
    settings : Settings
        The app's settings: its database and its cells' parameters.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings

    def close(self, timeout: float = 0.5) -> None:
        """End the child process (:func:`shutdown`), a build in progress with it (its
        wait raises ``BrokenProcessPool``); the next build starts another."""
        shutdown(timeout)

    def __call__(self, building_id: int, floor_id: int, version: int) -> dict[str, Any]:
        pool = _pool(self.settings.cells.process_nice)
        try:
            values: dict[str, Any] = pool.submit(
                _child_build, self.settings, building_id, floor_id, version
            ).result()
        except BrokenProcessPool:
            _drop(pool)  # the child died: the next build starts another
            raise
        return values
