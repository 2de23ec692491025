"""SDK: who am I, position consent, reporting this device's estimates (OilClient and
OilDevice.report_position), deleting them — against the real app."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from client import DeviceInfo, Me, OilDevice, PermissionDeniedError, Position
from tests.client.test_localize import SIG
from tests.client.test_prefetch import scan
from tests.server import conftest as _server_fixtures
from tests.server.services.test_organic import body

imported = _server_fixtures.imported
post_bind = _server_fixtures.post_bind
make_bind = _server_fixtures.make_bind


def _here(**kw) -> Position:
    return Position("tiny", "1", 2.0, 3.0, datetime.now(UTC), space="1-A", **kw)


def _floor(app_client, auth, token) -> list[dict]:
    r = app_client.get("/v1/buildings/tiny/floors/1/positions", headers=auth(token))
    return r.json()["devices"]


def test_me_and_consent_round_trip(imported, oil_client, user_token, app_client, auth):
    c = oil_client(user_token, device_id="phone-x", device_model="Pixel 8")
    me = c.me()
    assert isinstance(me, Me) and me.role == "user" and not me.is_admin and me.devices == ()
    with pytest.raises(PermissionDeniedError):  # registered, but not opted in
        c.report_positions([_here()])
    info = c.set_positions_consent(True)
    assert isinstance(info, DeviceInfo) and info.positions_consent and info.client_id == "phone-x"
    assert c.me().devices == (info,)
    ids = c.report_positions([_here(probability=0.9, uncertainty_m=3.0), _here(source="matched")])
    assert len(ids) == 2
    (d,) = _floor(app_client, auth, user_token)
    assert d["device_id"] == info.id and d["model"] == "Pixel 8"
    assert [p["source"] for p in d["trail"]] == ["wifi", "matched"]
    assert c.delete_positions() == 2
    c.report_positions([_here()])
    assert c.delete_positions(all_devices=True) == 1
    c.report_positions([_here()])
    assert not c.set_positions_consent(False).positions_consent  # ... and deletes
    assert _floor(app_client, auth, user_token) == []


def test_position_json_round_trip():
    t = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)
    p = Position("tiny", "1", 1.5, -2.0, t, space="1-A", probability=0.5, uncertainty_m=4.0)
    assert p.to_json() == {
        "building": "tiny",
        "floor": "1",
        "x": 1.5,
        "y": -2.0,
        "time": "2026-01-05T09:00:00Z",
        "source": "wifi",
        "space": "1-A",
        "probability": 0.5,
        "uncertainty_m": 4.0,
    }
    assert Position.from_json(p.to_json(), building="tiny", floor="1") == p
    bare = Position("tiny", "1", 0, 0, t - timedelta(seconds=1))
    assert set(bare.to_json()) == {"building", "floor", "x", "y", "time", "source"}


def test_device_reports_its_estimate_only_once_opted_in(
    imported, post_bind, oil_client, user_token, tmp_path, app_client, auth
):
    for sp, aps in SIG.items():
        post_bind(body(sp, aps))
    dev = OilDevice(oil_client(user_token, device_id="phone-y"), cache=tmp_path)
    dev.fingerprints("tiny")
    dev.coverage("tiny", "1")
    res = dev.localize(scan({1: -47.0, 2: -71.0, 3: -84.0}))
    assert res.space == "1-A"
    assert dev.report_position(res) is None  # not opted in: nothing sent
    assert _floor(app_client, auth, user_token) == []
    assert dev.enable_position_reports().positions_consent and dev.reports_positions
    pid = dev.report_position(res)
    assert isinstance(pid, int)
    (d,) = _floor(app_client, auth, user_token)
    got = d["latest"]
    assert got["id"] == pid and got["space"] == "1-A"
    assert (got["x"], got["y"]) == pytest.approx(res.position)
    assert got["uncertainty_m"] == pytest.approx(res.region.r)  # r(b) of 1-A's cell, Eq. 3.1
    assert got["probability"] == pytest.approx(res.probability)
    unknown = dev.localize(scan({99: -40.0}))
    assert dev.report_position(unknown) is None
    dev.enable_position_reports(False)
    assert not dev.reports_positions and dev.report_position(res) is None
