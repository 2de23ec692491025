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


def _serve(tmp_path, env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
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
        timeout=90,  # a hang is a failure, not a stuck suite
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
