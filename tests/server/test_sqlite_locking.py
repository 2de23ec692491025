"""SQLite under a long write: reads go on (WAL snapshot), writers get a 503 to retry."""

from __future__ import annotations

import sqlite3

import pytest
from sqlalchemy.engine import make_url

pytestmark = pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)


@pytest.fixture
def locked_client(settings):
    from fastapi.testclient import TestClient

    from server.auth import create_token
    from server.main import create_app

    app = create_app(settings.model_copy(update={"sqlite_busy_timeout_ms": 300}))
    with TestClient(app, raise_server_exceptions=False) as client:
        with app.state.sessionmaker() as s:
            token = create_token(s, name="u", role="user").token
        path = make_url(settings.database_url).database
        holder = sqlite3.connect(path, isolation_level=None, timeout=5)
        holder.execute("BEGIN IMMEDIATE")  # another process in the middle of a long write
        holder.execute(
            "INSERT INTO users (name, role, created_at) VALUES ('x', 'user', '2026-01-01')"
        )
        try:
            yield client, {"Authorization": f"Bearer {token}"}
        finally:
            holder.execute("ROLLBACK")
            holder.close()


def test_reads_do_not_wait_for_a_writer(locked_client):
    client, headers = locked_client
    assert client.get("/healthz").status_code == 200
    r = client.get("/v1/buildings", headers=headers)
    assert r.status_code == 200 and r.json() == []


def test_a_read_answers_though_its_tokens_last_use_cannot_be_recorded(locked_client, caplog):
    """The record of a token's first use needs the writer lock, held elsewhere: the read
    is answered anyway, the failure is logged without the token, and it stays due."""
    import logging

    from server.api.deps import wait_for_touches

    client, headers = locked_client
    with caplog.at_level(logging.WARNING, logger="oil.server"):
        r = client.get("/v1/buildings", headers=headers)
        wait_for_touches()
    assert r.status_code == 200 and r.json() == []
    (record,) = [m for m in caplog.messages if "last use not recorded" in m]
    assert "OperationalError" in record
    assert headers["Authorization"].split()[1] not in caplog.text


def test_writers_past_the_busy_timeout_get_503(locked_client):
    client, headers = locked_client
    body = {
        "device": {"client_id": "p"},
        "scans": [
            {
                "timestamp": "2026-01-01T00:00:00Z",
                "readings": [{"bssid": "00:11:22:33:44:55", "rssi": -50}],
            }
        ],
    }
    r = client.post("/v1/scans", json=body, headers=headers)
    assert r.status_code == 503, r.text
    assert r.headers["Retry-After"] == "1"
    assert r.headers["content-type"].startswith("application/problem+json")


def test_concurrent_binds_with_the_pipeline_never_5xx(app_client, imported, make_token, auth):
    """Many concurrent writers (binds through the organic pipeline) on one SQLite file:
    they queue on the fair writer lock; no 500, no 503 at the default busy timeout."""
    from concurrent.futures import ThreadPoolExecutor
    from datetime import timedelta

    from tests.server.conftest import T0, bind_payload

    tokens = [make_token() for _ in range(4)]
    spaces = ["1-A", "1-B", "1-A", "1-C"]

    def post(i: int) -> tuple[int, int | None]:
        body = bind_payload(
            spaces[i % len(spaces)], start=T0 + timedelta(minutes=i), client_id=f"p{i % 4}"
        )
        r = app_client.post("/v1/binds", json=body, headers=auth(tokens[i % 4]))
        return r.status_code, r.json().get("id")

    with ThreadPoolExecutor(max_workers=8) as pool:
        out = list(pool.map(post, range(48)))
    assert [c for c, _ in out] == [201] * 48, out
    ids = [i for _, i in out]
    assert len(set(ids)) == 48  # 48 distinct binds stored, each readable with its space
    got = [app_client.get(f"/v1/binds/{i}", headers=auth(tokens[k % 4])) for k, i in enumerate(ids)]
    assert [r.status_code for r in got] == [200] * 48
    assert [r.json()["space"] for r in got] == [spaces[k % len(spaces)] for k in range(48)]
