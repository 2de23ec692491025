"""Device calibration on the client: fetched with the prefetched artefacts, cached on disk,
applied by ``localize`` offline; a phone reading 16 dB weaker is placed in the right space
with it and in the wrong one without; explicit and disabled overrides."""

from __future__ import annotations

import uuid

import pytest

from client import Calibration, NoResponseError, NotFoundError, OilDevice, RSSITransform
from tests.client.conftest import offline_client
from tests.server import conftest as _server_fixtures
from tests.server.conftest import bind_payload

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind

AP = "aa:bb:cc:00:02:{:02x}"
WEAK = 16.0  # model "W" reads this much weaker than model "A"


def pattern(first: int, level: float) -> dict[int, float]:
    """8 APs from ``first``, strongest at ``level`` and spread over 28 dB."""
    return {first + j: level - 4.0 * j for j in range(8)}


#: 1-A and 1-B hear the same APs, 1-B 16 dB weaker: a raw scan of "W" in 1-A looks like 1-B.
ROOMS = {"1-A": pattern(0, -48.0), "1-B": pattern(0, -48.0 - WEAK)}
#: Where "W" and "A" both bound (3 x 8 co-located pairs >= the server's 20).
SHARED = {"1-C": pattern(8, -45.0), "1-CORR": pattern(16, -47.0), "2-HALL": pattern(24, -46.0)}


def body(space: str, aps: dict[int, float], model: str, shift: float = 0.0) -> dict:
    return bind_payload(
        space,
        client_id=f"{model}-{uuid.uuid4().hex[:4]}",
        model=model,
        readings=[
            {AP.format(a): v + shift + (i - 1) * 0.5 for a, v in aps.items()} for i in range(3)
        ],
    )


@pytest.fixture
def deployment(imported, post_bind):
    """Model A bound every space (3 times where W also bound once, 16 dB weaker)."""
    for space, aps in ROOMS.items():
        assert post_bind(body(space, aps, "A")).json()["status"] == "accepted"
    for space, aps in SHARED.items():
        for _ in range(3):
            assert post_bind(body(space, aps, "A")).json()["status"] == "accepted"
        assert post_bind(body(space, aps, "W", -WEAK)).json()["status"] == "accepted"


def offline(token: str, tmp_path, model: str) -> OilDevice:
    return OilDevice(offline_client(token, device_model=model), cache=tmp_path)


def weak_scan_in_1a() -> dict[str, float]:
    return {AP.format(a): v - WEAK for a, v in ROOMS["1-A"].items()}


def test_prefetch_caches_calibration_and_offline_localize_applies_it(
    deployment, oil_client, user_token, tmp_path
):
    online = OilDevice(oil_client(user_token, device_model="W"), cache=tmp_path)
    report = online.prefetch(weak_scan_in_1a())
    assert not report.offline and ("tiny", "1") in report.floors
    cal = online.device_calibration("tiny")  # now a 304 revalidation
    assert isinstance(cal, Calibration) and cal.building == "tiny"
    w = cal.for_model("W")
    # W's binds are a quarter of the pooled readings where it bound: lifted by 3/4 of 16 dB.
    assert w.calibrated and w.beta == 1.0 and w.alpha == pytest.approx(0.75 * WEAK, abs=0.01)
    assert w.n_pairs == 24
    assert cal.for_model("A").alpha == pytest.approx(-0.25 * WEAK, abs=0.01)
    assert cal.for_model("never-seen") == RSSITransform(calibrated=False)

    off = offline(user_token, tmp_path, "W")  # no network from here on
    res = off.localize(weak_scan_in_1a())
    assert res.calibration == w
    assert (res.building, res.space) == ("tiny", "1-A")
    raw = off.localize(weak_scan_in_1a(), calibration=None)
    assert raw.calibration is None and raw.space == "1-B"  # the offset phone, uncalibrated
    # An explicit transform, and the client-wide default switched off.
    mine = RSSITransform(1.0, WEAK)
    assert off.localize(weak_scan_in_1a(), calibration=mine).calibration == mine
    off.localizer.calibration = None
    assert off.localize(weak_scan_in_1a()).space == "1-B"
    # Another model's client on the same cache gets its own (A: pulled down 4 dB).
    a = offline(user_token, tmp_path, "A").localize({AP.format(0): -48.0, AP.format(1): -52.0})
    assert a.calibration is not None and a.calibration.alpha == pytest.approx(-4.0, abs=0.01)
    assert off.device_calibration("tiny") == cal


def test_calibration_offline_and_errors(imported, oil_client, user_token, tmp_path):
    c = OilDevice(oil_client(user_token, device_model="W"), cache=tmp_path)
    with pytest.raises(NotFoundError):
        c.device_calibration("nowhere")
    empty = c.device_calibration("tiny")  # no binds: no models, identity for everyone
    assert empty.models == {} and empty.for_model("W") == RSSITransform(calibrated=False)
    off = offline(user_token, tmp_path, "W")
    assert off.device_calibration("tiny") == empty  # served from the cache
    with pytest.raises(NoResponseError):
        offline(user_token, tmp_path / "other", "W").device_calibration("tiny")
    with pytest.raises(ValueError, match="calibration must be"):
        off.localize({AP.format(0): -50.0}, calibration="sometimes")  # type: ignore[arg-type]
