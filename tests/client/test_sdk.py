"""SDK v1 against the real app: uploads, binds (idempotent retries), reads, errors."""

from __future__ import annotations

import uuid
from datetime import UTC, datetime, timedelta

import httpx
import pytest

import client
from client import (
    APIError,
    AuthenticationError,
    NotFoundError,
    OilClient,
    OilError,
    PermissionDeniedError,
    Reading,
    Scan,
    ServerError,
    TransportError,
    ValidationError,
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
    modules = {"_client", "_exceptions", "_models"}
    assert set(client.__all__) == public - modules
    for name in client.__all__:
        assert getattr(client, name).__module__.startswith("client.")


def test_exception_tree():
    for cls in (
        AuthenticationError,
        NotFoundError,
        ValidationError,
        PermissionDeniedError,
        ServerError,
    ):
        assert issubclass(cls, APIError) and issubclass(cls, OilError)
    assert issubclass(TransportError, OilError) and not issubclass(TransportError, APIError)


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
    assert user.floorplan("tiny")["oil:building"]["name"] == "tiny"
    spaces = {s.name: s for s in user.spaces("tiny", "1")}
    assert spaces["1-A"].category == "room" and spaces["1-A"].polygon is not None
    assert spaces["1-A"].centroid == pytest.approx((2.0, 2.0))

    bind = user.bind("1-A", T0, T0 + timedelta(seconds=20), scans=_scans(3), building="tiny")
    # the space's only bind: Algorithm 2, line 5 (no information) accepts it
    assert (bind.status, bind.scan_count, bind.replayed) == ("accepted", 3, False)
    again = user.bind(
        "1-A", T0, T0 + timedelta(seconds=20), scans=_scans(3), bind_id=bind.id, building="tiny"
    )
    assert again.replayed and again.id == bind.id and again.received_at == bind.received_at
    assert user.get_bind(bind.id) == bind

    ids = user.upload_scans(_scans(4, start=T0 + timedelta(minutes=5)))
    assert len(ids) == 4
    later = user.bind("1-B", T0 + timedelta(minutes=5), T0 + timedelta(minutes=6))
    assert later.scan_count == 4 and later.building == "tiny"


def test_errors_carry_status_problem_and_response(oil_client, user_token, make_token):
    user = oil_client(user_token)
    with pytest.raises(NotFoundError) as e:
        user.building("nowhere")
    assert e.value.status == 404 and e.value.problem["field"] == "path.building"
    assert isinstance(e.value.response, httpx.Response)
    with pytest.raises(ValidationError) as e:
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
    bind = c.bind("1-C", T0, T0 + timedelta(seconds=10), scans=_scans(2), building="tiny")
    assert state["calls"] == 2 and bind.replayed and bind.scan_count == 2


def test_transport_errors_are_wrapped():
    def refuse(request):
        raise httpx.ConnectError("refused", request=request)

    c = OilClient(
        base_url="http://x", token="t", transport=httpx.MockTransport(refuse), backoff=0.0
    )
    with pytest.raises(TransportError):
        c.bind("s", T0, T0, scans=_scans(1), bind_id=uuid.uuid4())
    assert c.health() is False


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
