"""Requests uvicorn refuses before the app sees them are answered as problem documents;
a nearby query over the BSSID bound that does reach the app is a 422 naming it."""

from __future__ import annotations

import http.client
import json
import threading
import time

import pytest


@pytest.fixture
def served(app):
    import uvicorn

    from server.http_protocols import http_protocol

    def start(protocol):
        config = uvicorn.Config(app, host="127.0.0.1", port=0, log_level="error", http=protocol)
        server = uvicorn.Server(config)
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        deadline = time.monotonic() + 20
        while not server.started and time.monotonic() < deadline:
            time.sleep(0.05)
        assert server.started
        servers.append((server, thread))
        return server.servers[0].sockets[0].getsockname()[1]

    servers: list = []
    yield start, http_protocol
    for server, thread in servers:
        server.should_exit = True
        thread.join(10)


def _get(port: int, n: int, token: str) -> tuple[int, str, dict]:
    query = "&".join(f"bssid=00:11:22:33:{i // 256:02x}:{i % 256:02x}" for i in range(n))
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=20)
    conn.request(
        "GET", f"/v1/fingerprints/nearby?{query}", headers={"Authorization": f"Bearer {token}"}
    )
    r = conn.getresponse()
    body = r.read()
    conn.close()
    return r.status, r.getheader("content-type", ""), json.loads(body)


@pytest.mark.parametrize("db_backend", ["sqlite"], indirect=True)
@pytest.mark.parametrize("which", ["default", "h11"])
def test_5000_bssids_get_a_problem_document(served, user_token, which):
    from server.http_protocols import ProblemH11Protocol

    start, default = served
    port = start(default() if which == "default" else ProblemH11Protocol)
    status, ctype, doc = _get(port, 5000, user_token)
    assert 400 <= status < 500 and ctype.startswith("application/problem+json"), (status, doc)
    assert doc["status"] == status and doc["field"] in ("request", "query.bssid")
    status, ctype, doc = _get(port, 600, user_token)  # over the bound, within the parser's limit
    assert status == 422 and doc["field"] == "query.bssid", doc
    status, _, doc = _get(port, 3, user_token)
    assert status == 200 and doc["bssids"] == 3
