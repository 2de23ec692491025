"""SDK v1 against the real app: uploads, binds (idempotent retries), reads, errors."""

from __future__ import annotations

import gzip
import json
import uuid
from datetime import UTC, datetime, timedelta

import httpx
import pytest

import client
from client import (
    APIError,
    AuthenticationError,
    NoResponseError,
    NotFoundError,
    OilClient,
    OilError,
    PermissionDeniedError,
    Reading,
    Scan,
    ServerError,
    UnprocessableEntityError,
    UnreadableResponseError,
)

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def _scans(n: int = 3, start: datetime = T0) -> list[Scan]:
    return [
        Scan(
            start + timedelta(seconds=5 * i),
            (Reading("00:11:22:33:44:55", -55.0 - i, 2412), Reading("00:11:22:33:44:66", -70.0)),
        )
        for i in range(n)
    ]


def test_all_is_sorted_and_complete():
    assert client.__all__ == sorted(client.__all__)
    public = {n for n in dir(client) if not n.startswith("_")}
    assert set(client.__all__) == public  # no stray public name, no private module leaked
    for name in client.__all__:
        assert getattr(client, name).__module__.startswith("client.")


def test_exception_names_shadow_neither_httpx_nor_pydantic():
    import pydantic

    clash = {n for n in client.__all__ if hasattr(httpx, n) or hasattr(pydantic, n)}
    assert clash == set()


def test_exception_tree():
    for cls in (
        AuthenticationError,
        NotFoundError,
        UnprocessableEntityError,
        PermissionDeniedError,
        ServerError,
    ):
        assert issubclass(cls, APIError) and issubclass(cls, OilError)
    assert issubclass(NoResponseError, OilError) and not issubclass(NoResponseError, APIError)
    assert issubclass(UnreadableResponseError, NoResponseError)
    assert issubclass(client.TokenExpiredError, AuthenticationError)
    assert issubclass(client.LocalStorageError, OilError)
    assert not issubclass(client.LocalStorageError, APIError | NoResponseError)


def test_import_read_and_bind(oil_client, admin_token, user_token, tiny_building):
    from oil.floorplan.geojson import dump_geojson

    admin = oil_client(admin_token)
    report = admin.import_floorplan("tiny", dump_geojson(tiny_building))
    assert (report.plan_version, report.floors, report.spaces) == (1, 2, 8)
    user = oil_client(user_token, device_id="phone-9", device_model="Pixel 7")
    (b,) = user.buildings()
    assert b.name == "tiny" and b.space_count == 8
    assert [f.name for f in user.building("tiny").floors] == ["1", "2"]
    assert [f.level for f in user.floors("tiny")] == [1, 2]
    plan = user.floorplan("tiny")
    assert plan.name == "tiny" and [f.name for f in plan.floors] == ["1", "2"]
    spaces = {s.name: s for s in user.spaces("tiny", "1")}
    assert spaces["1-A"].category == "room" and spaces["1-A"].polygon is not None
    assert spaces["1-A"].centroid == pytest.approx((2.0, 2.0))

    bind = user.submit_bind("1-A", T0, T0 + timedelta(seconds=20), scans=_scans(3), building="tiny")
    # the space's only bind: Algorithm 2, line 5 (no information) accepts it
    assert (bind.status, bind.scan_count, bind.replayed) == ("accepted", 3, False)
    again = user.submit_bind(
        "1-A", T0, T0 + timedelta(seconds=20), scans=_scans(3), bind_id=bind.id, building="tiny"
    )
    assert again.replayed and again.id == bind.id and again.received_at == bind.received_at
    assert user.bind(bind.id) == bind

    ids = user.upload_scans(_scans(4, start=T0 + timedelta(minutes=5)))
    assert len(ids) == 4
    later = user.submit_bind("1-B", T0 + timedelta(minutes=5), T0 + timedelta(minutes=6))
    assert later.scan_count == 4 and later.building == "tiny"


