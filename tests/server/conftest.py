"""Server test helpers: a building imported through the API, scan payload factories."""

from __future__ import annotations

import uuid
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime, timedelta
from typing import Any

import pytest

T0 = datetime(2026, 1, 5, 9, 0, tzinfo=UTC)


def iso(t: datetime) -> str:
    return t.isoformat().replace("+00:00", "Z")


def scan_payload(t: datetime, n: int = 3, rssi: float = -60.0) -> dict[str, Any]:
    return {
        "timestamp": iso(t),
        "readings": [
            {"bssid": f"00:11:22:33:44:{i:02x}", "rssi": rssi - 5 * i, "frequency": 2412 + 5 * i}
            for i in range(n)
        ],
    }


def bind_payload(
    space: str = "1-A",
    *,
    building: str | None = "tiny",
    start: datetime = T0,
    seconds: float = 60,
    scans: int | None = 3,
    client_id: str = "phone-1",
    model: str = "Pixel 7",
    bind_id: uuid.UUID | None = None,
    readings: Sequence[Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """A ``POST /v1/binds`` body; ``readings``: one ``{bssid: dBm}`` per inline scan
    (instead of ``scans`` scans of :func:`scan_payload`'s fixed readings)."""
    end = start + timedelta(seconds=seconds)
    body: dict[str, Any] = {
        "id": str(bind_id or uuid.uuid4()),
        "space": space,
        "start": iso(start),
        "end": iso(end),
        "device": {"client_id": client_id, "model": model},
    }
    if building is not None:
        body["building"] = building
    if readings is not None:
        step = seconds / max(len(readings), 1)
        body["scans"] = [
            {
                "timestamp": iso(start + timedelta(seconds=i * step)),
                "readings": [{"bssid": b, "rssi": v} for b, v in scan.items()],
            }
            for i, scan in enumerate(readings)
        ]
    elif scans:
        step = seconds / max(scans, 1)
        body["scans"] = [scan_payload(start + timedelta(seconds=i * step)) for i in range(scans)]
    return body


def import_plan(client: Any, headers: dict[str, str], name: str, building: Any) -> Any:
    """``POST /v1/admin/buildings/{name}/floorplan`` with ``building`` as OIL GeoJSON."""
    from oil.floorplan.geojson import dumps_geojson

    return client.post(
        f"/v1/admin/buildings/{name}/floorplan",
        content=dumps_geojson(building),
        headers={**headers, "Content-Type": "application/geo+json"},
    )


@pytest.fixture
def imported(app_client, admin_token, auth, tiny_building) -> dict[str, Any]:
    """``tiny_building`` imported through the admin endpoint (as OIL GeoJSON)."""
    r = import_plan(app_client, auth(admin_token), "tiny", tiny_building)
    assert r.status_code == 200, r.text
    return r.json()


@pytest.fixture
def post_bind(app_client, user_token, auth) -> Callable[..., Any]:
    def _post(body: dict[str, Any], token: str | None = None):
        return app_client.post("/v1/binds", json=body, headers=auth(token or user_token))

    return _post


@pytest.fixture
def make_bind() -> Callable[..., dict[str, Any]]:
    """``make_bind(space="1-A", *, building="tiny", start=T0, seconds=60, scans=3, ...)``."""
    return bind_payload


@pytest.fixture
def make_scan() -> Callable[..., dict[str, Any]]:
    """``make_scan(t, n=3, rssi=-60.0)``: one scan payload with ``n`` readings."""
    return scan_payload


@pytest.fixture
def no_derived_hooks(monkeypatch) -> None:
    """Detach the derived-state hooks (bind filter, fingerprints, coverage, routes) so a
    foundation test exercises storage alone. The fuzz, demo and SDK tests keep them."""
    from server.services import binds, buildings

    monkeypatch.setattr(binds, "AFTER_BIND_STORED", [])
    monkeypatch.setattr(buildings, "BEFORE_IMPORT", [])
    monkeypatch.setattr(buildings, "AFTER_IMPORT", [])
