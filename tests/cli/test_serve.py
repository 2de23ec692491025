"""``oil serve`` at start: a bad setting or an unreachable database is a one-line error
and a non-zero exit in bounded time (never a traceback, a hang or a 500 per request)."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading

import pytest

SERVE = [sys.executable, "-c", "from cli.main import main; main()", "serve"]


def _serve(
    tmp_path, env: dict[str, str], *args: str, timeout: float = 90
) -> subprocess.CompletedProcess:
    with socket.socket() as s:  # a free port (the check for a taken port runs first)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    full = {**os.environ, **env}
    full.setdefault("OIL_DATABASE_URL", f"sqlite:///{tmp_path / 'oil.db'}")
    return subprocess.run(
        [*SERVE, "--port", str(port), *args],
        env=full,
        capture_output=True,
        text=True,
        timeout=timeout,  # a hang is a failure, not a stuck suite
        cwd=tmp_path,
    )


@pytest.mark.parametrize(
    ("variable", "value"),
    [
        ("OIL_FILTER_METHOD", "contrasst"),
        ("OIL_MAX_BODY_BYTES", "abc"),
        ("OIL_DB_STATEMENT_TIMEOUT", "-1"),
        ("OIL_LOG_FORMAT", "xml"),
        ("OIL_FILTER_LOCAL_BINDS", "-3"),
    ],
)
def test_an_invalid_setting_fails_at_start_naming_the_variable(tmp_path, variable, value):
    r = _serve(tmp_path, {variable: value})
    assert r.returncode != 0
    assert "Traceback" not in r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert variable in line and "invalid" in line
    assert not (tmp_path / "oil.db").exists()  # nothing touched the database


@pytest.fixture
def black_hole():
    """A TCP server that accepts connections and never answers (a frozen database)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(16)
    held: list[socket.socket] = []
    stop = threading.Event()

    def accept() -> None:
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                continue

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield srv.getsockname()[1]
    stop.set()
    t.join(2)
    for c in held:
        c.close()
    srv.close()


def test_serve_exits_when_the_database_never_answers(tmp_path, black_hole):
    url = f"postgresql+psycopg://oil:secret@127.0.0.1:{black_hole}/oil"
    r = _serve(tmp_path, {"OIL_DB_START_TIMEOUT": "1"}, "--database-url", url)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "cannot reach the database" in r.stderr and "OIL_DB_START_TIMEOUT" in r.stderr
    assert "secret" not in r.stderr  # the password is not printed


def test_serve_exits_when_nothing_listens_at_the_database(tmp_path, black_hole):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed = s.getsockname()[1]  # bound, never listening: connection refused
        url = f"postgresql+psycopg://oil@127.0.0.1:{closed}/oil"
        r = _serve(tmp_path, {"OIL_DB_START_TIMEOUT": "0.5"}, "--database-url", url)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "cannot reach the database" in r.stderr and "refused" in r.stderr


def _lockable_server(db, role: str, **extra: str) -> tuple[str, int, dict[str, str]]:
    """A migrated SQLite database at ``db`` with one token of ``role``, a free port and the
    environment of a server that waits up to 60 s on a lock and gives up a request 1 s
    into a shutdown (the shutdown tests' set-up)."""
    from server.auth import create_token
    from server.db import make_engine, make_sessionmaker, migrate

    engine = make_engine(f"sqlite:///{db}")
    migrate(engine)
    with make_sessionmaker(engine)() as s:
        token = create_token(s, name="u" if role == "user" else "a", role=role).token
    engine.dispose()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = {
        **os.environ,
        "OIL_DATABASE_URL": f"sqlite:///{db}",
        "OIL_SQLITE_BUSY_TIMEOUT_MS": "60000",
        "OIL_SHUTDOWN_TIMEOUT": "1",
        **extra,
    }
    return token, port, env


def test_serve_shuts_down_in_bounded_time_with_a_request_stuck_on_the_database(tmp_path):
    """A bind waits on a SQLite lock held by another process (busy timeout 60 s): the
    client gets its 503 within the request deadline, and SIGTERM ends the server within
    a few seconds, not when the lock is released."""
    import signal
    import sqlite3
    import time

    import httpx

    from tests.conftest import bearer
    from tests.server.conftest import bind_payload

    db = tmp_path / "oil.db"
    token, port, env = _lockable_server(db, "user", OIL_REQUEST_TIMEOUT="0.5")
    proc = subprocess.Popen(
        [*SERVE, "--port", str(port)], env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True
    )
    holder = sqlite3.connect(db, isolation_level=None)
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, "server did not start"
            try:
                if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        holder.execute("BEGIN EXCLUSIVE")
        r = httpx.post(base + "/v1/binds", json=bind_payload(), headers=bearer(token), timeout=30)
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=20)  # the stuck thread would hold it for the 60 s busy timeout
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        holder.close()
    assert "Traceback" not in proc.stderr.read()


