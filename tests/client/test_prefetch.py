"""Prefetch (§2.3.1) through the nearby endpoint: only the floors heard, deltas only,
304 when current, nothing (and no error) offline."""

from __future__ import annotations

import httpx

from client import OilClient, OilDevice
from tests.client.conftest import offline_client
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import body

# The server tests' fixtures: a building imported through the API, bind posting.
imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind


class Recorder(httpx.BaseTransport):
    """Wraps a transport, recording (method, path, params, status) of every exchange."""

    def __init__(self, inner: httpx.BaseTransport) -> None:
        self.inner = inner
        self.log: list[tuple[str, str, dict, int]] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        r = self.inner.handle_request(request)
        self.log.append((request.method, request.url.path, dict(request.url.params), r.status_code))
        return r


F1 = {1: -50.0, 2: -60.0}
F2 = {5: -50.0, 6: -60.0}


def scan(aps: dict[int, float]) -> dict[str, float]:
    return {f"aa:bb:cc:00:00:{a:02x}": v for a, v in aps.items()}


def test_prefetch_fetches_heard_floors_and_then_only_deltas(
    imported, post_bind, app_client, user_token, tmp_path
):
    post_bind(body("1-A", F1))
    post_bind(body("2-HALL", F2))
    rec = Recorder(app_client._transport)
    c = OilDevice(
        OilClient(base_url="http://testserver", token=user_token, transport=rec), cache=tmp_path
    )
    rep = c.prefetch(scan(F1))
    assert rep.floors == [("tiny", "1")] and rep.fetched == [("tiny", "1")] and not rep.offline
    assert c.cache.get("fingerprints", "tiny", "2") is None  # not heard: not fetched
    assert c.cache.get("coverage", "tiny", "1") is not None
    assert c.localize(scan(F1)).space == "1-A"

    rec.log.clear()
    rep = c.prefetch(scan(F1))  # nothing changed
    assert rep.up_to_date == [("tiny", "1")] and rep.fetched == []
    assert [p for _, p, _, _ in rec.log] == [
        "/v1/fingerprints/nearby",
        "/v1/buildings/tiny/floors/1/coverage",
        "/v1/buildings/tiny/calibration",
    ]
    assert rec.log[-1][3] == 304 and rec.log[-2][3] == 304

    v = c.cache.version("fingerprints", "tiny", "1")
    post_bind(body("1-B", {1: -70.0, 2: -45.0}))
    rec.log.clear()
    rep = c.prefetch(scan(F1))
    assert rep.fetched == [("tiny", "1")]
    (fp_req,) = [x for x in rec.log if x[1] == "/v1/fingerprints"]
    assert fp_req[2]["since"] == str(v) and fp_req[3] == 200  # a delta, not a snapshot
    assert sorted(s.id for s in c.fingerprints("tiny", floor="1").spaces) == ["1-A", "1-B"]
    assert c.localize(scan({1: -70.0, 2: -45.0})).space == "1-B"  # refitted on the delta


def test_prefetch_offline_does_nothing_and_says_so(tmp_path):
    c = OilDevice(offline_client(), cache=tmp_path)
    rep = c.prefetch(scan(F1))
    assert rep.offline and rep.fetched == [] and c.cache.entries() == []
    assert c.prefetch({}).floors == []