def test_errors_carry_status_problem_and_response(oil_client, user_token, make_token):
    user = oil_client(user_token)
    with pytest.raises(NotFoundError) as e:
        user.building("nowhere")
    assert e.value.status == 404 and e.value.problem["field"] == "path.building"
    assert isinstance(e.value.response, httpx.Response)
    with pytest.raises(UnprocessableEntityError) as e:
        user.upload_scans(
            [
                {
                    "timestamp": "2026-01-01T00:00:00Z",
                    "readings": [{"bssid": "00:11:22:33:44:55", "rssi": 10}],
                }
            ]
        )
    assert e.value.field == "body.scans.0.readings.0.rssi"
    with pytest.raises(PermissionDeniedError):
        user.import_floorplan("x", b"<corpus/>")
    with pytest.raises(AuthenticationError):
        oil_client("oil_wrong").buildings()


def test_bind_retries_after_a_lost_response(
    oil_client, admin_token, user_token, tiny_building, app_client
):
    """The first attempt reaches the server but its answer is lost: the retry gets it."""
    from oil.floorplan.geojson import dump_geojson

    oil_client(admin_token).import_floorplan("tiny", dump_geojson(tiny_building))
    inner = app_client._transport
    state = {"calls": 0}

    class Flaky(httpx.BaseTransport):
        def handle_request(self, request):
            state["calls"] += 1
            response = inner.handle_request(request)
            if state["calls"] == 1:
                response.read()
                raise httpx.ReadTimeout("lost", request=request)
            return response

    c = OilClient(
        base_url="http://testserver",
        token=user_token,
        transport=Flaky(),
        backoff=0.0,
        device_id="d",
    )
    bind = c.submit_bind("1-C", T0, T0 + timedelta(seconds=10), scans=_scans(2), building="tiny")
    assert state["calls"] == 2 and bind.replayed and bind.scan_count == 2


def test_transport_errors_are_wrapped():
    def refuse(request):
        raise httpx.ConnectError("refused", request=request)

    c = OilClient(
        base_url="http://x", token="t", transport=httpx.MockTransport(refuse), retry_horizon=0
    )
    with pytest.raises(NoResponseError):
        c.submit_bind("s", T0, T0, scans=_scans(1), bind_id=uuid.uuid4())
    assert c.health() is False


def _answering(response: httpx.Response) -> OilClient:
    def answer(request: httpx.Request) -> httpx.Response:
        return httpx.Response(
            response.status_code, headers=response.headers, content=response.content
        )

    return OilClient(
        base_url="http://x", token="t", transport=httpx.MockTransport(answer), retry_horizon=0
    )


PORTAL = httpx.Response(200, html="<html>Sign in to the Wi-Fi</html>")


@pytest.mark.parametrize(
    "response",
    [
        PORTAL,  # a captive portal's login page
        httpx.Response(200, json={"unexpected": 1}),  # not what the OIL server sends
        httpx.Response(200, json=[1, 2]),
        httpx.Response(201, json={"scan_ids": None}),
    ],
)
def test_a_success_the_sdk_cannot_read_is_one_error_of_the_tree(response):
    # these escaped as raw json.JSONDecodeError / KeyError / TypeError
    c = _answering(response)
    calls = [
        c.me,
        c.buildings,
        lambda: c.bind(uuid.UUID(int=1)),
        lambda: c.coverage("b", "f"),
        lambda: c.upload_scans(_scans(1)),
        lambda: c.submit_bind("s", T0, T0, scans=_scans(1)),
    ]
    for call in calls:
        with pytest.raises(UnreadableResponseError) as e:
            call()
        assert isinstance(e.value, NoResponseError)  # a device takes it as offline
        assert e.value.response.status_code == response.status_code
        assert isinstance(e.value.__cause__, ValueError | KeyError | TypeError | AttributeError)
    assert c.health() is False


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"base_url": "http://[::1", "token": "t"}, "base_url 'http://\\[::1' is not a URL"),
        ({"base_url": "http://x", "token": "t\u00f6ken"}, "token must be printable ASCII"),
        ({"base_url": "http://x", "token": "oil_a\nX-Injected: 1"}, "without spaces"),
    ],
)
def test_bad_construction_arguments_are_value_errors(kwargs, match):
    # were httpx.InvalidURL, a UnicodeEncodeError at the first request, a header with "\n"
    with pytest.raises(ValueError, match=match):
        OilClient(**kwargs)


