"""Database faults under a bounded bind load (issue 15, acceptance): the database
unreachable, frozen and restarted (PostgreSQL behind a :class:`FaultProxy`), and a SQLite
database held locked by another process's transaction. Every request is answered —
201, or 503 with ``Retry-After`` — within the configured bound; after recovery every bind
is stored exactly once and the derived state equals a recomputation."""

from __future__ import annotations

import queue
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field

import httpx
import pytest
from sqlalchemy import func, select
from sqlalchemy.engine import make_url

from server.models import BindRow, ScanRow
from tests.conftest import bearer
from tests.server.faults import FaultProxy, live_server, proxied_url
from tests.server.services.test_diagrams import body as diagram_bind
from tests.server.services.test_diagrams import stored_is_recomputed
from tests.server.services.test_organic import assert_consistent

REQUEST_TIMEOUT = 1.0  # the server's bound (OIL_REQUEST_TIMEOUT) in these tests
#: What "within the bound" allows on top: scheduling on a loaded 2-core machine.
BOUND = REQUEST_TIMEOUT + 4.0
SPACES = ("1-A", "1-B", "1-C", "1-CORR")


@pytest.fixture
def proxy(db_backend, migrated_url):
    if db_backend != "postgres":
        yield None
        return
    p = FaultProxy("127.0.0.1", make_url(migrated_url).port or 5432)
    yield p
    p.resume()
    p.close()


@pytest.fixture
def settings(settings, proxy):
    """Short timeouts; on PostgreSQL the app reaches its database through ``proxy``."""
    update = {
        "request_timeout": REQUEST_TIMEOUT,
        "db_pool_timeout": 0.5,
        "db_connect_timeout": 1.0,
        "db_statement_timeout": 2.0,
        "sqlite_busy_timeout_ms": 300,
    }
    if proxy is not None:
        update["database_url"] = proxied_url(settings.database_url, proxy.port)
    return settings.model_copy(update=update)


