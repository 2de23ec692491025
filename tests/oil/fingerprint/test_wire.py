import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from oil.fingerprint.database import FingerprintDB
from oil.fingerprint.estimators import EstimatorConfig, log_pmf
from oil.fingerprint.wire import from_wire, merge_wire, to_wire


def _db() -> FingerprintDB:
    db = FingerprintDB()
    db.add_scans("s1", [{"a": -50, "b": -70}, {"a": -52}], positions=[(0, 0), (1, 1)])
    db.set_space_info("s1", building="32", floor="8")
    db.add_scans("s2", [{"b": -60}])
    return db


def _state(db: FingerprintDB) -> dict:
    return {
        s: (
            db.space(s).n_scans,
            {a: r.tolist() for a, r in db.space(s).counts.items()},
            db.space(s).centroid,
            db.space(s).floor,
        )
        for s in db.space_ids
    }


def test_round_trip_through_json() -> None:
    db = _db()
    doc = json.loads(json.dumps(to_wire(db)))
    back = from_wire(doc)
    assert _state(back) == _state(db)
    assert back.version == db.version
    assert to_wire(back) == doc


def test_counts_are_trimmed() -> None:
    doc = to_wire(_db())
    s1 = next(s for s in doc["spaces"] if s["id"] == "s1")
    assert s1["aps"]["a"] == [58, 1, 0, 1]  # bins of -52 and -50 on the -110..0 grid
    assert s1["n_scans"] == 2


def test_delta_merge() -> None:
    server = _db()
    client = from_wire(to_wire(server))
    v = client.version
    server.add_scans("s2", [{"a": -40}])
    server.add_scans("s3", [{"c": -90}])
    server.remove_space("s1")
    delta = to_wire(server, since=v)
    assert sorted(s["id"] for s in delta["spaces"]) == ["s2", "s3"] and delta["removed"] == ["s1"]
    merge_wire(client, json.loads(json.dumps(delta)))
    assert _state(client) == _state(server) and client.version == server.version
    merge_wire(client, delta)  # idempotent
    assert _state(client) == _state(server)
    assert to_wire(server, since=server.version)["spaces"] == []


def test_delta_gap_and_bad_documents() -> None:
    server = _db()
    v = server.version
    server.add_scans("s2", [{"a": -40}])
    stale = FingerprintDB()
    with pytest.raises(ValueError, match="cannot apply"):
        merge_wire(stale, to_wire(server, since=v))
    with pytest.raises(ValueError):
        from_wire({"format": "something"})
    with pytest.raises(ValueError):
        from_wire(to_wire(server, encoding="logprob"))


def test_logprob_encoding() -> None:
    db = _db()
    doc = json.loads(json.dumps(to_wire(db, encoding="logprob")))
    s2 = next(s for s in doc["spaces"] if s["id"] == "s2")
    row = s2["aps"]["b"]
    assert row[0] == 1 and len(row) == 1 + db.grid.n_bins
    expect = log_pmf(db.space("s2").counts["b"][None], EstimatorConfig())[0]
    assert max(abs(q / 1000 - e) for q, e in zip(row[1:], expect, strict=True)) < 1e-3


def test_restrict_to_spaces() -> None:
    db = _db()
    doc = to_wire(db, spaces=["s2", "nope"])
    assert [s["id"] for s in doc["spaces"]] == ["s2"] and doc["version"] == db.version


_scan = st.dictionaries(st.sampled_from(["a", "b", "c"]), st.integers(-120, 5), max_size=3)


@settings(max_examples=25, deadline=None)
@given(
    first=st.lists(
        st.tuples(st.sampled_from(["s1", "s2"]), st.lists(_scan, min_size=1, max_size=3)),
        max_size=4,
    ),
    later=st.lists(
        st.tuples(st.sampled_from(["s2", "s3"]), st.lists(_scan, min_size=1, max_size=3)),
        max_size=4,
    ),
)
def test_snapshot_plus_delta_equals_server(first, later) -> None:
    server = FingerprintDB()
    for space, scans in first:
        server.add_scans(space, scans)
    client = from_wire(json.loads(json.dumps(to_wire(server))))
    v = client.version
    for space, scans in later:
        server.add_scans(space, scans)
    merge_wire(client, json.loads(json.dumps(to_wire(server, since=v))))
    assert _state(client) == _state(server)
