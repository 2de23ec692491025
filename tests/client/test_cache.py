"""The on-disk cache: survives restarts, merges deltas, bounded (stale and distant out),
and the client answers from it when the network is gone."""

from __future__ import annotations

import httpx
import pytest

from client import FingerprintCache, OilClient, TransportError
from client._cache import merge_fingerprint_docs
from tests.server import conftest as _server_fixtures

# The server tests' fixtures: a building imported through the API, bind posting.
imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def snap(version: int, ids: list[str], since: int = 0, removed=()) -> dict:
    return {
        "format": "oil.fingerprints",
        "format_version": 1,
        "version": version,
        "since": since,
        "grid": {"lo": -110, "hi": 0},
        "encoding": "counts",
        "spaces": [{"id": i, "version": version, "n_scans": 1, "aps": {"a": [50, 1]}} for i in ids],
        "removed": list(removed),
    }


def test_entries_survive_a_restart(tmp_path):
    with FingerprintCache(tmp_path) as c:
        c.put("fingerprints", "B", "1", snap(3, ["x"]), version=3, etag='"e3"')
        c.put("routes", "B", None, {"type": "FeatureCollection", "features": []}, version=2)
    with FingerprintCache(tmp_path) as c:
        e = c.get("fingerprints", "B", "1")
        assert e.version == 3 and e.etag == '"e3"' and [s["id"] for s in e.doc["spaces"]] == ["x"]
        assert c.get("routes", "B").version == 2 and c.get("coverage", "B", "1") is None
        assert c.total_bytes() == sum(x.size for x in c.entries())
    with pytest.raises(ValueError, match="kind"):
        FingerprintCache(tmp_path).get("nope", "B")


def test_delta_merge_replaces_adds_and_removes():
    base = snap(3, ["a", "b"])
    delta = snap(5, ["b", "c"], since=3, removed=["a"])
    out = merge_fingerprint_docs(base, delta)
    assert out["version"] == 5 and out["since"] == 0
    assert [s["id"] for s in out["spaces"]] == ["b", "c"]
    assert all(s["version"] == 5 for s in out["spaces"])
    with pytest.raises(ValueError, match="cannot apply"):
        merge_fingerprint_docs(base, snap(9, ["z"], since=7))
    assert merge_fingerprint_docs(base, snap(9, ["z"]))["spaces"][0]["id"] == "z"


def test_eviction_drops_stale_then_distant_entries(tmp_path):
    clock = Clock()
    c = FingerprintCache(tmp_path, max_bytes=10**9, max_age=100.0, clock=clock)
    c.put("fingerprints", "B", "1", snap(1, ["a"]), version=1)
    clock.t += 50
    c.put("fingerprints", "B", "2", snap(1, ["b"]), version=1)
    clock.t += 60  # floor 1 unused for 110 s > max_age: stale
    assert c.evict() == [("fingerprints", "B", "1")]
    assert [e.floor for e in c.entries()] == ["2"]
    # Size bound: the least recently relevant go first; the floors heard now never.
    c.delete("fingerprints", "B", "2")
    for f in ("3", "4", "5"):
        clock.t += 1
        c.put("fingerprints", "B", f, snap(1, [f]), version=1)
    size = c.entries()[0].size
    assert {e.size for e in c.entries()} == {size}
    c.max_bytes = 2 * size + 1
    clock.t += 1
    c.touch("fingerprints", "B", "3", relevant=True)  # heard again: "3" is near
    assert c.evict() == [("fingerprints", "B", "4")]
    clock.t += 1
    c.put("fingerprints", "B", "6", snap(1, ["6"]), version=1)
    assert c.evict(keep={("B", "5")}) == [("fingerprints", "B", "3")]
    assert {e.floor for e in c.entries()} == {"5", "6"} and c.total_bytes() <= c.max_bytes


def _offline() -> httpx.MockTransport:
    def handler(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("network is down", request=request)

    return httpx.MockTransport(handler)


def test_client_answers_from_the_cache_offline(
    imported, post_bind, make_bind, oil_client, user_token, tmp_path
):
    post_bind(make_bind("1-A"))
    online = oil_client(user_token)
    online.use_cache(tmp_path / "cache")
    doc = online.fingerprints("tiny")
    routes = online.routes("tiny")
    cov = online.coverage("tiny", "1")
    online.cache.close()
    # "Restart" with no network: a new client, same cache directory.
    off = OilClient(
        base_url="http://testserver", token=user_token, transport=_offline(), max_retries=0
    )
    off.use_cache(tmp_path / "cache")
    assert off.fingerprints("tiny") == doc
    assert off.routes("tiny") == routes and off.coverage("tiny", "1") == cov
    with pytest.raises(TransportError):
        off.fingerprints("tiny", "2")  # never fetched: nothing to answer with
    res = off.localize({"00:11:22:33:44:00": -60, "00:11:22:33:44:01": -65})
    assert res.space == "1-A" and res.building == "tiny"
