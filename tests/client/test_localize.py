"""On-device localize: fingerprints from the cache, the best space with its uncertainty
region (coverage cell), unknown with no fingerprints, and Algorithm 1 prompting."""

from __future__ import annotations

import httpx

from client import OilClient
from oil.organic.prompting import BIND_NEARBY, Algorithm1, Prompter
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


def _offline(token, tmp_path) -> OilClient:
    def down(request: httpx.Request) -> httpx.Response:
        raise httpx.ConnectError("down", request=request)

    c = OilClient(
        base_url="http://x", token=token, transport=httpx.MockTransport(down), max_retries=0
    )
    c.use_cache(tmp_path)
    return c


def test_localize_on_the_device_with_region(imported, post_bind, oil_client, user_token, tmp_path):
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    online = oil_client(user_token)
    online.use_cache(tmp_path)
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
    c = oil_client(user_token)
    c.use_cache(tmp_path)
    c.fingerprints("tiny")
    c.coverage("tiny", "1")
    c.prompter.prompter = Prompter(algorithm=Algorithm1(c_s_max=2, c_i_max=2, n_star=0))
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
    import pytest

    from client import DeviceLocalizer
    from oil.localize import HybridLocalizer, NaiveBayesLocalizer

    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    online = oil_client(user_token)
    online.use_cache(tmp_path)
    online.fingerprints("tiny")
    cache = online._oil_cache
    here = scan({1: -47.0, 2: -71.0, 3: -84.0})
    best = DeviceLocalizer(cache)
    thesis = DeviceLocalizer(cache, method="thesis")
    assert best.localize(here).space == thesis.localize(here).space == "1-A"
    assert type(best._fitted) is HybridLocalizer
    assert type(thesis._fitted) is NaiveBayesLocalizer
    custom = NaiveBayesLocalizer(alpha=0.5)
    mine = DeviceLocalizer(cache, localizer=custom)
    assert mine.localize(here).space == "1-A"
    assert mine._fitted is not custom and not hasattr(custom, "db_")  # copied, never fitted
    with pytest.raises(ValueError, match="method"):
        DeviceLocalizer(cache, method="knn")