@dataclass
class Load:
    """Binds sent by a few threads; each is re-sent (same id) until it is stored."""

    base: str
    token: str
    bodies: list[dict]
    answers: list[tuple[int, float, str | None]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    stored: int = 0
    #: Set once the fault has begun: after the first binds, the senders wait for it, so
    #: the rest of the load meets the fault however slow or fast the machine is.
    fault_started: threading.Event = field(default_factory=threading.Event)
    wait_after: int | None = None

    def run(self, threads: int = 4, give_up_s: float = 40.0) -> None:
        todo: queue.Queue[dict] = queue.Queue()
        for b in self.bodies:
            todo.put(b)
        lock = threading.Lock()
        stop_at = time.monotonic() + give_up_s

        def worker() -> None:
            with httpx.Client(base_url=self.base, timeout=BOUND + 5) as c:
                while time.monotonic() < stop_at:
                    try:
                        b = todo.get_nowait()
                    except queue.Empty:
                        return
                    while time.monotonic() < stop_at and not self._send(c, b, lock):
                        time.sleep(0.05)

        pool = [threading.Thread(target=worker) for _ in range(threads)]
        for t in pool:
            t.start()
        for t in pool:
            t.join()

    def _send(self, c: httpx.Client, b: dict, lock: threading.Lock) -> bool:
        if self.wait_after is not None and self.stored >= self.wait_after:
            self.fault_started.wait(20)
        t0 = time.monotonic()
        try:
            r = c.post("/v1/binds", json=b, headers=bearer(self.token))
        except httpx.TransportError as exc:  # never expected: the server always answers
            with lock:
                self.errors.append(repr(exc))
            return False
        with lock:
            self.answers.append(
                (r.status_code, time.monotonic() - t0, r.headers.get("retry-after"))
            )
            if r.status_code == 201:
                self.stored += 1
        return r.status_code == 201


def _bodies(n: int) -> list[dict]:
    return [diagram_bind(SPACES[i % len(SPACES)]) for i in range(n)]


def _with_fault(load: Load, start: Callable[[], None], stop: Callable[[], None]) -> None:
    """Run ``load``; the fault begins after the first binds and lasts 1.5 s (the senders
    hold the rest of the load until it has begun)."""
    load.wait_after = 3
    runner = threading.Thread(target=load.run)
    runner.start()
    deadline = time.monotonic() + 20
    while load.stored < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    start()
    load.fault_started.set()
    time.sleep(1.5)
    stop()
    runner.join()


def _check(app, load: Load, *, faulted: bool = True) -> None:
    assert load.errors == []  # every request answered
    statuses = {s for s, _, _ in load.answers}
    assert statuses <= {201, 503}, statuses
    assert all(ra == "1" for s, _, ra in load.answers if s == 503)
    slowest = max(t for _, t, _ in load.answers)
    assert slowest <= BOUND, slowest
    if faulted:
        assert 503 in statuses  # the fault was seen (and answered)
    with app.state.sessionmaker() as s:
        ids = s.scalars(select(BindRow.client_uuid)).all()
        assert sorted(map(str, ids)) == sorted(b["id"] for b in load.bodies)  # once each
        n_scans = s.scalar(select(func.count()).select_from(ScanRow))
        assert n_scans == sum(len(b["scans"]) for b in load.bodies)
    print(  # the figures of docs/operations.md (pytest -s)
        f"answers {len(load.answers)}: {sum(s == 503 for s, _, _ in load.answers)} x 503, "
        f"slowest {slowest:.2f} s (bound {BOUND:g} s)"
    )
    stored_is_recomputed(app)  # the Voronoi diagram equals a full recompute
    assert_consistent(app, fixed_point=False)  # fingerprints = their accepted binds


@pytest.fixture
def pg_only(db_backend):
    if db_backend != "postgres":
        pytest.skip("network faults: PostgreSQL behind the proxy (SQLite: the lock test)")


@pytest.fixture
def sqlite_only(db_backend):
    if db_backend != "sqlite":
        pytest.skip("a lock held by another process: SQLite")


def _serve(app, user_token):
    return live_server(app, timeout_keep_alive=5)


@pytest.mark.parametrize("fault", ["down", "freeze", "restart"])
def test_postgres_faults_during_a_bind_load(pg_only, fault, proxy, app, imported, user_token):
    start, stop = {
        "down": (proxy.down, proxy.up),
        "freeze": (proxy.freeze, proxy.resume),
        "restart": (lambda: (proxy.restart(), proxy.freeze()), proxy.resume),
    }[fault]
    with _serve(app, user_token) as base:
        load = Load(base, user_token, _bodies(40))
        _with_fault(load, start, stop)
    _check(app, load)


def test_sqlite_database_locked_by_another_process_during_a_bind_load(
    sqlite_only, app, imported, user_token, migrated_url
):
    import sqlite3

    holder = sqlite3.connect(make_url(migrated_url).database, isolation_level=None)
    with _serve(app, user_token) as base:
        load = Load(base, user_token, _bodies(30))
        _with_fault(
            load,
            lambda: holder.execute("BEGIN EXCLUSIVE"),
            lambda: holder.execute("ROLLBACK"),
        )
    holder.close()
    _check(app, load)


def test_a_lost_database_is_503_not_500(pg_only, proxy, app, imported, user_token):
    """Reads, writes and authentication with nothing listening at the database's port."""
    with _serve(app, user_token) as base, httpx.Client(base_url=base, timeout=10) as c:
        proxy.down()
        for method, path, body in [
            ("GET", "/v1/buildings", None),
            ("GET", "/v1/buildings/tiny/floors", None),
            ("POST", "/v1/binds", diagram_bind("1-A")),
            ("GET", f"/v1/binds/{uuid.uuid4()}", None),
        ]:
            r = c.request(method, path, json=body, headers=bearer(user_token))
            assert r.status_code == 503, (path, r.text)
            assert r.headers["retry-after"] == "1"
            assert r.headers["content-type"] == "application/problem+json"
        assert c.get("/healthz").status_code == 200
        assert c.get("/readyz").status_code == 503


@pytest.mark.parametrize("path", ["/v1/buildings", "/v1/buildings/nope"])
def test_a_connection_terminated_before_its_session_closes_is_no_error(
    pg_only, app, app_client, imported, user_token, caplog, path
):
    """``pg_terminate_backend`` (a PostgreSQL restart, an admin) on a read's connection
    after its answer was made: the session's ROLLBACK at close fails. That turned the
    answer into a 503 (here, and for the token lookup's session), or, under uvicorn once
    the response had started, an ``unhandled error`` logged with its traceback for a
    request answered 200 (probe: `oil serve --workers 2`, 6 rounds of terminating every
    backend during a bind load); it is a warning, and the pool drops the connection."""
    import psycopg
    from sqlalchemy.orm import sessionmaker

    from server.db import OilSession, make_sessionmaker
    from tests.conftest import PG_ADMIN_URL

    class TerminatedAtClose(OilSession):
        def close(self) -> None:
            if self.in_transaction():
                pid = self.connection().exec_driver_sql("SELECT pg_backend_pid()").scalar()
                dsn = PG_ADMIN_URL.replace("postgresql+psycopg://", "postgresql://")
                with psycopg.connect(dsn, autocommit=True) as admin:
                    admin.execute("SELECT pg_terminate_backend(%s)", (pid,))
            super().close()

    app.state.read_sessionmaker = sessionmaker(
        bind=app.state.read_engine, class_=TerminatedAtClose, expire_on_commit=False
    )
    with caplog.at_level("WARNING"):
        r = app_client.get(path, headers=bearer(user_token))
    assert r.status_code == (200 if path == "/v1/buildings" else 404), r.text
    assert not [rec for rec in caplog.records if rec.levelname == "ERROR"], caplog.text
    assert any("connection lost" in m for m in caplog.messages)
    app.state.read_sessionmaker = make_sessionmaker(app.state.read_engine)
    assert app_client.get(path, headers=bearer(user_token)).status_code == r.status_code
