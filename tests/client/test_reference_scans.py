"""Reference scans on the device: the SDK's default localizer, fitted on the served
fingerprints and reference scans, is the in-process default localizer exactly."""

from __future__ import annotations

import numpy as np
import pytest

from client import DeviceLocalizer, OilDevice, ReferenceScanSet
from client._localizer import combined_document, combined_scans
from oil.fingerprint.wire import from_wire
from oil.localize import ReferenceScans
from oil.localize.defaults import make_localizer
from tests.client.conftest import offline_client
from tests.client.test_prefetch import scan
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import body

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind

SIG = {
    "1-A": {1: -45.0, 2: -70.0, 3: -85.0},
    "1-B": {1: -60.0, 2: -55.0, 3: -75.0},
    "1-C": {1: -85.0, 2: -70.0, 3: -45.0},
    "2-HALL": {1: -88.0, 7: -50.0, 8: -55.0},
}
QUERIES = [{1: -47.0, 2: -71.0, 3: -84.0}, {1: -62.0, 2: -60.0, 3: -70.0}, {1: -86.0, 7: -52.0}]


def _post_all(post_bind) -> list[dict]:
    bodies = [body(sp, aps, n=4) for sp, aps in SIG.items()]
    for b in bodies:
        assert post_bind(b).status_code == 201
    return bodies


def test_device_default_equals_the_in_process_default(imported, post_bind, oil_client, user_token):
    bodies = _post_all(post_bind)
    c = oil_client(user_token)
    scopes = [("tiny", c.fingerprints("tiny").value)]
    refs = [("tiny", c.reference_scans("tiny").value)]
    dev = DeviceLocalizer().fit(scopes, scans=refs)
    assert dev.n_reference_scans_ == sum(len(b["scans"]) for b in bodies) == 16
    assert dev.model_.knn_ is not None  # the k-NN half is live
    # in process: the same factory, the posted scans at their spaces' centroids
    doc = combined_document(scopes)
    pos = {s["id"]: s["position"] for s in doc["spaces"]}
    aps = sorted({r["bssid"] for b in bodies for s in b["scans"] for r in s["readings"]})
    rows, ids = [], []
    for b in bodies:
        for s in b["scans"]:
            x = np.full(len(aps), np.nan)
            for r in s["readings"]:
                x[aps.index(r["bssid"])] = r["rssi"]
            rows.append(x)
            ids.append(f"tiny/{b['space']}")
    ref = ReferenceScans(np.array(rows), aps, np.array([pos[i] for i in ids]), ids)
    here = make_localizer().fit(from_wire(doc), ref)
    without = DeviceLocalizer().fit(scopes)  # fingerprints only: the hierarchical half
    assert without.model_.knn_ is None
    differs = False
    for q in QUERIES:
        got, want = dev.localize(scan(q)).localization, here.localize(scan(q))
        assert (got.best, got.floor) == (want.best, want.floor)
        assert got.position == pytest.approx(want.position)
        assert got.space_ids == want.space_ids and np.allclose(got.posterior, want.posterior)
        assert got.floor_probability == pytest.approx(want.floor_probability)
        differs |= without.localize(scan(q)).position != pytest.approx(got.position)
    assert differs  # the reference scans move the estimate


def test_the_device_prefetches_caches_and_uses_them_offline(
    imported, post_bind, oil_client, user_token, tmp_path
):
    _post_all(post_bind)
    dev = OilDevice(oil_client(user_token), cache=tmp_path)
    rep = dev.prefetch(scan(QUERIES[0]))  # AP 1 is heard on both floors
    assert rep.floors == [("tiny", "1"), ("tiny", "2")]
    assert all(dev.cache.get("scans", "tiny", f) is not None for f in ("1", "2"))
    off = OilDevice(offline_client(user_token), cache=tmp_path)
    res = off.localize(scan(QUERIES[0]))
    assert res.space == "1-A" and off.localizer.n_reference_scans_ == 16
    assert off.reference_scans("tiny", floor="1").version == dev.cache.version("scans", "tiny", "1")
    plain = OilDevice(offline_client(user_token), cache=tmp_path, reference_scans=False)
    plain.localize(scan(QUERIES[0]))
    assert plain.localizer.n_reference_scans_ == 0 and plain.localizer.model_.knn_ is None


def test_combined_scans_takes_a_space_from_the_newer_scope() -> None:
    old = ReferenceScanSet(1, ("aa",), ("k",), (0,), (0, 1), (0,), (-50.0,))
    new = ReferenceScanSet(2, ("aa", "bb"), ("k", "o"), (0, 1), (0, 1, 2), (1, 0), (-60.0, -70.0))
    got = combined_scans([("B", old), ("B", new)], {"B/k": [1.0, 2.0]})
    assert got is not None and list(got.space_ids) == ["B/k", "B/o"]
    assert got.rssi[0].tolist() == [pytest.approx(np.nan, nan_ok=True), -60.0]
    assert got.positions[0].tolist() == [1.0, 2.0] and np.isnan(got.positions[1]).all()
    assert combined_scans([("B", ReferenceScanSet(0, (), (), (), (0,), (), ()))], {}) is None


@pytest.mark.parametrize(
    "bad",
    [
        {"space": [0], "ptr": [0, 2], "ap": [0], "rssi": [-50]},  # ptr past the readings
        {"space": [0], "ptr": [0, 1], "ap": [0], "rssi": []},  # rssi != ap
        {"space": [1], "ptr": [0, 1], "ap": [0], "rssi": [-50]},  # space out of range
        {"space": [0], "ptr": [0, 1], "ap": [3], "rssi": [-50]},  # ap out of range
        {"format": "oil.fingerprints"},
    ],
)
def test_malformed_documents_are_refused(bad) -> None:
    doc = {"version": 1, "aps": ["aa"], "spaces": ["k"], **bad}
    with pytest.raises(ValueError):
        ReferenceScanSet.from_json(doc)


def test_binds_teach_the_device_its_radius_scale_and_it_persists(
    imported, post_bind, oil_client, user_token, tmp_path
):
    from datetime import datetime

    _post_all(post_bind)
    now = [1000.0]
    dev = OilDevice(oil_client(user_token), cache=tmp_path, clock=lambda: now[0])
    dev.prefetch(scan(QUERIES[0]))
    res = dev.localize(scan(QUERIES[0]))  # near 1-A
    assert res.radius_shifts == {} and res.radius(0.68) == res.localization.radius(0.68)
    assert dev.localizer.radius_scale_ is None  # nothing learned (nor loaded) yet
    t = datetime(2026, 1, 2, 9, 30)
    dev.submit_bind("1-C", t, t.replace(minute=31), building="tiny")  # the truth: far away
    sc = dev.localizer.radius_scale_
    assert sc is not None and sc.n_binds == 1 and sc.shift(0.68) > 0
    assert (tmp_path / "radius_scale.json").exists()
    again = dev.localize(scan(QUERIES[0]))
    assert again.radius(0.68) > again.localization.radius(0.68)
    # one bind per localization, and only a recent one counts
    dev.submit_bind("1-C", t, t.replace(minute=31), building="tiny")
    dev.submit_bind("1-C", t, t.replace(minute=31), building="tiny")
    assert sc.n_binds == 2
    dev.localize(scan(QUERIES[0]))
    now[0] += 1000.0
    dev.submit_bind("1-C", t, t.replace(minute=31), building="tiny")
    assert sc.n_binds == 2
    # a new session on the same cache starts from the learned scale
    off = OilDevice(offline_client(user_token), cache=tmp_path)
    assert off.localizer.radius_scale_ == sc
