"""The device's outbox: binds and scans made offline are kept on disk, in order, and
delivered exactly once — by ``flush()``, after the next successful call, after a restart
of the app, after a lost response."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime, timedelta

import httpx
import pytest
from sqlalchemy import func, select

from client import (
    NoResponseError,
    OilClient,
    OilDevice,
    Outbox,
    Reading,
    Scan,
    ServerError,
    TooManyRequestsError,
    UnreadableResponseError,
)
from server.models import BindRow, BindScanRow, ScanRow

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def _scans(n: int = 3, start: datetime = T0) -> list[Scan]:
    return [
        Scan(
            start + timedelta(seconds=5 * i),
            (Reading("00:11:22:33:44:55", -55.0 - i), Reading("00:11:22:33:44:66", -70.0)),
        )
        for i in range(n)
    ]


def _count(app, model) -> int:
    with app.state.sessionmaker() as s:
        return int(s.scalar(select(func.count()).select_from(model)))


class Switch(httpx.BaseTransport):
    """The real app behind a network that is up or down; ``lose`` responses to writes
    are lost after the server handled the request (reads, e.g. the device's first
    ``GET /healthz`` for the server's clock, are answered); behind a ``portal`` every
    request is answered 200 with a captive portal's login page (the server never sees
    it); with ``status`` (e.g. 503) every request is answered so by a server that cannot
    serve."""

    def __init__(self, inner: httpx.BaseTransport) -> None:
        self.inner, self.up, self.lose, self.portal = inner, True, 0, False
        self.status: int | None = None
        self.redirect: int | None = None  # e.g. 302: a portal redirecting to its login page
        self.paths: list[str] = []

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        if not self.up:
            raise httpx.ConnectError("network is down", request=request)
        if self.portal:
            return httpx.Response(200, html="<html>Sign in to the Wi-Fi</html>")
        if self.redirect is not None:
            return httpx.Response(self.redirect, headers={"Location": "http://portal.test/login"})
        if self.status is not None:
            problem = {"title": "Service Unavailable", "detail": "database unreachable"}
            return httpx.Response(self.status, json=problem)
        self.paths.append(request.url.path)
        r = self.inner.handle_request(request)
        if self.lose and request.method != "GET":
            self.lose -= 1
            r.read()
            raise httpx.ReadError("connection reset", request=request)
        return r


@pytest.fixture
def net(app_client, oil_client, admin_token, tiny_building) -> Switch:
    from oil.floorplan.geojson import dump_geojson

    oil_client(admin_token).import_floorplan("tiny", dump_geojson(tiny_building))
    return Switch(app_client._transport)


def _device(net: Switch, token: str, directory, **kwargs) -> OilDevice:
    c = OilClient(
        base_url="http://testserver",
        token=token,
        transport=net,
        device_id="phone-1",
        retry_horizon=0,
    )
    return OilDevice(c, cache=directory, **kwargs)


def test_offline_writes_wait_on_disk_and_arrive_once_after_a_restart(
    net, user_token, tmp_path, app
):
    net.up = False
    device = _device(net, user_token, tmp_path)
    batch = device.upload_scans(_scans(4))
    over = device.submit_bind("1-A", T0, T0 + timedelta(seconds=20), building="tiny")
    inline = device.submit_bind(
        "1-B",
        T0 + timedelta(minutes=5),
        T0 + timedelta(minutes=6),
        scans=_scans(2, T0 + timedelta(minutes=5)),
        building="tiny",
    )
    assert [d.state for d in (batch, over, inline)] == ["queued"] * 3
    assert [(d.kind, d.id) for d in device.pending()] == [
        ("scans", batch.id),
        ("bind", over.id),
        ("bind", inline.id),
    ]
    assert len(batch.scan_ids) == 4 and len(inline.scan_ids) == 2
    device.close()  # the app is closed (or killed): the outbox is on disk
    assert _count(app, ScanRow) == 0

    net.up = True
    again = _device(net, user_token, tmp_path)
    out = again.flush()
    assert [(d.id, d.state) for d in out] == [(x.id, "delivered") for x in (batch, over, inline)]
    assert out[1].bind is not None and out[1].bind.scan_count == 4  # the scans went first
    assert out[0].server_ids and len(out[0].server_ids) == 4
    assert again.pending() == [] and again.flush() == []
    assert _count(app, ScanRow) == 6 and _count(app, BindRow) == 2
    assert _count(app, BindScanRow) == 6


def test_a_lost_response_is_sent_again_and_replayed(net, user_token, tmp_path, app):
    device = _device(net, user_token, tmp_path)
    net.lose = 1
    d = device.submit_bind("1-C", T0, T0 + timedelta(seconds=10), scans=_scans(2), building="tiny")
    assert d.state == "queued" and "connection reset" in (d.error or "")
    assert _count(app, BindRow) == 1  # the server has it; the device does not know yet
    (sent,) = device.flush()
    assert sent.state == "delivered" and sent.bind is not None and sent.bind.replayed
    assert _count(app, BindRow) == 1 and _count(app, ScanRow) == 2


def test_queued_writes_go_out_after_the_next_successful_call(net, user_token, tmp_path, app):
    device = _device(net, user_token, tmp_path)
    net.up = False
    assert device.upload_scans(_scans(3)).state == "queued"
    with pytest.raises(NoResponseError):  # offline with nothing cached
        device.coverage("tiny", "1")
    net.up = True
    device.coverage("tiny", "1")  # a read: then the outbox is delivered
    assert net.paths[-1] == "/v1/scans" and device.pending() == []
    assert _count(app, ScanRow) == 3


def test_an_entry_refused_for_good_is_kept_aside_and_the_rest_flows(net, user_token, tmp_path, app):
    device = _device(net, user_token, tmp_path)
    bad = device.submit_bind(
        "no-such-room", T0, T0 + timedelta(seconds=5), scans=_scans(1), building="tiny"
    )
    assert bad.state == "failed" and "no-such-room" in (bad.error or "")
    good = device.submit_bind(
        "1-A", T0, T0 + timedelta(seconds=5), scans=_scans(1), building="tiny"
    )
    assert good.state == "delivered"
    (kept,) = device.pending()
    assert (kept.id, kept.state) == (bad.id, "failed") and device.flush() == []
    assert device.outbox.discard_failed() == 1 and device.pending() == []


def test_the_outbox_is_durable_fifo_and_idempotent_on_its_keys(tmp_path):
    box = Outbox(tmp_path)
    keys = [uuid.uuid4() for _ in range(3)]
    for i, k in enumerate(keys):
        box.put("bind", k, {"n": i})
    box.put("bind", keys[0], {"n": 99})  # the same key again: nothing new
    box.attempted(keys[1], "timeout")
    box.close()
    box = Outbox(tmp_path)
    got = box.entries()
    assert [(e.key, e.body, e.attempts) for e in got] == [
        (keys[0], {"n": 0}, 0),
        (keys[1], {"n": 1}, 1),
        (keys[2], {"n": 2}, 0),
    ]
    assert box._db.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    box.done(keys[0])
    box.failed(keys[1], "422")
    assert box.queued() == 1 and [e.key for e in box.entries("failed")] == [keys[1]]
    box.close()


def test_behind_a_captive_portal_writes_wait_and_reads_come_from_the_cache(
    net, user_token, tmp_path, app
):
    device = _device(net, user_token, tmp_path)
    cov = device.coverage("tiny", "1")  # cached while online
    net.portal = True  # a 200 login page for everything: raw JSONDecodeErrors escaped
    d = device.submit_bind("1-A", T0, T0 + timedelta(seconds=5), scans=_scans(2), building="tiny")
    assert d.state == "queued" and "cannot read" in (d.error or "")
    assert device.upload_scans(_scans(1, T0 + timedelta(minutes=1))).state == "queued"
    assert device.coverage("tiny", "1") == cov  # from the cache, as offline
    assert device.prefetch({"00:11:22:33:44:55": -50.0}).offline
    assert _count(app, BindRow) == 0
    net.portal = False
    out = device.flush()
    assert [x.state for x in out] == ["delivered", "delivered"] and device.pending() == []
    assert _count(app, BindRow) == 1 and _count(app, ScanRow) == 3


@pytest.mark.parametrize("status", [302, 307])
def test_a_redirect_is_offline_not_a_refusal(net, user_token, tmp_path, app, status):
    device = _device(net, user_token, tmp_path)
    cov = device.coverage("tiny", "1")
    net.redirect = status  # a portal's redirect: the bind was "failed" for good, reads raised
    d = device.submit_bind("1-A", T0, T0 + timedelta(seconds=5), scans=_scans(2), building="tiny")
    assert d.state == "queued" and "portal.test/login" in (d.error or "")
    assert device.coverage("tiny", "1") == cov
    assert device.prefetch({"00:11:22:33:44:55": -50.0}).offline
    with pytest.raises(UnreadableResponseError, match="not followed"):
        device.client.buildings()
    assert _count(app, BindRow) == 0 and "/login" not in " ".join(net.paths)
    net.redirect = None
    assert [x.state for x in device.flush()] == ["delivered"] and device.pending() == []
    assert _count(app, BindRow) == 1 and _count(app, ScanRow) == 2
    device.close()


@pytest.mark.parametrize("status", [503, 429])
def test_a_server_that_cannot_serve_leaves_cached_reads_to_the_cache(
    net, user_token, tmp_path, app, status
):
    device = _device(net, user_token, tmp_path)
    cov = device.coverage("tiny", "1")
    routes = device.routes("tiny")
    net.status = status  # e.g. its database is down: was a ServerError despite the cache
    assert device.coverage("tiny", "1") == cov
    assert device.routes("tiny").n_nodes == routes.n_nodes
    assert device.prefetch({"00:11:22:33:44:55": -50.0}).offline
    assert device.submit_bind("1-A", T0, T0 + timedelta(seconds=5), building="tiny").state == (
        "queued"
    )
    with pytest.raises(ServerError if status == 503 else TooManyRequestsError):
        device.coverage("tiny", "2")  # nothing cached: the server's answer


@pytest.mark.parametrize("why", ["expired", "revoked"])
def test_a_refused_token_keeps_every_upload_queued_until_a_new_token_sends_them(
    net, app, make_token, tmp_path, why
):
    """A token that expires (or is revoked) meanwhile: reads raise ``TokenExpiredError``
    (or a plain ``AuthenticationError``, so the app tells "get a new token" from "this
    token is gone"); uploads stay queued, in order, nothing lost; with a new token
    (``set_token``) the next flush delivers them all, once."""
    from sqlalchemy import update

    from client import AuthenticationError, TokenExpiredError
    from server.auth import hash_token
    from server.model_base import utcnow
    from server.models import ApiTokenRow

    token = make_token("user", name="nurse")
    device = _device(net, token, tmp_path)
    assert device.upload_scans(_scans(1)).state == "delivered"
    gone = {"revoked": True} if why == "revoked" else {"expires_at": utcnow()}
    with app.state.sessionmaker() as s:
        s.execute(
            update(ApiTokenRow).where(ApiTokenRow.token_hash == hash_token(token)).values(**gone)
        )
        s.commit()
    batch = device.upload_scans(_scans(2, T0 + timedelta(minutes=1)))
    bind = device.submit_bind(
        "1-A", T0, T0 + timedelta(seconds=20), scans=_scans(2), building="tiny"
    )
    assert (batch.state, bind.state) == ("queued", "queued")
    assert "401" in (batch.error or "") and bind.error is None  # FIFO: behind the batch
    assert device.flush()[0].state == "queued" and len(device.pending()) == 2
    with pytest.raises(AuthenticationError) as err:
        device.client.me()
    assert isinstance(err.value, TokenExpiredError) == (why == "expired")
    assert err.value.code == ("token-expired" if why == "expired" else "unauthenticated")
    assert _count(app, ScanRow) == 1 and _count(app, BindRow) == 0
    device.client.set_token(make_token("user", name="nurse"))
    out = device.flush()
    assert [(d.id, d.state) for d in out] == [(batch.id, "delivered"), (bind.id, "delivered")]
    assert device.pending() == [] and _count(app, ScanRow) == 5 and _count(app, BindRow) == 1
