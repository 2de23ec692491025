"""SDK: who am I, position consent, reporting this device's estimates (OilClient and
OilDevice.report_position), deleting them — against the real app."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import httpx
import pytest
from sqlalchemy import func, select

from client import (
    DeviceInfo,
    Me,
    OilClient,
    OilDevice,
    PermissionDeniedError,
    Position,
    Reading,
    Scan,
)
from server.models import PositionRow
from tests.client.test_localize import SIG
from tests.client.test_prefetch import scan
from tests.server import conftest as _server_fixtures
from tests.server.conftest import T0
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
    sent = dev.report_position(res)
    assert sent is not None and sent.state == "delivered" and sent.kind == "positions"
    (pid,) = sent.server_ids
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


SCANS = [
    Scan(T0 + timedelta(seconds=10 * i), (Reading("aa:bb:cc:00:00:01", -50.0 - i),))
    for i in range(3)
]


class Switch(httpx.BaseTransport):
    """The app's transport, or (``down``) no network at all."""

    def __init__(self, inner: httpx.BaseTransport) -> None:
        self.inner, self.down = inner, False

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        if self.down:
            raise httpx.ConnectError("network is down", request=request)
        return self.inner.handle_request(request)


def test_reports_made_offline_are_queued_and_sent_once(
    imported, app, app_client, auth, user_token, tmp_path
):
    net = Switch(app_client._transport)
    c = OilClient(base_url="http://testserver", token=user_token, transport=net, max_retries=0)
    dev = OilDevice(c, cache=tmp_path)
    dev.enable_position_reports()
    net.down = True
    queued = dev.report_positions([_here(), _here(source="matched")])
    bind = dev.submit_bind("1-A", T0, T0 + timedelta(seconds=30), scans=SCANS, building="tiny")
    assert queued is not None and queued.state == "queued" and bind.state == "queued"
    assert [d.kind for d in dev.pending()] == ["positions", "bind"]
    restarted = OilDevice(c, cache=tmp_path)  # the outbox is on disk
    net.down = False
    done = restarted.flush()
    assert [(d.kind, d.state) for d in done] == [("positions", "delivered"), ("bind", "delivered")]
    assert len(done[0].server_ids) == 2 and restarted.pending() == []
    assert restarted.flush() == [] and len(_floor(app_client, auth, user_token)) == 1
    with app.state.sessionmaker() as s:
        assert s.scalar(select(func.count()).select_from(PositionRow)) == 2


def test_without_consent_queued_reports_are_dropped_or_fail_without_blocking(
    imported, app_client, auth, user_token, tmp_path, oil_client
):
    net = Switch(app_client._transport)
    c = OilClient(base_url="http://testserver", token=user_token, transport=net, max_retries=0)
    dev = OilDevice(c, cache=tmp_path)
    info = dev.enable_position_reports()
    net.down = True
    dev.report_positions([_here()])
    net.down = False
    dev.enable_position_reports(False)  # opting out drops what is still queued
    assert dev.pending() == [] and dev.report_positions([_here()]) is None
    dev.enable_position_reports()
    # consent withdrawn elsewhere (another client of the same user) while this device
    # still believes it is opted in: the report fails for good, the bind after it goes
    oil_client(user_token).set_positions_consent(False, device=info.id)
    failed = dev.report_positions([_here()])
    assert failed is not None and failed.state == "failed" and "opted in" in (failed.error or "")
    later = dev.submit_bind("1-A", T0, T0 + timedelta(seconds=30), scans=SCANS, building="tiny")
    assert later.state == "delivered"