def test_a_body_that_cannot_be_decoded_is_no_response():
    # httpx.DecodingError (not a TransportError) escaped raw
    def broken(request: httpx.Request) -> httpx.Response:
        return httpx.Response(200, content=b"not gzip", headers={"Content-Encoding": "gzip"})

    c = OilClient(
        base_url="http://x", token="t", transport=httpx.MockTransport(broken), retry_horizon=0
    )
    with pytest.raises(NoResponseError) as e:
        c.buildings()
    assert isinstance(e.value.__cause__, httpx.DecodingError)


def test_server_errors_are_retried_then_raised():
    calls = []

    def fail(request):
        calls.append(request)
        return httpx.Response(503, json={"title": "down", "status": 503, "detail": "maintenance"})

    c = OilClient(
        base_url="http://x",
        token="t",
        transport=httpx.MockTransport(fail),
        backoff=0.0,
        max_retries=2,
    )
    with pytest.raises(ServerError) as e:
        c.buildings()
    assert len(calls) == 3 and e.value.detail == "maintenance"


def test_large_documents_travel_gzipped(
    oil_client, admin_token, user_token, tiny_building, app_client
):
    """The server gzips what is worth it (the route network, the floor plan); the SDK's
    httpx asks for gzip and reads it transparently."""
    from oil.floorplan.geojson import dump_geojson

    oil_client(admin_token).import_floorplan("tiny", dump_geojson(tiny_building))
    inner = app_client._transport
    seen: list[tuple[str, str | None, bytes]] = []

    class Spy(httpx.BaseTransport):
        def handle_request(self, request):
            r = inner.handle_request(request)
            raw = b"".join(r.stream)
            seen.append((request.url.path, r.headers.get("content-encoding"), raw))
            return httpx.Response(r.status_code, headers=r.headers, content=raw, request=request)

    spied = OilClient(base_url="http://testserver", token=user_token, transport=Spy())
    net = spied.routes("tiny").value
    plan = spied.floorplan("tiny")
    assert net.n_nodes > 0 and plan.name == "tiny"
    assert [(p, enc) for p, enc, _ in seen] == [
        ("/v1/buildings/tiny/routes", "gzip"),
        ("/v1/buildings/tiny/floorplan", "gzip"),
    ]
    for _, _, raw in seen:
        text = gzip.decompress(raw)
        assert json.loads(text) and len(raw) < len(text) / 2


def test_one_funnel_retries_revalidations_with_backoff(monkeypatch):
    """A versioned read goes through the same funnel: 5xx retried with doubling backoff,
    then the 304 answered as None (the cached copy stands)."""
    import client._client as funnel

    sleeps: list[float] = []
    monkeypatch.setattr(funnel.time, "sleep", sleeps.append)
    calls: list[str | None] = []

    def flaky(request):
        calls.append(request.headers.get("if-none-match"))
        if len(calls) < 3:
            return httpx.Response(503, json={"title": "busy", "status": 503})
        return httpx.Response(304, headers={"ETag": '"cov-1"'})

    c = OilClient(base_url="http://x", token="t", transport=httpx.MockTransport(flaky), jitter=0)
    assert c.coverage("b", "1", etag='"cov-1"') is None
    assert calls == ['"cov-1"'] * 3 and sleeps == [0.2, 0.4]
    calls.clear()
    with pytest.raises(ServerError):  # without an ETag a 304 is no answer; 5xx exhausts
        OilClient(
            base_url="http://x",
            token="t",
            transport=httpx.MockTransport(lambda r: httpx.Response(500)),
            max_retries=1,
            backoff=0.5,
            jitter=0,
        ).coverage("b", "1")
    assert sleeps == [0.2, 0.4, 0.5]


def test_import_floorplan_sends_a_dxf_file_as_dxf_in_its_own_units(oil_client, admin_token):
    # The SDK used to label every non-XML body GeoJSON (a DXF file: 422) and to send
    # units=m, overriding the DXF's $INSUNITS header (millimetres: a floor 20 km wide).
    import io

    from client._client import _plan_media_type
    from tests.oil.floorplan.test_dxf import office_doc

    buf = io.StringIO()
    office_doc(insunits=4, scale=1000.0).write(buf)
    data = buf.getvalue().encode()
    assert _plan_media_type(data) == "application/dxf"
    report = oil_client(admin_token).import_floorplan("dxf-mm", data)
    assert (report.format, report.floors, report.spaces) == ("dxf", 1, 6)
