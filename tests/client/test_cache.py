"""The on-disk cache: survives restarts, merges deltas, bounded (stale and distant out),
and the client answers from it when the network is gone."""

from __future__ import annotations

import json

import pytest

from client import DeviceCache, FingerprintSet, NoResponseError, OilDevice
from tests.client.conftest import offline_client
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


def snap(version: int, ids: list[str], since: int = 0, removed=()) -> str:
    return json.dumps(doc(version, ids, since, removed))


def doc(version: int, ids: list[str], since: int = 0, removed=()) -> dict:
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
    with DeviceCache(tmp_path) as c:
        c.put("fingerprints", "B", "1", snap(3, ["x"]), version=3, etag='"e3"')
        c.put("routes", "B", None, '{"type":"FeatureCollection","features":[]}', version=2)
    with DeviceCache(tmp_path) as c:
        e = c.get("fingerprints", "B", "1")
        assert e.version == 3 and e.etag == '"e3"' and e.text == snap(3, ["x"])
        assert c.get("routes", "B").version == 2 and c.get("coverage", "B", "1") is None
        assert c.total_bytes() == sum(x.size for x in c.entries())
    with pytest.raises(ValueError, match="kind"):
        DeviceCache(tmp_path).get("nope", "B")


def test_delta_merge_replaces_adds_and_removes():
    base = FingerprintSet.from_json(doc(3, ["a", "b"]))
    delta = FingerprintSet.from_json(doc(5, ["b", "c"], since=3, removed=["a"]))
    out = base.merged(delta)
    assert out.version == 5 and out.since == 0 and out.removed == ()
    assert [s.id for s in out.spaces] == ["b", "c"]
    assert [s.version for s in out.spaces] == [5, 5]
    with pytest.raises(ValueError, match="cannot apply"):
        base.merged(FingerprintSet.from_json(doc(9, ["z"], since=7)))
    assert [s.id for s in base.merged(FingerprintSet.from_json(doc(9, ["z"]))).spaces] == ["z"]
    assert FingerprintSet.from_json(out.to_json()) == out  # the cache's round trip


def test_reads_never_write_and_generations_are_per_kind(tmp_path):
    clock = Clock()
    c = DeviceCache(tmp_path, clock=clock)
    c.put("fingerprints", "B", "1", snap(1, ["a"]), version=1)
    used = c.get("fingerprints", "B", "1").last_used
    clock.t += 10
    c.get("fingerprints", "B", "1")
    c.entries()
    assert c.get("fingerprints", "B", "1").last_used == used  # reading marks nothing
    c.touch("fingerprints", "B", "1")
    assert c.get("fingerprints", "B", "1").last_used == used + 10
    c.put("coverage", "B", "1", "{}", version=1)
    assert (c.generation("fingerprints"), c.generation("coverage")) == (1, 1)
    assert c.generation("routes") == 0


def test_eviction_drops_stale_then_distant_entries(tmp_path):
    clock = Clock()
    c = DeviceCache(tmp_path, max_bytes=10**9, max_age=100.0, clock=clock)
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


def test_client_answers_from_the_cache_offline(
    imported, post_bind, make_bind, oil_client, user_token, tmp_path
):
    post_bind(make_bind("1-A"))
    online = OilDevice(oil_client(user_token), cache=tmp_path / "cache")
    fps = online.fingerprints("tiny")
    routes = online.routes("tiny")
    cov = online.coverage("tiny", "1")
    assert [s.id for s in fps.spaces] == ["1-A"] and routes.n_nodes > 0
    online.close()
    # "Restart" with no network: a new client and device, same cache directory.
    off = OilDevice(offline_client(user_token), cache=tmp_path / "cache")
    assert off.fingerprints("tiny") == fps
    assert off.routes("tiny").equals(routes) and off.coverage("tiny", "1") == cov
    with pytest.raises(NoResponseError):
        off.fingerprints("tiny", floor="2")  # never fetched: nothing to answer with
    res = off.localize({"00:11:22:33:44:00": -60, "00:11:22:33:44:01": -65})
    assert res.space == "1-A" and res.building == "tiny"


def test_a_cache_directory_under_home_is_expanded(tmp_path, monkeypatch):
    # The README writes OilDevice(oil, cache="~/.cache/oil"); that used to make a folder
    # named "~" in the working directory.
    from client import DeviceCache, Outbox

    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.chdir(tmp_path)
    cache, outbox = DeviceCache("~/.cache/oil"), Outbox("~/.cache/oil")
    try:
        assert cache.directory == outbox.directory == tmp_path / "home" / ".cache" / "oil"
        assert cache.path.is_file() and outbox.path.is_file()
        assert not (tmp_path / "~").exists()
    finally:
        cache.close()
        outbox.close()


