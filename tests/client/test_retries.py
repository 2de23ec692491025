"""The request funnel's retries: a horizon longer than a server restart, exponential
backoff with jitter, ``Retry-After``, idempotent scan uploads, and the ids on the error
(so the caller can send the very same write again)."""

from __future__ import annotations

import time
import uuid
from datetime import UTC, datetime, timedelta

import httpx
import pytest
from sqlalchemy import func, select

import client._client as funnel
from client import ConflictError, NoResponseError, OilClient, Reading, Scan, ServerError
from server.models import BindRow, ScanRow

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def _scans(n: int = 3, start: datetime = T0) -> list[Scan]:
    return [
        Scan(start + timedelta(seconds=5 * i), (Reading("00:11:22:33:44:55", -55.0 - i, 2412),))
        for i in range(n)
    ]


def _count(app, model) -> int:
    with app.state.sessionmaker() as s:
        return int(s.scalar(select(func.count()).select_from(model)))


class VirtualTime:
    """``time.sleep`` of the funnel replaced: sleeping advances this clock instantly."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.now = 0.0
        self.sleeps: list[float] = []
        monkeypatch.setattr(funnel.time, "sleep", self.sleep)

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += seconds


class Outage(httpx.BaseTransport):
    """The real app behind a network that refuses connections until ``until`` seconds
    of virtual time (a server restart)."""

    def __init__(self, inner: httpx.BaseTransport, clock: VirtualTime, until: float) -> None:
        self.inner, self.clock, self.until = inner, clock, until
        self.calls = 0

    def handle_request(self, request: httpx.Request) -> httpx.Response:
        self.calls += 1
        if self.clock.now < self.until:
            raise httpx.ConnectError("connection refused", request=request)
        return self.inner.handle_request(request)


@pytest.fixture
def imported(oil_client, admin_token, tiny_building):
    from oil.floorplan.geojson import dump_geojson

    oil_client(admin_token).import_floorplan("tiny", dump_geojson(tiny_building))


def test_a_bind_survives_a_server_restart(imported, app_client, user_token, app, monkeypatch):
    """A restart takes about 2.6 s: the default horizon (30 s) outlasts it, and the bind
    is stored once."""
    clock = VirtualTime(monkeypatch)
    net = Outage(app_client._transport, clock, until=3.0)
    c = OilClient(base_url="http://testserver", token=user_token, transport=net)
    bind = c.submit_bind("1-A", T0, T0 + timedelta(seconds=10), scans=_scans(), building="tiny")
    assert not bind.replayed and bind.scan_count == 3
    assert net.calls == len(clock.sleeps) + 1 and 3.0 <= sum(clock.sleeps) < 30.0
    assert _count(app, BindRow) == 1 and _count(app, ScanRow) == 3


def test_retries_stop_at_the_horizon_and_the_error_names_the_ids(
    imported, app_client, user_token, app, monkeypatch
):
    clock = VirtualTime(monkeypatch)
    net = Outage(app_client._transport, clock, until=1e9)
    c = OilClient(base_url="http://testserver", token=user_token, transport=net, retry_horizon=20)
    scans = _scans()
    with pytest.raises(NoResponseError) as e:
        c.submit_bind("1-A", T0, T0 + timedelta(seconds=10), scans=scans, building="tiny")
    err = e.value
    assert isinstance(err.bind_id, uuid.UUID) and len(err.scan_ids) == 3
    assert err.attempts == net.calls == len(clock.sleeps) + 1
    assert 20.0 - c.max_backoff < sum(clock.sleeps) <= 20.0
    net.until = 0.0  # the server is back: the same write again, by its ids
    again = c.submit_bind(
        "1-A",
        T0,
        T0 + timedelta(seconds=10),
        scans=scans,
        building="tiny",
        bind_id=err.bind_id,
        scan_ids=err.scan_ids,
    )
    assert again.id == err.bind_id and not again.replayed
    assert c.submit_bind(
        "1-A", T0, T0 + timedelta(seconds=10), scans=scans, building="tiny", bind_id=err.bind_id
    ).replayed
    assert _count(app, BindRow) == 1 and _count(app, ScanRow) == 3


def test_upload_scans_is_retried_after_a_lost_response_and_stored_once(
    app_client, user_token, app, monkeypatch
):
    VirtualTime(monkeypatch)
    inner, calls = app_client._transport, {"n": 0}

    class LoseFirstResponse(httpx.BaseTransport):
        def handle_request(self, request):
            calls["n"] += 1
            r = inner.handle_request(request)
            if calls["n"] == 1:
                r.read()  # the server committed; the answer is lost
                raise httpx.ReadError("connection reset", request=request)
            return r

    c = OilClient(base_url="http://testserver", token=user_token, transport=LoseFirstResponse())
    ids = c.upload_scans(_scans(4))
    assert calls["n"] == 2 and len(set(ids)) == 4
    assert _count(app, ScanRow) == 4

    def down(request):
        raise httpx.ConnectError("down", request=request)

    offline = OilClient(
        base_url="http://x", token="t", transport=httpx.MockTransport(down), retry_horizon=0
    )
    with pytest.raises(NoResponseError) as e:  # and the ids travel on the error
        offline.upload_scans(_scans(2))
    assert len(e.value.scan_ids) == 2 and e.value.attempts == 1


def test_the_ids_are_made_once_per_scan(app_client, user_token, app):
    """A scan's own id is kept; a resend with the error's ids is a replay."""
    c = OilClient(base_url="http://testserver", token=user_token, transport=app_client._transport)
    own = uuid.uuid4()
    scans = [Scan(T0, (Reading("aa:bb:cc:dd:ee:ff", -60.0),), id=own), *_scans(2, T0)]
    body, ids = c._scans_body(scans)
    assert ids[0] == own and len(set(ids)) == 3
    first = c.upload_scans(scans, scan_ids=ids)
    assert c.upload_scans(scans, scan_ids=ids) == first
    assert _count(app, ScanRow) == 3
    with pytest.raises(ValueError, match="2 scan_ids for 3 scans"):
        c.upload_scans(scans, scan_ids=ids[:2])


def test_backoff_doubles_with_jitter_up_to_the_cap(monkeypatch):
    clock = VirtualTime(monkeypatch)

    def down(request):
        raise httpx.ConnectError("down", request=request)

    def waits(seed: int | None, jitter: float) -> list[float]:
        clock.sleeps.clear()
        c = OilClient(
            base_url="http://x",
            token="t",
            transport=httpx.MockTransport(down),
            backoff=0.5,
            max_backoff=4.0,
            retry_horizon=40.0,
            jitter=jitter,
            seed=seed,
        )
        with pytest.raises(NoResponseError):
            c.buildings()
        return list(clock.sleeps)

    plain = waits(None, 0.0)
    assert plain[:5] == [0.5, 1.0, 2.0, 4.0, 4.0] and sum(plain) <= 40.0
    jittered = waits(7, 0.5)
    assert jittered == waits(7, 0.5) != waits(8, 0.5)  # seeded: reproducible
    base = [min(4.0, 0.5 * 2**i) for i in range(len(jittered))]
    assert all(b / 2 <= w <= b for w, b in zip(jittered, base, strict=True))
    assert len(set(jittered)) == len(jittered)


def test_retry_after_lengthens_a_wait_and_4xx_is_not_retried(monkeypatch):
    clock = VirtualTime(monkeypatch)
    answers = [
        httpx.Response(503, headers={"Retry-After": "3"}, json={"status": 503}),
        httpx.Response(429, headers={"Retry-After": "soon"}, json={"status": 429}),
        httpx.Response(200, json=[]),
    ]
    c = OilClient(
        base_url="http://x",
        token="t",
        transport=httpx.MockTransport(lambda r: answers.pop(0)),
        jitter=0,
    )
    assert c.buildings() == []
    assert clock.sleeps == [3.0, 0.4]  # Retry-After 3 s; an unreadable one is ignored
    calls: list[httpx.Request] = []

    def conflict(request):
        calls.append(request)
        return httpx.Response(409, json={"status": 409, "detail": "bind id reused"})

    c = OilClient(base_url="http://x", token="t", transport=httpx.MockTransport(conflict))
    with pytest.raises(ConflictError) as e:
        c.submit_bind("1-A", T0, T0, scans=_scans(1))
    assert len(calls) == 1 and e.value.bind_id is not None and e.value.attempts == 1
    with pytest.raises(ServerError):  # a cap on the count as well as the horizon
        OilClient(
            base_url="http://x",
            token="t",
            transport=httpx.MockTransport(lambda r: httpx.Response(500)),
            max_retries=0,
        ).buildings()


class _Trickle(httpx.SyncByteStream):
    """A body sent a few bytes at a time, ``pause`` seconds apart (a server or a link that
    is alive but very slow: each read gets its bytes well within httpx's read timeout)."""

    def __init__(self, body: bytes, pause: float) -> None:
        self.body, self.pause, self.sent = body, pause, 0

    def __iter__(self):
        for i in range(0, len(self.body), 4):
            time.sleep(self.pause)
            self.sent += 1
            yield self.body[i : i + 4]


def test_timeout_bounds_the_whole_body_not_each_read():
    streams: list[_Trickle] = []

    def slow(request: httpx.Request) -> httpx.Response:
        streams.append(_Trickle(b"[" + b" " * 80 + b"]", pause=0.02))  # 21 chunks: 0.42 s
        return httpx.Response(200, headers={"Content-Type": "application/json"}, stream=streams[-1])

    c = OilClient(
        base_url="http://oil.test", token="t", transport=httpx.MockTransport(slow), timeout=0.1,
        retry_horizon=0,
    )  # fmt: skip
    with pytest.raises(NoResponseError, match="took longer than timeout"):
        c.buildings()  # was answered [] after the whole body, however long it took
    assert streams[0].sent < 21  # the rest was not waited for
    patient = OilClient(
        base_url="http://oil.test", token="t", transport=httpx.MockTransport(slow), timeout=5.0
    )
    assert patient.buildings() == [] and streams[1].sent == 21
    with pytest.raises(ValueError, match="timeout"):
        OilClient(base_url="http://oil.test", token="t", timeout=0)
