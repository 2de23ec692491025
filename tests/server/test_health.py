"""Probes and metrics: ``/healthz`` never touches the database, ``/readyz`` answers within
a second whatever the database does, ``/metrics`` counts requests, binds, filter time."""

from __future__ import annotations

import time

import httpx
import pytest
from sqlalchemy import event

from tests.server.conftest import bind_payload
from tests.server.faults import FaultProxy, live_server, proxied_url


def test_healthz_runs_no_statement(app, app_client):
    app.state.cell_builder.stop()  # its own start-up pass queries the database
    statements: list[str] = []
    for engine in {app.state.engine, app.state.read_engine}:
        event.listen(engine, "before_cursor_execute", lambda *a: statements.append(a[2]))
    r = app_client.get("/healthz")
    assert r.status_code == 200 and r.json() == {"status": "ok"}
    assert statements == []
    assert app_client.get("/readyz").json() == {"status": "ready", "database": "ok"}
    assert statements  # readiness does ask the database


@pytest.fixture
def frozen_app(migrated_url, settings, db_backend):
    """The app on PostgreSQL through a :class:`FaultProxy` (short timeouts)."""
    if db_backend != "postgres":
        pytest.skip("a network database: the proxy sits in front of PostgreSQL")
    from sqlalchemy.engine import make_url

    from server.main import create_app

    proxy = FaultProxy("127.0.0.1", make_url(migrated_url).port or 5432)
    app = create_app(
        settings.model_copy(
            update={
                "database_url": proxied_url(migrated_url, proxy.port),
                "request_timeout": 1.0,
                "db_pool_timeout": 1.0,
            }
        )
    )
    try:
        yield app, proxy
    finally:
        proxy.resume()
        proxy.close()
        app.state.engine.dispose()


def test_readiness_with_a_frozen_and_a_stopped_database(frozen_app, db_backend):
    app, proxy = frozen_app
    with live_server(app) as base, httpx.Client(base_url=base, timeout=10) as c:
        assert c.get("/readyz").status_code == 200
        proxy.freeze()
        t0 = time.monotonic()
        r = c.get("/readyz")
        first = time.monotonic() - t0
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert r.headers["content-type"] == "application/problem+json"
        assert "did not answer within 1 s" in r.json()["detail"]
        again = c.get("/readyz")  # the first check still waits: no second thread
        assert again.status_code == 503 and "still waiting" in again.json()["detail"]
        assert c.get("/healthz").status_code == 200  # liveness does not care
        proxy.resume()
        deadline = time.monotonic() + 10
        while c.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        proxy.down()
        r = c.get("/readyz")
        assert r.status_code == 503 and "unreachable" in r.json()["detail"]
        assert c.get("/healthz").status_code == 200
    assert first < 4.0, first  # within the second (plus scheduling on a busy machine)


def test_metrics_count_requests_binds_and_filter_time(app_client, imported, post_bind, admin_token):
    assert post_bind(bind_payload("1-A")).status_code == 201
    assert app_client.get("/v1/binds/00000000-0000-0000-0000-000000000000").status_code == 401
    r = app_client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain")
    text = r.text
    assert 'oil_requests_total{method="POST",route="/v1/binds",status="201"} 1.0' in text
    assert 'oil_requests_total{method="GET",route="/v1/binds/{bind_id}",status="401"} 1.0' in (text)
    assert 'oil_binds_total{status="accepted"} 1.0' in text
    assert "oil_bind_filter_duration_seconds_count 1.0" in text
    assert 'oil_request_duration_seconds_count{method="POST",route="/v1/binds"} 1.0' in text


def test_metrics_can_be_switched_off(settings):
    from fastapi.testclient import TestClient

    from server.main import create_app

    off = create_app(settings.model_copy(update={"metrics": False}))
    try:
        with TestClient(off) as c:
            assert c.get("/metrics").status_code == 404
    finally:
        off.state.engine.dispose()


def _stamp(url: str, revision: str) -> None:
    from sqlalchemy import text

    from server.db import make_engine

    engine = make_engine(url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = :r"), {"r": revision})
    engine.dispose()


def test_readiness_is_not_ready_while_the_database_is_not_at_this_revision(db_url, caplog):
    """``OIL_MIGRATE_ON_START=false`` on a database nobody migrated (or a newer OIL's):
    ``/readyz`` said ready (``SELECT 1``) while every request was a 500 (no such column)."""
    from fastapi.testclient import TestClient

    from server.db import head_revision, migrate
    from server.main import create_app
    from server.settings import Settings

    settings = Settings(database_url=db_url, migrate_on_start=False)
    settings = settings.model_copy(
        update={"cells": settings.cells.model_copy(update={"background": False})}
    )
    head = head_revision()
    with TestClient(create_app(settings)) as c:  # no schema at all
        r = c.get("/readyz")
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert "no OIL schema" in r.json()["detail"] and head in r.json()["detail"]
    migrate(db_url, "0010")
    caplog.clear()
    with caplog.at_level("ERROR", logger="oil.server"), TestClient(create_app(settings)) as c:
        r = c.get("/readyz")
        assert r.status_code == 503
        assert f"at revision 0010; this server needs {head}" in r.json()["detail"]
        assert any("at revision 0010" in m for m in caplog.messages)  # said at start too
        migrate(db_url)
        assert c.get("/readyz").json() == {"status": "ready", "database": "ok"}
        _stamp(db_url, "0099_future")
        r = c.get("/readyz")
        assert r.status_code == 503 and "at revision 0099_future" in r.json()["detail"]


def test_serve_refuses_a_newer_oils_database_in_one_line(db_url):
    """A database migrated by a newer OIL (a revision ``migrations/`` does not know):
    ``oil serve`` printed Alembic's 80-line traceback."""
    import click

    from cli.serve import migrate_or_fail
    from server.db import migrate

    migrate(db_url)
    _stamp(db_url, "0099_future")
    with pytest.raises(click.ClickException) as err:
        migrate_or_fail(db_url)
    message = err.value.format_message()
    assert "0099_future" in message and "newer OIL" in message and "\n" not in message