def _damage(cache: DeviceCache, kind: str, building: str, floor: str | None) -> None:
    """Cut a cached document in half (the row stays sound: SQLite sees nothing wrong)."""
    e = cache.get(kind, building, floor)
    assert e is not None
    cache.put(kind, building, floor, e.text[: len(e.text) // 2], version=e.version, etag=e.etag)


def test_an_unreadable_cached_document_is_dropped_and_fetched_again(
    imported, post_bind, make_bind, oil_client, user_token, tmp_path, caplog
):
    post_bind(make_bind("1-A"))
    online = OilDevice(oil_client(user_token), cache=tmp_path)
    fps, cov = online.fingerprints("tiny"), online.coverage("tiny", "1")
    routes = online.routes("tiny")
    scan = {"00:11:22:33:44:00": -60, "00:11:22:33:44:01": -65}
    assert online.localize(scan).space == "1-A"
    for kind, floor in [("fingerprints", None), ("coverage", "1"), ("routes", None)]:
        _damage(online.cache, kind, "tiny", floor)
    online.close()
    # Offline, a damaged document was a raw json.JSONDecodeError out of every read and of
    # localize; now it is dropped: nothing cached (NoResponseError), localize says so.
    off = OilDevice(offline_client(user_token), cache=tmp_path)
    assert off.localize(scan).reason == "no_fingerprints"
    with pytest.raises(NoResponseError):
        off.coverage("tiny", "1")
    with pytest.raises(NoResponseError):
        off.routes("tiny")
    assert off.cache.entries("fingerprints") == off.cache.entries("routes") == []
    assert "cannot be read" in caplog.text
    off.close()
    # Online, the damaged copy is not revalidated (a 304 would keep it): fetched in full.
    online = OilDevice(oil_client(user_token), cache=tmp_path)
    online.coverage("tiny", "1"), online.routes("tiny")
    _damage(online.cache, "coverage", "tiny", "1")
    assert online.coverage("tiny", "1") == cov and online.fingerprints("tiny") == fps
    _damage(online.cache, "routes", "tiny", None)
    online.close()
    online = OilDevice(oil_client(user_token), cache=tmp_path)  # reads the network from disk
    assert online.routes("tiny").equals(routes)
    assert online.localize(scan).space == "1-A"
    assert json.loads(online.cache.get("coverage", "tiny", "1").text)["version"] == cov.version
    online.close()


def test_a_cache_file_of_another_version_starts_anew(tmp_path, caplog):
    import sqlite3

    db = sqlite3.connect(tmp_path / "oil-cache.sqlite3")  # a table without size, last_used, ...
    db.execute("CREATE TABLE entries (kind TEXT, building TEXT, floor TEXT, version INT, doc TEXT)")
    db.execute("INSERT INTO entries VALUES ('coverage', 'B', '1', 3, '{}')")
    db.commit()
    db.close()
    with DeviceCache(tmp_path) as c:  # was sqlite3.OperationalError "no such column: size"
        assert c.entries() == [] and c.get("coverage", "B", "1") is None
        c.put("coverage", "B", "1", '{"version": 4}', version=4)
        assert c.version("coverage", "B", "1") == 4
    assert "another version" in caplog.text
    with DeviceCache(tmp_path) as c:  # the new table is kept
        assert c.version("coverage", "B", "1") == 4


def test_a_device_sees_what_another_process_cached(
    imported, post_bind, make_bind, oil_client, user_token, tmp_path
):
    post_bind(make_bind("1-A"))
    heard = {"00:11:22:33:44:00": -60, "00:11:22:33:44:01": -65}
    ui = OilDevice(offline_client(user_token), cache=tmp_path)  # e.g. the app's UI process
    assert ui.localize(heard).reason == "no_fingerprints"
    service = OilDevice(oil_client(user_token), cache=tmp_path)  # its background service
    service.fingerprints("tiny")
    service.coverage("tiny", "1")
    res = ui.localize(heard)  # was "no_fingerprints" until a write of its own
    assert res.space == "1-A" and res.region is not None
    gen = ui.cache.generation("fingerprints")
    assert ui.cache.generation("fingerprints") == gen  # no other write: no refit
    service.close()
    ui.close()
