"""On-device localize: fingerprints from the cache, the best space with its uncertainty
region (coverage cell), unknown with no fingerprints, and Algorithm 1 prompting."""

from __future__ import annotations

import pytest

from client import DeviceLocalizer, FingerprintSet, OilDevice
from oil.localize import HybridLocalizer, NaiveBayesLocalizer
from oil.organic.prompting import BIND_NEARBY, Algorithm1, Prompter
from tests.client.conftest import offline_client
from tests.client.test_prefetch import scan
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import body

# The server tests' fixtures: a building imported through the API, bind posting.
imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind

SIG = {
    "1-A": {1: -45.0, 2: -70.0, 3: -85.0},
    "1-C": {1: -85.0, 2: -70.0, 3: -45.0},
    "2-HALL": {7: -50.0, 8: -55.0},
}


def _offline(token, tmp_path) -> OilDevice:
    return OilDevice(offline_client(token), cache=tmp_path)


def test_localize_on_the_device_with_region(imported, post_bind, oil_client, user_token, tmp_path):
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    online = OilDevice(oil_client(user_token), cache=tmp_path)
    online.fingerprints("tiny")
    for fl in ("1", "2"):
        online.coverage("tiny", fl)
    off = _offline(user_token, tmp_path)  # no network from here on
    res = off.localize(scan({1: -47.0, 2: -71.0, 3: -84.0}))
    assert (res.building, res.floor, res.space) == ("tiny", "1", "1-A") and not res.unknown
    assert res.probability > 0.5 and res.top_k[0][:2] == ("tiny", "1-A")
    assert res.position is not None
    reg = res.region
    # Floor 1 sites 1-A (2,2) and 1-C (10,2): 1-A's cell holds 1-B and 1-CORR (ties by name).
    assert reg.site == "1-A" and reg.n == 2 and reg.unbound == ("1-B", "1-CORR")
    assert abs(reg.r - 5.0) < 1e-6
    res = off.localize(scan({7: -52.0, 8: -54.0}))
    assert res.space == "2-HALL" and res.region.unbound == ("2-STAIR",)  # 2-AP: inaccessible
    nothing = off.localize(scan({99: -40.0}))
    assert nothing.unknown and nothing.space is None


def test_empty_cache_gives_unknown(tmp_path):
    c = _offline("t", tmp_path)
    r = c.localize({"aa:bb:cc:dd:ee:ff": -50})
    assert r.unknown and r.reason == "no_fingerprints" and r.region is None


def test_prompting_on_localize_results(imported, post_bind, oil_client, user_token, tmp_path):
    post_bind(body("1-A", SIG["1-A"]))
    c = OilDevice(
        oil_client(user_token),
        cache=tmp_path,
        prompter=Prompter(algorithm=Algorithm1(c_s_max=2, c_i_max=2, n_star=0)),
    )
    c.fingerprints("tiny")
    c.coverage("tiny", "1")
    here = scan({1: -46.0, 2: -70.0, 3: -85.0})
    prompts = [c.prompt(c.localize(here)) for _ in range(5)]
    # Estimates 1..4 are stable (C_s = 0,1,2,3): the 4th exceeds C_s^max = 2 with n(l) = 4.
    assert prompts[:3] == [None, None, None] and prompts[3] is not None
    p = prompts[3]
    assert p.kind == BIND_NEARBY and p.suggestions[0] == "1-B"  # nearest unbound first
    c.prompter.snooze("short")
    assert all(c.prompt(c.localize(here)) is None for _ in range(6))


def test_default_is_oils_best_method_and_the_thesis_one_is_selectable(
    imported, post_bind, oil_client, user_token, tmp_path
):
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    fps = oil_client(user_token).fingerprints("tiny").value
    here = scan({1: -47.0, 2: -71.0, 3: -84.0})
    scopes = [("tiny", fps)]
    best = DeviceLocalizer().fit(scopes)
    thesis = DeviceLocalizer(method="thesis").fit(scopes)
    assert best.localize(here).space == thesis.localize(here).space == "1-A"
    assert type(best.model_) is HybridLocalizer
    assert type(thesis.model_) is NaiveBayesLocalizer
    custom = NaiveBayesLocalizer(alpha=0.5)
    mine = DeviceLocalizer(localizer=custom).fit(scopes)
    assert mine.localize(here).space == "1-A"
    assert mine.model_ is not custom and not hasattr(custom, "db_")  # copied, never fitted
    assert DeviceLocalizer().fit([("tiny", FingerprintSet(1, 0, (-110, 0), ()))]).model_ is None
    with pytest.raises(ValueError, match="method"):
        DeviceLocalizer(method="knn")


def test_localize_refits_only_when_fingerprints_change(
    imported, post_bind, oil_client, user_token, tmp_path
):
    post_bind(body("1-A", SIG["1-A"]))
    dev = OilDevice(oil_client(user_token), cache=tmp_path)
    dev.fingerprints("tiny")
    here = scan({1: -46.0, 2: -70.0, 3: -85.0})
    dev.localize(here)
    model = dev.localizer.model_
    db_mtime = (tmp_path / "oil-cache.sqlite3").stat().st_mtime_ns
    wal = tmp_path / "oil-cache.sqlite3-wal"
    wal_size = wal.stat().st_size if wal.exists() else 0
    for _ in range(3):
        dev.localize(here)
    assert dev.localizer.model_ is model  # no refit
    assert (tmp_path / "oil-cache.sqlite3").stat().st_mtime_ns == db_mtime
    assert (wal.stat().st_size if wal.exists() else 0) == wal_size  # no disk write
    dev.coverage("tiny", "1")  # new coverage: region appears, model kept
    assert dev.localize(here).region is not None and dev.localizer.model_ is model
    post_bind(body("1-C", SIG["1-C"]))
    dev.fingerprints("tiny")
    assert dev.localize(scan({1: -85.0, 2: -70.0, 3: -45.0})).space == "1-C"
    assert dev.localizer.model_ is not model  # refitted on the new fingerprints


@pytest.mark.parametrize("level", [1e300, 1e20, 60.0, float("inf"), float("-inf")])
def test_a_level_beyond_the_grid_counts_as_its_end(
    imported, post_bind, oil_client, user_token, tmp_path, level
):
    # 1e300 dBm (a driver's garbage) was cast to an arbitrary bin before the clip: 1-C at
    # 0.94, weak evidence, where a level at the grid's end (0 dBm) gives 0.89
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    device = OilDevice(oil_client(user_token), cache=tmp_path)
    device.fingerprints("tiny")
    end = 0.0  # the served grid's top: -110..0 dBm
    for query in ({3: -47.0}, {2: -70.0}, {7: -52.0}):
        res = device.localize(scan({**query, 1: level}))
        if abs(level) == float("inf"):  # no level at all: dropped, as NaN is
            ref = device.localize(scan(query))
        else:
            ref = device.localize(scan({**query, 1: end}))
        assert (res.space, res.unknown) == (ref.space, ref.unknown)
        assert res.top_k == ref.top_k
    device.close()