@pytest.mark.parametrize(
    ("host", "reason"),
    [("nosuch.invalid", "cannot listen on nosuch.invalid:"), ("192.0.2.1", "cannot listen on ")],
)
def test_an_address_that_cannot_be_listened_on_is_not_called_a_taken_port(tmp_path, host, reason):
    # An unknown host or an address not on this machine used to be reported as "port ...
    # is already in use; try --port".
    r = _serve(tmp_path, {}, "--host", host)
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith(f"Error: {reason}") and "already in use" not in r.stderr
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1, r.stderr


@pytest.mark.parametrize(
    ("env", "args", "level"),
    [
        ({}, [], "info"),
        ({"OIL_LOG_LEVEL": "debug"}, [], "debug"),  # docs/operations.md, "Logs"
        ({"OIL_LOG_LEVEL": "debug"}, ["--log-level", "warning"], "warning"),
        ({}, ["--log-level", "error"], "error"),
    ],
)
def test_the_log_level_is_the_option_else_oil_log_level(monkeypatch, tmp_path, env, args, level):
    from click.testing import CliRunner

    import cli.serve

    ran = []
    monkeypatch.setattr(cli.serve, "port_in_use", lambda host, port: False)
    monkeypatch.setattr(cli.serve, "wait_for_database", lambda settings: None)
    monkeypatch.setattr(cli.serve, "migrate_or_fail", lambda settings: None)
    monkeypatch.setattr(cli.serve, "_run", lambda settings, **kw: ran.append(kw["log_level"]))
    monkeypatch.delenv("OIL_LOG_LEVEL", raising=False)
    full = {"OIL_DATABASE_URL": f"sqlite:///{tmp_path / 'oil.db'}", **env}
    r = CliRunner().invoke(cli.serve.serve, args, env=full)
    assert r.exit_code == 0, r.output
    assert ran == [level]


@pytest.mark.parametrize("url", ["sqlite://", "sqlite:///:memory:"])
def test_an_in_memory_database_is_refused_before_serving(tmp_path, url):
    """``oil serve --database-url sqlite://`` migrated one in-memory database and served
    another, empty one: /readyz not ready and every request a 500 (no such table)."""
    r = _serve(tmp_path, {}, "--database-url", url, timeout=30)  # it served for ever
    assert r.returncode == 2 and "in-memory SQLite database" in r.stderr, r.stderr
    assert "sqlite:///PATH" in r.stderr and "Traceback" not in r.stderr
    r = _serve(tmp_path, {"OIL_DATABASE_URL": url}, timeout=30)
    assert r.returncode == 1 and "invalid setting OIL_DATABASE_URL" in r.stderr, r.stderr


def _wait_until_the_server_writes(lock_file, proc, seconds: float = 60.0) -> None:
    """Until the server holds its writer file lock (the import is inside its
    transaction, waiting on the database's lock): a fixed sleep was too short on a
    loaded machine, and SIGTERM then closed the idle connection instead."""
    import fcntl
    import time

    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the server ended"
        if lock_file.exists():
            with open(lock_file, "rb") as f:
                try:
                    fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    return
                fcntl.flock(f, fcntl.LOCK_UN)
        time.sleep(0.02)
    raise AssertionError("the import never reached the database")


def test_a_request_still_running_at_shutdown_gets_a_503_problem(tmp_path, tiny_building):
    """SIGTERM while a floor-plan import waits on a SQLite lock another process holds
    (imports have no request deadline): after ``OIL_SHUTDOWN_TIMEOUT`` uvicorn cancels
    it, which logged "Exception in ASGI application" with a traceback and answered a
    text/plain 500. Now a 503 problem with ``Retry-After``, a warning, nothing stored."""
    import signal
    import sqlite3
    import threading
    import time

    import httpx

    from oil.floorplan.geojson import dumps_geojson
    from tests.conftest import bearer

    db = tmp_path / "oil.db"
    token, port, env = _lockable_server(db, "admin")
    proc = subprocess.Popen(
        [*SERVE, "--port", str(port)], env=env, cwd=tmp_path, stderr=subprocess.PIPE, text=True
    )
    holder = sqlite3.connect(db, isolation_level=None)
    answer: list[httpx.Response] = []
    plan = dumps_geojson(tiny_building)
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            assert proc.poll() is None and time.monotonic() < deadline, "server did not start"
            try:
                if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        holder.execute("BEGIN EXCLUSIVE")
        headers = {**bearer(token), "Content-Type": "application/geo+json"}
        post = threading.Thread(
            target=lambda: answer.append(
                httpx.post(
                    f"{base}/v1/admin/buildings/tiny/floorplan",
                    content=plan,
                    headers=headers,
                    timeout=30,
                )
            )
        )
        post.start()
        _wait_until_the_server_writes(tmp_path / "oil.db.writers.lock", proc)
        proc.send_signal(signal.SIGTERM)
        post.join(30)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        holder.close()
    stderr = proc.stderr.read()
    (r,) = answer
    assert r.status_code == 503, (r.status_code, r.text)
    assert r.headers["content-type"] == "application/problem+json"
    assert r.headers["retry-after"] == "1" and r.json()["type"].endswith(":shutting-down")
    assert "Traceback" not in stderr and "abandoned: the server is shutting down" in stderr
    check = sqlite3.connect(db)
    assert check.execute("SELECT count(*) FROM buildings").fetchone() == (0,)
    check.close()
